#pragma once
// Receding-horizon nonlinear MPC on the iLQR (real-time iteration), a controller of the one
// interface (controller.hpp), in two parts that meet only in an Exchange of lock-free
// buffers (mpc_replanner.hpp, plan_exchange.hpp), over one plan value (mpc_plan.hpp):
//   the feedback, Mpc::control() (this file): every control period, the plan's feedback law,
//     the fallbacks, the measurement check and a log entry of the call; it never runs an
//     iLQR iteration or the disturbance observer (kExternal) and never waits;
//   the replanner, MpcReplanner (mpc_replanner.hpp), run by replan_once(): the observer over
//     the feedback's log, the prediction over the compute latency, the iLQR iterations and a
//     publish the feedback picks up at its next call.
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
// kExternal publishes it when the solve ends (publish_at_start: at the feedback's call before
// t_p); L = 0 there predicts over an estimate of the measured latency: the largest latency of
// the warm replans so far (the cold start's excluded), x1.5 rounded up to the control grid
// plus one control period, within [control_dt, a quarter of the horizon]; before the first
// warm replan, a guess of a quarter replan period per cold-start iteration. The largest, not
// a recent one: a virtual machine's rare stalls (7x the median here) come back, and a longer
// L costs little (the README's latency table). A plan the feedback
// would receive after its start (the feedback already called past t_p) is refused and counted
// (late_plans); a plan received before its start is flown at its first knot until then.
//
// Plan: H knots of period h = model.dt() starting at t_p: (x*_i, u*_i, K_i), i = 0 .. H-1,
// x*_H (on a graded grid, MpcOptions::fine_knots and coarse_knot_dt, knot i has its own
// period h_i and starts at t_p + t_i, knot_grid.hpp: the shift below is then the position
// s(elapsed + t_i) of each new knot in the last plan, and the references are sampled at the
// knots' times). Every `replan_period` seconds (a whole number of control periods) at a measurement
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
// Tension guard (MpcOptions::tension_guard = T_g > 0; models with params(), ignored for
// others): the last stage
// of every command of a usable measurement (the plan's law, a stale plan's, the fallback
// LQR's): when the command leaves a rope's model tension at the measured state below T_g,
// tension_guard.hpp raises the collective thrust of each low rope's quadrotor, the torques
// unchanged, until the rope is at T_g (the least total addition of both when that drags the
// other rope under; within the rotor bounds), and the call returns kLimited (counted in
// stats().tension_guard_calls). The plan's floor holds at knots planned from a measurement
// one latency old; the guard holds at every call on the current one. It is not in the
// latency prediction (which flies the plan's law alone). Robust (robust_tension_guard, the
// default): the floor holds at the four corners of the stated uncertainty's box of the
// payload mass and the thrust coefficient about the nominal model; else at the plan's
// parameter estimate. It costs the closed-form tensions of tension_guard.hpp a call.
// Periodic coordinates: the measurement's angles (MeasurementCheck::periodic) are moved by
// 2 pi n onto the branch of the plan at t (the trim before any plan) before any use (observer,
// replan, feedback), so an estimator that reports yaw wrapped to (-pi, pi] or [0, 2 pi) is
// flown as the same state.
// Work: a replan costs `iterations` x (H linearisations + H Riccati steps + H to
// (1 + max_line_search) H model steps) plus one rollout of H steps, the prediction
// (L / control_dt model steps) and the observer's updates for the calls since the last one;
// a feedback call costs one m x n gain product, a log entry (a copy of x and u) and two byte
// exchanges (kInline: plus the observer's update and the replan at the replan instants). Nothing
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
// action. Every call logs its measurement and command (the log of mpc_replanner.hpp); the
// replanner feeds them in order to the disturbance observer of disturbance_observer.hpp
// (kInline after every call; kExternal before each replan, up to its call, and while idle:
// the same sequence of updates). The observer takes the residual of the measured velocity
// change against the model's acceleration from the previous measurement and command, maps it
// to payload and rope-perpendicular quadrotor forces, filters it with two low-pass stages of
// disturbance_time_constant / 2 and clamps it to disturbance_max_force:
//   d_hat(t) = estimate after the measurement x(t) of the replan;  the model it solves on is
//   x_{i+1} = f(x_i, u_i; d_hat(t))   (d_hat held constant over the horizon)
// so the plan (and its feedback law) counters the estimated force; the reference states and
// input references are the reference shape's (no steady-state target for the force). A
// rejected measurement restarts the residual (the estimate is kept), as does a call missing
// from the log (observer_gaps); a non-finite residual is rejected by the observer; reset()
// clears the estimate. The observer costs one acceleration and one mass matrix per call, on
// the replanner's side.
// Parameter estimate (estimate_parameters, the default with estimate_disturbance): the
// observer also estimates the payload mass and the thrust coefficient as factors of the
// model's (disturbance_observer.hpp, "Parameter estimate"); each replan sets the solver's
// model to the parameters they make (set_params, with d_hat the rest of the force), the plan
// records the factors, and the feedback's tension guard evaluates the plan's model. reset()
// restores the nominal parameters.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "slungload/control/controller.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/control/mpc_options.hpp"
#include "slungload/control/mpc_plan.hpp"
#include "slungload/control/mpc_replanner.hpp"
#include "slungload/control/plan_exchange.hpp"
#include "slungload/control/tension_guard.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/solvers/storage.hpp"

namespace slungload {

template <class Model, class Clock = std::chrono::steady_clock, class Storage = DynamicStorage>
class Mpc {
 public:
  using Replanner = MpcReplanner<Model, Clock, Storage>;
  using Solver = typename Replanner::Solver;
  using Scalar = typename Solver::Scalar;
  using StateVec = typename Solver::StateVec;
  using InputVec = typename Solver::InputVec;
  using StateMat = typename Solver::StateMat;
  using InputWeight = typename Solver::InputWeight;
  using GainMat = typename Solver::GainMat;
  using FallbackLqr = Lqr<Model::kStates, Model::kInputs, Scalar>;
  static constexpr int kMaxKnots = Solver::kMaxKnots;
  using Plan = typename Replanner::Plan;
  using Request = typename Replanner::Request;
  using Exchange = typename Replanner::Exchange;
  /// Whether the model can take the disturbance estimate (MpcOptions::estimate_disturbance).
  static constexpr bool kCanEstimateDisturbance = Replanner::kCanEstimateDisturbance;
  static constexpr bool kCanPredict = Replanner::kCanPredict;
  using Observer = typename Replanner::Observer;

  /// All storage is allocated here (the solver's per-knot arrays and the three plans; with
  /// StaticStorage<K> nothing is: a horizon above K makes valid() false).
  Mpc(const Model& model, const MpcOptions& options,
      const IlqrOptions& ilqr = ilqr_options_for<Scalar>())
      : options_(options), replanner_(model, options, ilqr) {
    check_ = DefaultMeasurementCheck<Model, Model::kStates, Scalar>::make();
    valid_ = replanner_.valid() && options.replan_period > 0.0 && options.control_dt > 0.0 &&
             std::isfinite(options.replan_blend) && options.replan_blend >= 0.0 &&
             (options.execution == MpcExecution::kInline ||
              options.execution == MpcExecution::kExternal);
    valid_ = valid_ && std::isfinite(options.tension_guard) && options.tension_guard >= 0.0;
    // a model without params() has no ropes to guard: the floor is ignored there (as
    // estimate_disturbance is for a model without external forces), so that the default
    // options stay valid for every model
    if constexpr (detail::HasParams<Model>::value) {
      guard_ = Guard(model.params(), options.tension_guard);
      if (options.robust_tension_guard && options.tension_guard > 0.0) {
        valid_ = valid_ && valid_factor_bound(options.payload_mass_bound) &&
                 valid_factor_bound(options.k_thrust_bound);
        guard_.set_uncertainty({options.payload_mass_bound, options.k_thrust_bound});
      }
    }
    for (int i = 0; i < 3; ++i) ex_.plans.slot(i).assign(replanner_.solver().horizon());
    const double every = options.replan_period / options.control_dt;  // range-checked
    replan_every_ =
        every >= 1.0 && every < 1e12 ? static_cast<std::int64_t>(std::llround(every)) : 1;
    if (!(every < 1e12)) valid_ = false;
  }

  bool valid() const noexcept { return valid_; }

  // ---- set-up (no replan running) ---------------------------------------------------------
  bool set_weights(const StateMat& Q, const InputWeight& R, const StateMat& Qf) {
    return solver().set_weights(Q, R, Qf);
  }
  bool set_input_bounds(const InputVec& lo, const InputVec& hi) {
    return replanner_.set_input_bounds(lo, hi);
  }
  /// A stage constraint c(x, u) <= 0 on every knot of every replan (solvers/constraints.hpp;
  /// for the slung load: add_slung_load_constraints of slung_load_constraints.hpp on
  /// solver()). The multipliers are warm-started: shifted with the plan, updated once per
  /// replan (see the top). Returns false when the solver refuses it.
  bool add_constraint(const typename Solver::Constraint& c) { return solver().add_constraint(c); }
  /// The payload reference (must outlive the MPC), sampled from t_start, and the trim the
  /// reference states are built from (u_trim: input reference and initial warm start).
  /// Returns false and changes nothing when x_trim, u_trim or t_start is not finite (every
  /// fallback of the MPC flies u_trim: it must be a command).
  bool set_reference(const PayloadReference& reference, const StateVec& x_trim,
                     const InputVec& u_trim, double t_start = 0.0) {
    if (!x_trim.allFinite() || !u_trim.allFinite() || !std::isfinite(t_start)) return false;
    replanner_.set_reference(reference, x_trim, u_trim, t_start);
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
  /// Forgets the plans, the requests, the observer and the statistics (the next call
  /// replans from the trim input). Not while a replan runs.
  void reset() {
    calls_since_request_ = 0;
    stats_ = MpcStats{};
    ex_.reset();
    tick_ = 0;
    pending_ = false;
    have_last_u_ = false;
    blend_until_ = -std::numeric_limits<double>::infinity();
    replanner_.reset();
  }

  // ---- the feedback: the controller interface -----------------------------------------------
  ControlStatus control(double t, const StateVec& x, const StateVec& x_ref,
                        InputVec& u) noexcept;  // defined below the class

  // ---- the replanner ----------------------------------------------------------------------------
  /// kExternal: replans from the newest measurement the feedback posted since the last call,
  /// and publishes the plan (or counts it failed or late). Returns false, doing nothing, when
  /// there is none (or the MPC is not set up, or kInline: control() replans there).
  bool replan_once() noexcept {
    if (options_.execution != MpcExecution::kExternal || !valid_ ||
        replanner_.reference() == nullptr)
      return false;
    return replanner_.run_once(ex_, stats_);
  }

  /// The disturbance observer (on the replanner's side: kInline, the estimate after the last
  /// call; kExternal, after the last replan's measurement, read while no replan runs).
  const Observer& disturbance_observer() const noexcept { return replanner_.observer(); }

  const MpcStats& stats() const noexcept { return stats_; }
  const MpcOptions& options() const noexcept { return options_; }
  // The plan in force (the feedback's side).
  bool has_plan() const noexcept { return ex_.plans.has_front(); }
  /// True while the plan in force is the last replan's (false after a failed replan).
  bool plan_fresh() const noexcept {
    return ex_.plans.has_front() && !ex_.stale.load(std::memory_order_acquire);
  }
  double plan_start() const noexcept { return ex_.plans.front().t_start; }
  const Plan& plan() const noexcept { return ex_.plans.front(); }
  const StateVec& plan_state(int i) const {
    return ex_.plans.front().x[static_cast<std::size_t>(i)];
  }
  const InputVec& plan_control(int i) const {
    return ex_.plans.front().u[static_cast<std::size_t>(i)];
  }
  /// The replanner's solver (the replanner's thread only, or while none runs).
  const Solver& solver() const noexcept { return replanner_.solver(); }
  Solver& solver() noexcept { return replanner_.solver(); }
  /// Bytes of the MPC's storage: the object (with StaticStorage every array is inside it)
  /// and what it holds on the heap (DynamicStorage: the solver's per-knot arrays and the plans).
  std::size_t workspace_bytes() const {
    return sizeof(*this) + replanner_.heap_bytes() + ex_.plans.slot(0).heap_bytes() +
           ex_.plans.slot(1).heap_bytes() + ex_.plans.slot(2).heap_bytes();
  }

 private:
  using Law = typename Replanner::Law;
  const Law& law() const noexcept { return replanner_.law(); }

  ControlStatus control_step(double t, const StateVec& x, InputVec& u) noexcept {
    ++stats_.calls;
    ++tick_;
    ex_.feedback_tick.store(tick_, std::memory_order_relaxed);
    if (!valid_ || replanner_.reference() == nullptr) {
      u = replanner_.u_trim();
      clamp_to_bounds(u, law().lo, law().hi);
      return ControlStatus::kFailed;
    }
    receive_plan(t);
    const MeasurementVerdict verdict = check_.check(x);
    usable_ = verdict.ok() && std::isfinite(t);
    // the periodic entries (angles) onto the branch of the plan at t (the trim before any
    // plan): a wrapped measurement is the same state, and every use below sees it so
    if (usable_) {
      if (covers(t))
        law().state_at(ex_.plans.front(), t, xn_);
      else
        xn_ = replanner_.x_trim();
      check_.unwrap_onto(x, xn_, xu_);
    }
    const bool due = stats_.requests == 0 || calls_since_request_ >= replan_every_;
    if (usable_ && due) {
      if (options_.execution == MpcExecution::kInline) {
        if (pending_) {
          ++stats_.busy_skips;  // the replanner is still "computing" the last one
        } else {
          fill_request(inline_request_, t);
          replan_inline();
          receive_plan(t);  // L = 0: published now and flown from this call
        }
      } else {
        fill_request(ex_.requests.back(), t);
        ex_.requests.publish();
      }
    }
    ++calls_since_request_;
    if (!usable_) {
      ++stats_.rejected_measurements;
      stats_.last_rejected = verdict;  // ok() here means t was non-finite
      return fallback_open_loop(t, u);
    }
    if (covers(t)) {
      const Plan& p = ex_.plans.front();
      const double age = t - p.t_measured;
      if (age > stats_.plan_age_max_s) stats_.plan_age_max_s = age;
      ControlStatus s = law().command(p, t, xu_, u);
      if (s != ControlStatus::kFallback) s = blend(t, u, s);
      s = guard(u, s);
      const bool fresh = !ex_.stale.load(std::memory_order_acquire);
      if (!fresh && s != ControlStatus::kFallback) return count(ControlStatus::kFallback);
      return s == ControlStatus::kFallback ? count(s) : s;
    }
    return count(guard(u, lqr_or_trim(t, xu_, u)));
  }

  /// The tension guard on the command of a usable measurement (MpcOptions::tension_guard,
  /// tension_guard.hpp): kLimited when it raised the command (a fallback stays kFallback).
  ControlStatus guard(InputVec& u, ControlStatus s) noexcept {
    if constexpr (detail::HasParams<Model>::value) {
      if (!guard_.enabled()) return s;
      // robust: the box of the stated uncertainty about the nominal model (set at
      // construction); else the model the plan in force was solved on (its parameter
      // estimate; the nominal model before any plan)
      if (!options_.robust_tension_guard)
        guard_.set_factors(ex_.plans.has_front() ? ex_.plans.front().factors
                                                 : ParameterFactors{});
      if (!guard_.apply(xu_, u, law().lo, law().hi).acted) return s;
      ++stats_.tension_guard_calls;
      return s == ControlStatus::kOk ? ControlStatus::kLimited : s;
    } else {
      (void)u;
      return s;
    }
  }

  /// Command continuity at a plan switch (MpcOptions::replan_blend = T > 0): the first call
  /// on a new plan at t_s flies the command of the call before, and the difference fades out
  /// linearly over T,
  ///   u = clamp(u_plan(t) + w(t) (u_prev(t_s) - u_plan(t_s))),  w = 1 - (t - t_s) / T,
  /// so the replan's step is spread over T / control_dt calls.
  ControlStatus blend(double t, InputVec& u, ControlStatus s) noexcept {
    if (!(options_.replan_blend > 0.0)) return s;
    if (switched_) {
      switched_ = false;
      if (have_last_u_) {
        blend_offset_ = last_u_ - u;
        blend_start_ = t;
        blend_until_ = t + options_.replan_blend;
      }
    }
    if (!(t < blend_until_)) return s;
    const Scalar w = static_cast<Scalar>(1.0 - (t - blend_start_) / options_.replan_blend);
    u += w * blend_offset_;
    if (!u.allFinite()) return s;
    return clamp_to_bounds(u, law().lo, law().hi) ? ControlStatus::kLimited : s;
  }

  void fill_request(Request& r, double t) noexcept {
    calls_since_request_ = 0;
    ++stats_.requests;
    r.t = t;
    r.x = xu_;
    r.tick = tick_;
    r.stamp = Clock::now();
  }

  /// kInline's replan and hand-over: the plan is published by the feedback at t_p
  /// (receive_plan), or now when L = 0.
  void replan_inline() noexcept {
    const typename Replanner::Outcome o = replanner_.solve(inline_request_, ex_, stats_);
    stats_.latency.add(o.latency);
    if (o.latency > 0.0) {
      pending_ = true;
      pending_ok_ = o.ok;
      pending_time_ = o.t_start;
    } else if (o.ok) {
      ex_.stale.store(false, std::memory_order_release);
      ex_.plans.publish();
    } else {
      ex_.stale.store(true, std::memory_order_release);
    }
  }

  /// The feedback side of the exchange: kInline publishes the waiting plan when its time has
  /// come, then the newest published plan (if any) becomes the one in force.
  void receive_plan(double t) noexcept {
    if (options_.execution == MpcExecution::kInline && pending_ && t >= pending_time_ - 1e-9) {
      pending_ = false;
      if (pending_ok_) {
        ex_.stale.store(false, std::memory_order_release);
        ex_.plans.publish();
      } else {
        ex_.stale.store(true, std::memory_order_release);
      }
    }
    if (ex_.plans.acquire()) {
      ++stats_.plans_received;
      switched_ = true;
    }
  }

  /// The call's measurement and command into the observer's log (kInline: consumed at once).
  void log_call(double t, const InputVec& u) noexcept {
    if (!replanner_.estimating() || !valid_ || replanner_.reference() == nullptr) return;
    typename Replanner::LogEntry* e = ex_.log.prepare();
    if (e != nullptr) {
      e->tick = tick_;
      e->usable = usable_;
      e->t = t;
      if (usable_) e->x = xu_;
      e->u = u;
      ex_.log.push();
    }
    if (options_.execution == MpcExecution::kInline) replanner_.absorb_log(ex_, true, 0, stats_);
  }

  /// Cache hints for the next call (nothing is read): the knot of t + control_dt of the plan
  /// in force, the first knot of a plan published and not yet taken (lines the replanner's
  /// core wrote) and the log's next slot (lines it read). Their fetch overlaps the time until the next call instead of
  /// stalling it.
  void prefetch_next(double t) const noexcept {
    const double next = t + options_.control_dt;
    if (std::isfinite(next) && covers(next))
      law().prefetch(ex_.plans.front(), law().knot_of(ex_.plans.front(), next));
    if (const Plan* p = ex_.plans.pending_address()) law().prefetch(*p, 0);
    if (replanner_.estimating())  // the log's next slot, which the replanner's core read last
      prefetch_bytes_for_write(ex_.log.next_address(), sizeof(typename Replanner::LogEntry));
  }

  ControlStatus count(ControlStatus s) noexcept {
    if (s == ControlStatus::kFallback) ++stats_.fallback_steps;
    return s;
  }
  /// Whether the plan in force covers t (the feedback's side).
  bool covers(double t) const noexcept {
    return ex_.plans.has_front() && law().covers(ex_.plans.front(), t);
  }

  /// A rejected measurement: the open-loop command of the plan in force at t, or the trim.
  ControlStatus fallback_open_loop(double t, InputVec& u) noexcept {
    if (std::isfinite(t) && covers(t)) {
      law().open_loop(ex_.plans.front(), t, u);
    } else {
      u = replanner_.u_trim();
      clamp_to_bounds(u, law().lo, law().hi);
    }
    return count(ControlStatus::kFallback);
  }

  /// No plan covers t: the LQR about the trim tracking the current reference, or the trim.
  ControlStatus lqr_or_trim(double t, const StateVec& x, InputVec& u) const noexcept {
    if (fallback_ != nullptr && fallback_->designed()) {
      VectorX x_ref_d;
      reference_state(*replanner_.reference(), replanner_.x_trim_ref(),
                      t - replanner_.t_start(), x_ref_d);
      const StateVec x_ref = x_ref_d.template cast<Scalar>();
      fallback_->control(t, x, x_ref, u);
    } else {
      u = replanner_.u_trim();
    }
    clamp_to_bounds(u, law().lo, law().hi);
    return ControlStatus::kFallback;
  }

  MpcOptions options_;
  Replanner replanner_;  ///< kExternal: its methods from the replanner's thread only
  Exchange ex_;          ///< between the two (mpc_replanner.hpp)
  // the feedback's
  StateVec xu_ = StateVec::Zero();  ///< the measurement on the plan's branch (unwrap_onto)
  StateVec xn_ = StateVec::Zero();  ///< the nominal state it was unwrapped onto
  bool usable_ = false;             ///< the measurement of this call passed the check
  std::int64_t calls_since_request_ = 0;
  std::uint32_t tick_ = 0;          ///< calls, modulo 2^32
  InputVec last_u_ = InputVec::Zero();
  bool have_last_u_ = false;
  bool switched_ = false;           ///< a new plan arrived at this call (blend)
  InputVec blend_offset_ = InputVec::Zero();
  double blend_start_ = 0.0;
  double blend_until_ = -std::numeric_limits<double>::infinity();
  Request inline_request_{};        ///< kInline: the request (no exchange needed)
  bool pending_ = false;            ///< kInline: a replan's outcome waiting for its time
  bool pending_ok_ = false;
  double pending_time_ = 0.0;
  // set-up (read by the feedback, written by neither side while flying)
  bool valid_ = false;
  const FallbackLqr* fallback_ = nullptr;
  MeasurementCheck<Model::kStates, Scalar> check_;
  using Guard = std::conditional_t<detail::HasParams<Model>::value, TensionGuard<Scalar>, char>;
  Guard guard_{};  ///< the tension guard (models with params(); see guard())
  std::int64_t replan_every_ = 10;
  MpcStats stats_;  ///< both sides' counters (MpcStats says which are whose)
};

// control() out of the class: not inline, so that with SLUNGLOAD_EXTERN_TEMPLATES
// (the end of this file; src/instances) a translation unit does not instantiate the replan
// path for the instance compiled once in the build's slungload_instances library.
template <class Model, class Clock, class Storage>
ControlStatus Mpc<Model, Clock, Storage>::control(double t, const StateVec& x,
                                                  const StateVec& /*x_ref*/,
                                                  InputVec& u) noexcept {
  const ControlStatus s = control_step(t, x, u);
  log_call(t, u);
  prefetch_next(t);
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
