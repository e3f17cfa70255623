#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <stdexcept>
#include <vector>

#include "echinus/thread_pool.hpp"

using namespace echinus;

// The pool runs every index of every call exactly once, on any number of threads, also when calls
// follow each other faster than a worker wakes (a call ends when its indices are done, and a late
// worker can only claim indices of the call it saw announced), and rethrows a job's exception.
TEST(ThreadPool, EveryIndexOncePerCallAndExceptionsPropagate) {
    for (int threads : {2, 3, 4}) {
        ThreadPool pool(threads);
        std::vector<std::atomic<int>> hits(64);
        for (int call = 0; call < 20000; ++call) {
            const int count = 1 + (call * 7919) % 64;
            pool.run(count, [&](int i) { hits[static_cast<size_t>(i)].fetch_add(1, std::memory_order_relaxed); });
            for (int i = 0; i < 64; ++i) {
                ASSERT_EQ(hits[static_cast<size_t>(i)].exchange(0), i < count ? 1 : 0) << "call " << call << " index " << i;
            }
        }
        EXPECT_THROW(pool.run(16, [](int i) { if (i == 11) throw std::runtime_error("job 11"); }), std::runtime_error);
        int sum = 0;
        std::mutex m;
        pool.run(10, [&](int i) { std::lock_guard<std::mutex> l(m); sum += i; });  // usable after an exception
        EXPECT_EQ(sum, 45);
    }
}
