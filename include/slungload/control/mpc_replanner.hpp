#pragma once
// The MPC's replanner: the iLQR side of the real-time MPC (mpc.hpp is the feedback side and
// the controller; what a replan does, step by step, is written at its top). It owns the
// solver, the disturbance observer and the latency estimate, and meets the feedback only in
// the Exchange below:
//   requests  (TripleBuffer, feedback -> replanner): the newest measurement to replan from;
//   log       (SpscRing, feedback -> replanner): every call's measurement and command, which
//             the observer consumes here, off the feedback's path;
//   plans     (TripleBuffer, replanner -> feedback): the newest plan (mpc_plan.hpp);
//   feedback_tick, stale (atomics): the feedback's call count (late plans) and whether the
//             last replan failed.
// Threads: solve(), run_once() and absorb_log() from one thread (kInline: the feedback's
// own); the set-up (set_reference, set_input_bounds, solver(), reset()) while no replan runs.
// The set-up values (reference, trim, plan law) are read by the feedback as well: nothing
// writes them while flying.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <type_traits>

#include "slungload/control/disturbance_observer.hpp"
#include "slungload/control/mpc_options.hpp"
#include "slungload/control/mpc_plan.hpp"
#include "slungload/control/plan_exchange.hpp"
#include "slungload/control/tracking.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/solvers/storage.hpp"

namespace slungload {

/// Feedback calls the observer's log holds (64 ms at 1 kHz): a replanner further behind
/// loses the calls that do not fit (MpcStats::observer_gaps), the observer's residual
/// restarting over the gap.
constexpr int kMpcLogCalls = 64;

template <class Model, class Clock = std::chrono::steady_clock, class Storage = DynamicStorage>
class MpcReplanner {
 public:
  using Solver = Ilqr<Model, Storage, Clock>;
  using Scalar = typename Solver::Scalar;
  using StateVec = typename Solver::StateVec;
  using InputVec = typename Solver::InputVec;
  using GainMat = typename Solver::GainMat;
  static constexpr int kMaxKnots = Solver::kMaxKnots;
  using Plan = MpcPlan<StateVec, InputVec, GainMat, kMaxKnots>;
  using Law = MpcPlanLaw<Plan>;
  static constexpr bool kCanEstimateDisturbance = detail::HasExternalForces<Model>::value;
  static constexpr bool kCanPredict = detail::HasStepFor<Model>::value;
  using Observer = std::conditional_t<kCanEstimateDisturbance, DisturbanceObserver<Scalar>,
                                      detail::NoDisturbanceObserver>;

  /// What the feedback hands the replanner: the measurement on the plan's branch, the
  /// feedback's call count and the clock at the call.
  struct Request {
    double t = 0.0;
    StateVec x = StateVec::Zero();
    std::uint32_t tick = 0;
    typename Clock::time_point stamp{};
  };
  /// One feedback call, for the observer: its measurement (usable: passed the check) and the
  /// command it returned.
  struct LogEntry {
    std::uint32_t tick = 0;
    bool usable = false;
    double t = 0.0;
    StateVec x = StateVec::Zero();
    InputVec u = InputVec::Zero();
  };
  /// Everything the two sides share while flying (the top).
  struct Exchange {
    TripleBuffer<Plan> plans;
    TripleBuffer<Request> requests;
    SpscRing<LogEntry, kMpcLogCalls> log;
    // the feedback writes the first, the replanner the second: a cache line each
    alignas(kCacheLineBytes) std::atomic<std::uint32_t> feedback_tick{0};
    alignas(kCacheLineBytes) std::atomic<bool> stale{false};
    void reset() noexcept {
      plans.reset();
      requests.reset();
      log.reset();
      feedback_tick.store(0, std::memory_order_relaxed);
      stale.store(false, std::memory_order_relaxed);
    }
  };
  /// A solve's result: accepted (its plan in plans.back()), the latency it was predicted over
  /// and its start time.
  struct Outcome {
    bool ok = false;
    double latency = 0.0;
    double t_start = 0.0;
    bool cold = false;  ///< the cold start's iterations (no plan before it)
  };

  MpcReplanner(const Model& model, const MpcOptions& options, const IlqrOptions& ilqr)
      : options_(options),
        solver_(model, clamp_horizon(options.horizon)),
        observer_(make_observer(model, options)) {
    IlqrOptions o = ilqr;
    // the iteration log sized for the cold start (set_budget switches without allocating)
    o.max_iterations = std::max(options.iterations, options.cold_start_iterations);
    o.refresh_gains = false;
    o.unconstrained_warmup = 0;
    o.constraints.max_outer_updates = 1;  // one multiplier update per replan (mpc.hpp)
    o.constraints.penalty_init = options.constraint_penalty;
    o.constraints.penalty_max = options.constraint_penalty_max;
    o.constraints.extra_iterations = options.constraint_extra_iterations;
    o.constraints.extra_iteration_violation = options.constraint_extra_violation;
    valid_ = solver_.set_options(o) && solver_.set_budget(options.iterations, 1) &&
             options.cold_start_iterations >= 0 && options.cold_start_updates >= 1 &&
             options.constraint_penalty > 0.0 &&
             options.constraint_penalty_max >= options.constraint_penalty &&
             options.horizon >= 1 && (kMaxKnots == 0 || options.horizon <= kMaxKnots) &&
             options.iterations >= 1 && options.control_dt > 0.0 &&
             std::isfinite(options.max_cost) && model.dt() > 0.0 && options.latency >= 0.0 &&
             options.latency < 1e3;
    if constexpr (kCanEstimateDisturbance)
      valid_ = valid_ && (!options.estimate_disturbance || observer_.valid());
    if constexpr (detail::HasParams<Model>::value) {
      gravity_ = model.params().gravity;
    } else {
      valid_ = valid_ && options.reference_shape == ReferenceShape::kTrim;
    }
    law_.h = model.dt();
    law_.grid = KnotGrid::uniform(model.dt());
    if (options.fine_knots != 0) {  // a graded grid: the solver refuses what it cannot fly
      const KnotGrid g{model.dt(), options.fine_knots, options.coarse_knot_dt};
      valid_ = valid_ && options.fine_knots > 0 && kCanPredict && g.graded() &&
               solver_.set_knot_grid(g);
      if (valid_) law_.grid = g;
    }
    law_.horizon = solver_.horizon();
    law_.interpolate_controls = options.interpolate_controls;
    law_.lo = solver_.input_lower_bound();
    law_.hi = solver_.input_upper_bound();
    x_trim_.setZero();
    u_trim_.setZero();
    warm_u_.setZero();
  }

  bool valid() const noexcept { return valid_; }

  // ---- set-up (no replan running) ---------------------------------------------------------
  Solver& solver() noexcept { return solver_; }
  const Solver& solver() const noexcept { return solver_; }
  const Law& law() const noexcept { return law_; }
  bool set_input_bounds(const InputVec& lo, const InputVec& hi) {
    if (!solver_.set_input_bounds(lo, hi)) return false;
    law_.lo = solver_.input_lower_bound();
    law_.hi = solver_.input_upper_bound();
    return true;
  }
  /// Mpc::set_reference (checked there): the reference, the trim, the reference's start.
  void set_reference(const PayloadReference& reference, const StateVec& x_trim,
                     const InputVec& u_trim, double t_start) {
    reference_ = &reference;
    x_trim_ = x_trim;
    u_trim_ = u_trim;
    x_trim_ref_ = x_trim.template cast<double>();
    u_trim_ref_ = u_trim.template cast<double>();
    t_start_ = t_start;
  }
  const PayloadReference* reference() const noexcept { return reference_; }
  const StateVec& x_trim() const noexcept { return x_trim_; }
  const InputVec& u_trim() const noexcept { return u_trim_; }
  const VectorX& x_trim_ref() const noexcept { return x_trim_ref_; }
  double t_start() const noexcept { return t_start_; }
  /// Forgets the plans' warm start, the multipliers, the observer and the latency estimate.
  void reset() {
    seq_ = 0;
    held_ = false;
    // before any measurement: a guess at the first solve, the cold start's iterations at a
    // quarter of a replan period each (too long a guess only delays the first plan; too short
    // a one has it refused as late, and the measured latency then corrects it)
    latency_estimate_ = 0.25 * options_.replan_period *
                        static_cast<double>(std::max(1, options_.cold_start_iterations));
    have_warm_latency_ = false;
    have_released_ = false;
    have_logged_ = false;
    have_measured_ = false;
    solver_.set_controls(u_trim_);
    solver_.reset_multipliers();
    if constexpr (kCanEstimateDisturbance) {
      observer_.reset();
      solver_.mutable_model().clear_external_forces();
      solver_.mutable_model().set_params(observer_.nominal_params());
    }
  }

  /// Whether the feedback logs its calls for the observer (estimate_disturbance on a model
  /// with external forces).
  bool estimating() const noexcept {
    if constexpr (kCanEstimateDisturbance) return options_.estimate_disturbance;
    return false;
  }
  /// The disturbance observer (the replanner's side; the estimate as of the last call it
  /// consumed).
  const Observer& observer() const noexcept { return observer_; }

  // ---- the observer's log -------------------------------------------------------------------
  /// Consumes the feedback's log: every entry (all), or those before the call `tick` (a
  /// replan from that call's measurement). An entry is the observer's update with the
  /// call's measurement (a restart for an unusable one; skipped when the replan of that call
  /// already made it) and then its command; a call missing from the sequence (the log was
  /// full) restarts the residual first.
  void absorb_log(Exchange& ex, bool all, std::uint32_t tick, MpcStats& st) noexcept {
    if constexpr (kCanEstimateDisturbance) {
      while (const LogEntry* e = ex.log.peek()) {
        if (!all && static_cast<std::int32_t>(e->tick - tick) >= 0) break;
        if (!(have_measured_ && e->tick == measured_tick_)) {
          if (have_logged_ && e->tick != logged_tick_ + 1u) gap(st);
          if (e->usable)
            observer_.update(e->t, e->x);
          else
            observer_.restart();
        }
        observer_.set_command(e->u);
        logged_tick_ = e->tick;
        have_logged_ = true;
        ex.log.pop();
      }
    } else {
      (void)ex;
      (void)all;
      (void)tick;
      (void)st;
    }
  }

  // ---- the work -----------------------------------------------------------------------------
  /// kExternal's step: publishes a held plan whose time has come (publish_at_start), or
  /// replans from the newest request and hands the plan over (published, held, late or
  /// failed). false, doing nothing, when there is nothing to do.
  bool run_once(Exchange& ex, MpcStats& st) noexcept {
    if (held_) {  // publish_at_start: the feedback's call before the plan's start is past
      const std::uint32_t now = ex.feedback_tick.load(std::memory_order_relaxed);
      if (static_cast<std::int32_t>(now + 1u - ex.plans.back().start_tick) < 0) return false;
      held_ = false;
      ex.stale.store(false, std::memory_order_release);
      ex.plans.publish();
      released_ = Clock::now();
      have_released_ = true;
      return true;
    }
    if (!ex.requests.acquire()) {
      // idle: keep the observer's log short (the calls it holds so far; bounded by its size)
      if (ex.log.peek() == nullptr) return false;
      absorb_log(ex, true, 0, st);
      return false;
    }
    const Request& r = ex.requests.front();
    if (have_released_ && r.stamp < released_) {
      // posted while a plan was held (the replanner busy, as kInline's busy_skips): planned
      // from now it would start late; the next request is a fresh one
      ++st.stale_requests;
      return true;
    }
    const Outcome o = solve(r, ex, st);
    const double measured = std::chrono::duration<double>(Clock::now() - r.stamp).count();
    // the largest latency of the warm replans so far (the cold start's many iterations are
    // not what the next replan takes; before the first warm one, the guess of reset())
    if (!o.cold) {
      latency_estimate_ = have_warm_latency_ ? std::max(measured, latency_estimate_) : measured;
      have_warm_latency_ = true;
    }
    st.latency_estimate_s = o.latency;
    if (!o.ok) {
      ex.stale.store(true, std::memory_order_release);
      return true;
    }
    // late: the feedback has already called past the plan's start
    const std::uint32_t now = ex.feedback_tick.load(std::memory_order_relaxed);
    if (static_cast<std::int32_t>(now - ex.plans.back().start_tick) > 0) {
      ++st.late_plans;
      return true;
    }
    st.latency.add(measured);
    if (options_.publish_at_start &&
        static_cast<std::int32_t>(now + 1u - ex.plans.back().start_tick) < 0) {
      held_ = true;  // run_once() publishes it at the call before its start
      return true;
    }
    ex.stale.store(false, std::memory_order_release);
    ex.plans.publish();
    return true;
  }

  /// One replan from the request r (steps 0-4 of mpc.hpp): the observer brought up to r's
  /// call, the prediction over the latency, the warm start, the references, the iterations;
  /// an accepted plan is written to ex.plans.back() (not published: the caller hands it over).
  Outcome solve(const Request& r, Exchange& ex, MpcStats& st) noexcept {
    const typename Clock::time_point c0 = Clock::now();
    ++st.replans;
    const int H = solver_.horizon();
    if constexpr (kCanEstimateDisturbance) {
      if (options_.estimate_disturbance) {
        absorb_log(ex, false, r.tick, st);
        // the log may hold r's call already (an idle run_once() consumed it): its entry
        // carried the same measurement
        const bool seen =
            have_logged_ && static_cast<std::int32_t>(logged_tick_ - r.tick) >= 0;
        if (!seen) {
          if (have_logged_ && r.tick != logged_tick_ + 1u) gap(st);
          observer_.update(r.t, r.x);
          measured_tick_ = r.tick;
          have_measured_ = true;
        }
        solver_.mutable_model().set_external_forces(observer_.estimate());
        if (options_.estimate_parameters) solver_.mutable_model().set_params(observer_.params());
      }
    }
    const bool have = ex.plans.has_published();
    KnotShift shift{law_.grid, H};  // from the last plan's start to this one's
    const double L = plan_latency();
    const double t_p = r.t + L;
    // 0. the state the plan starts from: the measurement predicted over L
    predict(r, L, ex, xp_);
    // 1. warm start by shifting the last published plan (solver_ holds u* of the last solve
    //    when it was accepted; the published plan is the one in force either way)
    if (have) {
      const Plan& last = ex.plans.published();
      shift.set(t_p - last.t_start);
      shifted_controls(last, shift);
      if (options_.feedback_warm_start) feedback_warm_start(last, xp_, shift);
      // the multipliers move with the plan
      if (shift.graded)
        solver_.shift_constraint_state_to(shift);
      else
        solver_.shift_constraint_state(shift.knots);
    } else {
      solver_.set_controls(u_trim_);
    }
    // 2. references over the horizon
    const bool ref_ok = set_tracking_reference(solver_, *reference_, x_trim_ref_, u_trim_ref_,
                                               t_p - t_start_, law_.grid,
                                               options_.reference_shape, gravity_);
    // 3. iterations
    const bool cold = !have && options_.cold_start_iterations > 0;
    if (cold) solver_.set_budget(options_.cold_start_iterations, options_.cold_start_updates);
    IlqrStatus status = ref_ok ? solver_.solve(xp_) : IlqrStatus::kNonFinite;
    // 3b. a solve that went non-finite from the warm start (a rollout through the rope
    //     angles' singular region, a state far off the plan) is retried, multipliers cleared,
    //     from the last plan's controls shifted without the feedback rollout, then from the
    //     trim controls: at most three solves in a replan, only when it would fail
    if (status == IlqrStatus::kNonFinite && ref_ok && have && options_.retry_warm_start) {
      for (int attempt = 0; attempt < 2 && status == IlqrStatus::kNonFinite; ++attempt) {
        if (attempt == 0)
          shifted_controls(ex.plans.published(), shift);
        else
          solver_.set_controls(u_trim_);
        solver_.reset_multipliers();
        ++st.warm_start_retries;
        status = solver_.solve(xp_);
      }
    }
    if (cold) solver_.set_budget(options_.iterations, 1);
    st.last_solve = status;
    st.iterations_last = solver_.stats().iterations;
    st.iterations_total += solver_.stats().iterations;
    if (solver_.stats().extra_iterations > 0) {
      st.constraint_extra_iterations += solver_.stats().extra_iterations;
      ++st.constraint_extra_replans;
    }
    const double J = static_cast<double>(solver_.cost());
    // a budget that ended on a rejected line search (kStepRejected) improved nothing: failed
    const bool ok = ilqr_plan_accepted(status, options_.accept_iteration_limit) &&
                    std::isfinite(J) && J <= options_.max_cost;
    if (ok) {
      Plan& p = ex.plans.back();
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
      if constexpr (kCanEstimateDisturbance) p.factors = observer_.parameter_factors();
      if (status == IlqrStatus::kConverged) ++st.converged_replans;
      if (solver_.num_constraints() > 0) {
        const IlqrSolveStats& ss = solver_.stats();
        st.plan_max_constraint_violation =
            std::max(st.plan_max_constraint_violation, ss.max_constraint_violation);
        for (int j = 0; j < solver_.num_constraints(); ++j)
          st.plan_constraint_max[j] = std::max(st.plan_constraint_max[j], ss.constraint_max[j]);
      }
    } else {
      ++st.failed_replans;
      solver_.reset_multipliers();  // a failed solve's multipliers are no warm start
    }
    const double dt = std::chrono::duration<double>(Clock::now() - c0).count();
    st.replan_time_last_s = dt;
    if (dt > st.replan_time_max_s) st.replan_time_max_s = dt;
    st.replan_time.add(dt);
    if (dt > options_.deadline) ++st.deadline_misses;
    return Outcome{ok, L, t_p, cold};
  }

  std::size_t heap_bytes() const { return solver_.heap_bytes(); }

 private:
  static Observer make_observer(const Model& model, const MpcOptions& o) {
    if constexpr (kCanEstimateDisturbance) {
      DisturbanceObserverOptions d;
      d.time_constant = o.disturbance_time_constant;
      d.max_force = o.disturbance_max_force;
      d.delay_steps = o.disturbance_delay_steps;
      d.rotor_time_constant = o.disturbance_rotor_time_constant;
      d.estimate_parameters = o.estimate_parameters;
      d.parameter_window = o.parameter_window;
      d.parameter_noise_density = o.parameter_noise_density;
      d.payload_mass_bound = o.payload_mass_bound;
      d.k_thrust_bound = o.k_thrust_bound;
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
  void gap(MpcStats& st) noexcept {
    if constexpr (kCanEstimateDisturbance) observer_.restart();
    ++st.observer_gaps;
  }

  /// The L of a plan: kInline the option; kExternal the option, or the measured estimate.
  double plan_latency() const noexcept {
    if (options_.execution == MpcExecution::kInline || options_.latency > 0.0)
      return options_.latency;
    const double dt = options_.control_dt;
    double L = (std::ceil(1.5 * latency_estimate_ / dt - 1e-9) + 1.0) * dt;
    // at least two replan periods: a stall longer than any before it (this host's come at
    // 7-15x the median) still lands before the start, and a plan two periods ahead costs the
    // spiral nothing measurable (README: 20 ms fixed, 0.00928 m against 0.00927 at zero)
    const double floor = std::ceil(2.0 * options_.replan_period / dt - 1e-9) * dt;
    if (L < floor) L = floor;
    const double cap = law_.grid.graded()
                           ? 0.25 * law_.grid.time(solver_.horizon())
                           : 0.25 * law_.h * static_cast<double>(solver_.horizon());
    if (L > cap) L = cap;
    if (L < dt) L = dt;
    return L;
  }
  /// Calls of the feedback from a request to the plan's start: ceil(L / control_dt).
  std::uint32_t latency_ticks(double L) const noexcept {
    const double n = std::ceil(L / options_.control_dt - 1e-9);
    return n > 0.0 && n < 4.0e9 ? static_cast<std::uint32_t>(n) : 0u;
  }

  /// 0. The prediction over the latency: from the measurement (t_k, x_k), n = ceil(L /
  /// control_dt) model steps of L / n with the law of the plan in force (the last published:
  /// what the feedback flies until the new plan arrives; sat(u_trim) where no plan covers the
  /// time), on the replan's model (the disturbance estimate included):
  ///   x_0 = x_k,  u_j = law(t_k + j L/n, x_j),  x_{j+1} = step_for(x_j, u_j, L/n).
  /// L = 0, a model without step_for, or a rollout that turns non-finite: x_p = x_k.
  void predict(const Request& r, double L, const Exchange& ex, StateVec& out) noexcept {
    out = r.x;
    if constexpr (kCanPredict) {
      if (!(L > 0.0)) return;
      const double nd = std::ceil(L / options_.control_dt - 1e-9);
      const int n = nd >= 1.0 ? (nd < 1e6 ? static_cast<int>(nd) : 1000000) : 1;
      const double dt = L / static_cast<double>(n);
      const bool have = ex.plans.has_published();
      wx_ = r.x;
      for (int j = 0; j < n; ++j) {
        const double tau = r.t + static_cast<double>(j) * dt;
        if (have && law_.covers(ex.plans.published(), tau)) {
          law_.command(ex.plans.published(), tau, wx_, warm_u_);
        } else {
          warm_u_ = u_trim_;
          clamp_to_bounds(warm_u_, law_.lo, law_.hi);
        }
        solver_.model().step_for(wx_, warm_u_, dt, wxn_);
        if (!wxn_.allFinite()) return;
        wx_ = wxn_;
      }
      out = wx_;
    } else {
      (void)L;
      (void)ex;
    }
  }

  /// Where the new plan's knot i falls in the last plan, as a knot position (need not be
  /// whole; in [0, H]): uniform, s_i = shift + i with shift = elapsed / h knots (clamped to
  /// [0, H]: past the plan's end every knot takes its last knot's values, and the casts stay
  /// in range whatever t is); graded, s_i = s(elapsed + t_i) (knot_grid.hpp), at most H.
  struct KnotShift {
    const KnotGrid& grid;
    int H;
    bool graded = false;
    double knots = 0.0;    ///< uniform: the shift in knots
    double elapsed = 0.0;  ///< graded: [s] from the last plan's start to this one's
    KnotShift(const KnotGrid& g, int horizon) : grid(g), H(horizon), graded(g.graded()) {}
    void set(double elapsed_s) {
      if (graded) {
        const double t_end = grid.time(H);
        elapsed = elapsed_s > 0.0 ? std::min(elapsed_s, t_end) : 0.0;
      } else {
        const double e = elapsed_s / grid.fine_dt;
        knots = e > 0.0 ? std::min(e, static_cast<double>(H)) : 0.0;
      }
    }
    double operator()(int i) const {
      if (!graded) return knots + static_cast<double>(i);
      return std::min(grid.position(elapsed + grid.time(i)), static_cast<double>(H));
    }
  };

  /// 1a. The last plan's controls shifted (KnotShift: interpolated between its knots; past its
  /// end its last control) as the solver's controls.
  void shifted_controls(const Plan& last, const KnotShift& shift) noexcept {
    const int H = solver_.horizon();
    for (int i = 0; i < H; ++i) {
      const double s = shift(i);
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
  void feedback_warm_start(const Plan& last, const StateVec& x, const KnotShift& shift) noexcept {
    const int H = solver_.horizon();
    wx_ = x;
    for (int i = 0; i < H; ++i) {
      const double s = shift(i);
      const long j = static_cast<long>(s + 1e-9);
      const std::size_t k = static_cast<std::size_t>(j >= H - 1 ? H - 1 : j);
      if (j >= H) {
        wxp_ = last.x[static_cast<std::size_t>(H)];
      } else {
        const Scalar frac =
            static_cast<Scalar>(std::max(0.0, std::min(1.0, s - static_cast<double>(j))));
        wxp_ = last.x[k] + frac * (last.x[k + 1] - last.x[k]);
      }
      warm_u_ = solver_.control(i);
      warm_u_.noalias() += last.K[k] * (wx_ - wxp_);
      if (!warm_u_.allFinite()) return;
      clamp_to_bounds(warm_u_, law_.lo, law_.hi);
      solver_.set_control(i, warm_u_);
      step_knot(i, wx_, warm_u_, wxn_);
      if (!wxn_.allFinite()) return;
      wx_ = wxn_;
    }
  }
  /// The model's step over knot i's period (the grid's when graded).
  void step_knot(int i, const StateVec& x, const InputVec& u, StateVec& x_next) const noexcept {
    if constexpr (kCanPredict) {
      if (law_.grid.graded()) {
        solver_.model().step_for(x, u, law_.grid.period(i), x_next);
        return;
      }
    }
    (void)i;
    solver_.model().step(x, u, x_next);
  }

  MpcOptions options_;
  Solver solver_;
  Observer observer_;
  bool valid_ = false;
  // set-up (read by the feedback too; written by neither while flying)
  Law law_;
  const PayloadReference* reference_ = nullptr;
  StateVec x_trim_;
  InputVec u_trim_;
  VectorX x_trim_ref_;  ///< the trim in double, for the reference states
  VectorU u_trim_ref_ = VectorU::Zero();
  double t_start_ = 0.0;
  double gravity_ = 0.0;  ///< the model's (quasi-static reference shape)
  // the replanner's working state
  InputVec warm_u_;
  StateVec wx_ = StateVec::Zero(), wxp_ = StateVec::Zero(), wxn_ = StateVec::Zero();
  StateVec xp_ = StateVec::Zero();  ///< the predicted state the plan starts from
  double latency_estimate_ = 0.01;  ///< kExternal: the largest measured latency [s]
  bool have_warm_latency_ = false;  ///< latency_estimate_ is measured (not reset()'s guess)
  bool held_ = false;               ///< publish_at_start: a finished plan waits in back()
  typename Clock::time_point released_{};  ///< when the last held plan was published
  bool have_released_ = false;
  std::int64_t seq_ = 0;
  std::uint32_t logged_tick_ = 0;   ///< the last call whose command the observer has
  bool have_logged_ = false;
  std::uint32_t measured_tick_ = 0;  ///< the last call whose measurement a replan applied
  bool have_measured_ = false;
};

}  // namespace slungload
