#pragma once
// Set-up helpers of the iLQR (ilqr.hpp) that need a second controller design: the warm start
// from the LQR closed loop, and the terminal weight from the DARE.
//
// 1. LQR warm start. Far from the reference (an initial offset of 0.5 m and 10 deg on every
//    attitude angle), the trim controls held open loop let the unstable plant drift off within
//    a second; the first backward pass then linearises about a useless trajectory and the
//    line search fails. The LQR closed loop stays near the reference, so its controls are a
//    good first iterate:
//        x_0 = x0,   u_t = lqr.control(t dt, x_t, xref_t),   x_{t+1} = model.step(x_t, u_t)
//    with xref_t = solver.reference(t), t = 0 .. N-1; u_t are stored with solver.set_control.
//    solve(x0) then starts from exactly this trajectory (the same model, the same controls).
// 2. Terminal weight Qf = P_inf: the stabilising DARE solution of the linearisation at the
//    final reference state with the trim input, (A, B) = d step / d(x, u) at (xref_N, u_trim),
//    P_inf = Q + A^T P A - A^T P B (R + B^T P B)^-1 B^T P A  (dare.hpp). With it the finite
//    horizon's tail behaves as the infinite-horizon LQR from x_N on, so the plan keeps
//    anticipating up to the end (with Qf = Q it stops). Qf = Q stays possible (set_weights).
//
// Both are allocation-free and noexcept given preallocated solvers.
#include <cmath>

#include "slungload/control/controller.hpp"
#include "slungload/solvers/dare.hpp"
#include "slungload/solvers/riccati.hpp"

namespace slungload {

/// What the LQR warm-start rollout saw.
struct WarmStartResult {
  bool ok = false;            ///< every control nominal (ok / limited) and every state finite
  int limited_steps = 0;      ///< knots with a clamped input
  int fallback_steps = 0;     ///< knots where the controller was not nominal
  double max_error_inf = 0.0; ///< max_t ||x_t - xref_t||_inf along the rollout
};

/// Stores in `solver` the controls of the closed loop u_t = controller.control(t dt, x_t,
/// xref_t) rolled on `model` from x0 (see the top). Controller: the controller interface
/// (controller.hpp), e.g. Lqr; Solver: horizon(), reference(t), set_control(t, u) (Ilqr).
template <class Solver, class Model, class Controller>
inline WarmStartResult closed_loop_warm_start(Solver& solver, const Model& model,
                                              const Controller& controller,
                                              const typename Model::StateVec& x0,
                                              double dt) noexcept {
  WarmStartResult r;
  typename Model::StateVec x = x0, x_next;
  typename Model::InputVec u;
  bool finite = x.allFinite();
  for (int t = 0; t < solver.horizon(); ++t) {
    const typename Model::StateVec& xref = solver.reference(t);
    const ControlStatus s = controller.control(static_cast<double>(t) * dt, x, xref, u);
    if (s == ControlStatus::kLimited) ++r.limited_steps;
    if (!nominal(s)) ++r.fallback_steps;
    solver.set_control(t, u);
    if (finite) {
      const double err = (x - xref).template lpNorm<Eigen::Infinity>();
      if (err > r.max_error_inf) r.max_error_inf = err;
      model.step(x, u, x_next);
      x = x_next;
      finite = x.allFinite();
    }
  }
  r.ok = finite && r.fallback_steps == 0;
  return r;
}

/// Qf = P_inf of the linearisation at (x_ref_final, u_trim) with weights Q, R (see the top).
/// On any status but kOk, Qf is left unchanged.
template <class Model, int N, int M>
inline DareStatus dare_terminal_weight(const Model& model,
                                       const Eigen::Matrix<double, N, 1>& x_ref_final,
                                       const Eigen::Matrix<double, M, 1>& u_trim,
                                       const Eigen::Matrix<double, N, N>& Q,
                                       const Eigen::Matrix<double, M, M>& R,
                                       DareSolver<N, M, double>& solver,
                                       DareResult<N, M, double>& result,
                                       Eigen::Matrix<double, N, N>& Qf) noexcept {
  Eigen::Matrix<double, N, N> A;
  Eigen::Matrix<double, N, M> B;
  Eigen::Matrix<double, N, 1> x_next;
  model.linearize(x_ref_final, u_trim, x_next, A, B);
  const DareStatus s = solver.solve(A, B, Q, R, result);
  if (s == DareStatus::kOk) {
    Qf = result.P;
    // the DARE's P is symmetric to round-off; make it exactly so (set_weights checks symmetry)
    symmetrize_lower_to_upper(Qf);
  }
  return s;
}

}  // namespace slungload
