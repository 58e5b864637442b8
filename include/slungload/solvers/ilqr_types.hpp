#pragma once
// Types of the iLQR (ilqr.hpp): statuses, options, per-iteration and per-solve statistics,
// and the progress callback. ilqr.hpp includes this header; users of the solver see no
// difference. Kept apart so a tool that only reads results (a logger, a summary writer)
// need not compile the solver.
#include <cstddef>

#include "slungload/solvers/box_qp.hpp"
#include "slungload/solvers/constraints.hpp"

namespace slungload {

enum class IlqrStatus {
  kConverged = 0,        ///< a convergence test passed (see IlqrConvergence)
  kIterationLimit,       ///< max_iterations forward passes without convergence, the last
                         ///< one accepted (or no forward pass asked for: max_iterations = 0)
  kStepRejected,         ///< the iteration budget ended on a rejected line search: the last
                         ///< iteration improved nothing (x*, u* are the previous iterate's)
  kNoDescent,            ///< no step accepted even with mu = mu_max
  kBackwardPassFailed,   ///< Quu + mu I not PD (or box QP failed) even with mu = mu_max
  kNonFinite,            ///< NaN/inf in x0, in the initial rollout or in the backward pass
  kPredictedIncrease,    ///< the LQ model predicted a cost increase (-dJ(1) < 0) even at mu_max
  kNotReserved,          ///< no horizon reserved (reserve(N) with N >= 1 first)
  kInvalidInput,         ///< invalid weights / bounds / options
  kAborted,              ///< the progress callback asked to stop
  kNotSolved,            ///< solve() has not run yet
  /// With stage constraints: the inner problem converged at every multiplier update of the
  /// budget (IlqrConstraintOptions::max_outer_updates) but a constraint is still violated by
  /// more than the tolerance (stats().max_constraint_violation says by how much)
  kConstraintsViolated,
};

inline const char* to_string(IlqrStatus s) {
  switch (s) {
    case IlqrStatus::kConverged: return "converged";
    case IlqrStatus::kIterationLimit: return "iteration limit";
    case IlqrStatus::kStepRejected:
      return "iteration limit with the last line search rejected (no improvement)";
    case IlqrStatus::kNoDescent: return "no descent (line search failed at maximal regularisation)";
    case IlqrStatus::kBackwardPassFailed: return "backward pass failed at maximal regularisation";
    case IlqrStatus::kNonFinite: return "non-finite value";
    case IlqrStatus::kPredictedIncrease:
      return "the LQ model predicts a cost increase (negative expected decrease) at maximal "
             "regularisation";
    case IlqrStatus::kNotReserved: return "horizon not reserved";
    case IlqrStatus::kInvalidInput: return "invalid input";
    case IlqrStatus::kAborted: return "aborted by the progress callback";
    case IlqrStatus::kNotSolved: return "not solved";
    case IlqrStatus::kConstraintsViolated:
      return "converged with a constraint violated past its tolerance";
  }
  return "unknown";
}

/// Whether a plan ending in `s` may be flown: converged, or (when accept_iteration_limit)
/// stopped at its iteration budget on an accepted step or with a constraint still violated
/// (kConstraintsViolated: the best plan the budget gave). kStepRejected and every failure are
/// refused (PlanController::arm, the MPC's replan).
constexpr bool ilqr_plan_accepted(IlqrStatus s, bool accept_iteration_limit) noexcept {
  return s == IlqrStatus::kConverged ||
         (accept_iteration_limit &&
          (s == IlqrStatus::kIterationLimit || s == IlqrStatus::kConstraintsViolated));
}

/// Which convergence test ended the solve.
enum class IlqrConvergence { kNone = 0, kFeedforward, kExpectedDecrease, kCostDecrease };

inline const char* to_string(IlqrConvergence c) {
  switch (c) {
    case IlqrConvergence::kNone: return "none";
    case IlqrConvergence::kFeedforward: return "feedforward norm";
    case IlqrConvergence::kExpectedDecrease: return "expected decrease";
    case IlqrConvergence::kCostDecrease: return "relative cost decrease of a full step";
  }
  return "unknown";
}

/// Where the Levenberg-Marquardt term mu enters the backward pass.
///   kControl: Quu + mu s I,          s = max(regularization_scale_floor, max_i |Quu_ii|)
///   kState:   Vxx+ = P+ + mu s I in Quu and Qux (Tassa, Erez & Todorov 2012, eq. 10):
///               Quu~ = luu + B^T (P+ + mu s I) B,  Qux~ = lux + B^T (P+ + mu s I) A,
///             s = max(regularization_scale_floor, max_i |P+_ii|)
/// In both, the scale s makes mu dimensionless (relative to the matrix it regularises, as
/// in Crocoddyl), so one schedule fits problems whose Quu is 1e-4 or 1e6. The value update
/// (riccati_value) and the expected decrease always use the unregularised Q-function.
/// With scale_regularization = false, s = 1 (mu in the units of Quu or P).
enum class IlqrRegularization { kControl = 0, kState };

inline const char* to_string(IlqrRegularization r) {
  return r == IlqrRegularization::kState ? "state (P+ + mu I)" : "control (Quu + mu I)";
}

struct IlqrOptions {
  int max_iterations = 50;               ///< forward passes (each after one backward pass)
  double cost_tolerance = 1e-9;          ///< relative cost decrease / expected decrease
  double feedforward_tolerance = 1e-7;   ///< max_t ||k_t||_inf / (1 + ||u_t||_inf)
  double convergence_mu_max = 1e-6;      ///< feedforward test only when mu <= this
  /// The cost-decrease and expected-decrease tests count only if the feedforward norm of the
  /// same backward pass is at most this (so "converged" never stands beside a large step).
  double converged_feedforward_max = 1e-3;
  // Levenberg-Marquardt regularisation (dimensionless when scale_regularization).
  double mu_init = 0.0;
  double mu_min = 1e-8;
  double mu_max = 1e10;
  double mu_factor = 1.6;
  IlqrRegularization regularization = IlqrRegularization::kControl;
  bool scale_regularization = true;          ///< mu relative to max |diag| of Quu (or P+)
  double regularization_scale_floor = 1.0;   ///< s = max(floor, max |diag|)
  // Backtracking line search: alpha = 1, ls_factor, ls_factor^2, ... (max_line_search trials).
  int max_line_search = 10;
  double ls_factor = 0.5;
  double armijo = 0.1;                   ///< accept when actual >= armijo * expected decrease
  /// After kIterationLimit, run one more backward pass so K_t belongs to (x*, u*).
  bool refresh_gains = true;
  /// Keep what the backward pass needs from the linearisation (the model's compact cache, or
  /// A_t, B_t) so a backward pass redone after a rejected line search or a regularisation
  /// increase does not linearise again. Costs the model's cache size per knot.
  bool cache_linearization = true;
  /// With bounds: the first `unconstrained_warmup` iterations compute K, k without the bounds
  /// (riccati_gains, full feedback) and only clamp u in the forward pass. Far from the optimum
  /// the box QP clamps most inputs and zeroes their feedback rows; long rollouts of an
  /// open-loop unstable plant then diverge for all but tiny alpha. One unconstrained pass brings
  /// the trajectory near the reference, after which the box QP takes over.
  int unconstrained_warmup = 1;
  BoxQpOptions<double> box_qp{};
  /// The augmented Lagrangian of the stage constraints (constraints.hpp; unused without).
  IlqrConstraintOptions constraints{};
};

/// One backward pass (plus its line search), recorded after it ends.
struct IlqrIterationStats {
  int iteration = 0;                 ///< 0-based
  double cost = 0.0;                 ///< J after the iteration
  double cost_decrease = 0.0;        ///< J before - J after (0 when rejected)
  double expected_decrease = 0.0;    ///< -dJ(alpha) of the accepted (or last tried) alpha
  double alpha = 0.0;                ///< accepted step, 0 when none (or no forward pass)
  double mu = 0.0;                   ///< regularisation of the successful backward pass
  double feedforward_norm = 0.0;     ///< max_t ||k_t||_inf / (1 + ||u_t||_inf)
  int line_search_trials = 0;        ///< forward rollouts
  int backward_restarts = 0;         ///< backward passes that failed and were redone
  int linearizations = 0;            ///< knots linearised in this iteration
  int clamped_inputs = 0;            ///< sum over knots of clamped entries in the box QP
  bool accepted = false;
  double backward_time_s = 0.0;
  double forward_time_s = 0.0;
  double time_s = 0.0;               ///< whole iteration
};

struct IlqrSolveStats {
  IlqrStatus status = IlqrStatus::kNotSolved;
  IlqrConvergence convergence = IlqrConvergence::kNone;
  int iterations = 0;                ///< recorded iterations (entries of iteration())
  int backward_passes = 0;           ///< including restarts and the final gain refresh
  int rollouts = 0;                  ///< forward rollouts including the initial one
  int accepted_steps = 0;            ///< iterations whose line search accepted a step
  /// The last forward pass of the solve rejected every step (also true for kNoDescent).
  bool last_step_rejected = false;
  long linearizations = 0;           ///< knot linearisations (model.linearize calls)
  double initial_cost = 0.0;
  double final_cost = 0.0;
  /// max_t ||k_t||_inf / (1 + ||u_t||_inf) of the last successful backward pass (the one whose
  /// gains are returned); -1 when none ran.
  double final_feedforward_norm = -1.0;
  double final_mu = 0.0;             ///< mu of that backward pass
  double solve_time_s = 0.0;
  // ---- stage constraints (constraints.hpp; all 0 without) --------------------------------
  int outer_updates = 0;             ///< multiplier updates (inner solves) of this solve
  /// iterations run past max_iterations on a violated constraint
  /// (IlqrConstraintOptions::extra_iterations; counted in `iterations` too)
  int extra_iterations = 0;
  /// max over knots and rows of c at the first rollout (> 0: an infeasible start) and at the
  /// returned trajectory
  double initial_constraint_violation = 0.0;
  double max_constraint_violation = 0.0;
  int active_constraints = 0;        ///< rows with lambda > 0 or c > 0 at the end
  double max_penalty = 0.0;          ///< largest rho
  double max_multiplier = 0.0;       ///< largest lambda
  /// max over knots and rows of each registered constraint function's c at the returned
  /// trajectory (e.g. T_min - min T for the tension constraint)
  double constraint_max[kMaxStageConstraints] = {0.0, 0.0, 0.0, 0.0};
};

/// Progress callback: called after every iteration from inside solve() (no allocation on
/// the solver's side). Return false to stop the solve with IlqrStatus::kAborted.
using IlqrProgressCallback = bool (*)(const IlqrIterationStats& stats, void* user_data);

}  // namespace slungload
