#pragma once
// The closed-loop program of the embedded test, one source for the Cortex-M7 firmware
// (firmware_main.cpp, run under QEMU) and the host (test/test_embedded.cpp): the MPC in the
// scalar S, with static storage (no heap, not even at set-up), flies the first kDuration
// seconds of the spiral and of the figure-eight against the model itself in S as the plant
// (RK4 at the 1 ms control period, the MPC's knots semi-implicit Euler), from the trim plus the
// offsets of kInitialOffset (the state table compiled into the program).
//
// Set-up needs no Ipopt and no DARE on the target: the symmetric hover trim is closed form
// (hover.hpp), the terminal weight is the stage weight Q, and the fallback LQR (a failed replan
// keeps the last plan, then flies it) has the gain of the host's double design at the 1 ms
// control period, stored as constants (fallback_gain.hpp; the DARE needs double, dare.hpp):
// test_embedded's FallbackGain test designs it again on the host and fails when the stored
// constants differ, writing the header to regenerate. fly_fallback() flies that LQR alone.
//
// Firmware horizon: kHorizon knots of kKnotDt (compile-time, SLUNGLOAD_FW_HORIZON and
// SLUNGLOAD_FW_KNOT_MS override them), chosen by measurement (README, flight-stack section).
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "slungload/model/hover.hpp"
#include "slungload/model/model.hpp"
#include "slungload/control/mpc.hpp"
#include "slungload/solvers/slung_load_constraints.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/reference/reference_paths.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/control/weights.hpp"
#include "fallback_gain.hpp"  // beside this file

#ifndef SLUNGLOAD_FW_HORIZON
#define SLUNGLOAD_FW_HORIZON 25
#endif
#ifndef SLUNGLOAD_FW_KNOT_MS
#define SLUNGLOAD_FW_KNOT_MS 40
#endif
// a graded knot grid (knot_grid.hpp): the first SLUNGLOAD_FW_FINE_KNOTS knots of
// SLUNGLOAD_FW_KNOT_MS, the rest of SLUNGLOAD_FW_COARSE_MS (0: uniform)
#ifndef SLUNGLOAD_FW_FINE_KNOTS
#define SLUNGLOAD_FW_FINE_KNOTS 15
#endif
#ifndef SLUNGLOAD_FW_COARSE_MS
#define SLUNGLOAD_FW_COARSE_MS 80
#endif
// 1: the host's constraints (the plans' rope-tension floor and the feedback's tension guard),
// the firmware; 0: neither, only to measure what they cost (scripts/embedded.sh with
// EMB_CMAKE_ARGS=-DSLUNGLOAD_FW_CONSTRAINTS=OFF, docs/embedded.md)
#ifndef SLUNGLOAD_FW_CONSTRAINTS
#define SLUNGLOAD_FW_CONSTRAINTS 1
#endif

namespace slungload::firmware {

// The MPC's counters on the target (long is 32 bits here): at 1 kHz a 32-bit `calls` would
// overflow after ~24.8 days of flight.
static_assert(std::numeric_limits<decltype(MpcStats::calls)>::digits >= 63 &&
                  std::numeric_limits<decltype(MpcStats::fallback_steps)>::digits >= 63,
              "MpcStats counters must be 64-bit on the target");

constexpr int kHorizon = SLUNGLOAD_FW_HORIZON;
constexpr double kKnotDt = SLUNGLOAD_FW_KNOT_MS * 1e-3;
constexpr int kFineKnots = SLUNGLOAD_FW_FINE_KNOTS;
constexpr double kCoarseKnotDt = SLUNGLOAD_FW_COARSE_MS * 1e-3;
constexpr double kControlDt = 1e-3;
constexpr double kReplanPeriod = 0.01;
/// The compute latency every firmware flight models: a plan from the measurement at t_k is
/// flown from t_k + kLatency (one replan period: the firmware's replan, ~5.3e6 instructions
/// with the feedback interrupts beside it, fits the 6e6 of 10 ms at 600 MHz).
constexpr double kLatency = 0.01;
constexpr double kDuration = 5.0;     ///< [s] of each reference
constexpr int kSteps = 5000;          ///< kDuration / kControlDt
constexpr int kRowEvery = 10;         ///< a trajectory row every 10 control steps
constexpr double kDivergedError = 1.0;  ///< [m]: a larger payload error ends the flight
constexpr double kFallbackDuration = 2.0;  ///< [s] of the fallback LQR's hover (fly_fallback)

/// The initial state is the trim plus these offsets (eq. (9) order: positions and rates
/// interleaved): payload 5 cm off in x, -3 cm in y, 2 cm in z; rope 1 azimuth +0.03 rad;
/// quadrotor 2 roll +0.02 rad.
constexpr double kInitialOffset[kNx] = {
    0.05, 0.0, -0.03, 0.0, 0.02, 0.0,  // xP, yP, zP (and rates)
    0.03, 0.0, 0.0, 0.0,               // alpha1, beta1
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0,      // phi1, theta1, psi1
    0.0, 0.0, 0.0, 0.0,                // alpha2, beta2
    0.02, 0.0, 0.0, 0.0, 0.0, 0.0};    // phi2, theta2, psi2

enum class Path { kSpiral = 0, kFigureEight = 1 };
inline const char* to_string(Path p) { return p == Path::kSpiral ? "spiral" : "figure8"; }

struct FlightResult {
  double rms_error_m = 0.0;     ///< payload position error over the flight
  double max_error_m = 0.0;
  double min_tension_n = 0.0;   ///< smallest rope tension seen (> 0: taut)
  std::int64_t steps = 0;               ///< control steps flown
  std::int64_t replans = 0;
  std::int64_t failed_replans = 0;
  std::int64_t fallback_steps = 0;
  unsigned long long replan_instructions_max = 0;  ///< of the counter given to fly()
  unsigned long long replan_instructions_total = 0;
  bool diverged = false;        ///< non-finite state or error > kDivergedError
  /// the plans' rope-tension constraint (T >= kMinTension): the largest violation of a plan
  /// flown [N] (0: every knot of every plan taut to the floor)
  double max_constraint_violation = 0.0;
  // the cooperative flight (kExternal; 0 inline)
  unsigned long long feedback_instructions_max = 0;  ///< of one control call, in the interrupt
  std::int64_t late_plans = 0;
  double latency_max_s = 0.0;      ///< request to the end of the solve [s of the Clock]
  double latency_median_s = 0.0;   ///< (inline: the modelled kLatency)
};

/// The program in scalar S. Large (the MPC's whole workspace is inside): a firmware makes it
/// a global, the host allocates it.
template <typename S, class Clock>
class Program {
 public:
  using Model = BasicSlungLoadDiscrete<S>;
  using Controller = Mpc<Model, Clock, StaticStorage<kHorizon, false>>;
  using StateVec = typename Controller::StateVec;
  using InputVec = typename Controller::InputVec;
  using Fallback = Lqr<kNx, kNu, S>;

  /// cooperative: the MPC kExternal for the firmware's interrupt and main loop (begin, tick,
  /// replan_once, finish); otherwise kInline (fly()).
  explicit Program(bool cooperative = false)
      : trim_(symmetric_hover_trim(params_)),
        plant_(params_, kControlDt, DiscreteMethod::kRk4),
        mpc_(Model(params_, kKnotDt), options(cooperative)) {
    const TrackingWeights w;
    const MatXX<S> Q = state_weight_matrix(w).template cast<S>();
    const Eigen::Matrix<S, kNu, kNu> R = input_weight_matrix(w).template cast<S>();
    const InputVec lo = InputVec::Constant(static_cast<S>(params_.rotor_speed_min));
    const InputVec hi = InputVec::Constant(static_cast<S>(params_.rotor_speed_max));
    ok_ = mpc_.valid() && mpc_.set_weights(Q, R, Q) && mpc_.set_input_bounds(lo, hi);
    Eigen::Matrix<S, kNu, kNx> K;
    for (int i = 0; i < kNu; ++i)
      for (int j = 0; j < kNx; ++j) K(i, j) = static_cast<S>(kFallbackGain[i][j]);
    ok_ = ok_ && fallback_.set_design(K, trim_.x.template cast<S>(), trim_.u.template cast<S>()) &&
          fallback_.set_input_bounds(lo, hi) &&
          fallback_.set_measurement_check(slung_load_measurement_check<S>());
    mpc_.set_fallback(&fallback_);
    // the rope-tension floor of the host's MPC ([constraints] min_tension, the same default)
    if (SLUNGLOAD_FW_CONSTRAINTS)
      ok_ = ok_ && add_slung_load_constraints(mpc_.solver(), SlungLoadConstraintSpec{});
  }

  Program(const Program&) = delete;  // the MPC points at this object's references
  Program& operator=(const Program&) = delete;

  bool ok() const { return ok_; }
  const Controller& controller() const { return mpc_; }
  const Fallback& fallback() const { return fallback_; }

  /// The fallback LQR alone holding the hover for kFallbackDuration from the trim plus
  /// kInitialOffset, on the same plant: its rms and max payload error, and the most
  /// counter() ticks one control call took.
  template <class Counter>
  FlightResult fly_fallback(Counter counter, unsigned long long& call_max) {
    FlightResult r;
    call_max = 0;
    StateVec x = trim_.x.template cast<S>();
    for (int i = 0; i < kNx; ++i) x(i) += static_cast<S>(kInitialOffset[i]);
    const StateVec xref = trim_.x.template cast<S>();
    StateVec x_next;
    InputVec u;
    double sq = 0.0;
    r.min_tension_n = 1e300;
    constexpr int kFallbackSteps = static_cast<int>(kFallbackDuration / kControlDt + 0.5);
    for (int k = 0; k < kFallbackSteps; ++k) {
      const unsigned long long c0 = counter();
      const ControlStatus s = fallback_.control(static_cast<double>(k) * kControlDt, x, xref, u);
      const unsigned long long c1 = counter();
      if (c1 - c0 > call_max) call_max = c1 - c0;
      if (!nominal(s)) ++r.fallback_steps;
      r.min_tension_n = std::min(r.min_tension_n, min_tension(x, u));
      plant_.step(x, u, x_next);
      x = x_next;
      r.steps = k + 1;
      double e2 = 0.0;
      for (int i = 0; i < 3; ++i) {
        const double d = static_cast<double>(x(x_pos(qi::kXP + i)) - xref(x_pos(qi::kXP + i)));
        e2 += d * d;
      }
      sq += e2;
      r.max_error_m = std::max(r.max_error_m, std::sqrt(e2));
      if (!x.allFinite() || !(std::sqrt(e2) <= kDivergedError)) {
        r.diverged = true;
        break;
      }
    }
    r.rms_error_m = std::sqrt(sq / static_cast<double>(r.steps));
    return r;
  }

  /// Flies `path` for kDuration with the replans inline (the host; the MPC built kInline):
  /// counter(), a monotone count (instructions on the target, 0 on the host), is read around
  /// every control call that replans. sink(step, row, 7) receives [t, payload xyz, reference
  /// xyz] every kRowEvery steps.
  template <class Counter, class Sink>
  FlightResult fly(Path path, Counter counter, Sink& sink) {
    begin(path);
    while (tick(counter, sink)) {
    }
    return finish();
  }

  // ---- one flight in steps: begin(), tick() every control period, finish() ---------------
  // The cooperative firmware calls tick() from its 1 kHz SysTick interrupt (the feedback and
  // the simulated world) and Controller::replan_once() from its main loop (the MpcOptions of
  // options(true)); fly() calls tick() in a loop.
  void begin(Path path) {
    f_ = Flight{};
    f_.ref = path == Path::kSpiral ? static_cast<const PayloadReference*>(&spiral_)
                                   : static_cast<const PayloadReference*>(&figure8_);
    mpc_.set_reference(*f_.ref, trim_.x.template cast<S>(), trim_.u.template cast<S>());
    f_.x = trim_.x.template cast<S>();
    for (int i = 0; i < kNx; ++i) f_.x(i) += static_cast<S>(kInitialOffset[i]);
    f_.r.min_tension_n = 1e300;
  }

  /// One control period k: the MPC's control call (counter() around it: the replan's count
  /// inline, the feedback's alone in the cooperative build), the plant step, the error and
  /// every kRowEvery steps a row. False when the flight is over (kSteps flown, or diverged).
  template <class Counter, class Sink>
  bool tick(Counter counter, Sink& sink) {
    if (f_.k >= kSteps || f_.r.diverged) return false;
    const int k = f_.k;
    const double t = static_cast<double>(k) * kControlDt;
    reference_state(*f_.ref, trim_.x, t, f_.xref_d);
    f_.xref = f_.xref_d.template cast<S>();
    const std::int64_t before = mpc_.options().execution == MpcExecution::kInline
                                    ? mpc_.stats().replans
                                    : 0;
    const unsigned long long c0 = counter();
    mpc_.control(t, f_.x, f_.xref, f_.u);
    const unsigned long long c1 = counter();
    if (mpc_.options().execution == MpcExecution::kInline) {
      if (mpc_.stats().replans != before) {
        const unsigned long long d = c1 - c0;
        f_.r.replan_instructions_total += d;
        if (d > f_.r.replan_instructions_max) f_.r.replan_instructions_max = d;
      }
    } else if (c1 - c0 > f_.r.feedback_instructions_max) {
      f_.r.feedback_instructions_max = c1 - c0;
    }
    f_.r.min_tension_n = std::min(f_.r.min_tension_n, min_tension(f_.x, f_.u));
    plant_.step(f_.x, f_.u, f_.x_next);
    f_.x = f_.x_next;
    f_.r.steps = k + 1;
    f_.k = k + 1;
    double e2 = 0.0;
    double row[7] = {t + kControlDt, 0, 0, 0, 0, 0, 0};
    reference_state(*f_.ref, trim_.x, t + kControlDt, f_.xref_d);
    for (int i = 0; i < 3; ++i) {
      const double p = static_cast<double>(f_.x(x_pos(qi::kXP + i)));
      const double pr = f_.xref_d(x_pos(qi::kXP + i));
      e2 += (p - pr) * (p - pr);
      row[1 + i] = p;
      row[4 + i] = pr;
    }
    f_.sq += e2;
    const double e = std::sqrt(e2);
    if (e > f_.r.max_error_m) f_.r.max_error_m = e;
    if ((k + 1) % kRowEvery == 0) sink(k + 1, row, 7);
    if (!f_.x.allFinite() || !(e <= kDivergedError)) f_.r.diverged = true;
    return f_.k < kSteps && !f_.r.diverged;
  }

  /// The flight's result (after the last tick; the replanner stopped).
  FlightResult finish() {
    FlightResult r = f_.r;
    r.rms_error_m = std::sqrt(f_.sq / static_cast<double>(r.steps > 0 ? r.steps : 1));
    const MpcStats& st = mpc_.stats();
    r.replans = st.replans;
    r.failed_replans = st.failed_replans;
    r.max_constraint_violation = st.plan_max_constraint_violation;
    r.fallback_steps = st.fallback_steps;
    r.late_plans = st.late_plans;
    r.latency_max_s = st.latency.max;
    r.latency_median_s = st.latency.quantile(0.5);
    return r;
  }
  Controller& controller_mut() { return mpc_; }

  /// The MpcOptions of the firmware: inline (fly()) or cooperative (kExternal, each plan
  /// held to its start), both with the latency kLatency, so that the two fly the same plans.
  static MpcOptions options(bool cooperative) {
    MpcOptions o;
    o.horizon = kHorizon;
    o.fine_knots = kFineKnots;
    o.coarse_knot_dt = kCoarseKnotDt;
    o.replan_period = kReplanPeriod;
    o.control_dt = kControlDt;
    o.iterations = 1;
    o.deadline = kReplanPeriod;
    o.latency = kLatency;
    o.execution = cooperative ? MpcExecution::kExternal : MpcExecution::kInline;
    o.publish_at_start = cooperative;
    // no cold start: every replan, the first included, is one real-time iteration inside
    // the replan budget (a 20-iteration first solve would take ~20 budgets)
    o.cold_start_iterations = 0;
    // no extra iteration on a plan that violates the tension floor (the host's default,
    // MpcOptions::constraint_extra_iterations = 1): its worst case, two iterations a replan
    // (~8e6 instructions), does not fit the 6e6 budget of one replan period
    o.constraint_extra_iterations = 0;
    // the host's other defaults hold: the observer told a 20 ms rotor lag and the tension
    // guard at 0.3 N in every feedback call (one tension evaluation, ~3,900 instructions of
    // the interrupt's 8,120; docs/embedded.md)
    if (!SLUNGLOAD_FW_CONSTRAINTS) o.tension_guard = 0.0;
    return o;
  }

 private:
  struct Flight {
    const PayloadReference* ref = nullptr;
    StateVec x = StateVec::Zero(), x_next = StateVec::Zero(), xref = StateVec::Zero();
    InputVec u = InputVec::Zero();
    VectorX xref_d = VectorX::Zero();
    double sq = 0.0;
    int k = 0;
    FlightResult r;
  };

  double min_tension(const StateVec& x, const InputVec& u) const {
    VecQ<S> q, qd, qdd;
    split_state<StateVec, S>(x, q, qd);
    Eigen::Matrix<S, 2, 1> T;
    accelerations_and_tensions<S>(params_, q, qd, u, qdd, T);
    return static_cast<double>(T.minCoeff());
  }

  Params params_{};
  HoverTrim trim_;
  Model plant_;
  Controller mpc_;
  Fallback fallback_;
  SpiralReference spiral_{SpiralSpec{}};
  FigureEightReference figure8_{FigureEightSpec{}, Vector3(0.0, 0.0, 1.0)};
  Flight f_;
  bool ok_ = false;
};

}  // namespace slungload::firmware
