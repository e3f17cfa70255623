// Python twin: none (echinus.sim.world.BatchWorld and echinus.control.engine.run_many step on it).
// echinus/thread_pool.hpp -- the persistent worker pool of a batch of worlds (Batch.step, Batch.run_gait)
// and of many closed loops at once (run_loops). Which thread runs an index never changes its result.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace echinus {

// A persistent pool for batches stepped many times with few steps per call. Waking a sleeping thread
// costs ~40 us on the machines here, as much as stepping 32 worlds for 40 steps, so workers (and the
// caller, waiting for them) spin on an atomic for up to ~0.2 ms before they sleep on a condition
// variable (no PAUSE in the spin: on the EPYC it made the slowest calls 2-4x slower, BENCHMARKS.md).
// run() gives thread t the contiguous block t of [0, count) (block 0 to the caller), taken one index
// at a time from the block's own counter; a thread done with its block takes indices from the others'. So a world stays on the core whose cache holds it, and a slow world or a
// paused vCPU does not leave the other thread idle. Which thread runs index i does not change its result.
// A call ends when every index is done, not when every worker has checked in: a worker the OS has not
// scheduled yet (a busy machine, or still waking) does not hold up a call whose indices the caller took.
// Each block's counter carries the call's number in its high 32 bits, so a worker that wakes late, into
// a later call, can only claim indices of the call it saw announced.
class ThreadPool {
  public:
    explicit ThreadPool(int threads) {
        if (threads <= 0) threads = static_cast<int>(std::thread::hardware_concurrency());
        size_ = threads < 1 ? 1 : threads;
        lanes_ = std::make_unique<Lane[]>(static_cast<size_t>(size_));
        for (int t = 1; t < size_; ++t) workers_.emplace_back([this, t] { loop(t); });
    }
    ~ThreadPool() {
        {
            std::lock_guard<std::mutex> lock(m_);
            stop_.store(true);
            generation_.fetch_add(1);
        }
        cv_.notify_all();
        for (auto& w : workers_) w.join();
    }
    ThreadPool(const ThreadPool&) = delete;
    ThreadPool& operator=(const ThreadPool&) = delete;
    int size() const { return size_; }

    void run(int count, const std::function<void(int)>& fn) {
        if (size_ == 1 || count <= 1) {
            for (int i = 0; i < count; ++i) fn(i);
            return;
        }
        const std::uint32_t call = generation_.load() + 1;  // only run() writes it (one caller at a time)
        fn_.store(&fn, std::memory_order_relaxed);
        err_ = nullptr;
        remaining_.store(count, std::memory_order_relaxed);
        for (int t = 0; t < size_; ++t) {
            const auto begin = static_cast<std::uint64_t>(static_cast<long>(count) * t / size_);
            lanes_[t].end.store(static_cast<int>(static_cast<long>(count) * (t + 1) / size_), std::memory_order_relaxed);
            lanes_[t].next.store((static_cast<std::uint64_t>(call) << 32) | begin, std::memory_order_relaxed);
        }
        {
            std::lock_guard<std::mutex> lock(m_);
            generation_.store(call);  // publishes the lanes, fn_, remaining_ (seq_cst)
        }
        cv_.notify_all();
        block(0, call);
        for (long spin = 0; remaining_.load(std::memory_order_acquire) != 0; ++spin) {
            if (spin > kSpin) {
                std::unique_lock<std::mutex> lock(m_);
                done_.wait(lock, [this] { return remaining_.load(std::memory_order_acquire) == 0; });
                break;
            }
        }
        if (err_) std::rethrow_exception(err_);
    }

  private:
    static constexpr long kSpin = 200000;  // ~0.2 ms of polling before sleeping

    // Take and run indices of call `call` from every block, own block first.
    void block(int t, std::uint32_t call) {
        const std::function<void(int)>* fn = nullptr;
        for (int k = 0; k < size_; ++k) {
            Lane& l = lanes_[(t + k) % size_];
            std::uint64_t cur = l.next.load(std::memory_order_acquire);
            for (;;) {
                if (static_cast<std::uint32_t>(cur >> 32) != call) break;  // another call's block
                const int i = static_cast<int>(cur & 0xffffffffu);
                if (i >= l.end.load(std::memory_order_relaxed)) break;
                if (!l.next.compare_exchange_weak(cur, cur + 1, std::memory_order_acq_rel)) continue;
                // index i of this call is ours: the call cannot end (nor fn die) before we count it done
                if (!fn) fn = fn_.load(std::memory_order_relaxed);
                try {
                    (*fn)(i);
                } catch (...) {
                    std::lock_guard<std::mutex> lock(m_);
                    if (!err_) err_ = std::current_exception();
                }
                if (remaining_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
                    std::lock_guard<std::mutex> lock(m_);
                    done_.notify_one();
                }
                cur = l.next.load(std::memory_order_acquire);
            }
        }
    }
    void loop(int t) {
        std::uint32_t seen = 0;
        for (;;) {
            for (long spin = 0; generation_.load() == seen; ++spin) {
                if (spin > kSpin) {
                    std::unique_lock<std::mutex> lock(m_);
                    cv_.wait(lock, [&] { return generation_.load() != seen; });
                }
            }
            seen = generation_.load();
            if (stop_.load()) return;
            block(t, seen);
        }
    }

    int size_ = 1;
    std::vector<std::thread> workers_;
    std::mutex m_;
    std::condition_variable cv_, done_;
    std::atomic<const std::function<void(int)>*> fn_{nullptr};
    struct alignas(64) Lane {  // one block on its own cache line: (call << 32 | next index), end
        std::atomic<std::uint64_t> next{0};
        std::atomic<int> end{0};
    };
    std::unique_ptr<Lane[]> lanes_;
    alignas(64) std::atomic<int> remaining_{0};  // indices of the current call not yet done
    alignas(64) std::atomic<std::uint32_t> generation_{0};  // the current call's number; bumped to stop
    std::atomic<bool> stop_{false};
    std::exception_ptr err_ = nullptr;
};

}  // namespace echinus
