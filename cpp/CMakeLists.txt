# C++ unit tests of the header-only core (one file per header), run by `make test` through ctest.
cmake_minimum_required(VERSION 3.18)
project(echinus_cpp_tests LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
find_package(GTest REQUIRED)
find_package(Threads REQUIRED)
enable_testing()
file(GLOB TEST_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_*.cpp)
add_executable(echinus_tests ${TEST_SOURCES})
target_include_directories(echinus_tests PRIVATE include)
target_compile_options(echinus_tests PRIVATE -O2 -Wall -Wextra -Werror)
target_link_libraries(echinus_tests PRIVATE GTest::gtest_main Threads::Threads)
include(GoogleTest)
gtest_discover_tests(echinus_tests)

# World::step is built in two clones (AVX2, baseline) on x86-64 Linux; both must give the same bits.
add_executable(clone_trace tests/clone_trace.cpp)
add_executable(clone_trace_baseline tests/clone_trace.cpp)
target_compile_definitions(clone_trace_baseline PRIVATE ECHINUS_NO_CLONES)
# ... and pass 1 without its load-free shortcut (World::step_once) must give the same bits too.
add_executable(clone_trace_full_pass1 tests/clone_trace.cpp)
target_compile_definitions(clone_trace_full_pass1 PRIVATE ECHINUS_FULL_PASS1)
foreach(t clone_trace clone_trace_baseline clone_trace_full_pass1)
  target_include_directories(${t} PRIVATE include)
  target_compile_options(${t} PRIVATE -O3 -fno-math-errno -Wall -Wextra -Werror)
endforeach()
add_test(NAME core.clones_bit_identical
         COMMAND sh -c "$<TARGET_FILE:clone_trace> > clone.txt && $<TARGET_FILE:clone_trace_baseline> > baseline.txt && test -s clone.txt && cmp clone.txt baseline.txt")
add_test(NAME core.pass1_shortcut_bit_identical
         COMMAND sh -c "$<TARGET_FILE:clone_trace> > shortcut.txt && $<TARGET_FILE:clone_trace_full_pass1> > full_pass1.txt && test -s shortcut.txt && cmp shortcut.txt full_pass1.txt")
