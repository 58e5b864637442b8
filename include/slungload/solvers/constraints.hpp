#pragma once
// Stage constraints c(x_t, u_t) <= 0 for the iLQR (ilqr.hpp), handled by an augmented
// Lagrangian (ALTRO-style: Howell, Jackson & Manchester 2019; the inner iLQR unchanged, the
// rotor box kept in the box QP).
//
// A constraint is a value: a function pointer that writes `rows` rows of c and, when asked,
// of its Jacobian, plus a few parameters and a user pointer (nothing to allocate, nothing to
// own). The solver evaluates every registered constraint at every knot t = 0 .. N-1 (the
// terminal state x_N, which no control reaches any more, is not constrained).
//
// Augmented Lagrangian, per row r of knot t with multiplier lambda >= 0 and penalty rho > 0
// (the Powell-Hestenes-Rockafellar form for an inequality):
//   phi(c) = ( max(0, lambda + rho c)^2 - lambda^2 ) / (2 rho)
//   d phi / d(x, u) = max(0, lambda + rho c) dc,   Gauss-Newton Hessian  rho dc^T dc  where
//   lambda + rho c > 0 (the constraint's own curvature left out, as ALTRO does).
// phi is added to the stage cost in every rollout (so the line search sees it) and its
// gradient and Hessian to the Q-function in the backward pass (so the expected decrease
// does). After an inner solve the multipliers are updated,
//   lambda <- min(max(0, lambda + rho c), multiplier_max),
//   rho    <- min(rho penalty_factor, penalty_max)   on the rows still violated (c > tol),
// and the inner solve runs again from the trajectory it left (ilqr.hpp solve()).
#include <Eigen/Core>

namespace slungload {

/// Rows of constraint value and Jacobian that one knot can hold (every registered constraint
/// together).
constexpr int kMaxConstraintRows = 8;
/// Constraint functions that one solver can hold.
constexpr int kMaxStageConstraints = 4;
/// Parameters a constraint carries by value (bounds, margins).
constexpr int kConstraintParams = 4;

/// c (P) and its Jacobian [cx cu] (P x n, P x m) at one knot.
template <typename S, int N, int M, int P = kMaxConstraintRows>
struct ConstraintRows {
  Eigen::Matrix<S, P, 1> c;
  Eigen::Matrix<S, P, N> cx;
  Eigen::Matrix<S, P, M> cu;
};

/// One constraint function c(x, u) <= 0 of `rows` rows for the model type Model.
template <class Model>
struct StageConstraint {
  using Scalar = typename Model::StateVec::Scalar;
  using StateVec = typename Model::StateVec;
  using InputVec = typename Model::InputVec;
  using Rows = ConstraintRows<Scalar, Model::kStates, Model::kInputs>;
  /// Writes rows row0 .. row0 + rows - 1 of out.c and, when `jacobian`, of out.cx and out.cu
  /// (every entry of those rows: the solver does not clear them). knot: t = 0 .. N-1.
  using Evaluate = void (*)(const StageConstraint& self, const Model& model, int knot,
                            const StateVec& x, const InputVec& u, bool jacobian, int row0,
                            Rows& out);
  Evaluate evaluate = nullptr;
  int rows = 0;                               ///< 1 .. kMaxConstraintRows
  double param[kConstraintParams] = {0.0, 0.0, 0.0, 0.0};  ///< the function's own numbers
  const void* user = nullptr;                 ///< anything else it needs (not owned)
  const char* name = "constraint";            ///< for reports
};

/// The augmented Lagrangian's options (IlqrOptions::constraints).
struct IlqrConstraintOptions {
  /// Inner solves per solve() (each followed by one multiplier update). 1: the real-time
  /// iteration's one update per replan (the MPC).
  int max_outer_updates = 10;
  double tolerance = 1e-3;        ///< c <= tolerance counts as satisfied (constraint units)
  double penalty_init = 10.0;     ///< rho of a fresh knot, > 0
  double penalty_factor = 10.0;   ///< rho growth on a row still violated, >= 1
  double penalty_max = 1e6;       ///< >= penalty_init
  double multiplier_max = 1e6;    ///< lambda's upper clamp, > 0
  /// An inner solve that reaches its iteration budget with a constraint still violated by
  /// more than `extra_iteration_violation` (constraint units) runs up to `extra_iterations`
  /// more iterations at the same multipliers before the update (the MPC's real-time iteration
  /// where a rope unloads: MpcOptions::constraint_extra_iterations). 0: never.
  int extra_iterations = 0;
  double extra_iteration_violation = 0.0;  ///< >= 0
};

/// phi(c) of one row (see the top).
template <typename S>
inline S al_penalty(S c, S lambda, S rho) {
  const S w = lambda + rho * c;
  return ((w > S(0) ? w * w : S(0)) - lambda * lambda) / (S(2) * rho);
}

}  // namespace slungload
