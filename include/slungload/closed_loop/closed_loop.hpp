#pragma once
// The closed loop as a library layer: a runner that flies any controller of the interface in
// controller.hpp against any plant, driven by a payload reference, and feeds observers.
//
// Plant concept (sim::CvodePlant is one; a flight stack's simulator or a test double can be):
//   R    reset(double t0, const VectorX& x0);      R has bool ok() const
//   R    advance(const VectorU& u, double dt);     u held over [t, t + dt] (zero-order hold)
//   const VectorX& state() const;                  the true state after the last call
//   const Params& params() const;                  for the rope tensions of each record
// Controller concept: controller.hpp (control(t, x_measured, x_ref, u) -> ControlStatus).
//
// One run, control period dt, K = round(duration / dt) control steps, k = 0 .. K:
//   t_k = t0 + k dt,  x_ref,k = reference_state(reference(t_k - t0), x_trim)
//   k < K:  u_k = controller.control(t_k, x_k, x_ref,k)   (timed with Clock)
//   record k (state x_k, reference, u_k, status, rope tensions T(x_k, u_k)) -> observers
//   k < K:  plant.advance(u_k, dt)
// The last record (k = K) is the final state with the last command held (no control call),
// so a run has K + 1 records and K control steps. The reference is sampled at t - t0, i.e.
// every reference starts at its own t = 0 when the run starts.
//
// The runner itself does not allocate, print or throw; what observers do is theirs
// (MetricsObserver below allocates only in on_start).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <initializer_list>
#include <limits>
#include <utility>
#include <vector>

#include "slungload/control/controller.hpp"
#include "slungload/model/model.hpp"
#include "slungload/model/params.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/model/state.hpp"

namespace slungload {

struct ClosedLoopOptions {
  double t0 = 0.0;        ///< start time [s]
  double duration = 40.0; ///< flown time [s] (> 0; a whole number of dt)
  double dt = 1e-3;       ///< control period [s] (> 0)
  /// Stop the run at the first ControlStatus::kFailed (the command is still flown when false).
  bool stop_on_controller_failure = false;
};

enum class ClosedLoopStatus {
  kCompleted = 0,     ///< every control step flown
  kPlantFailed,       ///< plant.reset or plant.advance reported a failure (see plant_report)
  kControllerFailed,  ///< a kFailed status with stop_on_controller_failure
  kNonFiniteCommand,  ///< the controller broke its contract (a NaN/inf in u): not flown
  kAborted,           ///< an observer asked to stop
  kInvalidInput,      ///< bad options (dt, duration) or a non-finite x0 / x_trim
};

inline const char* to_string(ClosedLoopStatus s) {
  switch (s) {
    case ClosedLoopStatus::kCompleted: return "completed";
    case ClosedLoopStatus::kPlantFailed: return "plant failed";
    case ClosedLoopStatus::kControllerFailed: return "controller failed";
    case ClosedLoopStatus::kNonFiniteCommand: return "non-finite command";
    case ClosedLoopStatus::kAborted: return "aborted by an observer";
    case ClosedLoopStatus::kInvalidInput: return "invalid input";
  }
  return "unknown";
}

/// What the runner tells the observers at the start of a run.
struct ClosedLoopRunInfo {
  double t0 = 0.0;
  double dt = 0.0;
  int steps = 0;           ///< K control steps (K + 1 records)
  const VectorX* x_trim = nullptr;
};

/// One record of the run (references valid only during the observer call).
struct StepRecord {
  int k = 0;                         ///< 0 .. K
  double t = 0.0;                    ///< t0 + k dt [s]
  bool final = false;                ///< k == K: no control call, u is the last command
  const VectorX* x = nullptr;        ///< true plant state at t
  const VectorX* x_ref = nullptr;    ///< reference state at t
  const PayloadSample* ref = nullptr;///< payload reference at t
  const VectorU* u = nullptr;        ///< command held over [t, t + dt]
  ControlStatus status = ControlStatus::kOk;  ///< of this control call (final: of the last)
  double control_time_s = 0.0;       ///< wall time of the control call (0 for the final record)
  Eigen::Vector2d tensions = Eigen::Vector2d::Zero();  ///< rope tensions at (x, u) [N]
};

/// Observer of a run. on_step returning false stops the run (kAborted).
class ClosedLoopObserver {
 public:
  virtual ~ClosedLoopObserver() = default;
  virtual void on_start(const ClosedLoopRunInfo&) {}
  virtual bool on_step(const StepRecord&) { return true; }
  virtual void on_finish(ClosedLoopStatus) {}

 protected:
  ClosedLoopObserver() = default;
  ClosedLoopObserver(const ClosedLoopObserver&) = default;
  ClosedLoopObserver& operator=(const ClosedLoopObserver&) = default;
};

/// Result of a run. Report: the plant's report type.
template <class Report>
struct ClosedLoopResult {
  ClosedLoopStatus status = ClosedLoopStatus::kInvalidInput;
  int steps_flown = 0;     ///< control steps completed (plant advanced)
  double t_end = 0.0;      ///< time reached
  Report plant_report{};   ///< the failing report (kPlantFailed), else the last one
  bool ok() const { return status == ClosedLoopStatus::kCompleted; }
};

/// Number of control steps of a run: round(duration / dt), or -1 when the options are bad
/// (non-finite, dt <= 0, duration <= 0, or not a whole number of dt within 1e-9 relative).
inline int closed_loop_steps(const ClosedLoopOptions& o) noexcept {
  if (!std::isfinite(o.dt) || !std::isfinite(o.duration) || !std::isfinite(o.t0) ||
      !(o.dt > 0.0) || !(o.duration > 0.0))
    return -1;
  const double n = std::round(o.duration / o.dt);
  if (n < 1.0 || n > 2.0e9) return -1;
  if (std::abs(n * o.dt - o.duration) > 1e-9 * o.duration) return -1;
  return static_cast<int>(n);
}

/// Rope tensions at (x, u) with the model of p (model.hpp).
/// (A template on the scalar, deduced, so that only the units that call it compile the model.)
template <typename S>
inline Eigen::Matrix<S, 2, 1> tensions_at(const Params& p, const VecX<S>& x,
                                          const VecU<S>& u) noexcept {
  VecQ<S> q, qd, qdd;
  split_state<VecX<S>, S>(x, q, qd);
  Eigen::Matrix<S, 2, 1> T;
  accelerations_and_tensions<S>(p, q, qd, u, qdd, T);
  return T;
}

/// Flies `controller` on `plant` from x0 along `reference` (see the top of this file).
/// x_trim: the state the reference states are built from (reference.hpp). u_initial: the
/// command recorded if the controller is never called (and the value u starts from).
template <class Clock = std::chrono::steady_clock, class Plant, class Controller>
auto run_closed_loop(Plant& plant, Controller& controller, const PayloadReference& reference,
                     const VectorX& x_trim, const VectorX& x0, const VectorU& u_initial,
                     const ClosedLoopOptions& options,
                     std::initializer_list<ClosedLoopObserver*> observers = {})
    -> ClosedLoopResult<decltype(plant.advance(u_initial, options.dt))> {
  using Report = decltype(plant.advance(u_initial, options.dt));
  ClosedLoopResult<Report> res;
  const int K = closed_loop_steps(options);
  res.t_end = options.t0;
  if (K < 0 || !x0.allFinite() || !x_trim.allFinite() || !u_initial.allFinite()) {
    res.status = ClosedLoopStatus::kInvalidInput;
    for (ClosedLoopObserver* o : observers) o->on_finish(res.status);
    return res;
  }
  ClosedLoopRunInfo info;
  info.t0 = options.t0;
  info.dt = options.dt;
  info.steps = K;
  info.x_trim = &x_trim;
  for (ClosedLoopObserver* o : observers) o->on_start(info);
  const auto finish = [&](ClosedLoopStatus s) {
    res.status = s;
    for (ClosedLoopObserver* o : observers) o->on_finish(s);
  };

  res.plant_report = plant.reset(options.t0, x0);
  if (!res.plant_report.ok()) {
    finish(ClosedLoopStatus::kPlantFailed);
    return res;
  }
  VectorU u = u_initial;
  VectorX x_ref;
  PayloadSample ref;
  StepRecord rec;
  rec.x_ref = &x_ref;
  rec.ref = &ref;
  rec.u = &u;
  ControlStatus status = ControlStatus::kOk;
  for (int k = 0; k <= K; ++k) {
    const double t = options.t0 + static_cast<double>(k) * options.dt;
    reference.sample(t - options.t0, ref);
    reference_state(ref, x_trim, x_ref);
    const VectorX& x = plant.state();
    rec.k = k;
    rec.t = t;
    rec.final = (k == K);
    rec.x = &x;
    rec.control_time_s = 0.0;
    if (k < K) {
      const typename Clock::time_point c0 = Clock::now();
      status = controller.control(t, x, x_ref, u);
      rec.control_time_s = std::chrono::duration<double>(Clock::now() - c0).count();
    }
    rec.status = status;
    if (!u.allFinite()) {  // a broken controller: never fly it
      rec.tensions.setConstant(std::numeric_limits<double>::quiet_NaN());
      for (ClosedLoopObserver* o : observers) o->on_step(rec);
      finish(ClosedLoopStatus::kNonFiniteCommand);
      return res;
    }
    rec.tensions = tensions_at(plant.params(), x, u);
    bool go_on = true;
    for (ClosedLoopObserver* o : observers) go_on = o->on_step(rec) && go_on;
    if (k == K) break;
    if (!go_on) {
      finish(ClosedLoopStatus::kAborted);
      return res;
    }
    if (status == ControlStatus::kFailed && options.stop_on_controller_failure) {
      finish(ClosedLoopStatus::kControllerFailed);
      return res;
    }
    res.plant_report = plant.advance(u, options.dt);
    if (!res.plant_report.ok()) {
      finish(ClosedLoopStatus::kPlantFailed);
      return res;
    }
    res.steps_flown = k + 1;
    res.t_end = t + options.dt;
  }
  finish(ClosedLoopStatus::kCompleted);
  return res;
}

// ---- metrics, accumulated while running -----------------------------------------------------

/// The summary metrics of a run (every record counts, K + 1 of them; the control-step
/// quantities count the K control calls).
struct ClosedLoopMetrics {
  int records = 0;
  int control_steps = 0;
  double rms_error_m = 0.0;            ///< RMS of |p - p_ref| over the records
  double max_error_m = 0.0;            ///< largest |p - p_ref|
  double final_window_s = 10.0;        ///< length of the final window
  double final_rms_error_m = 0.0;      ///< RMS over the records with t >= t_end - window
  double max_rope_angle_dev_rad = 0.0; ///< max |alpha_k, beta_k - trim|
  double rms_rope_rate_rad_s = 0.0;    ///< RMS of the four rope-angle rates
  double max_yaw_dev_rad = 0.0;        ///< max |psi_k - trim|
  double min_tension_n = std::numeric_limits<double>::infinity();
  int limited_steps = 0;               ///< kLimited
  int fallback_steps = 0;              ///< kFallback
  int failed_steps = 0;                ///< kFailed
  double saturated_fraction = 0.0;     ///< limited_steps / control_steps
  double step_time_us_median = 0.0;    ///< over the recorded control calls
  double step_time_us_p99 = 0.0;
  double step_time_us_max = 0.0;
  double step_time_us_mean = 0.0;
};

/// Accumulates ClosedLoopMetrics while running. on_start reserves one float per control step
/// for the exact step-time quantiles (set `keep_step_times = false` for unbounded runs: then
/// only the max and the mean are kept); nothing allocates per step.
class MetricsObserver final : public ClosedLoopObserver {
 public:
  explicit MetricsObserver(double final_window_s = 10.0, bool keep_step_times = true)
      : window_(final_window_s), keep_times_(keep_step_times) {}

  void on_start(const ClosedLoopRunInfo& info) override {
    m_ = ClosedLoopMetrics{};
    m_.final_window_s = window_;
    x_trim_ = *info.x_trim;
    t_window_ = info.t0 + static_cast<double>(info.steps) * info.dt - window_;
    se_ = se_window_ = rope_rate2_ = time_sum_ = 0.0;
    n_window_ = 0;
    times_.clear();
    if (keep_times_) times_.reserve(static_cast<std::size_t>(info.steps));
  }

  bool on_step(const StepRecord& r) override {
    const VectorX& x = *r.x;
    double e2 = 0.0;
    for (int j = 0; j < 3; ++j) {
      const double d = x(x_pos(qi::kXP + j)) - r.ref->position(j);
      e2 += d * d;
    }
    ++m_.records;
    se_ += e2;
    m_.max_error_m = std::max(m_.max_error_m, std::sqrt(e2));
    if (r.t >= t_window_ - 1e-12) {
      se_window_ += e2;
      ++n_window_;
    }
    for (int a : {qi::kAlpha1, qi::kBeta1, qi::kAlpha2, qi::kBeta2}) {
      m_.max_rope_angle_dev_rad =
          std::max(m_.max_rope_angle_dev_rad, std::abs(x(x_pos(a)) - x_trim_(x_pos(a))));
      rope_rate2_ += x(x_vel(a)) * x(x_vel(a));
    }
    for (int a : {qi::kPsi1, qi::kPsi2})
      m_.max_yaw_dev_rad = std::max(m_.max_yaw_dev_rad, std::abs(x(x_pos(a)) - x_trim_(x_pos(a))));
    m_.min_tension_n = std::min({m_.min_tension_n, r.tensions(0), r.tensions(1)});
    if (!r.final) {
      ++m_.control_steps;
      if (r.status == ControlStatus::kLimited) ++m_.limited_steps;
      if (r.status == ControlStatus::kFallback) ++m_.fallback_steps;
      if (r.status == ControlStatus::kFailed) ++m_.failed_steps;
      const double us = r.control_time_s * 1e6;
      time_sum_ += us;
      m_.step_time_us_max = std::max(m_.step_time_us_max, us);
      if (keep_times_ && times_.size() < times_.capacity()) times_.push_back(static_cast<float>(us));
    }
    return true;
  }

  void on_finish(ClosedLoopStatus) override {
    const double n = static_cast<double>(std::max(m_.records, 1));
    m_.rms_error_m = std::sqrt(se_ / n);
    m_.final_rms_error_m = n_window_ ? std::sqrt(se_window_ / static_cast<double>(n_window_)) : 0.0;
    m_.rms_rope_rate_rad_s = std::sqrt(rope_rate2_ / (4.0 * n));
    if (m_.control_steps > 0) {
      m_.saturated_fraction =
          static_cast<double>(m_.limited_steps) / static_cast<double>(m_.control_steps);
      m_.step_time_us_mean = time_sum_ / static_cast<double>(m_.control_steps);
    }
    m_.step_time_us_median = quantile(0.5);
    m_.step_time_us_p99 = quantile(0.99);
  }

  const ClosedLoopMetrics& metrics() const { return m_; }

 private:
  /// Exact empirical quantile (nearest rank) of the kept step times; reorders them.
  double quantile(double q) {
    if (times_.empty()) return 0.0;
    std::size_t i = static_cast<std::size_t>(q * static_cast<double>(times_.size()));
    if (i >= times_.size()) i = times_.size() - 1;
    std::nth_element(times_.begin(), times_.begin() + static_cast<std::ptrdiff_t>(i), times_.end());
    return static_cast<double>(times_[i]);
  }

  double window_;
  bool keep_times_;
  ClosedLoopMetrics m_;
  VectorX x_trim_ = VectorX::Zero();
  double t_window_ = 0.0;
  double se_ = 0.0, se_window_ = 0.0, rope_rate2_ = 0.0, time_sum_ = 0.0;
  int n_window_ = 0;
  std::vector<float> times_;
};

}  // namespace slungload
