#pragma once
// The one Riccati step shared by the LQR (finite horizon and the DARE's residual/gain) and
// the iLQR backward pass.
//
// At a knot with discrete linearisation x+ = A x + B u and a quadratic stage cost
//   l = 1/2 [x;u]^T [lxx lxu; lux luu] [x;u] + lx^T x + lu^T u
// and the next value function V+ = 1/2 x^T P+ x + p+^T x, the Q-function is
//   Qxx = lxx + A^T P+ A        Qux = lux + B^T P+ A        Quu = luu + B^T P+ B
//   Qx  = lx  + A^T p+          Qu  = lu  + B^T p+
// computed here as one product H = [A B]^T P+ [A B]. For any policy du = K dx + k the value
// function becomes
//   P = Qxx + K^T Quu K + K^T Qux + Qux^T K,   p = Qx + K^T Quu k + K^T Qu + Qux^T k
// and the unconstrained minimiser is K = -Quu^-1 Qux, k = -Quu^-1 Qu (Quu inverted by
// Gauss-Jordan, which is also the PD test; a failure is reported, never thrown).
#include <Eigen/Core>

#include "slungload/linalg/column_product.hpp"
#include "slungload/solvers/box_qp.hpp"

namespace slungload {

enum class RiccatiStatus {
  kOk = 0,
  kNotPositiveDefinite,  ///< Quu (+ regularisation) is not positive definite
  kNonFinite,            ///< a NaN or infinity appeared
};

inline const char* to_string(RiccatiStatus s) {
  switch (s) {
    case RiccatiStatus::kOk: return "ok";
    case RiccatiStatus::kNotPositiveDefinite: return "Quu not positive definite";
    case RiccatiStatus::kNonFinite: return "non-finite value";
  }
  return "unknown";
}

/// Q-function of one knot. N states, M inputs.
template <int N, int M, typename S = double>
struct QFunction {
  Eigen::Matrix<S, N, N> Qxx;
  Eigen::Matrix<S, M, N> Qux;
  Eigen::Matrix<S, M, M> Quu;
  Eigen::Matrix<S, N, 1> Qx;
  Eigen::Matrix<S, M, 1> Qu;
};

/// Preallocated scratch for riccati_q_function (keeps the big products off the stack frame
/// of the caller's loop and out of the heap).
template <int N, int M, typename S = double>
struct RiccatiWorkspace {
  Eigen::Matrix<S, N, N + M> AB;
  Eigen::Matrix<S, N, N + M> PAB;
  Eigen::Matrix<S, N + M, N + M> H;
  Eigen::Matrix<S, M, M> Quu_inv;  ///< (Quu + mu I)^-1 of the last riccati_gains
};

/// Q-function terms at one knot. lxx, lux, luu, lx, lu: stage cost; P_next, p_next: next value.
template <int N, int M, typename S, typename DA, typename DB>
inline void riccati_q_function(const Eigen::MatrixBase<DA>& A, const Eigen::MatrixBase<DB>& B,
                               const Eigen::Matrix<S, N, N>& P_next,
                               const Eigen::Matrix<S, N, 1>& p_next,
                               const Eigen::Matrix<S, N, N>& lxx,
                               const Eigen::Matrix<S, M, N>& lux,
                               const Eigen::Matrix<S, M, M>& luu,
                               const Eigen::Matrix<S, N, 1>& lx,
                               const Eigen::Matrix<S, M, 1>& lu, QFunction<N, M, S>& qf,
                               RiccatiWorkspace<N, M, S>& ws) {
  ws.AB.template leftCols<N>() = A;
  ws.AB.template rightCols<M>() = B;
  ws.PAB.noalias() = P_next * ws.AB;
  ws.H.noalias() = ws.AB.transpose() * ws.PAB;
  qf.Qxx = lxx + ws.H.template topLeftCorner<N, N>();
  qf.Qux = lux + ws.H.template bottomLeftCorner<M, N>();
  qf.Quu = luu + ws.H.template bottomRightCorner<M, M>();
  qf.Qx.noalias() = lx + A.transpose() * p_next;
  qf.Qu.noalias() = lu + B.transpose() * p_next;
}

/// Q-function terms from model-computed products H = [A B]^T P+ [A B] and g = [A B]^T p+
/// (the structured path of discrete.hpp's lq_products): the same Q-function as
/// riccati_q_function without forming A and B.
template <int N, int M, typename S>
inline void riccati_q_function_from_products(const Eigen::Matrix<S, N + M, N + M>& H,
                                             const Eigen::Matrix<S, N + M, 1>& g,
                                             const Eigen::Matrix<S, N, N>& lxx,
                                             const Eigen::Matrix<S, M, N>& lux,
                                             const Eigen::Matrix<S, M, M>& luu,
                                             const Eigen::Matrix<S, N, 1>& lx,
                                             const Eigen::Matrix<S, M, 1>& lu,
                                             QFunction<N, M, S>& qf) {
  qf.Qxx = lxx + H.template topLeftCorner<N, N>();
  qf.Qux = lux + H.template bottomLeftCorner<M, N>();
  qf.Quu = luu + H.template bottomRightCorner<M, M>();
  qf.Qx = lx + g.template head<N>();
  qf.Qu = lu + g.template tail<M>();
}

/// Unconstrained gains K = -(Quu + mu I)^-1 Qux, k = -(Quu + mu I)^-1 Qu, with the M x M
/// inverse by Gauss-Jordan (box_qp.hpp spd_inverse: its pivots are positive iff Quu + mu I is
/// PD, so it is also the PD test) and coefficient-based products: no blocked triangular solve
/// with 26 right-hand sides, whose Eigen kernel keeps a heap path a firmware cannot link.
template <int N, int M, typename S>
inline RiccatiStatus riccati_gains(const QFunction<N, M, S>& qf, S mu,
                                   Eigen::Matrix<S, M, N>& K, Eigen::Matrix<S, M, 1>& k,
                                   RiccatiWorkspace<N, M, S>& ws) {
  ws.Quu_inv = qf.Quu;
  ws.Quu_inv.diagonal().array() += mu;
  if (!spd_inverse<M, S>(ws.Quu_inv)) {
    return qf.Quu.allFinite() ? RiccatiStatus::kNotPositiveDefinite : RiccatiStatus::kNonFinite;
  }
  linalg::column_product(ws.Quu_inv, qf.Qux, K);
  K = -K;
  k.noalias() = -(ws.Quu_inv.lazyProduct(qf.Qu));
  if (!K.allFinite() || !k.allFinite()) return RiccatiStatus::kNonFinite;
  return RiccatiStatus::kOk;
}

/// Exact symmetrisation against round-off, P <- 1/2 (P + P^T), written as an explicit fill:
/// `P = 0.5 * (P + P.transpose())` is an aliased assignment in Eigen (the transpose is read
/// while P is being written, so the upper triangle becomes 0.75 P_ij + 0.25 P_ji). Here each
/// pair (i, j), i > j, is averaged once and written to both places, so P == P^T exactly.
template <typename S, int N>
inline void symmetrize_lower_to_upper(Eigen::Matrix<S, N, N>& P) {
  for (int j = 0; j < P.cols(); ++j)
    for (int i = j + 1; i < P.rows(); ++i) {
      const S v = S(0.5) * (P(i, j) + P(j, i));
      P(i, j) = v;
      P(j, i) = v;
    }
}

/// Value function for the policy du = K dx + k (valid for any K, k, e.g. box-clamped ones).
template <int N, int M, typename S>
inline void riccati_value(const QFunction<N, M, S>& qf, const Eigen::Matrix<S, M, N>& K,
                          const Eigen::Matrix<S, M, 1>& k, Eigen::Matrix<S, N, N>& P,
                          Eigen::Matrix<S, N, 1>& p) {
  // K^T Quu K + K^T Qux + Qux^T K = K^T G + G^T K with G = 1/2 Quu K + Qux: one m x n by
  // n x m product instead of two, and P(i, j) = sym(Qxx)(i, j) + (KtG(i, j) + KtG(j, i)) is
  // the same sum for (j, i), so P == P^T exactly. The two products by column_product
  // (linalg/column_product.hpp: the output column in registers, faster here than Eigen's
  // lazy product or its blocked GEMM), with K^T copied once so that its columns are contiguous.
  Eigen::Matrix<S, M, N> G = qf.Qux;
  const Eigen::Matrix<S, M, M> half_Quu = S(0.5) * qf.Quu;  // exact: a power of two
  linalg::column_product_add(half_Quu, K, G);
  const Eigen::Matrix<S, N, M> Kt = K.transpose();
  Eigen::Matrix<S, N, N> KtG;
  linalg::column_product(Kt, G, KtG);
  for (int j = 0; j < N; ++j)
    for (int i = 0; i < N; ++i)
      P(i, j) = S(0.5) * (qf.Qxx(i, j) + qf.Qxx(j, i)) + (KtG(i, j) + KtG(j, i));
  p = qf.Qx;
  const Eigen::Matrix<S, M, 1> w = qf.Quu.lazyProduct(k) + qf.Qu;
  p.noalias() += K.transpose().lazyProduct(w);
  p.noalias() += qf.Qux.transpose().lazyProduct(k);
}

/// One step of the expected-change (costate) recursion of the iLQR line search, at the knot
/// whose Q-function is qf and whose policy is du = K dx + alpha k (K may be clamped or
/// regularised, k may come from a box QP).
///
/// The exact change of the LQ model (x+ = A x + B u, cost of riccati_q_function) under that
/// policy is dJ(alpha) = alpha d1 + alpha^2 d2 with d1, d2 summed over the knots. The value
/// gradient of the backward pass splits as p = p0 + p1: p0 is the costate of the nominal
/// under the closed-loop feedback K alone (no feedforward), p1 the rest (driven by k):
///     Qu0 = lu + B^T p0+,   Qx0 = lx + A^T p0+,   p0 = Qx0 + K^T Qu0        (p0_N = p_N)
///     d1 += k^T Qu0,        d2 += k^T (Qu - Qu0) + 1/2 k^T Quu k
/// (Qu = lu + B^T p+ from qf, Quu unregularised). Tassa's  alpha sum k^T Qu
/// + alpha^2/2 sum k^T Quu k  is the special case p1 = 0, which holds only for unclamped,
/// unregularised gains. Call at t = N-1 .. 0 with p0 = p_N (the terminal gradient) before the
/// first call; p0 is updated in place to the knot's p0_t. This form takes ATp0 = A^T p0+ and
/// BTp0 = B^T p0+ (from a model's structured products); the next one forms them.
template <int N, int M, typename S>
inline void riccati_expected_change_from_products(const Eigen::Matrix<S, N, 1>& ATp0,
                                                  const Eigen::Matrix<S, M, 1>& BTp0,
                                                  const Eigen::Matrix<S, N, 1>& lx,
                                                  const Eigen::Matrix<S, M, 1>& lu,
                                                  const QFunction<N, M, S>& qf,
                                                  const Eigen::Matrix<S, M, N>& K,
                                                  const Eigen::Matrix<S, M, 1>& k,
                                                  Eigen::Matrix<S, N, 1>& p0, S& d1, S& d2) {
  const Eigen::Matrix<S, M, 1> Qu0 = lu + BTp0;
  p0 = lx + ATp0;
  p0.noalias() += K.transpose().lazyProduct(Qu0);
  d1 += k.dot(Qu0);
  d2 += k.dot(qf.Qu - Qu0) + S(0.5) * k.dot(qf.Quu * k);
}

/// riccati_expected_change with A^T p0+ and B^T p0+ formed here from A and B.
template <int N, int M, typename S, typename DA, typename DB>
inline void riccati_expected_change(const Eigen::MatrixBase<DA>& A,
                                    const Eigen::MatrixBase<DB>& B,
                                    const Eigen::Matrix<S, N, 1>& lx,
                                    const Eigen::Matrix<S, M, 1>& lu,
                                    const QFunction<N, M, S>& qf,
                                    const Eigen::Matrix<S, M, N>& K,
                                    const Eigen::Matrix<S, M, 1>& k,
                                    Eigen::Matrix<S, N, 1>& p0, S& d1, S& d2) {
  Eigen::Matrix<S, M, 1> BTp0;
  BTp0.noalias() = B.transpose().lazyProduct(p0);
  Eigen::Matrix<S, N, 1> ATp0;
  ATp0.noalias() = A.transpose().lazyProduct(p0);
  riccati_expected_change_from_products<N, M, S>(ATp0, BTp0, lx, lu, qf, K, k, p0, d1, d2);
}

}  // namespace slungload
