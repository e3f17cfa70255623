cmake_minimum_required(VERSION 3.18)
project(echinus LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(Threads REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

# -O3 without -ffast-math: IEEE results, bit-identical run to run. -fno-math-errno only lets sqrt
# inline (errno is never read).
nanobind_add_module(_core NB_STATIC cpp/src/bindings.cpp cpp/src/bind_actuator.cpp cpp/src/bind_engine.cpp
                    cpp/src/bind_gait.cpp cpp/src/bind_policy.cpp cpp/src/bind_route.cpp cpp/src/bind_terrain.cpp
                    cpp/src/bind_world.cpp)
target_include_directories(_core PRIVATE cpp/include)
target_compile_options(_core PRIVATE -O3 -fno-math-errno -Wall -Wextra)
target_link_libraries(_core PRIVATE Threads::Threads)
install(TARGETS _core LIBRARY DESTINATION echinus)
