#pragma once
// The MPC's replanner on its own thread (host only: std::thread), beside a feedback that the
// caller's thread (or its 1 kHz loop) runs through Mpc::control():
//
//   Mpc<...> mpc(model, options);         // options.execution = MpcExecution::kExternal
//   ... set-up ...
//   MpcReplanThread<Mpc<...>> replanner(mpc);
//   replanner.start();                     // false (and no thread) if the MPC is not kExternal
//   loop at 1 kHz: mpc.control(t, x, x_ref, u);   // never waits for the replanner
//   replanner.stop();                      // joins; mpc.stats() is then safe to read
//
// The thread polls: it runs Mpc::replan_once() while there is a request and otherwise sleeps
// `poll` (100 us by default: the largest wait it adds to a replan's latency). The feedback
// does not notify it, so that control() makes no system call. A flight stack with its own
// executor calls replan_once() from its own task instead.
#include <atomic>
#include <chrono>
#include <thread>

#include "slungload/control/mpc.hpp"

namespace slungload {

template <class MpcT>
class MpcReplanThread {
 public:
  explicit MpcReplanThread(MpcT& mpc,
                           std::chrono::microseconds poll = std::chrono::microseconds(100))
      : mpc_(mpc), poll_(poll) {}
  MpcReplanThread(const MpcReplanThread&) = delete;
  MpcReplanThread& operator=(const MpcReplanThread&) = delete;
  ~MpcReplanThread() { stop(); }

  /// Starts the thread; false when it runs already or the MPC is not valid and kExternal.
  /// (std::thread may throw std::system_error here, at set-up, never in the control loop.)
  bool start() {
    if (thread_.joinable() || !mpc_.valid() ||
        mpc_.options().execution != MpcExecution::kExternal)
      return false;
    stop_.store(false, std::memory_order_relaxed);
    thread_ = std::thread([this] { run(); });
    return true;
  }
  /// Asks the thread to stop after its current replan and joins it.
  void stop() {
    stop_.store(true, std::memory_order_relaxed);
    if (thread_.joinable()) thread_.join();
  }
  bool running() const { return thread_.joinable(); }
  /// The thread's native handle while it runs (to pin it to a core or give it a priority:
  /// pthread_setaffinity_np / pthread_setschedparam on Linux), as a flight stack would.
  std::thread::native_handle_type native_handle() { return thread_.native_handle(); }
  /// Replans run by this thread since start() (the thread's count; read after stop()).
  long replans() const { return replans_; }

 private:
  void run() {
    while (!stop_.load(std::memory_order_relaxed)) {
      if (mpc_.replan_once())
        ++replans_;
      else
        std::this_thread::sleep_for(poll_);
    }
  }

  MpcT& mpc_;
  std::chrono::microseconds poll_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  long replans_ = 0;
};

}  // namespace slungload
