#pragma once
// Receding-horizon nonlinear MPC on the iLQR (real-time iteration), a controller of the one
// interface (controller.hpp), in two parts that meet only in two triple buffers
// (plan_exchange.hpp):
//   the feedback, control(): every control period, the plan's feedback law, the fallbacks and
//     the measurement check; it never runs an iLQR iteration (kExternal) and never waits;
//   the replanner, replan_once(): from the latest measurement the feedback posted, predicted
//     over the compute latency, the iLQR iterations and a publish the feedback picks up at its
//     next call.
// Three ways to run it, one code path (MpcOptions::execution): kInline, control() runs the
// replan itself at the replan instants (simulations, tests); kExternal, something else calls
// replan_once(): a thread on the host (mpc_thread.hpp) or a microcontroller's main loop beside
// a timer interrupt that calls control() (test/embedded).
//
// Latency (MpcOptions::latency = L): a replan from the measurement (t_k, x_k) plans from
//   t_p = t_k + L,  x_p = the model rolled out from x_k over L with the plan in force's law
//   (control_dt substeps; the model's step_for, discrete.hpp; x_p = x_k for a model without)
// so that the plan starts where the vehicle will be when it arrives. kInline publishes it at
// the first call with t >= t_p (a deterministic latency model: L = 0 is the zero-latency
// MPC); while a plan waits to be published no replan starts (the replanner is busy), so a
// latency above the replan period delays the next replan as a real replanner would.
// kExternal publishes it when the solve ends; L = 0 there predicts over a running estimate of
// the measured latency (the largest of recent replans, decaying 10 % per replan, x1.5 rounded
// up to the control grid plus one control period, within [control_dt, a quarter of the
// horizon]; before the first replan a guess of a quarter replan period per cold-start
// iteration). A plan the feedback
// would receive after its start (the feedback already called past t_p) is refused and counted
// (late_plans); a plan received before its start is flown at its first knot until then.
//
// Plan: H knots of period h = model.dt() starting at t_p: (x*_i, u*_i, K_i), i = 0 .. H-1,
// x*_H. Every `replan_period` seconds (a whole number of control periods) at a measurement
// (t, x):
//   1. warm start by shifting the previous plan by s = (t - t_p) / h knots (not necessarily
//      whole: a 10 ms replan period on 15 ms knots shifts by 2/3 of a knot):
//        u_i <- u*(s + i), linear between knots, u*_{H-1} past the plan's end
//      (the trim input before any plan); then, with feedback_warm_start (the default), the
//      controls are replaced by the shifted plan's feedback law rolled out from x on the model
//      (feedback_warm_start() below: the open-loop rollout from an off-plan state diverges)
//   2. references xref_i = reference_state(reference(t - t_start + i h), x_trim), i = 0 .. H,
//      input references u_trim (reference_shape kTrim), or both the quasi-static ones of the
//      path's acceleration at each knot (kQuasiStatic, reference_shape.hpp)
//   3. `iterations` iLQR iterations from x (the first replan, without a plan: up to
//      cold_start_iterations, the cold start; ilqr.hpp solve with max_iterations = iterations,
//      refresh_gains = false: one backward pass per iteration, the gains of the last backward
//      pass, as a real-time iteration does)
//   4. accepted when the solve ends converged, or at its iteration limit on an accepted step
//      (the real-time iteration's normal end; refused when accept_iteration_limit is false),
//      with a finite cost below max_cost (ilqr_plan_accepted); the plan becomes (x*, u*, K)
//      with t_p = t. A budget that ended on a rejected line search (kStepRejected: the
//      iteration improved nothing) is a failed replan.
// Between replans (and right after one) the command is the plan's time-varying feedback at
// the control rate, with x* interpolated linearly inside the knot:
//   i = floor((t - t_p) / h),  x*(t) = x*_i + (t - t_p - i h)/h (x*_{i+1} - x*_i)
//   u = clamp(u*(t) + K_i (x - x*(t)))                     (the sign convention of controller.hpp)
// with u*(t) = u*_i held over the knot, or interpolated as x* (interpolate_controls: no step
// of the command at a knot; the last knot's held).
// Failures and fallbacks (status kFallback, counted in stats(); the table of every
// controller's faults is in controller.hpp and docs/faults.md):
//   - a replan fails (backward pass failed at maximal regularisation, non-finite values, no
//     descent, a last step rejected, an iteration limit refused, cost non-finite or past
//     max_cost): keep flying the
//     last accepted plan's law while it covers t (kFallback: the plan is stale), then the
//     fallback LQR (set_fallback) about the trim tracking the reference, or sat(u_trim)
//     without one; the next replan is tried one replan_period later, and the first accepted
//     one recovers (kOk / kLimited from that call on);
//   - a rejected measurement (the measurement check of controller.hpp: non-finite, out of its
//     box, near a singular angle; or t non-finite): no replan (the iLQR would roll out the
//     model from a state it cannot represent), u = sat(u*_i) of the plan in force while it
//     covers t, else sat(u_trim); counted in stats().rejected_measurements with the last
//     verdict. The replan clock keeps running: the first good measurement at or past the
//     next replan instant replans, and until then the plan's law is flown again.
//   - a replan that misses `deadline` is still flown (kInline: the command is computed after
//     the replan in any case); it is counted in deadline_misses for the caller to act on;
//   - kExternal with a replanner that does not keep up (starved, stopped, late plans): the
//     feedback flies the last plan while it covers t, then the fallback LQR, and the first
//     plan published in time takes over.
// Stage constraints (add_constraint, solvers/constraints.hpp): the augmented Lagrangian of
// ilqr.hpp with one multiplier update per replan, after its iterations (a real-time
// iteration of the outer loop as of the inner). The multipliers and penalties move with the
// plan (shifted by the same s knots as the controls, linear between knots, the last knot's
// past the end) and are cleared after a failed replan and by reset(); a plan ending with a
// constraint still violated (kConstraintsViolated) is flown as a plan at its iteration limit
// is. stats() keeps the largest violation and each constraint's largest c over the plans
// flown.
// Periodic coordinates: the measurement's angles (MeasurementCheck::periodic) are moved by
// 2 pi n onto the branch of the plan at t (the trim before any plan) before any use (observer,
// replan, feedback), so an estimator that reports yaw wrapped to (-pi, pi] or [0, 2 pi) is
// flown as the same state.
// Work: a replan costs `iterations` x (H linearisations + H Riccati steps + H to
// (1 + max_line_search) H model steps) plus one rollout of H steps and the prediction
// (L / control_dt model steps); a feedback call costs one m x n gain product, the observer's
// update and two byte exchanges (kInline: plus the replan at the replan instants). Nothing
// allocates after construction; with StaticStorage<K> (storage.hpp) nothing allocates at all:
// the three plans, the two requests and the solver's arrays are members.
// Threads (kExternal): control() and the feedback accessors from one thread (or interrupt),
// replan_once() and solver() from one other; set-up, reset() and stats() while no replan runs
// (stats() holds both sides' counters: read it after stopping the replanner).
// The scalar is the model's (double or float); time, the reference and the trim used to build
// the reference states are double (the reference is sampled in double, then rounded).
//
// Offset-free (estimate_disturbance, the default; models with set_external_forces, i.e. the
// slung-load model): a near-constant force the nominal model lacks (steady wind drag, a mass
// or thrust error) leaves a steady tracking error under a controller without integral
// action. Every call with a usable measurement feeds it to the disturbance observer of
// disturbance_observer.hpp (the residual of the measured velocity change against the
// model's acceleration from the previous measurement and command, mapped to payload and
// rope-perpendicular quadrotor forces, two low-pass stages of disturbance_time_constant / 2,
// clamped to disturbance_max_force):
//   d_hat(t) = estimate after the measurement x(t);  the model the replan solves on is
//   x_{i+1} = f(x_i, u_i; d_hat(t))   (d_hat held constant over the horizon)
// so the plan (and its feedback law) counters the estimated force; the reference states and
// input references are the reference shape's (no steady-state target for the force). A
// rejected measurement restarts the residual (the estimate is kept); a non-finite residual
// is rejected by the observer; reset() clears the estimate. The observer costs one
// acceleration and one mass matrix per call.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <type_traits>
#include <utility>
#include <vector>

#include "slungload/control/controller.hpp"
#include "slungload/control/disturbance_observer.hpp"
#include "slungload/control/plan_exchange.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/solvers/storage.hpp"
#include "slungload/control/tracking.hpp"

namespace slungload {

/// Who runs the MPC's replans (see the top).
enum class MpcExecution {
  kInline = 0,  ///< control() replans at the replan instants (simulations and tests)
  kExternal,    ///< replan_once() beside the feedback: a thread (mpc_thread.hpp), a main loop
};

inline const char* to_string(MpcExecution e) {
  return e == MpcExecution::kInline ? "inline" : "external";
}

struct MpcOptions {
  int horizon = 100;            ///< H knots (of the model's period)
  double replan_period = 0.01;  ///< [s], > 0
  double control_dt = 1e-3;     ///< the caller's control period [s] (replans on its grid)
  int iterations = 1;           ///< iLQR iterations per replan (1: real-time iteration)
  double max_cost = 1e12;       ///< a replan with a larger cost counts as failed
  double deadline = 0.01;       ///< [s]: a replan taking longer counts as a deadline miss
  /// Who runs the replans; kExternal: control() only posts the measurement (see the top).
  MpcExecution execution = MpcExecution::kInline;
  /// [s] >= 0, the compute latency L the plans are predicted over (see the top). kInline: the
  /// modelled latency, each plan published L after its measurement; kExternal: the expected
  /// one, 0 for the measured estimate.
  double latency = 0.0;
  /// kExternal: hold a finished plan until the feedback has made the call before its start
  /// (replan_once() publishes it then), so that it is flown from t_p exactly as kInline flies
  /// it: a cooperative main loop (the firmware) replays the inline MPC of the same latency
  /// call for call. false (a thread): publish when the solve ends.
  bool publish_at_start = false;
  /// Interpolate u* linearly inside a knot as x* is (command continuity); false: u*_i held
  /// over the knot (the step at each knot the README measures).
  bool interpolate_controls = false;
  /// Warm start each replan by rolling the previous plan's feedback law out from the
  /// measured state (feedback_warm_start() in the class); false: the shifted controls alone
  /// (the open-loop rollout of the real-time iteration in its textbook form).
  bool feedback_warm_start = true;
  /// Accept a replan that ends at its iteration budget without converging (kIterationLimit):
  /// the real-time iteration's normal case. false: only a converged replan is flown.
  bool accept_iteration_limit = true;
  /// Offset-free MPC: estimate a constant external force (disturbance_observer.hpp) and plan
  /// with it (models with set_external_forces; ignored for other models). See the top.
  bool estimate_disturbance = true;
  /// [s] tau of the observer's filter, > 0. Fast on purpose: in the campaign the force the
  /// model lacks is mostly the drag of the flight itself (c |w - v| (w - v) at 5 m/s), which
  /// turns with the figure-eight; the estimate is a constant over the horizon but refreshed
  /// every replan. Replays of the figure-eight runs that failed without it (README): tau 2 s
  /// and 1 s made the first four worse, 0.3 s was mixed (3 of 7 still failed, one singular),
  /// 0.1 s and 0.04 s better (0.04 s: 6 of the first 7 passed, rms 0.069-0.137 m).
  double disturbance_time_constant = 0.04;
  double disturbance_max_force = 3.0;      ///< [N] bound on each estimated force, > 0
  /// The actuator the observer's prediction assumes (DisturbanceObserverOptions): the
  /// command `disturbance_delay_steps` control periods late (0 .. kMaxObserverDelaySteps),
  /// the rotor speeds lagging it with `disturbance_rotor_time_constant` [s] (0: instantly).
  int disturbance_delay_steps = 0;
  double disturbance_rotor_time_constant = 0.0;
  /// The reference states and input references of the horizon (reference_shape.hpp):
  /// kTrim, the trim's angles and rotor speeds beside the payload's path (the paper's choice),
  /// or kQuasiStatic, the relative equilibrium of the path's acceleration at every knot
  /// (models with params(), for the gravity; valid() is false otherwise).
  ReferenceShape reference_shape = ReferenceShape::kTrim;
  /// Stage constraints (add_constraint): the augmented Lagrangian's penalty rho of a fresh
  /// knot and its cap (rho grows x10 per replan on a row still violated, up to the cap). A
  /// real-time iteration cannot afford the offline solve's growth to 1e6: the replan's
  /// Q-function becomes stiff and the rollouts of a stale plan diverge (a replay of seed 1's
  /// run 163 failed every replan from 3.9 s with the cap at 1e6). Chosen on seed 1's slack
  /// runs (README "Taut ropes").
  double constraint_penalty = 10.0;
  double constraint_penalty_max = 1000.0;
  /// The cold start: the first replan (no plan yet, or after reset()) runs up to this many
  /// iterations and `cold_start_updates` multiplier updates, so the first plan flown is
  /// converged rather than one real-time iteration from the trim controls (a flight stack
  /// runs it before it hands over to the MPC). 0: as every replan.
  int cold_start_iterations = 20;
  int cold_start_updates = 5;
};

namespace detail {
/// True for a model with set_external_forces(const ExternalForces<Scalar>&) and params().
template <class M, class = void>
struct HasExternalForces : std::false_type {};
template <class M>
struct HasExternalForces<
    M, std::void_t<decltype(std::declval<M&>().set_external_forces(
                       std::declval<const ExternalForces<typename M::Scalar>&>())),
                   decltype(std::declval<M&>().clear_external_forces()),
                   decltype(std::declval<const M&>().params())>> : std::true_type {};
/// True for a model with params() (the slung-load model: gravity for the quasi-static shape).
template <class M, class = void>
struct HasParams : std::false_type {};
template <class M>
struct HasParams<M, std::void_t<decltype(std::declval<const M&>().params().gravity)>>
    : std::true_type {};
/// True for a model with step_for(x, u, dt, x_next) (the latency prediction).
template <class M, class = void>
struct HasStepFor : std::false_type {};
template <class M>
struct HasStepFor<M, std::void_t<decltype(std::declval<const M&>().step_for(
                         std::declval<const typename M::StateVec&>(),
                         std::declval<const typename M::InputVec&>(), 0.0,
                         std::declval<typename M::StateVec&>()))>> : std::true_type {};
/// The observer slot of a model without external forces.
struct NoDisturbanceObserver {};
}  // namespace detail

/// Counters are 64-bit: a 32-bit long (the Cortex-M7's) would overflow `calls` after ~24.8
/// days at 1 kHz. The feedback writes the first group, the replanner the second.
struct MpcStats {
  // ---- the feedback (control()) ----
  std::int64_t calls = 0;
  std::int64_t fallback_steps = 0;     ///< calls that returned kFallback
  std::int64_t rejected_measurements = 0;  ///< calls whose measurement the check rejected
  MeasurementVerdict last_rejected{};      ///< the verdict of the last rejected measurement
  std::int64_t requests = 0;           ///< measurements handed to the replanner
  std::int64_t busy_skips = 0;         ///< kInline: replan instants a waiting plan delayed
  std::int64_t plans_received = 0;     ///< plans the feedback took over
  double plan_age_max_s = 0.0;         ///< largest t - (the measurement of the plan flown)
  double max_command_step = 0.0;       ///< [rad/s] largest |u_k - u_{k-1}|_inf of the calls
  // ---- the replanner ----
  std::int64_t replans = 0;            ///< attempted
  std::int64_t failed_replans = 0;     ///< refused: status not accepted, cost, non-finite
  std::int64_t converged_replans = 0;  ///< accepted and converged (the others: iteration limit)
  std::int64_t late_plans = 0;         ///< accepted but refused: finished after their start
  std::int64_t deadline_misses = 0;
  int iterations_last = 0;             ///< iLQR iterations of the last replan
  std::int64_t iterations_total = 0;
  double replan_time_last_s = 0.0;     ///< compute time (Clock) of the last replan
  double replan_time_max_s = 0.0;
  LatencyHistogram replan_time;        ///< compute time of every replan
  /// measurement to plan: kInline the modelled L; kExternal the measured (Clock) time
  /// from the feedback's request to the end of the solve, waiting for the replanner included
  LatencyHistogram latency;
  double latency_estimate_s = 0.0;     ///< kExternal: the L of the last plan's prediction
  IlqrStatus last_solve = IlqrStatus::kNotSolved;
  // stage constraints (add_constraint; all 0 without): over the accepted plans
  double plan_max_constraint_violation = 0.0;  ///< largest max_t c of a plan flown
  /// per constraint function: the largest max_t c of a plan flown (the tension constraint's:
  /// T_min - the lowest tension of any plan); -inf before the first plan
  double plan_constraint_max[kMaxStageConstraints] = {
      -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
      -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
};

template <class Model, class Clock = std::chrono::steady_clock, class Storage = DynamicStorage>
class Mpc {
 public:
  using Solver = Ilqr<Model, Storage, Clock>;
  using Scalar = typename Solver::Scalar;
  using StateVec = typename Solver::StateVec;
  using InputVec = typename Solver::InputVec;
  using StateMat = typename Solver::StateMat;
  using InputWeight = typename Solver::InputWeight;
  using GainMat = typename Solver::GainMat;
  using FallbackLqr = Lqr<Model::kStates, Model::kInputs, Scalar>;
  static constexpr int kMaxKnots = Solver::kMaxKnots;
  using Plan = MpcPlan<StateVec, InputVec, GainMat, kMaxKnots>;
  /// Whether the model can take the disturbance estimate (MpcOptions::estimate_disturbance).
  static constexpr bool kCanEstimateDisturbance = detail::HasExternalForces<Model>::value;
  static constexpr bool kCanPredict = detail::HasStepFor<Model>::value;
  using Observer = std::conditional_t<kCanEstimateDisturbance, DisturbanceObserver<Scalar>,
                                      detail::NoDisturbanceObserver>;
  using Forces = std::conditional_t<kCanEstimateDisturbance, ExternalForces<Scalar>,
                                    detail::NoDisturbanceObserver>;

  /// What the feedback hands the replanner: the measurement on the plan's branch, the
  /// disturbance estimate, the feedback's call count and the clock at the call.
  struct Request {
    double t = 0.0;
    StateVec x = StateVec::Zero();
    Forces forces{};
    bool has_forces = false;
    std::uint32_t tick = 0;
    typename Clock::time_point stamp{};
  };

  /// All storage is allocated here (the solver's per-knot arrays and the three plans; with
  /// StaticStorage<K> nothing is: a horizon above K makes valid() false).
  Mpc(const Model& model, const MpcOptions& options,
      const IlqrOptions& ilqr = ilqr_options_for<Scalar>())
      : options_(options),
        solver_(model, clamp_horizon(options.horizon)),
        observer_(make_observer(model, options)) {
    IlqrOptions o = ilqr;
    // the iteration log sized for the cold start (set_budget switches without allocating)
    o.max_iterations = std::max(options.iterations, options.cold_start_iterations);
    o.refresh_gains = false;
    o.unconstrained_warmup = 0;
    o.constraints.max_outer_updates = 1;  // one multiplier update per replan (the top)
    o.constraints.penalty_init = options.constraint_penalty;
    o.constraints.penalty_max = options.constraint_penalty_max;
    check_ = DefaultMeasurementCheck<Model, Model::kStates, Scalar>::make();
    valid_ = solver_.set_options(o) && solver_.set_budget(options.iterations, 1) &&
             options.cold_start_iterations >= 0 && options.cold_start_updates >= 1 &&
             options.constraint_penalty > 0.0 &&
             options.constraint_penalty_max >= options.constraint_penalty &&
             options.horizon >= 1 &&
             (kMaxKnots == 0 || options.horizon <= kMaxKnots) && options.iterations >= 1 &&
             options.replan_period > 0.0 && options.control_dt > 0.0 &&
             std::isfinite(options.max_cost) && model.dt() > 0.0 &&
             options.latency >= 0.0 && options.latency < 1e3 &&
             (options.execution == MpcExecution::kInline ||
              options.execution == MpcExecution::kExternal);
    if constexpr (kCanEstimateDisturbance)
      valid_ = valid_ && (!options.estimate_disturbance || observer_.valid());
    if constexpr (detail::HasParams<Model>::value) {
      gravity_ = model.params().gravity;
    } else {
      valid_ = valid_ && options.reference_shape == ReferenceShape::kTrim;
    }
    const int H = solver_.horizon();
    for (int i = 0; i < 3; ++i) plans_.slot(i).assign(H);
    x_trim_ref_.setZero();
    h_ = model.dt();
    const double every = options.replan_period / options.control_dt;  // range-checked
    replan_every_ = every >= 1.0 && every < 1e12 ? static_cast<std::int64_t>(std::llround(every)) : 1;
    if (!(every < 1e12)) valid_ = false;
    u_trim_.setZero();
    warm_u_.setZero();
    x_trim_.setZero();
    lo_ = solver_.input_lower_bound();
    hi_ = solver_.input_upper_bound();
  }

  bool valid() const noexcept { return valid_; }

  // ---- set-up (no replan running) ---------------------------------------------------------
  bool set_weights(const StateMat& Q, const InputWeight& R, const StateMat& Qf) {
    return solver_.set_weights(Q, R, Qf);
  }
  bool set_input_bounds(const InputVec& lo, const InputVec& hi) {
    if (!solver_.set_input_bounds(lo, hi)) return false;
    lo_ = solver_.input_lower_bound();
    hi_ = solver_.input_upper_bound();
    return true;
  }
  /// A stage constraint c(x, u) <= 0 on every knot of every replan (solvers/constraints.hpp;
  /// for the slung load: add_slung_load_constraints of slung_load_constraints.hpp on
  /// solver()). The multipliers are warm-started: shifted with the plan, updated once per
  /// replan (see the top). Returns false when the solver refuses it.
  bool add_constraint(const typename Solver::Constraint& c) { return solver_.add_constraint(c); }
  /// The payload reference (must outlive the MPC), sampled from t_start, and the trim the
  /// reference states are built from (u_trim: input reference and initial warm start).
  /// Returns false and changes nothing when x_trim, u_trim or t_start is not finite (every
  /// fallback of the MPC flies u_trim: it must be a command).
  bool set_reference(const PayloadReference& reference, const StateVec& x_trim,
                     const InputVec& u_trim, double t_start = 0.0) {
    if (!x_trim.allFinite() || !u_trim.allFinite() || !std::isfinite(t_start)) return false;
    reference_ = &reference;
    x_trim_ = x_trim;
    u_trim_ = u_trim;
    x_trim_ref_ = x_trim.template cast<double>();
    u_trim_ref_ = u_trim.template cast<double>();
    t_start_ = t_start;
    reset();
    return true;
  }
  /// The LQR flown when no plan covers t (must outlive the MPC); optional.
  void set_fallback(const FallbackLqr* lqr) { fallback_ = lqr; }
  /// The envelope a measurement must pass to be replanned from and fed back (controller.hpp;
  /// default: DefaultMeasurementCheck of the model). false (unchanged) unless check.valid().
  bool set_measurement_check(const MeasurementCheck<Model::kStates, Scalar>& check) noexcept {
    if (!check.valid()) return false;
    check_ = check;
    return true;
  }
  const MeasurementCheck<Model::kStates, Scalar>& measurement_check() const noexcept {
    return check_;
  }
  /// Why control() would reject x (ok() when it would not).
  template <typename Derived>
  MeasurementVerdict check_measurement(const Eigen::MatrixBase<Derived>& x) const noexcept {
    return check_.check(x);
  }
  /// Forgets the plans, the requests and the statistics (the next call replans from the trim
  /// input). Not while a replan runs.
  void reset() {
    calls_since_request_ = 0;
    stats_ = MpcStats{};
    plans_.reset();
    requests_.reset();
    seq_ = 0;
    tick_ = 0;
    feedback_tick_.store(0, std::memory_order_relaxed);
    stale_.store(false, std::memory_order_relaxed);
    pending_ = false;
    held_ = false;
    have_last_u_ = false;
    // before any measurement: a guess at the first solve, the cold start's iterations at a
    // quarter of a replan period each (too long a guess only delays the first plan; too short
    // a one has it refused as late, and the measured latency then corrects it)
    latency_estimate_ = 0.25 * options_.replan_period *
                        static_cast<double>(std::max(1, options_.cold_start_iterations));
    solver_.set_controls(u_trim_);
    solver_.reset_multipliers();
    if constexpr (kCanEstimateDisturbance) {
      observer_.reset();
      solver_.mutable_model().clear_external_forces();
    }
  }

  // ---- the feedback: the controller interface -----------------------------------------------
  ControlStatus control(double t, const StateVec& x, const StateVec& x_ref,
                        InputVec& u) noexcept;  // defined below the class

  // ---- the replanner ----------------------------------------------------------------------------
  /// kExternal: replans from the newest measurement the feedback posted since the last call,
  /// and publishes the plan (or counts it failed or late). Returns false, doing nothing, when
  /// there is none (or the MPC is not set up, or kInline: control() replans there).
  bool replan_once() noexcept {
    if (options_.execution != MpcExecution::kExternal || !valid_ || reference_ == nullptr)
      return false;
    if (held_) {  // publish_at_start: the feedback's call before the plan's start is past
      const std::uint32_t now = feedback_tick_.load(std::memory_order_relaxed);
      if (static_cast<std::int32_t>(now + 1u - plans_.back().start_tick) < 0) return false;
      held_ = false;
      stale_.store(false, std::memory_order_release);
      plans_.publish();
      return true;
    }
    if (!requests_.acquire()) return false;
    replan(requests_.front());
    return true;
  }

  /// The disturbance estimate of the feedback's observer (zero without estimation).
  const Observer& disturbance_observer() const noexcept { return observer_; }

 private:
  ControlStatus control_step(double t, const StateVec& x, const StateVec& /*x_ref*/,
                             InputVec& u) noexcept {
    ++stats_.calls;
    ++tick_;
    feedback_tick_.store(tick_, std::memory_order_relaxed);
    if (!valid_ || reference_ == nullptr) {
      u = u_trim_;
      clamp_to_bounds(u, lo_, hi_);
      return ControlStatus::kFailed;
    }
    receive_plan(t);
    const MeasurementVerdict verdict = check_.check(x);
    const bool usable = verdict.ok() && std::isfinite(t);
    // the periodic entries (angles) onto the branch of the plan at t (the trim before any
    // plan): a wrapped measurement is the same state, and every use below sees it so
    if (usable) {
      if (covers(t))
        plan_state_at(plans_.front(), t, xn_);
      else
        xn_ = x_trim_;
      check_.unwrap_onto(x, xn_, xu_);
    }
    bool have_forces = false;
    if constexpr (kCanEstimateDisturbance) {
      if (options_.estimate_disturbance) {
        if (usable) {
          observer_.update(t, xu_);
          have_forces = true;
        } else {
          observer_.restart();
        }
      }
    }
    const bool due = stats_.requests == 0 || calls_since_request_ >= replan_every_;
    if (usable && due) {
      if (options_.execution == MpcExecution::kInline) {
        if (pending_) {
          ++stats_.busy_skips;  // the replanner is still "computing" the last one
        } else {
          fill_request(inline_request_, t, have_forces);
          replan(inline_request_);
          receive_plan(t);  // L = 0: published now and flown from this call
        }
      } else {
        fill_request(requests_.back(), t, have_forces);
        requests_.publish();
      }
    }
    ++calls_since_request_;
    if (!usable) {
      ++stats_.rejected_measurements;
      stats_.last_rejected = verdict;  // ok() here means t was non-finite
      return fallback_open_loop(t, u);
    }
    if (covers(t)) {
      const Plan& p = plans_.front();
      const double age = t - p.t_measured;
      if (age > stats_.plan_age_max_s) stats_.plan_age_max_s = age;
      const ControlStatus s = plan_law(p, t, xu_, u);
      const bool fresh = !stale_.load(std::memory_order_acquire);
      if (!fresh && s != ControlStatus::kFallback) return count(ControlStatus::kFallback);
      return s == ControlStatus::kFallback ? count(s) : s;
    }
    return count(lqr_or_trim(t, xu_, u));
  }

  void fill_request(Request& r, double t, bool have_forces) noexcept {
    calls_since_request_ = 0;
    ++stats_.requests;
    r.t = t;
    r.x = xu_;
    r.has_forces = have_forces;
    if constexpr (kCanEstimateDisturbance)
      if (have_forces) r.forces = observer_.estimate();
    r.tick = tick_;
    r.stamp = Clock::now();
  }

  /// The feedback side of the exchange: kInline publishes the waiting plan when its time has
  /// come, then the newest published plan (if any) becomes the one in force.
  void receive_plan(double t) noexcept {
    if (options_.execution == MpcExecution::kInline && pending_ && t >= pending_time_ - 1e-9) {
      pending_ = false;
      if (pending_ok_) {
        stale_.store(false, std::memory_order_release);
        plans_.publish();
      } else {
        stale_.store(true, std::memory_order_release);
      }
    }
    if (plans_.acquire()) ++stats_.plans_received;
  }

 public:
  const MpcStats& stats() const noexcept { return stats_; }
  const MpcOptions& options() const noexcept { return options_; }
  // The plan in force (the feedback's side).
  bool has_plan() const noexcept { return plans_.has_front(); }
  /// True while the plan in force is the last replan's (false after a failed replan).
  bool plan_fresh() const noexcept {
    return plans_.has_front() && !stale_.load(std::memory_order_acquire);
  }
  double plan_start() const noexcept { return plans_.front().t_start; }
  const Plan& plan() const noexcept { return plans_.front(); }
  const StateVec& plan_state(int i) const { return plans_.front().x[static_cast<std::size_t>(i)]; }
  const InputVec& plan_control(int i) const { return plans_.front().u[static_cast<std::size_t>(i)]; }
  /// The replanner's solver (the replanner's thread only, or while none runs).
  const Solver& solver() const noexcept { return solver_; }
  Solver& solver() noexcept { return solver_; }
  /// Bytes of the MPC's storage: the object (with StaticStorage every array is inside it)
  /// and what it holds on the heap (DynamicStorage: the solver's per-knot arrays and the plans).
  std::size_t workspace_bytes() const {
    return sizeof(*this) + solver_.heap_bytes() + plans_.slot(0).heap_bytes() +
           plans_.slot(1).heap_bytes() + plans_.slot(2).heap_bytes();
  }

 private:
  static Observer make_observer(const Model& model, const MpcOptions& o) {
    if constexpr (kCanEstimateDisturbance) {
      DisturbanceObserverOptions d;
      d.time_constant = o.disturbance_time_constant;
      d.max_force = o.disturbance_max_force;
      d.delay_steps = o.disturbance_delay_steps;
      d.rotor_time_constant = o.disturbance_rotor_time_constant;
      return Observer(model.params(), d);
    } else {
      (void)model;
      (void)o;
      return Observer{};
    }
  }

  static int clamp_horizon(int h) noexcept {
    if (h < 1) return 1;
    return kMaxKnots > 0 && h > kMaxKnots ? kMaxKnots : h;
  }

  ControlStatus count(ControlStatus s) noexcept {
    if (s == ControlStatus::kFallback) ++stats_.fallback_steps;
    return s;
  }

  int knot_of(const Plan& p, double t) const noexcept {
    const double s = (t - p.t_start) / h_ + 1e-6;
    if (!(s >= 0.0)) return 0;
    if (s >= static_cast<double>(solver_.horizon())) return solver_.horizon();
    return static_cast<int>(s);
  }
  /// Whether the plan in force covers t (the feedback's side).
  bool covers(double t) const noexcept {
    return plans_.has_front() && knot_of(plans_.front(), t) < solver_.horizon();
  }

  // ---- the replanner ----------------------------------------------------------------------------
  /// The L of a plan: kInline the option; kExternal the option, or the measured estimate.
  double plan_latency() const noexcept {
    if (options_.execution == MpcExecution::kInline || options_.latency > 0.0)
      return options_.latency;
    const double dt = options_.control_dt;
    double L = (std::ceil(1.5 * latency_estimate_ / dt - 1e-9) + 1.0) * dt;
    const double cap = 0.25 * h_ * static_cast<double>(solver_.horizon());
    if (L > cap) L = cap;
    if (L < dt) L = dt;
    return L;
  }

  /// Calls of the feedback from a request to the plan's start: ceil(L / control_dt).
  std::uint32_t latency_ticks(double L) const noexcept {
    const double n = std::ceil(L / options_.control_dt - 1e-9);
    return n > 0.0 && n < 4.0e9 ? static_cast<std::uint32_t>(n) : 0u;
  }

  void replan(const Request& r) noexcept {
    const typename Clock::time_point c0 = Clock::now();
    ++stats_.replans;
    const int H = solver_.horizon();
    if constexpr (kCanEstimateDisturbance)
      if (r.has_forces) solver_.mutable_model().set_external_forces(r.forces);
    const bool have = plans_.has_published();
    const double L = plan_latency();
    const double t_p = r.t + L;
    // 0. the state the plan starts from: the measurement predicted over L
    predict(r, L, xp_);
    // 1. warm start by shifting the last published plan (solver_ holds u* of the last solve
    //    when it was accepted; the published plan is the one in force either way)
    if (have) {
      const Plan& last = plans_.published();
      const double elapsed = (t_p - last.t_start) / h_;  // in knots; need not be whole
      // in [0, H]: past the plan's end every knot takes its last control (and the casts
      // below stay in range whatever t is)
      const double shift = elapsed > 0.0 ? std::min(elapsed, static_cast<double>(H)) : 0.0;
      for (int i = 0; i < H; ++i) {
        const double s = shift + static_cast<double>(i);
        const long j = static_cast<long>(s + 1e-9);  // a whole shift stays on its knot
        if (j >= H - 1) {
          solver_.set_control(i, last.u[static_cast<std::size_t>(H - 1)]);
          continue;
        }
        const std::size_t k = static_cast<std::size_t>(j);
        const Scalar frac = static_cast<Scalar>(std::max(0.0, s - static_cast<double>(j)));
        warm_u_ = last.u[k] + frac * (last.u[k + 1] - last.u[k]);
        solver_.set_control(i, warm_u_);
      }
      if (options_.feedback_warm_start) feedback_warm_start(last, xp_, shift);
      solver_.shift_constraint_state(shift);  // the multipliers move with the plan
    } else {
      solver_.set_controls(u_trim_);
    }
    // 2. references over the horizon
    const bool ref_ok = set_tracking_reference(solver_, *reference_, x_trim_ref_, u_trim_ref_,
                                               t_p - t_start_, h_, options_.reference_shape,
                                               gravity_);
    // 3. iterations
    const bool cold = !have && options_.cold_start_iterations > 0;
    if (cold) solver_.set_budget(options_.cold_start_iterations, options_.cold_start_updates);
    const IlqrStatus st = ref_ok ? solver_.solve(xp_) : IlqrStatus::kNonFinite;
    if (cold) solver_.set_budget(options_.iterations, 1);
    stats_.last_solve = st;
    stats_.iterations_last = solver_.stats().iterations;
    stats_.iterations_total += solver_.stats().iterations;
    const double J = static_cast<double>(solver_.cost());
    // a budget that ended on a rejected line search (kStepRejected) improved nothing: failed
    const bool ok = ilqr_plan_accepted(st, options_.accept_iteration_limit) && std::isfinite(J) &&
                    J <= options_.max_cost;
    if (ok) {
      Plan& p = plans_.back();
      for (int i = 0; i < H; ++i) {
        const std::size_t k = static_cast<std::size_t>(i);
        p.x[k] = solver_.state(i);
        p.u[k] = solver_.control(i);
        p.K[k] = solver_.gain(i);
      }
      p.x[static_cast<std::size_t>(H)] = solver_.state(H);
      p.t_start = t_p;
      p.t_measured = r.t;
      p.start_tick = r.tick + latency_ticks(L);
      p.seq = ++seq_;
      if (st == IlqrStatus::kConverged) ++stats_.converged_replans;
      if (solver_.num_constraints() > 0) {
        const IlqrSolveStats& ss = solver_.stats();
        stats_.plan_max_constraint_violation =
            std::max(stats_.plan_max_constraint_violation, ss.max_constraint_violation);
        for (int j = 0; j < solver_.num_constraints(); ++j)
          stats_.plan_constraint_max[j] =
              std::max(stats_.plan_constraint_max[j], ss.constraint_max[j]);
      }
    } else {
      ++stats_.failed_replans;
      solver_.reset_multipliers();  // a failed solve's multipliers are no warm start
    }
    const typename Clock::time_point c1 = Clock::now();
    const double dt = std::chrono::duration<double>(c1 - c0).count();
    stats_.replan_time_last_s = dt;
    if (dt > stats_.replan_time_max_s) stats_.replan_time_max_s = dt;
    stats_.replan_time.add(dt);
    if (dt > options_.deadline) ++stats_.deadline_misses;
    // 4. hand it over
    if (options_.execution == MpcExecution::kInline) {
      stats_.latency.add(L);
      if (L > 0.0) {  // published by the feedback at t_p (receive_plan)
        pending_ = true;
        pending_ok_ = ok;
        pending_time_ = t_p;
      } else if (ok) {
        stale_.store(false, std::memory_order_release);
        plans_.publish();
      } else {
        stale_.store(true, std::memory_order_release);
      }
      return;
    }
    const double measured = std::chrono::duration<double>(c1 - r.stamp).count();
    latency_estimate_ = std::max(measured, 0.9 * latency_estimate_);
    stats_.latency_estimate_s = L;
    if (!ok) {
      stale_.store(true, std::memory_order_release);
      return;
    }
    // late: the feedback has already called past the plan's start
    const std::uint32_t now = feedback_tick_.load(std::memory_order_relaxed);
    if (static_cast<std::int32_t>(now - plans_.back().start_tick) > 0) {
      ++stats_.late_plans;
      return;
    }
    stats_.latency.add(measured);
    if (options_.publish_at_start &&
        static_cast<std::int32_t>(now + 1u - plans_.back().start_tick) < 0) {
      held_ = true;  // replan_once() publishes it at the call before its start
      return;
    }
    stale_.store(false, std::memory_order_release);
    plans_.publish();
  }

  /// 0. The prediction over the latency: from the measurement (t_k, x_k), n = ceil(L /
  /// control_dt) model steps of L / n with the law of the plan in force (the last published:
  /// what the feedback flies until the new plan arrives; sat(u_trim) where no plan covers the
  /// time), on the replan's model (the disturbance estimate included):
  ///   x_0 = x_k,  u_j = law(t_k + j L/n, x_j),  x_{j+1} = step_for(x_j, u_j, L/n).
  /// L = 0, a model without step_for, or a rollout that turns non-finite: x_p = x_k.
  void predict(const Request& r, double L, StateVec& out) noexcept {
    out = r.x;
    if constexpr (kCanPredict) {
      if (!(L > 0.0)) return;
      const double nd = std::ceil(L / options_.control_dt - 1e-9);
      const int n = nd >= 1.0 ? (nd < 1e6 ? static_cast<int>(nd) : 1000000) : 1;
      const double dt = L / static_cast<double>(n);
      const bool have = plans_.has_published();
      wx_ = r.x;
      for (int j = 0; j < n; ++j) {
        const double tau = r.t + static_cast<double>(j) * dt;
        if (have && knot_of(plans_.published(), tau) < solver_.horizon()) {
          plan_law(plans_.published(), tau, wx_, warm_u_);
        } else {
          warm_u_ = u_trim_;
          clamp_to_bounds(warm_u_, lo_, hi_);
        }
        solver_.model().step_for(wx_, warm_u_, dt, wxn_);
        if (!wxn_.allFinite()) return;
        wx_ = wxn_;
      }
      out = wx_;
    } else {
      (void)L;
    }
  }

  /// 1b. The closed-loop warm start: the shifted plan's own feedback law rolled out on the
  /// model from the (predicted) measured state,
  ///   x_0 = x,   u_i = sat(u_w,i + K_w,i (x_i - x_w,i)),   x_{i+1} = f(x_i, u_i),
  /// (x_w, u_w, K_w) the plan in force shifted by `shift` knots (x_w linear between knots,
  /// K_w of the knot the shifted time falls in; past the plan's end its last knot). The
  /// iLQR then starts from a trajectory the plan's feedback keeps near the plan, instead of
  /// the open-loop rollout of u_w from x, which diverges from any state off the plan where
  /// the system is unstable (a quadrotor's attitude is) and so fails the replan exactly when
  /// noise, wind, delay or a model error push the state off the plan. A rollout that turns
  /// non-finite leaves the remaining controls open loop (the solve then reports it).
  void feedback_warm_start(const Plan& last, const StateVec& x, double shift) noexcept {
    const int H = solver_.horizon();
    wx_ = x;
    for (int i = 0; i < H; ++i) {
      const double s = shift + static_cast<double>(i);
      const long j = static_cast<long>(s + 1e-9);
      const std::size_t k = static_cast<std::size_t>(j >= H - 1 ? H - 1 : j);
      if (j >= H) {
        wxp_ = last.x[static_cast<std::size_t>(H)];
      } else {
        const Scalar frac = static_cast<Scalar>(std::max(0.0, std::min(1.0, s - static_cast<double>(j))));
        wxp_ = last.x[k] + frac * (last.x[k + 1] - last.x[k]);
      }
      warm_u_ = solver_.control(i);
      warm_u_.noalias() += last.K[k] * (wx_ - wxp_);
      if (!warm_u_.allFinite()) return;
      clamp_to_bounds(warm_u_, lo_, hi_);
      solver_.set_control(i, warm_u_);
      solver_.model().step(wx_, warm_u_, wxn_);
      if (!wxn_.allFinite()) return;
      wx_ = wxn_;
    }
  }

  // ---- the plan's law (both sides: the feedback on the plan in force, the prediction on the
  //      last published) ------------------------------------------------------------------------
  /// x*(t) = x*_i + (t - t_p - i h)/h (x*_{i+1} - x*_i), i = knot_of(t) < H.
  void plan_state_at(const Plan& p, double t, StateVec& out) const noexcept {
    const int i = knot_of(p, t);
    const std::size_t k = static_cast<std::size_t>(i);
    double frac_d = (t - p.t_start) / h_ - static_cast<double>(i);
    frac_d = frac_d < 0.0 ? 0.0 : (frac_d > 1.0 ? 1.0 : frac_d);
    const Scalar frac = static_cast<Scalar>(frac_d);
    out = p.x[k] + frac * (p.x[k + 1] - p.x[k]);
  }

  ControlStatus plan_law(const Plan& p, double t, const StateVec& x, InputVec& u) const noexcept {
    const int i = knot_of(p, t);
    const std::size_t k = static_cast<std::size_t>(i);
    double frac_d = (t - p.t_start) / h_ - static_cast<double>(i);
    frac_d = frac_d < 0.0 ? 0.0 : (frac_d > 1.0 ? 1.0 : frac_d);
    const Scalar frac = static_cast<Scalar>(frac_d);
    u = p.u[k];
    if (options_.interpolate_controls && i + 1 < solver_.horizon())
      u += frac * (p.u[k + 1] - p.u[k]);
    // x - x*(t), x*(t) as in plan_state_at (this order of the sums: the stop-16 rounding)
    u.noalias() += p.K[k] * (x - p.x[k] - frac * (p.x[k + 1] - p.x[k]));
    if (!u.allFinite()) {
      u = p.u[k];
      clamp_to_bounds(u, lo_, hi_);
      return ControlStatus::kFallback;
    }
    return clamp_to_bounds(u, lo_, hi_) ? ControlStatus::kLimited : ControlStatus::kOk;
  }

  /// A rejected measurement: the open-loop command of the plan in force at t, or the trim.
  ControlStatus fallback_open_loop(double t, InputVec& u) noexcept {
    if (std::isfinite(t) && covers(t))
      u = plans_.front().u[static_cast<std::size_t>(knot_of(plans_.front(), t))];
    else
      u = u_trim_;
    clamp_to_bounds(u, lo_, hi_);
    return count(ControlStatus::kFallback);
  }

  /// No plan covers t: the LQR about the trim tracking the current reference, or the trim.
  ControlStatus lqr_or_trim(double t, const StateVec& x, InputVec& u) const noexcept {
    if (fallback_ != nullptr && fallback_->designed()) {
      VectorX x_ref_d;
      reference_state(*reference_, x_trim_ref_, t - t_start_, x_ref_d);
      const StateVec x_ref = x_ref_d.template cast<Scalar>();
      fallback_->control(t, x, x_ref, u);
      clamp_to_bounds(u, lo_, hi_);
    } else {
      u = u_trim_;
      clamp_to_bounds(u, lo_, hi_);
    }
    return ControlStatus::kFallback;
  }

  MpcOptions options_;
  // the replanner's (kExternal: its thread only)
  Solver solver_;
  InputVec warm_u_;
  StateVec wx_ = StateVec::Zero(), wxp_ = StateVec::Zero(), wxn_ = StateVec::Zero();  ///< warm start
  StateVec xp_ = StateVec::Zero();  ///< the predicted state the plan starts from
  double latency_estimate_ = 0.01;  ///< kExternal: the running measured latency [s]
  bool held_ = false;               ///< publish_at_start: a finished plan waits in back()
  std::int64_t seq_ = 0;
  // the feedback's
  Observer observer_;
  StateVec xu_ = StateVec::Zero();  ///< the measurement on the plan's branch (unwrap_onto)
  StateVec xn_ = StateVec::Zero();  ///< the nominal state it was unwrapped onto
  std::int64_t calls_since_request_ = 0;
  std::uint32_t tick_ = 0;          ///< calls, modulo 2^32
  InputVec last_u_ = InputVec::Zero();
  bool have_last_u_ = false;
  Request inline_request_{};        ///< kInline: the request (no exchange needed)
  bool pending_ = false;            ///< kInline: a replan's outcome waiting for its time
  bool pending_ok_ = false;
  double pending_time_ = 0.0;
  // between the two (plan_exchange.hpp)
  TripleBuffer<Plan> plans_;
  TripleBuffer<Request> requests_;
  std::atomic<std::uint32_t> feedback_tick_{0};
  std::atomic<bool> stale_{false};  ///< the last replan failed: the plan in force is stale
  // set-up (read by both, written by neither while flying)
  bool valid_ = false;
  const PayloadReference* reference_ = nullptr;
  const FallbackLqr* fallback_ = nullptr;
  MeasurementCheck<Model::kStates, Scalar> check_;
  StateVec x_trim_;
  InputVec u_trim_;
  InputVec lo_ = InputVec::Zero(), hi_ = InputVec::Zero();  ///< the solver's input bounds
  VectorX x_trim_ref_;  ///< the trim in double, for the reference states
  VectorU u_trim_ref_ = VectorU::Zero();
  double t_start_ = 0.0;
  double gravity_ = 0.0;  ///< the model's (quasi-static reference shape)
  double h_ = 0.01;
  std::int64_t replan_every_ = 10;
  MpcStats stats_;  ///< both sides' counters (MpcStats says which are whose)
};

// control() out of the class: not inline, so that with SLUNGLOAD_EXTERN_TEMPLATES
// (the end of this file; src/instances) a translation unit does not instantiate the replan
// path for the instance compiled once in the build's slungload_instances library.
template <class Model, class Clock, class Storage>
ControlStatus Mpc<Model, Clock, Storage>::control(double t, const StateVec& x,
                                                  const StateVec& x_ref, InputVec& u) noexcept {
  const ControlStatus s = control_step(t, x, x_ref, u);
  if constexpr (kCanEstimateDisturbance)
    if (options_.estimate_disturbance) observer_.set_command(u);
  if (have_last_u_) {
    const double step = static_cast<double>((u - last_u_).cwiseAbs().maxCoeff());
    if (step > stats_.max_command_step) stats_.max_command_step = step;
  }
  last_u_ = u;
  have_last_u_ = true;
  return s;
}

}  // namespace slungload

#ifdef SLUNGLOAD_EXTERN_TEMPLATES
// The build's own targets (not consumers): the instance compiled once (src/instances).
#include "slungload/model/discrete.hpp"
namespace slungload {
extern template class Mpc<SlungLoadDiscrete>;
}  // namespace slungload
#endif
