#pragma once
// One worker thread that shares a solver's independent per-knot work with the calling thread
// (host only: std::thread). The executor of solvers/parallel_for.hpp:
//
//   KnotWorker worker;                                   // starts the thread (set-up)
//   mpc.solver().set_parallel_for(worker.parallel_for());
//   ... replans: each backward pass linearises its knots on both threads ...
//   mpc.solver().set_parallel_for({});                    // before the worker goes
//
// run() splits [0, n) into chunks of kChunk knots that both threads claim from one atomic
// counter (the caller starts at once; a worker that wakes late takes fewer), and returns
// when every chunk is done: the caller spins for the worker's last chunk (a few
// microseconds), the idle worker sleeps on a condition variable. Claims carry the run's
// generation, so a worker that wakes after its run has ended claims nothing of the next.
// Nothing allocates after the constructor; run() must be called from one thread at a time.
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>

#include "slungload/solvers/parallel_for.hpp"

namespace slungload {

class KnotWorker {
 public:
  static constexpr int kChunk = 4;  ///< knots per claim

  /// Starts the worker thread (std::thread may throw std::system_error here, at set-up).
  KnotWorker() : thread_([this] { work(); }) {}
  KnotWorker(const KnotWorker&) = delete;
  KnotWorker& operator=(const KnotWorker&) = delete;
  ~KnotWorker() {
    {
      std::lock_guard<std::mutex> lock(m_);
      stop_ = true;
    }
    cv_.notify_one();
    thread_.join();
  }

  /// The hook for a solver (valid while this object lives).
  ParallelFor parallel_for() noexcept { return ParallelFor{&KnotWorker::run_static, this}; }
  /// The worker's native handle (to pin it to a core, as a flight stack would).
  std::thread::native_handle_type native_handle() { return thread_.native_handle(); }
  /// Chunks the worker has run since construction (the rest ran on the callers).
  long worker_chunks() const noexcept { return worker_chunks_.load(std::memory_order_relaxed); }

 private:
  static void run_static(void* ctx, ParallelFor::Task task, void* arg, int n) {
    static_cast<KnotWorker*>(ctx)->run(task, arg, n);
  }

  void run(ParallelFor::Task task, void* arg, int n) {
    if (n <= 0) return;
    const std::uint32_t chunks = static_cast<std::uint32_t>((n + kChunk - 1) / kChunk);
    std::uint64_t gen;
    {
      std::lock_guard<std::mutex> lock(m_);
      gen = ++generation_;
      task_ = task;
      arg_ = arg;
      n_ = n;
      chunks_ = chunks;
      done_.store(0, std::memory_order_relaxed);
      next_.store(gen << 32, std::memory_order_release);
    }
    cv_.notify_one();
    run_chunks(gen, task, arg, n, chunks);
    while (done_.load(std::memory_order_acquire) < chunks) std::this_thread::yield();
  }

  /// Claims and runs chunks of run `gen` until none is left.
  std::uint32_t run_chunks(std::uint64_t gen, ParallelFor::Task task, void* arg, int n,
                           std::uint32_t chunks) {
    std::uint32_t ran = 0;
    for (;;) {
      std::uint64_t s = next_.load(std::memory_order_acquire);
      std::uint32_t c;
      do {
        if ((s >> 32) != gen) return ran;
        c = static_cast<std::uint32_t>(s & 0xffffffffu);
        if (c >= chunks) return ran;
      } while (!next_.compare_exchange_weak(s, s + 1, std::memory_order_acq_rel,
                                            std::memory_order_acquire));
      const int begin = static_cast<int>(c) * kChunk;
      const int end = begin + kChunk < n ? begin + kChunk : n;
      task(arg, begin, end);
      done_.fetch_add(1, std::memory_order_acq_rel);
      ++ran;
    }
  }

  void work() {
    std::uint64_t seen = 0;
    for (;;) {
      std::uint64_t gen;
      ParallelFor::Task task;
      void* arg;
      int n;
      std::uint32_t chunks;
      {
        std::unique_lock<std::mutex> lock(m_);
        cv_.wait(lock, [&] { return stop_ || generation_ != seen; });
        if (stop_) return;
        seen = gen = generation_;
        task = task_;
        arg = arg_;
        n = n_;
        chunks = chunks_;
      }
      const std::uint32_t ran = run_chunks(gen, task, arg, n, chunks);
      worker_chunks_.fetch_add(static_cast<long>(ran), std::memory_order_relaxed);
    }
  }

  std::mutex m_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::uint64_t generation_ = 0;  ///< guarded by m_ (the claims' copy is in next_)
  ParallelFor::Task task_ = nullptr;
  void* arg_ = nullptr;
  int n_ = 0;
  std::uint32_t chunks_ = 0;
  std::atomic<std::uint64_t> next_{0};  ///< generation << 32 | next chunk to claim
  std::atomic<std::uint32_t> done_{0};  ///< chunks finished in the current run
  std::atomic<long> worker_chunks_{0};
  std::thread thread_;  ///< last: started after every member above exists
};

}  // namespace slungload
