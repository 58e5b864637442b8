#pragma once
// The one linearisation contract shared by the LQR and the iLQR.
//
// A discrete model D provides, with n = D::kStates and m = D::kInputs:
//   void step(const StateVec& x, const InputVec& u, StateVec& x_next) const;
//   void linearize(const StateVec& x, const InputVec& u, StateVec& x_next,
//                  StateMat& A, InputMat& B) const;      // A = dx_next/dx, B = dx_next/du
// SlungLoadDiscrete implements it for the slung-load model at a fixed period dt with the
// input held over the period (zero-order hold). A and B are the EXACT derivatives of step()
// (the closed-form acceleration Jacobian of model_jacobian.hpp, then the chain rule of the
// step, through the four stages for RK4), so the LQR
// (at the trim) and the iLQR (along a trajectory) linearise the very discrete dynamics the
// iLQR rolls out. This is the only place where continuous time becomes discrete time.
//
// Two steps are offered:
//   kSemiImplicitEuler (default):  qd+ = qd + h qdd(q, qd, u),   q+ = q + h qd+
//       Jacobian from one continuous Jacobian:  with Aq = dqdd/dq, Av = dqdd/dqd, Bu = dqdd/du
//         dqd+/dq = h Aq,        dqd+/dqd = I + h Av,      dqd+/du = h Bu
//         dq+/dq  = I + h^2 Aq,  dq+/dqd  = h (I + h Av),  dq+/du  = h^2 Bu
//   kRk4:  classical RK4, Jacobian by the chain rule through the four stages, with the
//       continuous Jacobians A_i = dF/dx, B_i = dF/du at the stage points x_i:
//         K1 = [A1 | B1]
//         K2 = A2 ([I | 0] + h/2 K1) + [0 | B2]
//         K3 = A3 ([I | 0] + h/2 K2) + [0 | B3]
//         K4 = A4 ([I | 0] + h   K3) + [0 | B4]
//         [A | B] = [I | 0] + h/6 (K1 + 2 K2 + 2 K3 + K4)
//       (K_i = dk_i/d(x, u)). Four model Jacobians and three 26 x 34 products per step; the
//       test compares it with forward-mode autodiff through rk4_step.
// The continuous Jacobians use the model's translation invariance: qdd does not depend on
// xi_P or xi_P_dot (their columns are exactly zero): 13 x 28 entries (model_jacobian.hpp).
#include <Eigen/Core>
#include <unsupported/Eigen/AutoDiff>  // acceleration_jacobian_autodiff (the oracle)

#include "slungload/linalg/column_product.hpp"
#include "slungload/model/model.hpp"
#include "slungload/model/model_jacobian.hpp"

namespace slungload {

/// Forward-mode scalar with one derivative direction per entry of (x, u).
template <typename S>
using AutoDiffXUT = Eigen::AutoDiffScalar<Eigen::Matrix<S, kNx + kNu, 1>>;
using AutoDiffXU = AutoDiffXUT<double>;

template <typename S>
using AutoDiffAccelT = Eigen::AutoDiffScalar<Eigen::Matrix<S, kNumAccelInputs, 1>>;
using AutoDiffAccel = AutoDiffAccelT<double>;

template <typename S> using MatQQ = Eigen::Matrix<S, kNq, kNq>;
template <typename S> using MatQU = Eigen::Matrix<S, kNq, kNu>;
using MatrixQQ = MatQQ<double>;
using MatrixQU = MatQU<double>;

// The free functions below are templates on the scalar (deduced from the arguments) even
// where only double is used: a non-template inline function is compiled, with everything it
// instantiates, in every translation unit that includes this header.

/// The acceleration Jacobian of model_jacobian.hpp by forward-mode autodiff (28 directions
/// through accelerations()): the independent oracle of the closed form, about 10x its cost.
template <typename S>
inline void acceleration_jacobian_autodiff(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                                           const VecU<S>& u, VecQ<S>& qdd,
                                           AccelJacobian<S>& J) {
  using AD = AutoDiffAccelT<S>;
  VecQ<AD> qa, qda, qdda;
  VecU<AD> ua;
  for (int i = 0; i < kNq; ++i) {
    qa(i).value() = q(i);
    qa(i).derivatives().setZero();
    qda(i).value() = qd(i);
    qda(i).derivatives().setZero();
    if (i >= 3) {
      qa(i).derivatives()(jac_q(i)) = S(1);
      qda(i).derivatives()(jac_qd(i)) = S(1);
    }
  }
  for (int j = 0; j < kNu; ++j) {
    ua(j).value() = u(j);
    ua(j).derivatives().setZero();
    ua(j).derivatives()(jac_u(j)) = S(1);
  }
  accelerations<AD>(p, qa, qda, ua, qdda);
  for (int i = 0; i < kNq; ++i) {
    qdd(i) = qdda(i).value();
    J.row(i) = qdda(i).derivatives().transpose();
  }
}

/// qdd(q, qd, u) and its exact partial derivatives Aq = dqdd/dq, Av = dqdd/dqd, Bu = dqdd/du
/// (the closed form of model_jacobian.hpp spread into square blocks).
template <typename S>
inline void acceleration_jacobians(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                                   const VecU<S>& u, VecQ<S>& qdd, MatQQ<S>& Aq, MatQQ<S>& Av,
                                   MatQU<S>& Bu) {
  AccelJacobian<S> J;
  acceleration_jacobian<S>(p, q, qd, u, qdd, J);
  Aq.template leftCols<3>().setZero();
  Av.template leftCols<3>().setZero();
  Aq.template rightCols<kNq - 3>() = J.template leftCols<kNq - 3>();
  Av.template rightCols<kNq - 3>() = J.template middleCols<kNq - 3>(kNq - 3);
  Bu = J.template rightCols<kNu>();
}

/// xdot = F(x, u).
template <typename S>
inline void vector_field(const Params& p, const VecX<S>& x, const VecU<S>& u, VecX<S>& xdot) {
  dynamics<S>(p, x, u, xdot);
}

/// A_c = dF/dx (26x26), B_c = dF/du (26x8) from the acceleration Jacobian J (13 x 28):
///   d(q)'/d(qd) = I,  d(qd)'/dq = Aq,  d(qd)'/d(qd) = Av,  d(qd)'/du = Bu.
template <typename S>
inline void continuous_jacobians_from(const AccelJacobian<S>& J, MatXX<S>& A, MatXU<S>& B) {
  A.setZero();
  B.setZero();
  for (int i = 0; i < kNq; ++i) {
    A(x_pos(i), x_vel(i)) = S(1);
    for (int j = 3; j < kNq; ++j) {  // the xi_P columns are zero (translation invariance)
      A(x_vel(i), x_pos(j)) = J(i, jac_q(j));
      A(x_vel(i), x_vel(j)) = J(i, jac_qd(j));
    }
    for (int j = 0; j < kNu; ++j) B(x_vel(i), j) = J(i, jac_u(j));
  }
}

/// Exact continuous Jacobians A_c = dF/dx (26x26), B_c = dF/du (26x8); also returns F.
template <typename S>
inline void continuous_jacobians(const Params& p, const VecX<S>& x, const VecU<S>& u,
                                 VecX<S>& xdot, MatXX<S>& A, MatXU<S>& B) {
  VecQ<S> q, qd, qdd;
  split_state<VecX<S>, S>(x, q, qd);
  AccelJacobian<S> J;
  acceleration_jacobian<S>(p, q, qd, u, qdd, J);
  join_state<S>(qd, qdd, xdot);
  continuous_jacobians_from<S>(J, A, B);
}

/// One classical RK4 step of length dt with u held:  x+ = x + dt/6 (k1 + 2 k2 + 2 k3 + k4).
template <typename S>
inline void rk4_step(const Params& p, const VecX<S>& x, const VecU<S>& u, const S& dt,
                     VecX<S>& x_next) {
  VecX<S> k1, k2, k3, k4, xs;
  const S h2 = dt * S(0.5);
  dynamics<S>(p, x, u, k1);
  xs = x + h2 * k1;
  dynamics<S>(p, xs, u, k2);
  xs = x + h2 * k2;
  dynamics<S>(p, xs, u, k3);
  xs = x + dt * k3;
  dynamics<S>(p, xs, u, k4);
  x_next = x + (dt / S(6)) * (k1 + S(2) * k2 + S(2) * k3 + k4);
}

/// One semi-implicit (symplectic) Euler step:  qd+ = qd + h qdd(q, qd, u),  q+ = q + h qd+.
template <typename S>
inline void semi_implicit_euler_step(const Params& p, const VecX<S>& x, const VecU<S>& u,
                                     const S& dt, VecX<S>& x_next) {
  VecQ<S> q, qd, qdd;
  split_state<VecX<S>, S>(x, q, qd);
  accelerations<S>(p, q, qd, u, qdd);
  qd += dt * qdd;
  q += dt * qd;
  join_state<S>(q, qd, x_next);
}

/// RK4 with constant external forces `ext` (model.hpp ExternalForces, in the step's scalar).
template <typename S>
inline void rk4_step(const Params& p, const VecX<S>& x, const VecU<S>& u,
                     const ExternalForces<S>& ext, const S& dt, VecX<S>& x_next) {
  VecX<S> k1, k2, k3, k4, xs;
  const S h2 = dt * S(0.5);
  dynamics<S>(p, x, u, ext, k1);
  xs = x + h2 * k1;
  dynamics<S>(p, xs, u, ext, k2);
  xs = x + h2 * k2;
  dynamics<S>(p, xs, u, ext, k3);
  xs = x + dt * k3;
  dynamics<S>(p, xs, u, ext, k4);
  x_next = x + (dt / S(6)) * (k1 + S(2) * k2 + S(2) * k3 + k4);
}

/// The semi-implicit Euler step with constant external forces `ext`.
template <typename S>
inline void semi_implicit_euler_step(const Params& p, const VecX<S>& x, const VecU<S>& u,
                                     const ExternalForces<S>& ext, const S& dt,
                                     VecX<S>& x_next) {
  VecQ<S> q, qd, qdd;
  split_state<VecX<S>, S>(x, q, qd);
  accelerations<S>(p, q, qd, u, ext, qdd);
  qd += dt * qdd;
  q += dt * qd;
  join_state<S>(q, qd, x_next);
}

enum class DiscreteMethod {
  kSemiImplicitEuler,  ///< one model Jacobian per linearisation (default)
  kRk4,                ///< classical RK4, four model evaluations per step
};

inline const char* to_string(DiscreteMethod m) {
  return m == DiscreteMethod::kRk4 ? "rk4" : "semi_implicit_euler";
}

/// The slung-load model discretised at a fixed period dt (zero-order-hold input), in the
/// scalar S (double or float: the states, inputs, Jacobians and every product of the
/// contract are in S; the parameters and the period stay double and enter as S(value)).
template <typename S>
class BasicSlungLoadDiscrete {
 public:
  using Scalar = S;
  static constexpr int kStates = kNx;
  static constexpr int kInputs = kNu;
  using StateVec = VecX<S>;
  using InputVec = VecU<S>;
  using StateMat = MatXX<S>;
  using InputMat = MatXU<S>;

  BasicSlungLoadDiscrete(const Params& params, double dt,
                         DiscreteMethod method = DiscreteMethod::kSemiImplicitEuler)
      : params_(params), dt_(dt), method_(method) {}

  const Params& params() const { return params_; }
  /// Replaces the parameters (the MPC's parameter estimate, mpc_options.hpp
  /// estimate_parameters); not during a solve.
  void set_params(const Params& params) noexcept { params_ = params; }
  double dt() const { return dt_; }
  DiscreteMethod method() const { return method_; }

  // ---- optional constant external forces (the MPC's disturbance estimate) ----------------
  // Forces in the inertial frame on the payload and at each quadrotor's centre (model.hpp
  // ExternalForces, entering by virtual work), held constant in Cartesian space over every
  // step: step(), linearize() and the cache all use them, and the Jacobians stay exact
  // (model_jacobian.hpp: a constant Cartesian force changes the Jacobian through the rope
  // geometry, and the overload with ext takes that into account). Without a call, or after
  // clear_external_forces(), the model is the nominal one bit for bit.
  void set_external_forces(const ExternalForces<S>& ext) noexcept {
    ext_ = ext;
    has_ext_ = true;
  }
  void clear_external_forces() noexcept {
    ext_ = ExternalForces<S>{};
    has_ext_ = false;
  }
  bool has_external_forces() const noexcept { return has_ext_; }
  const ExternalForces<S>& external_forces() const noexcept { return ext_; }

  /// x_next = the discrete step from (x, u) (below the class, as the linearisations).
  void step(const StateVec& x, const InputVec& u, StateVec& x_next) const {
    step_for(x, u, dt_, x_next);
  }
  /// x_next after a step of length dt (> 0; not necessarily the model's period) by the same
  /// method and forces: the MPC's prediction over its compute latency (mpc.hpp).
  void step_for(const StateVec& x, const InputVec& u, double dt, StateVec& x_next) const;

  /// x_next and the exact Jacobians of step(): A = dx_next/dx, B = dx_next/du.
  void linearize(const StateVec& x, const InputVec& u, StateVec& x_next, StateMat& A,
                 InputMat& B) const {
    linearize_for(x, u, dt_, x_next, A, B);
  }
  /// The same for a step of length dt (> 0): a knot of a graded grid (knot_grid.hpp).
  void linearize_for(const StateVec& x, const InputVec& u, double dt, StateVec& x_next,
                     StateMat& A, InputMat& B) const {
    if (method_ == DiscreteMethod::kRk4) {
      linearize_rk4(x, u, dt, x_next, A, B);
      return;
    }
    LinearizationCache c;
    linearize_to_cache_for(x, u, dt, x_next, c);
    linearization_from_cache_for(c, dt, A, B);
  }
  /// Every member that depends on the period has a *_for form taking it (step_for,
  /// linearize_for, linearize_to_cache_for, linearization_from_cache_for, lq_products_for,
  /// lq_gradient_for); the plain form is the *_for form at dt(). The iLQR uses them on a
  /// graded knot grid (knot_grid.hpp, Ilqr::set_knot_grid).
  static constexpr bool kSupportsKnotPeriods = true;

  // ---- optional part of the contract: a compact linearisation cache ----------------------
  // A solver that keeps the linearisation of a whole trajectory (ilqr.hpp) stores, per knot,
  // a model-defined LinearizationCache instead of A and B when the model provides these
  // three members (and linearization_cacheable() is true), and rebuilds A, B from it:
  //   linearize(x, u, x+, A, B)  ==  linearize_to_cache(x, u, x+, c); linearization_from_cache(c, A, B)
  // bit for bit. For the semi-implicit Euler step the Jacobian is determined by the 13 x 28
  // acceleration Jacobian J = [Aq(:, 3..12)  Av(:, 3..12)  Bu] (the xi_P columns are zero):
  // 2,912 B per knot against 7,072 B for A and B. The RK4 step has no such structure
  // (linearization_cacheable() is false: the solver then stores A and B or relinearises).
  struct LinearizationCache {
    Eigen::Matrix<S, kNq, kNumAccelInputs> J;
  };
  bool linearization_cacheable() const { return method_ == DiscreteMethod::kSemiImplicitEuler; }

  /// x_next of the semi-implicit Euler step and its acceleration Jacobian into c.
  void linearize_to_cache(const StateVec& x, const InputVec& u, StateVec& x_next,
                          LinearizationCache& c) const {
    linearize_to_cache_for(x, u, dt_, x_next, c);
  }
  /// The same for a step of length dt (the Jacobian J does not depend on it; x_next does).
  void linearize_to_cache_for(const StateVec& x, const InputVec& u, double dt,
                              StateVec& x_next, LinearizationCache& c) const;  // below


  /// A, B of the semi-implicit Euler step from the acceleration Jacobian (see the top):
  ///   dqd+/dq = h Aq, dqd+/dqd = I + h Av, dq+/dq = I + h^2 Aq, dq+/dqd = h (I + h Av),
  ///   dqd+/du = h Bu, dq+/du = h^2 Bu.
  void linearization_from_cache(const LinearizationCache& c, StateMat& A, InputMat& B) const {
    linearization_from_cache_for(c, dt_, A, B);
  }
  void linearization_from_cache_for(const LinearizationCache& c, double dt, StateMat& A,
                                    InputMat& B) const {
    const S h = static_cast<S>(dt);
    constexpr int kR = kNq - 3;  // columns 3..12 of Aq and Av
    for (int i = 0; i < kNq; ++i) {
      for (int j = 0; j < kNq; ++j) {
        const S id = (i == j) ? S(1) : S(0);
        const S aq = j >= 3 ? c.J(i, j - 3) : S(0);
        const S av = j >= 3 ? c.J(i, kR + j - 3) : S(0);
        A(x_vel(i), x_pos(j)) = h * aq;
        A(x_vel(i), x_vel(j)) = id + h * av;
        A(x_pos(i), x_pos(j)) = id + h * h * aq;
        A(x_pos(i), x_vel(j)) = h * (id + h * av);
      }
      B.row(x_vel(i)) = h * c.J.row(i).template tail<kNu>();
      B.row(x_pos(i)) = (h * h) * c.J.row(i).template tail<kNu>();
    }
  }

  // ---- optional part of the contract: structured LQ products from the cache ---------------
  // A model with the cache may also provide, for a symmetric P (n x n) and p (n) given in its
  // product order (position k holds the state entry lq_index(k); the inputs follow the n
  // states unpermuted),
  //   lq_products(c, P, p, H, g):  H = [A B]^T P [A B]  ((n+m) x (n+m), exactly symmetric),
  //                                g = [A B]^T p
  //   lq_gradient(c, p, g):        g = [A B]^T p
  // with A, B, H, g in the same order. The iLQR backward pass uses them instead of forming A
  // and B (ilqr.hpp), and keeps P, p, the weights and the gains of a knot in that order (it
  // permutes the state error in and the gains out, 26 + 208 moves a knot, instead of
  // gathering P and scattering H, about 4,000 strided moves a knot). For the slung load the
  // order is the block order (q, qdot): P = [P11 P12; P21 P22] is four contiguous blocks. For
  // the semi-implicit Euler step, in that order, [A B] = L Z with
  //   L = [I  hI; 0  I],   Z = [I 0 0; 0 I 0] + [0; C],   C = h [Aq Av Bu] = h J
  // where C (13 x 34) is zero but in the 28 columns of J: those of q_3..q_12 (block-order
  // columns 3..12), qdot_3..qdot_12 and u (columns 16..33; the xi_P columns are zero by
  // translation invariance). With Pt = L^T P L = [P11, h P11 + P12; h P11 + P21,
  // h^2 P11 + h (P12 + P21) + P22] and Y = Pt(:, qdot) J' (26 x 28, J' = h J):
  //   H = [Pt 0; 0 0] + Yf + Yf^T + J'^T Y(qdot, :) placed in the active rows and columns,
  //   g = [L^T p; 0] + J'^T (L^T p)(qdot) in the active entries,
  // where Yf is Y placed in the active columns. Every term is a contiguous block product:
  // about 9,500 multiply-adds for Y and 7,100 for the lower block triangle of J'^T Y(qdot, :)
  // (the upper is its mirror), against 53,000 for the dense [A B]^T P [A B].
  using LqHessian = Eigen::Matrix<S, kNx + kNu, kNx + kNu>;
  using LqGradient = Eigen::Matrix<S, kNx + kNu, 1>;
  /// The state entry at position k (0 <= k < n) of the products' order: q, then qdot.
  static constexpr int lq_index(int k) { return k < kNq ? x_pos(k) : x_vel(k - kNq); }

  void lq_products(const LinearizationCache& c, const StateMat& P, const StateVec& p,
                   LqHessian& H, LqGradient& g) const {
    lq_products_for(c, dt_, P, p, H, g);
  }
  void lq_gradient(const LinearizationCache& c, const StateVec& p, LqGradient& g) const {
    lq_gradient_for(c, dt_, p, g);
  }
  /// The products of a knot of period dt (the cache's J is the same at any period).
  void lq_products_for(const LinearizationCache& c, double dt, const StateMat& P,
                       const StateVec& p, LqHessian& H, LqGradient& g) const {
    constexpr int n = kNq, na = kNumAccelInputs, nr = kNq - 3;
    const S h = static_cast<S>(dt);
    const auto P11 = P.template topLeftCorner<n, n>();
    const auto P12 = P.template topRightCorner<n, n>();
    const auto P22 = P.template bottomRightCorner<n, n>();
    // Pt(:, qdot) = [Pt12; Pt22] stacked (2n = 26 rows: one product of even height, which
    // vectorises fully, instead of two of 13). Pt22 entry (i, j) is summed in the same order
    // as (j, i), so with P == P^T it is exactly symmetric.
    Eigen::Matrix<S, 2 * n, n> Ptv;
    Ptv.template topRows<n>() = P12 + h * P11;
    Ptv.template bottomRows<n>() = (P22 + (h * h) * P11) + h * (P12 + P12.transpose());
    const Eigen::Matrix<S, n, na> C = h * c.J;
    Eigen::Matrix<S, 2 * n, na> Y;
    linalg::column_product(Ptv, C, Y);  // Pt(:, qdot) C: rows q, then rows qdot
    // [Pt 0; 0 0] + Yf + Yf^T: Y's columns added to the active columns (contiguous), its
    // transpose to the active rows. An entry with one active index gets one term, the same on
    // both sides of the diagonal; an entry with two gets two, summed in different orders on
    // the two sides, and the mirroring of the last step makes those exactly equal.
    H.template topLeftCorner<n, n>() = P11;
    H.template block<n, n>(0, n) = Ptv.template topRows<n>();
    H.template block<n, n>(n, 0) = Ptv.template topRows<n>().transpose();
    H.template block<n, n>(n, n) = Ptv.template bottomRows<n>();
    H.template block<2 * n, nr>(0, 3) += Y.template leftCols<nr>();
    H.template block<2 * n, nr>(0, n + 3) += Y.template middleCols<nr>(nr);
    H.template block<nr, 2 * n>(3, 0) += Y.template leftCols<nr>().transpose();
    H.template block<nr, 2 * n>(n + 3, 0) += Y.template middleCols<nr>(nr).transpose();
    H.template topRightCorner<2 * n, kNu>() = Y.template rightCols<kNu>();
    H.template bottomLeftCorner<kNu, 2 * n>() = Y.template rightCols<kNu>().transpose();
    H.template bottomRightCorner<kNu, kNu>().setZero();
    // + C^T Y(qdot, :) in the active rows and columns: the column groups of J (q_3..12,
    // qdot_3..12, u) sit at block-order columns 3, 16 and 26. The lower block triangle is
    // formed, each off-diagonal block's mirror copied over and each diagonal block's upper
    // triangle copied from its lower: every pair of active entries, and so H, is exactly
    // symmetric.
    const Eigen::Matrix<S, na, n> Yvt = Y.template bottomRows<n>().transpose();
    add_mirrored<nr, nr>(H, Yvt, C, 0, 0, 3, 3);
    add_mirrored<nr, nr>(H, Yvt, C, nr, 0, n + 3, 3);
    add_mirrored<kNu, nr>(H, Yvt, C, 2 * nr, 0, 2 * n, 3);
    add_mirrored<nr, nr>(H, Yvt, C, nr, nr, n + 3, n + 3);
    add_mirrored<kNu, nr>(H, Yvt, C, 2 * nr, nr, 2 * n, n + 3);
    add_mirrored<kNu, kNu>(H, Yvt, C, 2 * nr, 2 * nr, 2 * n, 2 * n);
    lq_gradient_for(c, dt, p, g);
  }

  void lq_gradient_for(const LinearizationCache& c, double dt, const StateVec& p,
                       LqGradient& g) const {
    constexpr int n = kNq, nr = kNq - 3;
    const S h = static_cast<S>(dt);
    g.template head<n>() = p.template head<n>();
    g.template segment<n>(n) = h * p.template head<n>() + p.template tail<n>();
    const Eigen::Matrix<S, kNumAccelInputs, 1> w =
        h * (c.J.transpose().lazyProduct(g.template segment<n>(n)));
    g.template segment<nr>(3) += w.template head<nr>();
    g.template segment<nr>(n + 3) += w.template segment<nr>(nr);
    g.template tail<kNu>() = w.template tail<kNu>();
  }

 private:
  /// H(r0.., c0..) += Yvt(a0.., :) C(:, b0..) (an R x Cn block of C^T Y(qdot, :), r0 >= c0),
  /// then the block's mirror (c0.., r0..) set to its transpose; a diagonal block (r0 == c0)
  /// gets its upper triangle from its lower.
  template <int R, int Cn, class Yt, class Cm>
  static void add_mirrored(LqHessian& H, const Yt& Yvt, const Cm& C, int a0, int b0, int r0,
                           int c0) {
    linalg::column_product_add(Yvt.template middleRows<R>(a0), C.template middleCols<Cn>(b0),
                               H.template block<R, Cn>(r0, c0));
    if (r0 != c0) {
      H.template block<Cn, R>(c0, r0) = H.template block<R, Cn>(r0, c0).transpose();
    } else {
      for (int j = 0; j < Cn; ++j)
        for (int i = j + 1; i < R; ++i) H(c0 + j, r0 + i) = H(r0 + i, c0 + j);
    }
  }

  /// RK4 step and its Jacobian by the chain rule through the stages (see the top). The
  /// stages are those of rk4_step(), operation for operation, so x_next equals step()'s.
  void linearize_rk4(const StateVec& x, const InputVec& u, double dt, StateVec& x_next,
                     StateMat& A, InputMat& B) const;  // below the class


  /// One RK4 stage: k = F(xs, u) exactly as rk4_step computes it (with the external forces
  /// when set) and the continuous Jacobians A_c, B_c there.
  void stage(const StateVec& xs, const InputVec& u, StateVec& k, StateMat& Ai,
             InputMat& Bi) const {
    VecQ<S> q, qd, qdd;
    split_state<StateVec, S>(xs, q, qd);
    AccelJacobian<S> J;
    if (has_ext_) {
      acceleration_jacobian<S>(params_, q, qd, u, ext_, qdd, J);
      dynamics<S>(params_, xs, u, ext_, k);
    } else {
      acceleration_jacobian<S>(params_, q, qd, u, qdd, J);
      dynamics<S>(params_, xs, u, k);
    }
    continuous_jacobians_from<S>(J, Ai, Bi);
  }

  Params params_;
  double dt_;
  DiscreteMethod method_;
  ExternalForces<S> ext_{};
  bool has_ext_ = false;
};

// step() and the two linearisations out of the class: not inline, so that with
// SLUNGLOAD_EXTERN_TEMPLATES (the end of this file; src/instances) a translation unit does not
// instantiate them (nor the model's dynamics under them) for the instances compiled once in
// the build's slungload_instances library.
template <typename S>
void BasicSlungLoadDiscrete<S>::step_for(const StateVec& x, const InputVec& u, double dt,
                                         StateVec& x_next) const {
  const S h = static_cast<S>(dt);
  if (method_ == DiscreteMethod::kRk4) {
    if (has_ext_)
      rk4_step<S>(params_, x, u, ext_, h, x_next);
    else
      rk4_step<S>(params_, x, u, h, x_next);
  } else if (has_ext_) {
    semi_implicit_euler_step<S>(params_, x, u, ext_, h, x_next);
  } else {
    semi_implicit_euler_step<S>(params_, x, u, h, x_next);
  }
}

template <typename S>
void BasicSlungLoadDiscrete<S>::linearize_to_cache_for(const StateVec& x, const InputVec& u,
                                                       double dt, StateVec& x_next,
                                                       LinearizationCache& c) const {
  const S h = static_cast<S>(dt);
  VecQ<S> q, qd, qdd;
  split_state<StateVec, S>(x, q, qd);
  if (has_ext_)
    acceleration_jacobian<S>(params_, q, qd, u, ext_, qdd, c.J);
  else
    acceleration_jacobian<S>(params_, q, qd, u, qdd, c.J);
  for (int i = 0; i < kNq; ++i) {
    const S qd_next = qd(i) + h * qdd(i);
    x_next(x_vel(i)) = qd_next;
    x_next(x_pos(i)) = q(i) + h * qd_next;
  }
}

template <typename S>
void BasicSlungLoadDiscrete<S>::linearize_rk4(const StateVec& x, const InputVec& u,
                                              double period, StateVec& x_next, StateMat& A,
                                              InputMat& B) const {
  constexpr int n = kNx, m = kNu;
  using Sens = Eigen::Matrix<S, n, n + m>;  // dk_i/d(x, u)
  const S dt = static_cast<S>(period);
  const S h2 = dt * S(0.5);
  StateVec k1, k2, k3, k4, xs;
  StateMat Ai;
  InputMat Bi;
  Sens K1, K2, K3, K4, D;  // D = d(stage point)/d(x, u)
  stage(x, u, k1, Ai, Bi);
  K1.template leftCols<n>() = Ai;
  K1.template rightCols<m>() = Bi;
  const auto next_stage = [&](const StateVec& k_prev, const Sens& K_prev, const S& c,
                              StateVec& k, Sens& K) {
    xs = x + c * k_prev;
    D = c * K_prev;
    D.template leftCols<n>().diagonal().array() += S(1);
    stage(xs, u, k, Ai, Bi);
    K.noalias() = Ai * D;
    K.template rightCols<m>() += Bi;
  };
  next_stage(k1, K1, h2, k2, K2);
  next_stage(k2, K2, h2, k3, K3);
  next_stage(k3, K3, dt, k4, K4);
  x_next = x + (dt / S(6)) * (k1 + S(2) * k2 + S(2) * k3 + k4);
  D = (dt / S(6)) * (K1 + S(2) * K2 + S(2) * K3 + K4);
  A = D.template leftCols<n>();
  A.diagonal().array() += S(1);
  B = D.template rightCols<m>();
}

/// The double-precision model (the host's default) and the single-precision one (firmware).
using SlungLoadDiscrete = BasicSlungLoadDiscrete<double>;
using SlungLoadDiscreteF = BasicSlungLoadDiscrete<float>;

}  // namespace slungload

#ifdef SLUNGLOAD_EXTERN_TEMPLATES
// The build's own targets (not consumers): the instances compiled once (src/instances).
namespace slungload {
extern template class BasicSlungLoadDiscrete<double>;
extern template class BasicSlungLoadDiscrete<float>;
}  // namespace slungload
#endif
