#pragma once
// Fixed-size box-constrained QP of the control-limited iLQR (Tassa, Mansard & Todorov,
// "Control-limited differential dynamic programming", ICRA 2014, algorithm 1):
//
//   minimise   f(x) = 1/2 x^T H x + g^T x      x, g, lower, upper in R^M,  H (M x M) SPD
//   subject to lower <= x <= upper             (entries may be -inf / +inf)
//
// Projected Newton: at the current x (always inside the box),
//   grad    = g + H x
//   clamped = { i : (x_i = lower_i and grad_i > 0) or (x_i = upper_i and grad_i < 0) }
//   free    = complement of clamped
//   Newton step on the free set with the clamped entries held:
//     dx_f = -H_ff^-1 (g + H x_c)_f - x_f,   dx_c = 0        (x_c: x with the free entries zeroed)
//   projected Armijo line search  x+ = clamp(x + s dx),  f(x+) - f(x) >= armijo * s * grad^T dx
//   until the free gradient vanishes, every entry is clamped, or the improvement stalls.
// Before that, the unconstrained minimiser -H^-1 g is tried: if it is inside the box it is the
// solution (convex QP), which is the common case of an iLQR knot with no active bound.
//
// H_ff is inverted inside a full M x M matrix, H_mod = [H_ff 0; 0 I] (clamped rows and columns
// replaced by the identity, no permutation), so everything stays fixed size and allocation
// free: H_mod^-1 = [H_ff^-1 0; 0 I]. The inverse is formed by Gauss-Jordan elimination without
// pivoting (spd_inverse below): for a symmetric matrix its pivots are the LDL^T pivots, all
// positive iff the matrix is positive definite, so it doubles as the PD test. At M = 8 it is
// 64 column updates of one SIMD register each, several times faster than a Cholesky factor
// plus Eigen's blocked triangular solves with 26 right-hand sides. The final inverse is kept
// in the result: the iLQR gains of the free rows are K_f = -H_ff^-1 Qux_f
// (BoxQpResult::solve_free), the clamped rows are zero.
//
// No heap allocation, no exceptions: the outcome is a BoxQpStatus.
#include <cmath>
#include <limits>

#include <Eigen/Core>

namespace slungload {

enum class BoxQpStatus {
  kGradientSmall = 0,    ///< converged: the gradient on the free set is below tolerance
  kAllClamped,           ///< converged: every entry is on a bound, gradient pushing outwards
  kSmallImprovement,     ///< stopped: relative improvement below tolerance (x usable)
  kIterationLimit,       ///< stopped: iteration limit (x feasible, usable, not optimal)
  kStepTooSmall,         ///< stopped: projected line search found no decrease (x usable)
  kNotPositiveDefinite,  ///< failed: H restricted to the free set is not positive definite
  kNonFinite,            ///< failed: NaN or infinity in H, g or a computed quantity
  kInvalidBounds,        ///< failed: lower > upper or a NaN bound
};

inline const char* to_string(BoxQpStatus s) {
  switch (s) {
    case BoxQpStatus::kGradientSmall: return "free gradient below tolerance";
    case BoxQpStatus::kAllClamped: return "all entries clamped";
    case BoxQpStatus::kSmallImprovement: return "improvement below tolerance";
    case BoxQpStatus::kIterationLimit: return "iteration limit";
    case BoxQpStatus::kStepTooSmall: return "line search step too small";
    case BoxQpStatus::kNotPositiveDefinite: return "free Hessian not positive definite";
    case BoxQpStatus::kNonFinite: return "non-finite value";
    case BoxQpStatus::kInvalidBounds: return "invalid bounds";
  }
  return "unknown";
}

/// True when x is a feasible point the caller may use (converged or stopped early).
inline bool box_qp_usable(BoxQpStatus s) {
  return s == BoxQpStatus::kGradientSmall || s == BoxQpStatus::kAllClamped ||
         s == BoxQpStatus::kSmallImprovement || s == BoxQpStatus::kIterationLimit ||
         s == BoxQpStatus::kStepTooSmall;
}

template <typename S = double>
struct BoxQpOptions {
  int max_iterations = 100;
  /// Converged when ||grad_free||_inf <= gradient_tolerance * scale, with
  /// scale = max(||g||_inf, ||H x||_inf) (relative; the absolute floor is the smallest normal).
  S gradient_tolerance = S(1e-12);
  /// Stop when f decreased by less than this times |f| in one iteration.
  S relative_improvement_tolerance = S(1e-14);
  S step_factor = S(0.6);  ///< line-search step reduction
  S min_step = S(1e-22);   ///< smallest line-search step
  S armijo = S(0.1);       ///< sufficient-decrease fraction of the projected line search
};

/// In-place inverse of a symmetric positive definite M x M matrix by Gauss-Jordan elimination
/// without pivoting (column form). Returns false, leaving A partly overwritten, when a pivot
/// is not positive (A not PD) or not finite. Exact zeros of a block-diagonal A (after any
/// symmetric permutation) stay exact zeros.
template <int M, typename S>
inline bool spd_inverse(Eigen::Matrix<S, M, M>& A) {
  // Column form of in-place Gauss-Jordan (equal to the row form for symmetric A), pivot k:
  //   a_ik <- a_ik / p (i != k),  a_kk <- 1 / p,
  //   a_ij <- a_ij - a_kj a_ik / p,  a_kj <- -a_kj / p   (j != k).
  // Written as one column axpy a_j -= a_kj u with u = a_k / p except u_k = 1 + 1/p, which
  // yields a_kj - a_kj (1 + 1/p) = -a_kj / p in the same vector operation (no scalar store
  // into a column that is then reloaded whole: that stalls store-to-load forwarding).
  using Vec = Eigen::Matrix<S, M, 1>;
  for (int k = 0; k < M; ++k) {
    const S piv = A(k, k);
    if (!(piv > S(0)) || !std::isfinite(piv)) return false;
    const S inv = S(1) / piv;
    Vec u = A.col(k) * inv;
    u(k) = S(1) + inv;
    for (int j = 0; j < M; ++j) {
      if (j == k) continue;
      const S f = A(k, j);
      A.col(j) -= f * u;
    }
    u(k) = inv;
    A.col(k) = u;
  }
  return true;
}

/// Solution, active set and the final free-set inverse. Also serves as the workspace.
template <int M, typename S = double>
struct BoxQpResult {
  using Vec = Eigen::Matrix<S, M, 1>;
  using Mat = Eigen::Matrix<S, M, M>;
  Vec x;                            ///< solution (always inside the box unless failed)
  Eigen::Matrix<bool, M, 1> free;   ///< false for entries clamped at the solution
  int num_free = 0;
  S value = S(0);                   ///< f(x)
  BoxQpStatus status = BoxQpStatus::kInvalidBounds;
  int iterations = 0;
  int factorizations = 0;           ///< inversions of H_mod
  Mat Hinv;                         ///< H_mod^-1 = [H_ff^-1 0; 0 I] for `free`
  // scratch
  Vec grad, rhs, search, xc;

  /// out = H_ff^-1 rhs_f on the free rows and 0 on the clamped rows (rhs: M x C).
  /// Valid after a usable solve (for kAllClamped, out = 0). Hinv has EXACT zeros off its two
  /// blocks, so the free rows of Hinv rhs are H_ff^-1 rhs_f; the clamped rows are zeroed.
  template <typename DR, typename DO>
  void solve_free(const Eigen::MatrixBase<DR>& rhs_in, Eigen::MatrixBase<DO>& out) const {
    if (num_free == 0) {
      out.derived().setZero();
      return;
    }
    out.derived().noalias() = Hinv.lazyProduct(rhs_in.derived());
    for (int i = 0; i < M; ++i)
      if (!free(i)) out.row(i).setZero();
  }
};

namespace detail {
template <int M, typename S>
inline S box_qp_value(const Eigen::Matrix<S, M, M>& H, const Eigen::Matrix<S, M, 1>& g,
                      const Eigen::Matrix<S, M, 1>& x) {
  return x.dot(g) + S(0.5) * x.dot(H * x);
}

/// Inverts H_mod for the current free set. Returns false when H_ff is not PD.
template <int M, typename S>
inline bool box_qp_factor(const Eigen::Matrix<S, M, M>& H, BoxQpResult<M, S>& r) {
  r.Hinv = H;
  for (int i = 0; i < M; ++i) {
    if (r.free(i)) continue;
    r.Hinv.row(i).setZero();
    r.Hinv.col(i).setZero();
    r.Hinv(i, i) = S(1);
  }
  ++r.factorizations;
  return spd_inverse<M, S>(r.Hinv);
}

/// Clamped set from x and grad = g + H x (written into r.free, r.num_free).
/// Returns true when the set differs from the previous one.
template <int M, typename S>
inline bool box_qp_active_set(const Eigen::Matrix<S, M, 1>& lower,
                              const Eigen::Matrix<S, M, 1>& upper, BoxQpResult<M, S>& r) {
  bool changed = false;
  int nf = 0;
  for (int i = 0; i < M; ++i) {
    const bool clamped = (r.x(i) == lower(i) && r.grad(i) > S(0)) ||
                         (r.x(i) == upper(i) && r.grad(i) < S(0));
    changed = changed || (r.free(i) == clamped);
    r.free(i) = !clamped;
    nf += clamped ? 0 : 1;
  }
  r.num_free = nf;
  return changed;
}
}  // namespace detail

/// Solves the box QP from the warm start x0 (clamped into the box first; zero is a good
/// default). Writes everything into `r`; returns r.status.
template <int M, typename S, typename DH, typename Dg, typename Dl, typename Du, typename D0>
inline BoxQpStatus box_qp(const Eigen::MatrixBase<DH>& H_in, const Eigen::MatrixBase<Dg>& g_in,
                          const Eigen::MatrixBase<Dl>& lower_in,
                          const Eigen::MatrixBase<Du>& upper_in,
                          const Eigen::MatrixBase<D0>& x0, const BoxQpOptions<S>& opt,
                          BoxQpResult<M, S>& r) {
  using Vec = Eigen::Matrix<S, M, 1>;
  using Mat = Eigen::Matrix<S, M, M>;
  const Mat& H = H_in.derived();
  const Vec& g = g_in.derived();
  const Vec& lower = lower_in.derived();
  const Vec& upper = upper_in.derived();
  r.iterations = 0;
  r.factorizations = 0;
  r.num_free = M;
  r.free.setConstant(true);
  for (int i = 0; i < M; ++i) {
    if (!(lower(i) <= upper(i))) {  // also catches NaN
      r.status = BoxQpStatus::kInvalidBounds;
      return r.status;
    }
  }
  if (!H.allFinite() || !g.allFinite()) {
    r.status = BoxQpStatus::kNonFinite;
    return r.status;
  }
  // Fast path: the unconstrained minimiser -H^-1 g, when it lies in the box, is the solution
  // (the QP is convex); the free set is then everything and the factor is that of H.
  bool factored = detail::box_qp_factor<M, S>(H, r);  // all free: Hinv = H^-1
  if (factored) {
    r.x.noalias() = -(r.Hinv.lazyProduct(g));
    if ((r.x.array() >= lower.array()).all() && (r.x.array() <= upper.array()).all()) {
      r.iterations = 1;
      r.value = detail::box_qp_value<M, S>(H, g, r.x);
      r.status = r.x.allFinite() ? BoxQpStatus::kGradientSmall : BoxQpStatus::kNonFinite;
      return r.status;
    }
  }
  // Warm start, clamped; a NaN entry of x0 becomes the projection of 0.
  for (int i = 0; i < M; ++i) {
    const S xi = (x0(i) == x0(i)) ? S(x0(i)) : S(0);
    r.x(i) = std::min(std::max(xi, lower(i)), upper(i));
  }
  r.value = detail::box_qp_value<M, S>(H, g, r.x);
  const S tiny = std::numeric_limits<S>::min();
  S old_value = S(0);
  r.status = BoxQpStatus::kIterationLimit;
  for (int it = 0; it < opt.max_iterations; ++it) {
    r.iterations = it + 1;
    r.grad.noalias() = H * r.x;
    const S scale = std::max(std::max(g.template lpNorm<Eigen::Infinity>(),
                                      r.grad.template lpNorm<Eigen::Infinity>()),
                             tiny);
    r.grad += g;
    const bool changed = detail::box_qp_active_set<M, S>(lower, upper, r);
    if (r.num_free == 0) {
      r.status = BoxQpStatus::kAllClamped;
      return r.status;
    }
    if (changed || !factored) {
      if (!detail::box_qp_factor<M, S>(H, r)) {
        r.status = BoxQpStatus::kNotPositiveDefinite;
        return r.status;
      }
      factored = true;
    }
    S gfree = S(0);
    for (int i = 0; i < M; ++i)
      if (r.free(i)) gfree = std::max(gfree, std::abs(r.grad(i)));
    if (gfree <= opt.gradient_tolerance * scale) {
      r.status = BoxQpStatus::kGradientSmall;
      return r.status;
    }
    if (it > 0 && (old_value - r.value) < opt.relative_improvement_tolerance * std::abs(old_value)) {
      r.status = BoxQpStatus::kSmallImprovement;
      break;
    }
    old_value = r.value;
    // Newton step on the free set: rhs = g + H x_c (free rows), solve, subtract x_f.
    r.xc = r.x;
    for (int i = 0; i < M; ++i)
      if (r.free(i)) r.xc(i) = S(0);
    r.rhs.noalias() = H * r.xc;
    r.rhs += g;
    for (int i = 0; i < M; ++i)
      if (!r.free(i)) r.rhs(i) = S(0);
    r.xc.noalias() = r.Hinv.lazyProduct(r.rhs);
    for (int i = 0; i < M; ++i) r.search(i) = r.free(i) ? (-r.xc(i) - r.x(i)) : S(0);
    const S sdotg = r.search.dot(r.grad);
    if (!(sdotg < S(0))) {
      if (!std::isfinite(sdotg)) {
        r.status = BoxQpStatus::kNonFinite;
        return r.status;
      }
      r.status = BoxQpStatus::kStepTooSmall;  // no descent left along the Newton direction
      break;
    }
    // Projected Armijo line search.
    S step = S(1);
    bool accepted = false;
    S vc = S(0);
    while (step >= opt.min_step) {
      r.xc = (r.x + step * r.search).cwiseMax(lower).cwiseMin(upper);
      vc = detail::box_qp_value<M, S>(H, g, r.xc);
      if ((vc - r.value) / (step * sdotg) >= opt.armijo) {
        accepted = true;
        break;
      }
      step *= opt.step_factor;
    }
    if (!accepted) {
      r.status = BoxQpStatus::kStepTooSmall;
      break;
    }
    r.x = r.xc;
    r.value = vc;
  }
  // Stopped without a converged test: make free set and factor consistent with the final x.
  r.grad.noalias() = H * r.x;
  r.grad += g;
  detail::box_qp_active_set<M, S>(lower, upper, r);
  if (r.num_free > 0 && !detail::box_qp_factor<M, S>(H, r)) {
    r.status = BoxQpStatus::kNotPositiveDefinite;
  }
  if (!r.x.allFinite()) r.status = BoxQpStatus::kNonFinite;
  return r.status;
}

}  // namespace slungload
