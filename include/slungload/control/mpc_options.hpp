#pragma once
// The MPC's options and statistics (mpc.hpp says what each means in the controller), and the
// traits that decide what a model offers it (external forces for the disturbance observer,
// params() for the quasi-static reference shape, step_for for the latency prediction).
#include <cstdint>
#include <limits>
#include <type_traits>
#include <utility>

#include "slungload/control/controller.hpp"
#include "slungload/control/plan_exchange.hpp"
#include "slungload/control/tracking.hpp"
#include "slungload/model/model.hpp"
#include "slungload/solvers/constraints.hpp"
#include "slungload/solvers/ilqr.hpp"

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
  int horizon = 100;            ///< H knots (of the model's period, or of the grid below)
  /// A graded knot grid (knot_grid.hpp): the first `fine_knots` knots of the model's period,
  /// the rest of `coarse_knot_dt` [s] (>= the model's). 0: every knot of the model's period.
  int fine_knots = 0;
  double coarse_knot_dt = 0.0;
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
  /// call for call; a thread polling replan_once() (spiral_sim's measured latency) publishes
  /// it within its poll after that call. false: publish when the solve ends (the plan flown at
  /// its first knot until its start).
  bool publish_at_start = false;
  /// Interpolate u* linearly inside a knot as x* is (command continuity); false: u*_i held
  /// over the knot (the step at each knot the README measures).
  bool interpolate_controls = false;
  /// [s] >= 0, command continuity at a plan switch: the first call on a new plan flies the
  /// command of the call before, the difference fading out linearly over this time (Mpc's
  /// blend()); 0: the new plan's command at once (the step at each replan the README
  /// measures).
  double replan_blend = 0.0;
  /// Warm start each replan by rolling the previous plan's feedback law out from the
  /// measured state (feedback_warm_start() in the class); false: the shifted controls alone
  /// (the open-loop rollout of the real-time iteration in its textbook form).
  bool feedback_warm_start = true;
  /// A replan whose solve turns non-finite from the warm start is solved again, multipliers
  /// cleared, from the last plan's shifted controls alone and then from the trim controls
  /// (MpcStats::warm_start_retries); false: it counts as failed at once.
  bool retry_warm_start = true;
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
  /// 20 ms since 2026-12-21 (0 before): the middle of the 0-40 ms rotor lags the campaign
  /// draws (perturbation.hpp; small brushless motors, 20-50 ms), not a value fitted to a
  /// seed. The lag the plant has and the model lacks is what the 8 ms-latency failures
  /// shared; on a plant with instant rotors it costs nothing measurable (README, "Taut
  /// ropes": the held-out seeds, and the nominal flights with and without it).
  double disturbance_rotor_time_constant = 0.02;
  /// The observer also estimates the payload mass and the thrust coefficient as factors of
  /// the model's (disturbance_observer.hpp, "Parameter estimate"), and every replan solves on
  /// the model they make (the plan carries them to the tension guard). A part of the
  /// observer: ignored without estimate_disturbance. On since 2026-12-22: what the
  /// figure-eight failures at 8 ms shared was the payload mass and the thrust (README, "Taut
  /// ropes"). The rest of its tuning is DisturbanceObserverOptions' defaults.
  bool estimate_parameters = true;
  double parameter_window = 3.0;       ///< [s] the regression's memory, > 0
  /// [N^2 s] the residual's noise density that sets the prior's weight, > 0 (0.01: chosen on
  /// the failure corner of the tuning seeds 1, 2, 5, 7, README "Taut ropes"; 1e-3 there
  /// estimated kF lower and failed 2 of its 108 flights, 0.01 none).
  double parameter_noise_density = 0.01;
  /// The stated uncertainty of the nominal payload mass and thrust coefficient: each factor
  /// within 1 +- its bound, in [0, 1) (0: not estimated), and the prior's sigma is half of
  /// it. The defaults are the campaign's model-error ranges (perturbation.hpp).
  double payload_mass_bound = 0.3;
  double k_thrust_bound = 0.1;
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
  /// A replan whose plan still violates a stage constraint by more than
  /// `constraint_extra_violation` (in the constraint's units: N for the rope tension) after
  /// its `iterations` runs up to `constraint_extra_iterations` more, at the same multipliers,
  /// before its one update (IlqrConstraintOptions::extra_iterations): the real-time
  /// iteration's work doubled only where a rope unloads. The replan's worst case is
  /// (iterations + constraint_extra_iterations) iterations. 0: never. An extra round with a
  /// multiplier update of its own was tried and was worse: two updates a replan grow rho
  /// x100 and the Q-function stiffens (docs/constraints.md). Chosen on seed 1 (README
  /// "Taut ropes").
  int constraint_extra_iterations = 1;
  double constraint_extra_violation = 0.05;
  /// [N] the rope-tension guard's floor (tension_guard.hpp; models with params(), ignored for
  /// other models, which have no ropes, so that the default stays valid for them): every
  /// feedback call whose command leaves a rope's model tension at the measured state below
  /// raises that rope's quadrotor's collective thrust to bring it there (both quadrotors' when
  /// that drags the other rope under; at every corner of the stated uncertainty's box with
  /// robust_tension_guard). 0: off. On since
  /// 2026-12-21, with the observer told the rotor lag (0 before: with the observer told no
  /// lag it did not help on seed 5); 0.2 N at first, then 0.3 N (three quarters of the plans'
  /// floor), chosen on seeds 1, 2, 5 and 7 with 8 ms latency: 1193/1200 flights and a
  /// lowest tension of 0.204 N, against 1194/1200 and 0.148 N at 0.2 N. README "Taut ropes".
  double tension_guard = 0.3;
  /// The guard holds its floor over the box of the stated uncertainty about the nominal
  /// model (every payload-mass factor in 1 +- payload_mass_bound and thrust factor in
  /// 1 +- k_thrust_bound, at the box's four corners; the bounds in [0, 1) as above, checked
  /// here whether or not the estimate is on) instead of at the plan's parameter estimate
  /// alone. On since 2026-12-25: the lowest tension of the held-out seed 10 (0.146 N) was in
  /// the first 8 ms of a flight with a light payload and weak rotors, flown before any plan
  /// and any estimate on the nominal model (README "Taut ropes"). false: the point model of
  /// the plan in force (the nominal one before any plan), the guard of 2026-12-22.
  bool robust_tension_guard = true;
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
                   decltype(std::declval<M&>().set_params(std::declval<const Params&>())),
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
  std::int64_t tension_guard_calls = 0;  ///< calls whose command the tension guard raised
  // ---- the replanner ----
  std::int64_t replans = 0;            ///< attempted
  std::int64_t failed_replans = 0;     ///< refused: status not accepted, cost, non-finite
  std::int64_t converged_replans = 0;  ///< accepted and converged (the others: iteration limit)
  std::int64_t late_plans = 0;         ///< accepted but refused: finished after their start
  /// feedback calls missing from the observer's log (it was full: the replanner fell more
  /// than kMpcLogCalls calls behind); the observer's residual restarted over each gap
  std::int64_t observer_gaps = 0;
  /// kExternal, publish_at_start: requests posted while a plan was held (the replanner busy)
  /// and dropped for the next fresh one
  std::int64_t stale_requests = 0;
  std::int64_t deadline_misses = 0;
  std::int64_t warm_start_retries = 0;  ///< solves repeated after a non-finite one (retry_warm_start)
  /// iterations run past `iterations` on plans still violating a constraint
  /// (constraint_extra_iterations), and the replans that ran at least one
  std::int64_t constraint_extra_iterations = 0;
  std::int64_t constraint_extra_replans = 0;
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

}  // namespace slungload
