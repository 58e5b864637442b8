#include "controllers.hpp"

#include "slungload/control/ilqr_warm_start.hpp"
#include "slungload/solvers/slung_load_constraints.hpp"

namespace slungload::campaign {

namespace {
DiscreteMethod method_of(const std::string& name) {
  return name == "rk4" ? DiscreteMethod::kRk4 : DiscreteMethod::kSemiImplicitEuler;
}

/// [constraints] onto a solver (nothing when disabled).
template <class Solver>
void add_configured_constraints(Solver& solver, const io::ExperimentConfig& c, const char* who) {
  if (!c.constraints.enabled) return;
  if (!add_slung_load_constraints(solver, constraint_spec(c)))
    throw SetupError(std::string(who) + ": the solver refused the [constraints]");
}
}  // namespace

SlungLoadConstraintSpec constraint_spec(const io::ExperimentConfig& c) {
  SlungLoadConstraintSpec s;
  s.min_tension = c.constraints.min_tension;
  s.max_tilt = c.constraints.max_tilt_deg > 0.0 ? c.constraints.max_tilt_deg * kDegToRad
                                                : std::numeric_limits<double>::infinity();
  s.min_payload_altitude = c.constraints.min_payload_altitude;
  s.max_rope_beta = c.constraints.max_rope_beta_deg > 0.0
                        ? c.constraints.max_rope_beta_deg * kDegToRad
                        : std::numeric_limits<double>::infinity();
  return s;
}

trim::TrimResult solve_configured_trim(const io::ExperimentConfig& c) {
  trim::TrimRequest r;
  r.payload_position = Eigen::Vector3d(c.trim.payload_position[0], c.trim.payload_position[1],
                                       c.trim.payload_position[2]);
  for (std::size_t k = 0; k < 2; ++k) {
    r.alpha[k] = c.trim.alpha_deg[k] * kDegToRad;
    r.beta[k] = c.trim.beta_deg[k] * kDegToRad;
    r.yaw[k] = c.trim.yaw_deg[k] * kDegToRad;
  }
  return trim::solve_trim(c.params, r);
}

std::unique_ptr<SlungLoadLqr> make_lqr(const io::ExperimentConfig& c, const trim::TrimResult& t) {
  const SlungLoadDiscrete model(c.params, c.dt, DiscreteMethod::kSemiImplicitEuler);
  auto solver = std::make_unique<SlungLoadDareSolver>();
  auto lqr = std::make_unique<SlungLoadLqr>();
  const DareStatus st = design_lqr(*lqr, model, t.x, t.u, state_weight_matrix(c.weights),
                                   input_weight_matrix(c.weights), *solver);
  if (st != DareStatus::kOk) throw SetupError(std::string("lqr: DARE failed: ") + to_string(st));
  return lqr;
}

std::unique_ptr<SlungLoadIlqr> solve_ilqr_plan(const io::ExperimentConfig& c,
                                               const trim::TrimResult& t,
                                               const PayloadReference& reference,
                                               const VectorX& x0, IlqrProgressCallback progress,
                                               WarmStartResult* warm_start) {
  const DiscreteMethod method = method_of(c.ilqr.discretisation);
  const SlungLoadDiscrete model(c.params, c.dt, method);
  const int steps = static_cast<int>(std::lround(c.duration / c.dt));
  IlqrOptions opt;
  opt.max_iterations = c.ilqr.max_iterations;
  opt.cost_tolerance = c.ilqr.cost_tolerance;
  auto solver = std::make_unique<SlungLoadIlqr>(model, steps, opt);
  const MatrixXX Q = state_weight_matrix(c.weights);
  const Eigen::Matrix<double, kNu, kNu> R = input_weight_matrix(c.weights);
  solver->set_input_bounds(VectorU::Constant(c.params.rotor_speed_min),
                           VectorU::Constant(c.params.rotor_speed_max));
  if (!set_tracking_reference(*solver, reference, t.x, t.u, 0.0, c.dt))
    throw SetupError("ilqr: the reference is not finite over the horizon");
  auto dare = std::make_unique<SlungLoadDareSolver>();
  MatrixXX Qf = Q;
  if (c.ilqr.terminal_weight == "dare") {
    auto res = std::make_unique<DareResult<kNx, kNu>>();
    const DareStatus ds =
        dare_terminal_weight(model, solver->reference(steps), t.u, Q, R, *dare, *res, Qf);
    if (ds != DareStatus::kOk)
      throw SetupError(std::string("ilqr: DARE for the terminal weight failed: ") + to_string(ds));
  }
  if (!solver->set_weights(Q, R, Qf)) throw SetupError("ilqr: invalid weights");
  add_configured_constraints(*solver, c, "ilqr");
  bool warm = false;
  if (c.ilqr.initialization == "lqr") {
    auto lqr = std::make_unique<SlungLoadLqr>();
    if (design_lqr(*lqr, model, t.x, t.u, Q, R, *dare) != DareStatus::kOk)
      throw SetupError("ilqr: the LQR of the warm start could not be designed");
    const WarmStartResult ws = closed_loop_warm_start(*solver, model, *lqr, x0, c.dt);
    warm = ws.ok && ws.max_error_inf < 1e3;  // else the LQR cannot follow: start from the trim
    if (warm_start != nullptr) {
      *warm_start = ws;
      warm_start->ok = warm;
    }
  }
  if (!warm) solver->set_controls(t.u);
  if (progress != nullptr) solver->set_progress_callback(progress);
  const IlqrStatus st = solver->solve(x0);
  PlanController<SlungLoadIlqr> probe(t.u);
  if (!probe.arm(*solver, 0.0, c.dt, c.ilqr.accept_iteration_limit))
    throw SetupError(std::string("ilqr: the solve ended with '") + to_string(st) +
                     "': no plan to fly");
  return solver;
}

MpcSetupOptions mpc_setup_options(const io::ExperimentConfig& c) {
  const io::MpcSettings& ms = c.mpc;
  MpcSetupOptions o;
  o.control_dt = c.dt;
  o.knot_dt = ms.knot_dt;
  o.discretisation = method_of(ms.discretisation);
  o.weights = c.weights;
  o.payload_position_weight = ms.payload_position_weight;  // the MPC's own ([mpc])
  MpcOptions& mo = o.mpc;
  mo.horizon = ms.horizon;
  mo.replan_period = ms.replan_period;
  mo.iterations = ms.iterations;
  mo.deadline = ms.replan_period;
  mo.reference_shape = ms.reference_shape == "quasi_static" ? ReferenceShape::kQuasiStatic
                                                             : ReferenceShape::kTrim;
  mo.estimate_disturbance = ms.estimate_disturbance;
  mo.disturbance_time_constant = ms.disturbance_time_constant;
  mo.disturbance_max_force = ms.disturbance_max_force;
  mo.disturbance_delay_steps = ms.disturbance_delay_steps;
  mo.disturbance_rotor_time_constant = ms.disturbance_rotor_time_constant;
  mo.estimate_parameters = ms.estimate_parameters;
  mo.parameter_window = ms.parameter_window;
  // [mpc] latency: zero and fixed are modelled inline (deterministic); measured needs the
  // replanner on its own thread (the caller's MpcReplanThread) and a paced flight
  mo.execution = ms.latency_mode == "measured" ? MpcExecution::kExternal : MpcExecution::kInline;
  // measured: each plan held to its start (t_k + L), as the inline modes publish it, so that
  // the plan in force flies until then instead of the new plan's first knot
  mo.publish_at_start = ms.latency_mode == "measured";
  mo.latency = ms.latency_mode == "fixed" ? ms.latency : 0.0;
  mo.interpolate_controls = ms.interpolate_controls;
  mo.replan_blend = ms.replan_blend;
  mo.retry_warm_start = ms.retry_warm_start;
  mo.constraint_extra_iterations = ms.constraint_extra_iterations;
  mo.constraint_extra_violation = ms.constraint_extra_violation;
  // a graded grid (fine_knots of knot_dt, then coarse_knot_dt); all fine: the uniform grid
  if (ms.fine_knots > 0 && ms.fine_knots < ms.horizon && ms.coarse_knot_dt != ms.knot_dt) {
    mo.fine_knots = ms.fine_knots;
    mo.coarse_knot_dt = ms.coarse_knot_dt;
  }
  mo.tension_guard = c.constraints.enabled ? c.constraints.guard_tension : 0.0;
  mo.robust_tension_guard = c.constraints.guard_robust;
  o.constraints = c.constraints.enabled;
  o.constraint_spec = constraint_spec(c);
  return o;
}

std::unique_ptr<SlungLoadMpcWithFallback> make_mpc(const io::ExperimentConfig& c,
                                                   const trim::TrimResult& t,
                                                   const PayloadReference& reference) {
  MpcSetupStatus st = MpcSetupStatus::kOk;
  auto m = make_slung_load_mpc(c.params, t.x, t.u, reference, mpc_setup_options(c), st);
  if (st != MpcSetupStatus::kOk) throw SetupError(std::string("mpc: ") + to_string(st));
  return m;
}

}  // namespace slungload::campaign
