#pragma once
// Discrete algebraic Riccati equation (DARE) for the infinite-horizon LQR.
//
//   P = A^T P A - A^T P B (R + B^T P B)^-1 B^T P A + Q          A: N x N, B: N x M
//   K = (R + B^T P B)^-1 B^T P A   (M x N),   policy u = u_trim - K (x - x_ref)
//
// Method: structured doubling (SDA-1, Chu, Fan and Lin 2005), quadratically convergent:
//   A_0 = A,  G_0 = B R^-1 B^T,  H_0 = Q,  W_k = I + G_k H_k
//   A_{k+1} = A_k W_k^-1 A_k
//   G_{k+1} = G_k + A_k W_k^-1 G_k A_k^T
//   H_{k+1} = H_k + A_k^T H_k W_k^-1 A_k           H_k -> P,  |H_k - P| ~ rho(A - BK)^(2^(k+1))
// Each step costs one N x N LU and five N x N products, so a slow closed loop (rho close to 1,
// as with a 1 ms period) needs only log2 of the number of fixed-point sweeps.
//
// Before the doubling, the existence conditions of the stabilising solution are checked by the
// PBH test on the eigenvalues with |lambda| >= 1 - margin (clustered, see DareOptions):
//   stabilisable (A, B):         rank [A - lambda I, B]        = N
//   detectable   (A, Q^1/2):     rank [A - lambda I; Q^1/2]    = N
// The rank is decided from an upper bound of the smallest singular value of the pencil with
// both blocks normalised to unit Frobenius norm (Householder QR, then inverse iteration on R).
//
// The relative residual |P - Ric(P)|_F / |P|_F and the gain are computed with the shared
// Riccati step of riccati.hpp (riccati_q_function, riccati_gains, riccati_value at P).
//
// Fixed-size, no heap, no exceptions: all workspace lives in DareSolver (about 190 kB for
// N = 26, M = 8, so create it once at set-up, not in a control loop or a small stack).
#include <cmath>
#include <complex>
#include <limits>
#include <type_traits>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/QR>

#include "slungload/solvers/riccati.hpp"

namespace slungload {

enum class DareStatus {
  kOk = 0,
  kNotStabilizable,  ///< an eigenvalue with |lambda| >= 1 is uncontrollable: rank [A - lambda I, B] < N
  kNotDetectable,    ///< an eigenvalue with |lambda| >= 1 is unobservable: rank [A - lambda I; Q^1/2] < N
  kNoConvergence,    ///< doubling did not converge, residual too large, or eigenvalues failed
  kNonFinite,        ///< a NaN or infinity in the data or during the iteration
  kInvalidWeights,   ///< Q not symmetric positive semidefinite, or R not symmetric positive definite
};

inline const char* to_string(DareStatus s) {
  switch (s) {
    case DareStatus::kOk: return "ok";
    case DareStatus::kNotStabilizable: return "(A, B) not stabilizable";
    case DareStatus::kNotDetectable: return "(A, Q^1/2) not detectable";
    case DareStatus::kNoConvergence: return "no convergence";
    case DareStatus::kNonFinite: return "non-finite value";
    case DareStatus::kInvalidWeights: return "invalid weights (Q not PSD or R not PD)";
  }
  return "unknown";
}

template <typename S = double>
struct DareOptions {
  int max_iterations = 100;  ///< doubling steps (100 covers rho(A - BK) up to 1 - 1e-28)
  /// Stop when |H_{k+1} - H_k|_F <= tolerance |H_{k+1}|_F (or when it stagnates below 1e-8).
  S tolerance = S(1e-13);
  /// Report kNoConvergence if the final relative residual exceeds this.
  S residual_tolerance = S(1e-8);
  /// Run the PBH stabilisability / detectability checks (off: trust the caller, save ~0.1 ms).
  bool check_conditions = true;
  /// Eigenvalues with |lambda| >= 1 - unit_circle_margin are treated as not strictly stable.
  S unit_circle_margin = S(1e-8);
  /// Eigenvalues closer than this are one cluster, tested once at their mean (a defective
  /// eigenvalue of a Jordan block of size k is computed spread by ~eps^(1/k); its mean is
  /// accurate to ~eps). Use about 100 x the expected spread.
  S cluster_tolerance = S(1e-6);
  /// A normalised PBH pencil with smallest singular value <= this is rank deficient.
  S rank_tolerance = S(1e-8);
  /// Relative tolerance of the symmetry of Q and R and of the PSD test of Q.
  S symmetry_tolerance = S(1e-10);
};

template <int N, int M, typename S = double>
struct DareResult {
  DareStatus status = DareStatus::kNoConvergence;
  int iterations = 0;  ///< doubling steps taken
  S residual = std::numeric_limits<S>::quiet_NaN();  ///< |P - Ric(P)|_F / |P|_F
  /// For kNotStabilizable / kNotDetectable: the (cluster mean) eigenvalue that fails PBH.
  std::complex<S> failing_eigenvalue{S(0), S(0)};
  /// For the PBH failures: the normalised smallest-singular-value bound found there.
  S pbh_sigma = S(0);
  Eigen::Matrix<S, N, N> P = Eigen::Matrix<S, N, N>::Zero();  ///< stabilising solution
  Eigen::Matrix<S, M, N> K = Eigen::Matrix<S, M, N>::Zero();  ///< u = u_trim - K (x - x_ref)
};

/// DARE solver with all workspace preallocated. N states, M inputs.
template <int N, int M, typename S = double>
class DareSolver {
  // The doubling's tolerances (1e-13 relative increment, 1e-8 residual) and the PBH rank and
  // eigenvalue-cluster decisions sit below float's resolution (epsilon 1.2e-7; the Jordan
  // blocks of the position integrators spread computed eigenvalues by ~eps^(1/2) = 3e-4), so
  // a float DARE would return gains whose quality nothing checks. Design in double and cast:
  // Lqr<N, M, float>::set_design(K.cast<float>(), ...) or cast_design (lqr.hpp).
  static_assert(std::is_same<S, double>::value,
                "DareSolver needs double: design the LQR in double and cast it to float with "
                "cast_design (lqr.hpp)");

 public:
  using MatN = Eigen::Matrix<S, N, N>;
  using MatNM = Eigen::Matrix<S, N, M>;
  using MatMN = Eigen::Matrix<S, M, N>;
  using MatM = Eigen::Matrix<S, M, M>;
  using VecN = Eigen::Matrix<S, N, 1>;
  using VecM = Eigen::Matrix<S, M, 1>;
  using Complex = std::complex<S>;
  using Result = DareResult<N, M, S>;

  explicit DareSolver(const DareOptions<S>& options = DareOptions<S>()) noexcept
      : opt_(options) {
    zero_MN_.setZero();
    zero_N_.setZero();
    zero_M_.setZero();
  }

  const DareOptions<S>& options() const noexcept { return opt_; }
  void set_options(const DareOptions<S>& options) noexcept { opt_ = options; }

  /// Solves the DARE for (A, B, Q, R); fills out.P, out.K, out.residual, out.iterations.
  DareStatus solve(const MatN& A, const MatNM& B, const MatN& Q, const MatM& R,
                   Result& out) noexcept;  // defined below the class (the end of this file; src/instances)

  /// PBH stabilisability of (A, B) on |lambda| >= 1 - margin. On failure, *lambda (if given)
  /// receives the failing eigenvalue and *sigma the pencil's singular-value bound there.
  bool is_stabilizable(const MatN& A, const MatNM& B, Complex* lambda = nullptr,
                       S* sigma = nullptr) noexcept;

  /// PBH detectability of (A, C) with C = Q^1/2 (N x N, any square root factor).
  bool is_detectable(const MatN& A, const MatN& C, Complex* lambda = nullptr,
                     S* sigma = nullptr) noexcept;

 private:
  // ---- weights --------------------------------------------------------------------------
  // Checks finiteness, symmetry and definiteness; leaves Qs_ = sym(Q), C_ = Q^1/2 (when the
  // detectability check will need it), q_positive_definite_, G_ = B R^-1 B^T.
  DareStatus prepare_weights(const MatN& A, const MatNM& B, const MatN& Q, const MatM& R) {
    if (!A.allFinite() || !B.allFinite() || !Q.allFinite() || !R.allFinite())
      return DareStatus::kNonFinite;
    const S qscale = Q.cwiseAbs().maxCoeff();
    const S rscale = R.cwiseAbs().maxCoeff();
    if (!(rscale > S(0))) return DareStatus::kInvalidWeights;
    if ((Q - Q.transpose()).cwiseAbs().maxCoeff() > opt_.symmetry_tolerance * qscale ||
        (R - R.transpose()).cwiseAbs().maxCoeff() > opt_.symmetry_tolerance * rscale)
      return DareStatus::kInvalidWeights;
    Qs_ = S(0.5) * (Q + Q.transpose());
    Rs_ = S(0.5) * (R + R.transpose());
    llt_R_.compute(Rs_);
    if (llt_R_.info() != Eigen::Success) return DareStatus::kInvalidWeights;
    // G = B R^-1 B^T = (L^-1 B^T)^T (L^-1 B^T), symmetric PSD by construction.
    LiBt_ = B.transpose();
    llt_R_.matrixL().solveInPlace(LiBt_);
    G_.noalias() = LiBt_.transpose() * LiBt_;
    // Q >= 0 and its square root. Diagonal Q (the common case) needs no eigen-decomposition.
    bool diagonal = true;
    for (int j = 0; j < N && diagonal; ++j)
      for (int i = 0; i < N; ++i)
        if (i != j && Qs_(i, j) != S(0)) {
          diagonal = false;
          break;
        }
    if (diagonal) {
      const S dmin = Qs_.diagonal().minCoeff();
      if (dmin < S(0)) return DareStatus::kInvalidWeights;
      q_positive_definite_ = dmin > opt_.symmetry_tolerance * qscale && dmin > S(0);
      if (!q_positive_definite_) {
        C_.setZero();
        C_.diagonal() = Qs_.diagonal().cwiseSqrt();
      }
    } else {
      // Pivoted LDLT, Q = P^T L D L^T P: Q >= 0 iff D >= 0, and C = D^1/2 L^T P has
      // C^T C = Q (same null space). Cheaper to compile and run than an eigen-decomposition.
      // For a singular PSD Q round-off leaves tiny pivots of either sign, which Eigen may flag
      // as a failed factorisation; the test is therefore D >= -tol max|D| plus the
      // reconstruction C^T C = Q with D clamped at 0.
      ldlt_Q_.compute(Qs_);
      const auto& D = ldlt_Q_.vectorD();
      const S dmax = D.cwiseAbs().maxCoeff();
      if (D.minCoeff() < -opt_.symmetry_tolerance * dmax) return DareStatus::kInvalidWeights;
      q_positive_definite_ =
          ldlt_Q_.info() == Eigen::Success && D.minCoeff() > opt_.symmetry_tolerance * dmax;
      if (!q_positive_definite_) {
        C_ = ldlt_Q_.matrixU();
        C_ = C_ * ldlt_Q_.transpositionsP();
        for (int i = 0; i < N; ++i) {
          using std::sqrt;
          C_.row(i) *= D(i) > S(0) ? sqrt(D(i)) : S(0);
        }
        W_.noalias() = C_.transpose() * C_;
        if ((W_ - Qs_).norm() > opt_.symmetry_tolerance * nonzero_or_one(Qs_.norm()))
          return DareStatus::kInvalidWeights;
      }
    }
    return DareStatus::kOk;
  }

  // ---- PBH checks -----------------------------------------------------------------------
  DareStatus check_conditions(const MatN& A, const MatNM& B, Result& out) {
    if (!compute_spectrum(A)) return DareStatus::kNoConvergence;
    if (!pbh_stabilizable(A, B, &out.failing_eigenvalue, &out.pbh_sigma))
      return DareStatus::kNotStabilizable;
    // Q > 0 makes [A - lambda I; Q^1/2] full rank at every lambda.
    if (!q_positive_definite_ && !pbh_detectable(A, &out.failing_eigenvalue, &out.pbh_sigma))
      return DareStatus::kNotDetectable;
    return DareStatus::kOk;
  }

  // Eigenvalues of A grouped into clusters; cluster_mean_[0..num_clusters_) are the ones to
  // test (|mean| >= 1 - margin, Im(mean) >= 0: the conjugate cluster has the same rank).
  bool compute_spectrum(const MatN& A) {
    eig_.compute(A, /*computeEigenvectors=*/false);
    if (eig_.info() != Eigen::Success) return false;
    const auto& ev = eig_.eigenvalues();
    bool used[N];
    for (int i = 0; i < N; ++i) used[i] = false;
    num_clusters_ = 0;
    for (int i = 0; i < N; ++i) {
      if (used[i]) continue;
      Complex sum(S(0), S(0));
      int count = 0;
      for (int j = i; j < N; ++j) {
        if (!used[j] && std::abs(ev(j) - ev(i)) <= opt_.cluster_tolerance) {
          used[j] = true;
          sum += ev(j);
          ++count;
        }
      }
      const Complex mean = sum / S(count);
      if (mean.imag() < -opt_.cluster_tolerance) continue;
      if (std::abs(mean) < S(1) - opt_.unit_circle_margin) continue;
      cluster_mean_(num_clusters_++) = Complex(mean.real(), mean.imag() > S(0) ? mean.imag() : S(0));
    }
    return true;
  }

  bool pbh_stabilizable(const MatN& A, const MatNM& B, Complex* lambda, S* sigma) {
    // rank [A - l I, B] = N  <=>  [(A - l I)^H; B^H] ((N+M) x N) has full column rank.
    const S sb = nonzero_or_one(B.norm());
    X_.setZero();
    X_.template middleRows<M>(N) = B.transpose().template cast<Complex>() / Complex(sb, S(0));
    for (int c = 0; c < num_clusters_; ++c) {
      const Complex l = cluster_mean_(c);
      X_.template topRows<N>() = A.template cast<Complex>().adjoint();
      X_.template topRows<N>().diagonal().array() -= std::conj(l);
      const S sa = nonzero_or_one(X_.template topRows<N>().norm());
      X_.template topRows<N>() /= Complex(sa, S(0));
      if (rank_deficient(l, lambda, sigma)) return false;
    }
    return true;
  }

  bool pbh_detectable(const MatN& A, Complex* lambda, S* sigma) {
    // rank [A - l I; C] = N with C = Q^1/2 (2N x N).
    const S sc = nonzero_or_one(C_.norm());
    X_.setZero();
    X_.template middleRows<N>(N) = C_.template cast<Complex>() / Complex(sc, S(0));
    for (int c = 0; c < num_clusters_; ++c) {
      const Complex l = cluster_mean_(c);
      X_.template topRows<N>() = A.template cast<Complex>();
      X_.template topRows<N>().diagonal().array() -= l;
      const S sa = nonzero_or_one(X_.template topRows<N>().norm());
      X_.template topRows<N>() /= Complex(sa, S(0));
      if (rank_deficient(l, lambda, sigma)) return false;
    }
    return true;
  }

  // QR of the stacked pencil X_ (zero rows padding the shorter of the two cases) and the rank
  // decision; reports the eigenvalue and the bound when deficient.
  bool rank_deficient(const Complex& l, Complex* lambda, S* sigma) {
    qr_.compute(X_);
    const S s = min_singular_upper_bound(qr_.matrixQR());
    if (s > opt_.rank_tolerance) return false;
    if (lambda) *lambda = l;
    if (sigma) *sigma = s;
    return true;
  }

  // Upper bound of sigma_min(X) for X = QR (R: top N x N triangle of the packed QR), by
  // inverse iteration on R^H R:  |(R^H R)^-1 v| <= 1/sigma_min^2 for |v| = 1, so
  // |(R^H R)^-1 v|^-1/2 >= sigma_min, tight when v is the right singular vector.
  // sigma_min(R) <= min |R_ii| gives an immediate bound for exactly deficient pencils.
  template <typename Packed>
  S min_singular_upper_bound(const Packed& qr) {
    const auto R = qr.template topRows<N>().template triangularView<Eigen::Upper>();
    S bound = qr.diagonal().cwiseAbs().minCoeff();
    if (!(bound > opt_.rank_tolerance)) return bound;
    for (int i = 0; i < N; ++i) v_(i) = Complex(S(1) + S(i) / S(N), S(0));
    v_.normalize();
    for (int it = 0; it < 12; ++it) {
      R.adjoint().solveInPlace(v_);
      R.solveInPlace(v_);
      const S nz = v_.norm();
      if (!std::isfinite(nz)) return S(0);
      using std::sqrt;
      const S b = S(1) / sqrt(nz);
      const bool settled = std::abs(b - bound) <= S(1e-3) * bound;
      if (b < bound) bound = b;
      if (bound <= opt_.rank_tolerance || settled) break;
      v_ /= Complex(nz, S(0));
    }
    return bound;
  }

  static S nonzero_or_one(S v) { return v > S(0) ? v : S(1); }

  // ---- doubling -------------------------------------------------------------------------
  DareStatus doubling(const MatN& A, Result& out) {
    Ak_ = A;
    Gk_ = G_;
    Hk_ = Qs_;
    S prev_delta = std::numeric_limits<S>::infinity();
    for (int k = 1; k <= opt_.max_iterations; ++k) {
      W_.setIdentity();
      W_.noalias() += Gk_ * Hk_;
      lu_.compute(W_);
      X1_.noalias() = lu_.solve(Ak_);  // W^-1 A_k
      X2_.noalias() = lu_.solve(Gk_);  // W^-1 G_k
      // H_{k+1} = H_k + A_k^T (H_k W^-1 A_k); the increment is symmetric PSD.
      T_.noalias() = Hk_ * X1_;
      dH_.noalias() = Ak_.transpose() * T_;
      dH_ = S(0.5) * (dH_ + dH_.transpose()).eval();
      // G_{k+1} = G_k + A_k W^-1 G_k A_k^T
      T_.noalias() = Ak_ * X2_;
      Gk_.noalias() += T_ * Ak_.transpose();
      Gk_ = S(0.5) * (Gk_ + Gk_.transpose()).eval();
      // A_{k+1} = A_k W^-1 A_k
      T_.noalias() = Ak_ * X1_;
      Ak_ = T_;
      Hk_ += dH_;
      out.iterations = k;
      if (!Hk_.allFinite() || !Gk_.allFinite() || !Ak_.allFinite()) return DareStatus::kNonFinite;
      const S delta = dH_.norm() / nonzero_or_one(Hk_.norm());
      if (delta <= opt_.tolerance) return DareStatus::kOk;
      // Round-off floor: the increment stopped shrinking although it is already tiny.
      if (delta < S(1e-8) && delta >= prev_delta) return DareStatus::kOk;
      prev_delta = delta;
    }
    return DareStatus::kNoConvergence;
  }

  // ---- gain and residual with the shared Riccati step -----------------------------------
  DareStatus gain_and_residual(const MatN& A, const MatNM& B, Result& out) {
    out.P = Hk_;
    riccati_q_function<N, M, S>(A, B, out.P, zero_N_, Qs_, zero_MN_, Rs_, zero_N_, zero_M_, qf_,
                                rws_);
    const RiccatiStatus rs = riccati_gains<N, M, S>(qf_, S(0), Kr_, kr_, rws_);
    if (rs == RiccatiStatus::kNonFinite) return DareStatus::kNonFinite;
    if (rs != RiccatiStatus::kOk) return DareStatus::kNoConvergence;
    riccati_value<N, M, S>(qf_, Kr_, kr_, Pnext_, pnext_);
    out.K = -Kr_;  // riccati_gains: du = Kr dx; here u = u_trim - K dx
    out.residual = (Pnext_ - out.P).norm() / nonzero_or_one(out.P.norm());
    if (!std::isfinite(out.residual)) return DareStatus::kNonFinite;
    if (out.residual > opt_.residual_tolerance) return DareStatus::kNoConvergence;
    return DareStatus::kOk;
  }

  DareOptions<S> opt_;
  // weights
  MatN Qs_, C_, G_;
  MatM Rs_;
  MatMN LiBt_;
  Eigen::LLT<MatM> llt_R_;
  Eigen::LDLT<MatN> ldlt_Q_;
  bool q_positive_definite_ = false;
  // spectrum and PBH
  Eigen::EigenSolver<MatN> eig_;
  Eigen::Matrix<Complex, N, 1> cluster_mean_;
  int num_clusters_ = 0;
  static constexpr int kPencilRows = N + (M > N ? M : N);
  using Pencil = Eigen::Matrix<Complex, kPencilRows, N>;
  Pencil X_;  // [(A - l I)^H; B^H; 0] or [A - l I; C; 0]
  Eigen::HouseholderQR<Pencil> qr_;
  Eigen::Matrix<Complex, N, 1> v_;
  // doubling
  MatN Ak_, Gk_, Hk_, dH_, W_, X1_, X2_, T_;
  Eigen::PartialPivLU<MatN> lu_;
  // residual
  QFunction<N, M, S> qf_;
  RiccatiWorkspace<N, M, S> rws_;
  MatMN Kr_, zero_MN_;
  VecM kr_, zero_M_;
  VecN zero_N_, pnext_;
  MatN Pnext_;
};

// The heavy members out of the class: not inline, so that with SLUNGLOAD_EXTERN_TEMPLATES
// (the end of this file; src/instances) a translation unit does not instantiate them for
// the instance compiled once in the build's slungload_instances library.
template <int N, int M, typename S>
DareStatus DareSolver<N, M, S>::solve(const MatN& A, const MatNM& B, const MatN& Q,
                                      const MatM& R, Result& out) noexcept {
  out.iterations = 0;
  out.residual = std::numeric_limits<S>::quiet_NaN();
  out.failing_eigenvalue = Complex(S(0), S(0));
  out.pbh_sigma = S(0);
  out.status = prepare_weights(A, B, Q, R);
  if (out.status != DareStatus::kOk) return out.status;
  if (opt_.check_conditions) {
    out.status = check_conditions(A, B, out);
    if (out.status != DareStatus::kOk) return out.status;
  }
  out.status = doubling(A, out);
  if (out.status != DareStatus::kOk) return out.status;
  out.status = gain_and_residual(A, B, out);
  return out.status;
}

template <int N, int M, typename S>
bool DareSolver<N, M, S>::is_stabilizable(const MatN& A, const MatNM& B, Complex* lambda,
                                          S* sigma) noexcept {
  if (!compute_spectrum(A)) return false;
  return pbh_stabilizable(A, B, lambda, sigma);
}

template <int N, int M, typename S>
bool DareSolver<N, M, S>::is_detectable(const MatN& A, const MatN& C, Complex* lambda,
                                        S* sigma) noexcept {
  if (!compute_spectrum(A)) return false;
  C_ = C;
  return pbh_detectable(A, lambda, sigma);
}

/// One-call DARE with a temporary solver (its ~190 kB workspace lives on the caller's stack:
/// for set-up code on a desktop, not for embedded targets).
template <int N, int M, typename S>
inline DareStatus solve_dare(const Eigen::Matrix<S, N, N>& A, const Eigen::Matrix<S, N, M>& B,
                             const Eigen::Matrix<S, N, N>& Q, const Eigen::Matrix<S, M, M>& R,
                             DareResult<N, M, S>& out,
                             const DareOptions<S>& options = DareOptions<S>()) noexcept {
  DareSolver<N, M, S> solver(options);
  return solver.solve(A, B, Q, R, out);
}

}  // namespace slungload

#ifdef SLUNGLOAD_EXTERN_TEMPLATES
// The build's own targets (not consumers): the instance compiled once (src/instances).
namespace slungload {
extern template class DareSolver<26, 8, double>;  // kNx, kNu (state.hpp)
}  // namespace slungload
#endif
