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
// and the unconstrained minimiser is K = -Quu^-1 Qux, k = -Quu^-1 Qu (Quu factored by LLT;
// a failed factorisation is reported, never thrown).
#include <Eigen/Cholesky>
#include <Eigen/Core>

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
  Eigen::LLT<Eigen::Matrix<S, M, M>> llt;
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

/// Unconstrained gains K = -(Quu + mu I)^-1 Qux, k = -(Quu + mu I)^-1 Qu.
template <int N, int M, typename S>
inline RiccatiStatus riccati_gains(const QFunction<N, M, S>& qf, S mu,
                                   Eigen::Matrix<S, M, N>& K, Eigen::Matrix<S, M, 1>& k,
                                   RiccatiWorkspace<N, M, S>& ws) {
  Eigen::Matrix<S, M, M> Quu = qf.Quu;
  Quu.diagonal().array() += mu;
  ws.llt.compute(Quu);
  if (ws.llt.info() != Eigen::Success) return RiccatiStatus::kNotPositiveDefinite;
  K = -ws.llt.solve(qf.Qux);
  k = -ws.llt.solve(qf.Qu);
  if (!K.allFinite() || !k.allFinite()) return RiccatiStatus::kNonFinite;
  return RiccatiStatus::kOk;
}

/// Value function for the policy du = K dx + k (valid for any K, k, e.g. box-clamped ones).
template <int N, int M, typename S>
inline void riccati_value(const QFunction<N, M, S>& qf, const Eigen::Matrix<S, M, N>& K,
                          const Eigen::Matrix<S, M, 1>& k, Eigen::Matrix<S, N, N>& P,
                          Eigen::Matrix<S, N, 1>& p) {
  const Eigen::Matrix<S, M, N> QuuK = qf.Quu * K;
  P = qf.Qxx;
  P.noalias() += K.transpose() * (QuuK + qf.Qux);
  P.noalias() += qf.Qux.transpose() * K;
  P = S(0.5) * (P + P.transpose());  // keep symmetric against round-off
  p = qf.Qx;
  p.noalias() += K.transpose() * (qf.Quu * k + qf.Qu);
  p.noalias() += qf.Qux.transpose() * k;
}

}  // namespace slungload
