#pragma once
// Pacing a closed loop against the clock (host only: std::this_thread), so that a replanner
// on its own thread (control/mpc_thread.hpp) meets the flight at the rate it would in the air:
// the simulation's time and the wall clock advance together, and the replan's real latency
// (the measured latency mode) is what the feedback sees.
//
// RealTimePacer is an observer of run_closed_loop (closed_loop.hpp): after the record of step
// k it sleeps until the wall clock reaches start + (k + 1) dt, then the runner advances the
// plant and calls the controller, so control call k happens at start + k dt plus the plant's
// step (which must take less than dt: the steps that start late are counted in overruns()).
#include <chrono>
#include <thread>

#include "slungload/closed_loop/closed_loop.hpp"

namespace slungload {

class RealTimePacer final : public ClosedLoopObserver {
 public:
  using Clock = std::chrono::steady_clock;

  void on_start(const ClosedLoopRunInfo& info) override {
    dt_ = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(info.dt));
    start_ = Clock::now();
    overruns_ = 0;
  }
  bool on_step(const StepRecord& r) override {
    if (r.final) return true;
    const Clock::time_point next = start_ + dt_ * (r.k + 1);
    if (Clock::now() > next)
      ++overruns_;
    else
      std::this_thread::sleep_until(next);
    return true;
  }
  /// Steps whose record came after the wall-clock instant of the next step.
  long overruns() const { return overruns_; }

 private:
  Clock::duration dt_{};
  Clock::time_point start_{};
  long overruns_ = 0;
};

}  // namespace slungload
