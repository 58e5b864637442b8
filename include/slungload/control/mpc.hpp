#pragma once
// Receding-horizon nonlinear MPC on the iLQR (real-time iteration), a controller of the one
// interface (controller.hpp).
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
//   u = clamp(u*_i + K_i (x - x*(t)))                      (the sign convention of controller.hpp)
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
//   - a replan that misses `deadline` is still flown (the command is computed after the
//     replan in any case); it is counted in deadline_misses for the caller to act on.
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
// Work per call: a replan call costs `iterations` x (H linearisations + H Riccati steps + H
// to (1 + max_line_search) H model steps) plus one rollout of H steps; other calls cost one
// m x n gain product. Nothing allocates after construction; with StaticStorage<K>
// (storage.hpp) nothing allocates at all: the plan and the solver's arrays are members.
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
#include "slungload/solvers/ilqr.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/solvers/storage.hpp"
#include "slungload/control/tracking.hpp"

namespace slungload {

struct MpcOptions {
  int horizon = 100;            ///< H knots (of the model's period)
  double replan_period = 0.01;  ///< [s], > 0
  double control_dt = 1e-3;     ///< the caller's control period [s] (replans on its grid)
  int iterations = 1;           ///< iLQR iterations per replan (1: real-time iteration)
  double max_cost = 1e12;       ///< a replan with a larger cost counts as failed
  double deadline = 0.01;       ///< [s]: a replan taking longer counts as a deadline miss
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
/// The observer slot of a model without external forces.
struct NoDisturbanceObserver {};
}  // namespace detail

/// Counters are 64-bit: a 32-bit long (the Cortex-M7's) would overflow `calls` after ~24.8
/// days at 1 kHz.
struct MpcStats {
  std::int64_t calls = 0;
  std::int64_t replans = 0;            ///< attempted
  std::int64_t failed_replans = 0;     ///< refused: status not accepted, cost, non-finite
  std::int64_t converged_replans = 0;  ///< accepted and converged (the others: iteration limit)
  std::int64_t fallback_steps = 0;     ///< calls that returned kFallback
  std::int64_t deadline_misses = 0;
  int iterations_last = 0;             ///< iLQR iterations of the last replan
  std::int64_t iterations_total = 0;
  double replan_time_last_s = 0.0;
  double replan_time_max_s = 0.0;
  IlqrStatus last_solve = IlqrStatus::kNotSolved;
  std::int64_t rejected_measurements = 0;  ///< calls whose measurement the check rejected
  MeasurementVerdict last_rejected{};      ///< the verdict of the last rejected measurement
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
  /// Whether the model can take the disturbance estimate (MpcOptions::estimate_disturbance).
  static constexpr bool kCanEstimateDisturbance = detail::HasExternalForces<Model>::value;
  using Observer = std::conditional_t<kCanEstimateDisturbance, DisturbanceObserver<Scalar>,
                                      detail::NoDisturbanceObserver>;

  /// All storage is allocated here (the solver's per-knot arrays and the plan buffer; with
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
             std::isfinite(options.max_cost) && model.dt() > 0.0;
    if constexpr (kCanEstimateDisturbance)
      valid_ = valid_ && (!options.estimate_disturbance || observer_.valid());
    if constexpr (detail::HasParams<Model>::value) {
      gravity_ = model.params().gravity;
    } else {
      valid_ = valid_ && options.reference_shape == ReferenceShape::kTrim;
    }
    const int H = solver_.horizon();
    px_.assign(static_cast<std::size_t>(H + 1), StateVec::Zero());
    pu_.assign(static_cast<std::size_t>(H), InputVec::Zero());
    pK_.assign(static_cast<std::size_t>(H), GainMat::Zero());
    x_trim_ref_.setZero();
    h_ = model.dt();
    const double every = options.replan_period / options.control_dt;  // range-checked
    replan_every_ = every >= 1.0 && every < 1e12 ? static_cast<std::int64_t>(std::llround(every)) : 1;
    if (!(every < 1e12)) valid_ = false;
    u_trim_.setZero();
    warm_u_.setZero();
    x_trim_.setZero();
  }

  bool valid() const noexcept { return valid_; }

  // ---- set-up ---------------------------------------------------------------------------------
  bool set_weights(const StateMat& Q, const InputWeight& R, const StateMat& Qf) {
    return solver_.set_weights(Q, R, Qf);
  }
  bool set_input_bounds(const InputVec& lo, const InputVec& hi) {
    return solver_.set_input_bounds(lo, hi);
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
  /// Forgets the plan and the statistics (the next call replans from the trim input).
  void reset() {
    have_plan_ = false;
    calls_since_replan_ = 0;
    stats_ = MpcStats{};
    solver_.set_controls(u_trim_);
    solver_.reset_multipliers();
    if constexpr (kCanEstimateDisturbance) {
      observer_.reset();
      solver_.mutable_model().clear_external_forces();
    }
  }

  // ---- the controller interface -------------------------------------------------------------
  ControlStatus control(double t, const StateVec& x, const StateVec& x_ref,
                        InputVec& u) noexcept;  // defined below the class

  // ---- results --------------------------------------------------------------------------------
  /// The disturbance estimate the last replan used (zero without estimation).
  const Observer& disturbance_observer() const noexcept { return observer_; }

 private:
  ControlStatus control_step(double t, const StateVec& x, const StateVec& /*x_ref*/,
                             InputVec& u) noexcept {
    ++stats_.calls;
    if (!valid_ || reference_ == nullptr) {
      u = u_trim_;
      clamp_to_bounds(u, solver_.input_lower_bound(), solver_.input_upper_bound());
      return ControlStatus::kFailed;
    }
    const MeasurementVerdict verdict = check_.check(x);
    const bool usable = verdict.ok() && std::isfinite(t);
    // the periodic entries (angles) onto the branch of the plan at t (the trim before any
    // plan): a wrapped measurement is the same state, and every use below sees it so
    if (usable) {
      if (have_plan_ && knot_of(t) < solver_.horizon())
        plan_state_at(t, xn_);
      else
        xn_ = x_trim_;
      check_.unwrap_onto(x, xn_, xu_);
    }
    if constexpr (kCanEstimateDisturbance) {
      if (options_.estimate_disturbance) {
        if (usable) {
          observer_.update(t, xu_);
          solver_.mutable_model().set_external_forces(observer_.estimate());
        } else {
          observer_.restart();
        }
      }
    }
    const bool due = stats_.replans == 0 || calls_since_replan_ >= replan_every_;
    if (usable && due) replan(t, xu_);
    ++calls_since_replan_;
    if (!usable) {
      ++stats_.rejected_measurements;
      stats_.last_rejected = verdict;  // ok() here means t was non-finite
      return fallback_open_loop(t, u);
    }
    if (have_plan_ && knot_of(t) < solver_.horizon()) {
      const ControlStatus s = plan_law(t, xu_, u);
      if (!plan_fresh_ && s != ControlStatus::kFallback) return count(ControlStatus::kFallback);
      return s == ControlStatus::kFallback ? count(s) : s;
    }
    return count(lqr_or_trim(t, xu_, u));
  }

 public:
  const MpcStats& stats() const noexcept { return stats_; }
  const MpcOptions& options() const noexcept { return options_; }
  bool has_plan() const noexcept { return have_plan_; }
  /// True while the plan in force is the last replan's (false after a failed replan).
  bool plan_fresh() const noexcept { return have_plan_ && plan_fresh_; }
  double plan_start() const noexcept { return t_plan_; }
  const StateVec& plan_state(int i) const { return px_[static_cast<std::size_t>(i)]; }
  const InputVec& plan_control(int i) const { return pu_[static_cast<std::size_t>(i)]; }
  const Solver& solver() const noexcept { return solver_; }
  Solver& solver() noexcept { return solver_; }
  /// Bytes of the MPC's storage: the object (with StaticStorage every array is inside it)
  /// and what it holds on the heap (DynamicStorage: the solver's per-knot arrays and the plan).
  std::size_t workspace_bytes() const {
    return sizeof(*this) + solver_.heap_bytes() + px_.heap_bytes() + pu_.heap_bytes() +
           pK_.heap_bytes();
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

  int knot_of(double t) const noexcept {
    const double s = (t - t_plan_) / h_ + 1e-6;
    if (!(s >= 0.0)) return 0;
    if (s >= static_cast<double>(solver_.horizon())) return solver_.horizon();
    return static_cast<int>(s);
  }

  void replan(double t, const StateVec& x) noexcept {
    const typename Clock::time_point c0 = Clock::now();
    ++stats_.replans;
    calls_since_replan_ = 0;
    const int H = solver_.horizon();
    // 1. warm start by shifting the previous plan (solver_ holds u* of the last solve when it
    //    was accepted; px_/pu_ hold the plan in force either way)
    if (have_plan_) {
      const double elapsed = (t - t_plan_) / h_;  // in knots; need not be whole
      // in [0, H]: past the plan's end every knot takes its last control (and the casts
      // below stay in range whatever t is)
      const double shift = elapsed > 0.0 ? std::min(elapsed, static_cast<double>(H)) : 0.0;
      for (int i = 0; i < H; ++i) {
        const double s = shift + static_cast<double>(i);
        const long j = static_cast<long>(s + 1e-9);  // a whole shift stays on its knot
        if (j >= H - 1) {
          solver_.set_control(i, pu_[static_cast<std::size_t>(H - 1)]);
          continue;
        }
        const std::size_t k = static_cast<std::size_t>(j);
        const Scalar frac = static_cast<Scalar>(std::max(0.0, s - static_cast<double>(j)));
        warm_u_ = pu_[k] + frac * (pu_[k + 1] - pu_[k]);
        solver_.set_control(i, warm_u_);
      }
      if (options_.feedback_warm_start) feedback_warm_start(x, shift);
      solver_.shift_constraint_state(shift);  // the multipliers move with the plan
    } else {
      solver_.set_controls(u_trim_);
    }
    // 2. references over the horizon
    const bool ref_ok = set_tracking_reference(solver_, *reference_, x_trim_ref_, u_trim_ref_,
                                               t - t_start_, h_, options_.reference_shape,
                                               gravity_);
    // 3. iterations
    const bool cold = !have_plan_ && options_.cold_start_iterations > 0;
    if (cold) solver_.set_budget(options_.cold_start_iterations, options_.cold_start_updates);
    const IlqrStatus st = ref_ok ? solver_.solve(x) : IlqrStatus::kNonFinite;
    if (cold) solver_.set_budget(options_.iterations, 1);
    stats_.last_solve = st;
    stats_.iterations_last = solver_.stats().iterations;
    stats_.iterations_total += solver_.stats().iterations;
    const double J = static_cast<double>(solver_.cost());
    // a budget that ended on a rejected line search (kStepRejected) improved nothing: failed
    const bool ok = ilqr_plan_accepted(st, options_.accept_iteration_limit) && std::isfinite(J) &&
                    J <= options_.max_cost;
    if (ok) {
      for (int i = 0; i < H; ++i) {
        const std::size_t k = static_cast<std::size_t>(i);
        px_[k] = solver_.state(i);
        pu_[k] = solver_.control(i);
        pK_[k] = solver_.gain(i);
      }
      px_[static_cast<std::size_t>(H)] = solver_.state(H);
      t_plan_ = t;
      have_plan_ = true;
      plan_fresh_ = true;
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
      plan_fresh_ = false;
      solver_.reset_multipliers();  // a failed solve's multipliers are no warm start
    }
    const double dt = std::chrono::duration<double>(Clock::now() - c0).count();
    stats_.replan_time_last_s = dt;
    if (dt > stats_.replan_time_max_s) stats_.replan_time_max_s = dt;
    if (dt > options_.deadline) ++stats_.deadline_misses;
  }

  /// 1b. The closed-loop warm start: the shifted plan's own feedback law rolled out on the
  /// model from the measured state,
  ///   x_0 = x,   u_i = sat(u_w,i + K_w,i (x_i - x_w,i)),   x_{i+1} = f(x_i, u_i),
  /// (x_w, u_w, K_w) the plan in force shifted by `shift` knots (x_w linear between knots,
  /// K_w of the knot the shifted time falls in; past the plan's end its last knot). The
  /// iLQR then starts from a trajectory the plan's feedback keeps near the plan, instead of
  /// the open-loop rollout of u_w from x, which diverges from any state off the plan where
  /// the system is unstable (a quadrotor's attitude is) and so fails the replan exactly when
  /// noise, wind, delay or a model error push the state off the plan. A rollout that turns
  /// non-finite leaves the remaining controls open loop (the solve then reports it).
  void feedback_warm_start(const StateVec& x, double shift) noexcept {
    const int H = solver_.horizon();
    wx_ = x;
    for (int i = 0; i < H; ++i) {
      const double s = shift + static_cast<double>(i);
      const long j = static_cast<long>(s + 1e-9);
      const std::size_t k = static_cast<std::size_t>(j >= H - 1 ? H - 1 : j);
      if (j >= H) {
        wxp_ = px_[static_cast<std::size_t>(H)];
      } else {
        const Scalar frac = static_cast<Scalar>(std::max(0.0, std::min(1.0, s - static_cast<double>(j))));
        wxp_ = px_[k] + frac * (px_[k + 1] - px_[k]);
      }
      warm_u_ = solver_.control(i);
      warm_u_.noalias() += pK_[k] * (wx_ - wxp_);
      if (!warm_u_.allFinite()) return;
      clamp_to_bounds(warm_u_, solver_.input_lower_bound(), solver_.input_upper_bound());
      solver_.set_control(i, warm_u_);
      solver_.model().step(wx_, warm_u_, wxn_);
      if (!wxn_.allFinite()) return;
      wx_ = wxn_;
    }
  }

  /// x*(t) = x*_i + (t - t_p - i h)/h (x*_{i+1} - x*_i), i = knot_of(t) < H.
  void plan_state_at(double t, StateVec& out) const noexcept {
    const int i = knot_of(t);
    const std::size_t k = static_cast<std::size_t>(i);
    double frac_d = (t - t_plan_) / h_ - static_cast<double>(i);
    frac_d = frac_d < 0.0 ? 0.0 : (frac_d > 1.0 ? 1.0 : frac_d);
    const Scalar frac = static_cast<Scalar>(frac_d);
    out = px_[k] + frac * (px_[k + 1] - px_[k]);
  }

  ControlStatus plan_law(double t, const StateVec& x, InputVec& u) const noexcept {
    const int i = knot_of(t);
    const std::size_t k = static_cast<std::size_t>(i);
    double frac_d = (t - t_plan_) / h_ - static_cast<double>(i);
    frac_d = frac_d < 0.0 ? 0.0 : (frac_d > 1.0 ? 1.0 : frac_d);
    const Scalar frac = static_cast<Scalar>(frac_d);
    u = pu_[k];
    // x - x*(t), x*(t) as in plan_state_at (this order of the sums: the stop-16 rounding)
    u.noalias() += pK_[k] * (x - px_[k] - frac * (px_[k + 1] - px_[k]));
    if (!u.allFinite()) {
      u = pu_[k];
      clamp_to_bounds(u, solver_.input_lower_bound(), solver_.input_upper_bound());
      return ControlStatus::kFallback;
    }
    return clamp_to_bounds(u, solver_.input_lower_bound(), solver_.input_upper_bound())
               ? ControlStatus::kLimited
               : ControlStatus::kOk;
  }

  /// A rejected measurement: the open-loop command of the plan in force at t, or the trim.
  ControlStatus fallback_open_loop(double t, InputVec& u) noexcept {
    if (have_plan_ && std::isfinite(t) && knot_of(t) < solver_.horizon())
      u = pu_[static_cast<std::size_t>(knot_of(t))];
    else
      u = u_trim_;
    clamp_to_bounds(u, solver_.input_lower_bound(), solver_.input_upper_bound());
    return count(ControlStatus::kFallback);
  }

  /// No plan covers t: the LQR about the trim tracking the current reference, or the trim.
  ControlStatus lqr_or_trim(double t, const StateVec& x, InputVec& u) const noexcept {
    if (fallback_ != nullptr && fallback_->designed()) {
      VectorX x_ref_d;
      reference_state(*reference_, x_trim_ref_, t - t_start_, x_ref_d);
      const StateVec x_ref = x_ref_d.template cast<Scalar>();
      fallback_->control(t, x, x_ref, u);
      clamp_to_bounds(u, solver_.input_lower_bound(), solver_.input_upper_bound());
    } else {
      u = u_trim_;
      clamp_to_bounds(u, solver_.input_lower_bound(), solver_.input_upper_bound());
    }
    return ControlStatus::kFallback;
  }

  static constexpr int kStateKnots = kMaxKnots > 0 ? kMaxKnots + 1 : 0;

  MpcOptions options_;
  Solver solver_;
  Observer observer_;
  bool valid_ = false;
  const PayloadReference* reference_ = nullptr;
  const FallbackLqr* fallback_ = nullptr;
  MeasurementCheck<Model::kStates, Scalar> check_;
  StateVec x_trim_;
  InputVec u_trim_;
  VectorX x_trim_ref_;  ///< the trim in double, for the reference states
  VectorU u_trim_ref_ = VectorU::Zero();
  InputVec warm_u_;
  StateVec wx_ = StateVec::Zero(), wxp_ = StateVec::Zero(), wxn_ = StateVec::Zero();  ///< warm start
  StateVec xu_ = StateVec::Zero();  ///< the measurement on the plan's branch (unwrap_onto)
  StateVec xn_ = StateVec::Zero();  ///< the nominal state it was unwrapped onto
  double t_start_ = 0.0;
  double gravity_ = 0.0;  ///< the model's (quasi-static reference shape)
  double h_ = 0.01;
  std::int64_t replan_every_ = 10;
  std::int64_t calls_since_replan_ = 0;
  // the plan in force
  KnotArray<StateVec, kStateKnots> px_;
  KnotArray<InputVec, kMaxKnots> pu_;
  KnotArray<GainMat, kMaxKnots> pK_;
  double t_plan_ = 0.0;
  bool have_plan_ = false;
  bool plan_fresh_ = false;
  MpcStats stats_;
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
