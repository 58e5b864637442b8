#pragma once
// Iterative LQR (Li & Todorov 2004; section 3 of the paper) with the input bounds inside the
// optimisation (control-limited iLQR, Tassa, Mansard & Todorov 2014), for any discrete model D
// of the linearisation contract of discrete.hpp (n = D::kStates, m = D::kInputs).
//
// Problem, horizon N (N controls u_0..u_{N-1}, N+1 states x_0..x_N, x_0 given):
//   minimise  J = sum_{t=0}^{N-1} [ 1/2 e_t^T Q e_t + 1/2 du_t^T R du_t ] + 1/2 e_N^T Qf e_N
//   e_t = x_t - xref_t (n),  du_t = u_t - uref_t (m),  x_{t+1} = D.step(x_t, u_t),
//   u_min <= u_t <= u_max (optional; entries may be infinite).
// On a graded knot grid (set_knot_grid, knot_grid.hpp) the step of knot t is the model's at
// the period h_t and its stage cost is weighted by w_t = h_t / h_f; a uniform grid (the
// default) is the above bit for bit.
//
// One iteration:
//  1. Backward pass, t = N-1 .. 0, starting from V_N = 1/2 e^T Qf e (P = Qf, p = Qf e_N):
//       (A_t, B_t) = D.linearize(x_t, u_t)       (n x n, n x m), once per trajectory: with
//                    cache_linearization the backward pass keeps the model's compact cache
//                    (D::LinearizationCache, discrete.hpp) or A_t, B_t, so a pass redone after
//                    a rejected line search or a larger mu does not linearise again
//       Q-function by riccati_q_function with lxx = Q, lux = 0, luu = R, lx = Q e_t, lu = R du_t
//       regularised Hessians (IlqrRegularization, ilqr_types.hpp), with s the scale:
//         control: Huu = Quu + mu s I,  Hux = Qux          s = max(1, max_i |Quu_ii|)
//         state:   Huu = Quu + mu s B^T B, Hux = Qux + mu s B^T A   (P+ + mu s I, Tassa 2012 eq. 10)
//                                                          s = max(1, max_i |P+_ii|)
//       bounded:   k_t = argmin 1/2 k^T Huu k + Qu^T k  s.t. u_min - u_t <= k <= u_max - u_t
//                  (box_qp, warm-started from the previous k_t); K_t = -Huu_ff^-1 Hux_f
//                  on the free rows, 0 on the clamped rows (Tassa et al. 2014)
//       unbounded: K_t = -Huu^-1 Hux, k_t = -Huu^-1 Qu (riccati_gains: Gauss-Jordan inverse)
//       V_t by riccati_value (exact for the clamped policy, with the unregularised Quu)
//       expected change of the LQ model under du = K dx + alpha k by riccati_expected_change
//       (riccati.hpp): dJ(alpha) = alpha d1 + alpha^2 d2, exact for clamped and regularised
//       gains. A pass whose -dJ(1) is negative beyond round-off (the LQ model predicts an
//       increase) is treated as failed: mu is raised and the pass redone; at mu_max the solve
//       ends with kPredictedIncrease.
//     With bounds, the first `unconstrained_warmup` iterations use riccati_gains instead of the
//     box QP (see IlqrOptions).
//  2. Forward pass with feedback, alpha = 1, beta, beta^2, ...:
//       xh_0 = x_0,  uh_t = clamp(u_t + alpha k_t + K_t (xh_t - x_t)),  xh_{t+1} = D.step(xh_t, uh_t)
//       accepted when  J - Jh > 0  and  J - Jh >= c (-dJ(alpha))  (Armijo on the expected decrease).
//  3. Levenberg-Marquardt regularisation mu on Quu (schedule of Tassa, Erez & Todorov 2012):
//       raise:  dmu = max(dmu f, f),   mu = max(mu dmu, mu_min)     (Quu not PD or no step accepted)
//       lower:  dmu = min(dmu / f, 1/f), mu = mu dmu, 0 below mu_min (after an accepted step)
//  Converged when, after a backward pass, any of: the relative feedforward
//  ff = max_t ||k_t||_inf / (1 + ||u_t||_inf) <= feedforward_tolerance (and mu <= convergence_mu_max);
//  |dJ(1)| <= cost_tolerance |J|; or the previous step was a full step (alpha = 1) that
//  decreased J by less than cost_tolerance |J|. The last two count only with
//  ff <= converged_feedforward_max, so a converged status always stands beside a small
//  feedforward (IlqrSolveStats::final_feedforward_norm). Every exit leaves gains K_t from a
//  backward pass at the returned trajectory (x*, u*), except kIterationLimit with
//  refresh_gains = false.
//
// Stage constraints c(x_t, u_t) <= 0 (constraints.hpp; add_constraint): an augmented
// Lagrangian around the iteration above. Every rollout adds phi(c) of each row to the cost,
// the backward pass adds its gradient to lx, lu and its Gauss-Newton Hessian to the
// Q-function, and solve() runs up to constraints.max_outer_updates inner solves (each the
// iteration above with its own max_iterations budget, extended once by
// constraints.extra_iterations when a row is still violated by more than
// constraints.extra_iteration_violation at its end), updating the multipliers and
// penalties after each:
//   converged inner solve and max c <= tolerance   -> kConverged
//   budget of updates used, inner converged         -> kConstraintsViolated (c > tolerance)
//   budget used, inner at its iteration limit        -> the inner status
// The multipliers and penalties persist between solves (a warm start, as the controls do);
// shift_constraint_state() moves them with a receding horizon (the MPC), reset_multipliers()
// clears them. Without constraints nothing of this runs.
//
// Scalar: the model's (Model::StateVec::Scalar, double or float); every vector, matrix and cost
// is in it; options and statistics are double (ilqr_options_for<S> raises the tolerances that
// sit below float's resolution).
// Storage (storage.hpp): DynamicStorage allocates once in the constructor or reserve(N);
// StaticStorage<K> holds every array inside the object (no heap at all, horizons up to K).
// solve() performs no heap allocation, throws nothing and does no I/O. Per knot: x, x_trial,
// xref (n each), u, u_trial, uref, k (m each), K (m x n): bytes_per_knot() =
// sizeof(S) (3n + 4m + mn) = 2544 B in double (1272 B in float) for n = 26, m = 8; plus the
// stage constraints' c, c_trial, lambda, rho (4 kMaxConstraintRows sizeof(S) = 256 B in
// double, held whether or not a constraint is added); plus, with cache_linearization,
// cache_bytes_per_knot(): the model's LinearizationCache (2912 B in double for the
// semi-implicit Euler slung load) or A and B (8 n (n + m) = 7072 B in double).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "slungload/solvers/box_qp.hpp"
#include "slungload/solvers/constraints.hpp"
#include "slungload/solvers/ilqr_types.hpp"
#include "slungload/solvers/knot_grid.hpp"
#include "slungload/solvers/riccati.hpp"
#include "slungload/solvers/parallel_for.hpp"
#include "slungload/solvers/storage.hpp"

namespace slungload {

namespace detail {
/// Whether a model of the linearisation contract offers the compact cache (discrete.hpp).
template <class M, class = void>
struct HasLinearizationCache : std::false_type {};
template <class M>
struct HasLinearizationCache<M, std::void_t<typename M::LinearizationCache>> : std::true_type {};
struct NoLinearizationCache {};
/// Whether the model also offers the structured products lq_products / lq_gradient.
template <class M, class = void>
struct HasLqProducts : std::false_type {};
template <class M>
struct HasLqProducts<M, std::void_t<typename M::LqHessian, typename M::LqGradient>>
    : std::true_type {};
/// Whether the model evaluates the contract at a period of the caller's (discrete.hpp
/// kSupportsKnotPeriods: step_for and the *_for linearisations), for a graded knot grid.
template <class M, class = void>
struct SupportsKnotPeriods : std::false_type {};
template <class M>
struct SupportsKnotPeriods<M, std::enable_if_t<M::kSupportsKnotPeriods>> : std::true_type {};
template <class M, bool = HasLinearizationCache<M>::value>
struct LinearizationCacheOf {
  using type = NoLinearizationCache;
};
template <class M>
struct LinearizationCacheOf<M, true> {
  using type = typename M::LinearizationCache;
};
}  // namespace detail

/// The options of `o` for the scalar S: the tolerances that sit below S's resolution are
/// raised to a small multiple of its epsilon (for double nothing changes; for float the
/// cost and feedforward tolerances become ~1e-5, the box QP's gradient tolerance ~2e-6).
template <typename S>
inline IlqrOptions ilqr_options_for(IlqrOptions o = IlqrOptions{}) {
  const double eps = static_cast<double>(std::numeric_limits<S>::epsilon());
  o.cost_tolerance = std::max(o.cost_tolerance, 100.0 * eps);
  o.feedforward_tolerance = std::max(o.feedforward_tolerance, 100.0 * eps);
  o.box_qp.gradient_tolerance = std::max(o.box_qp.gradient_tolerance, 16.0 * eps);
  o.box_qp.relative_improvement_tolerance =
      std::max(o.box_qp.relative_improvement_tolerance, 4.0 * eps);
  return o;
}

/// Model: a discrete model of the contract (discrete.hpp) in its scalar (Model::StateVec's:
/// double or float; every vector, matrix and cost of the solver is in it, the options and the
/// statistics are double). Storage: DynamicStorage or StaticStorage<K> (storage.hpp). Clock:
/// what times the statistics (a firmware passes its cycle counter).
template <class Model, class Storage = DynamicStorage, class Clock = std::chrono::steady_clock>
class Ilqr {
 public:
  static constexpr int kN = Model::kStates;
  static constexpr int kM = Model::kInputs;
  using Scalar = typename Model::StateVec::Scalar;
  using StateVec = Eigen::Matrix<Scalar, kN, 1>;
  using InputVec = Eigen::Matrix<Scalar, kM, 1>;
  using StateMat = Eigen::Matrix<Scalar, kN, kN>;
  using InputMat = Eigen::Matrix<Scalar, kN, kM>;   ///< B (n x m), as in the contract
  using InputWeight = Eigen::Matrix<Scalar, kM, kM>;
  using GainMat = Eigen::Matrix<Scalar, kM, kN>;
  static_assert(std::is_floating_point<Scalar>::value, "the model's scalar: float or double");
  static_assert(std::is_same<typename Model::StateVec, StateVec>::value, "StateVec: n x 1");
  static_assert(std::is_same<typename Model::InputVec, InputVec>::value, "InputVec: m x 1");
  static_assert(std::is_same<typename Model::StateMat, StateMat>::value, "StateMat: n x n");
  static_assert(std::is_same<typename Model::InputMat, InputMat>::value, "InputMat: n x m");
  /// Largest horizon (0: any, DynamicStorage).
  static constexpr int kMaxKnots = Storage::kMaxKnots;
  static constexpr bool kHasCompactCache = detail::HasLinearizationCache<Model>::value;
  using CompactCache = typename detail::LinearizationCacheOf<Model>::type;
  static constexpr bool kHasLqProducts = kHasCompactCache && detail::HasLqProducts<Model>::value;
  using LqHessian = Eigen::Matrix<Scalar, kN + kM, kN + kM>;
  using LqGradient = Eigen::Matrix<Scalar, kN + kM, 1>;
  using Constraint = StageConstraint<Model>;
  using ConstraintVec = Eigen::Matrix<Scalar, kMaxConstraintRows, 1>;
  using ConstraintEval = typename Constraint::Rows;

  /// How the linearisation along the trajectory is kept between backward passes.
  enum class CacheMode { kNone = 0, kCompact, kFull };

  /// Bytes of per-knot storage (x, x_trial, xref, u, u_trial, uref, k, K).
  static constexpr std::size_t bytes_per_knot() {
    return 3 * sizeof(StateVec) + 4 * sizeof(InputVec) + sizeof(GainMat);
  }

  /// Q = Qf = I, R = I, no bounds, zero references and controls. horizon > 0 reserves.
  explicit Ilqr(const Model& model, int horizon = 0,
                const IlqrOptions& options = ilqr_options_for<Scalar>())
      : model_(model), options_(options), options_valid_(valid(options)) {
    box_qp_options_ = box_qp_options(options_);
    Q_.setIdentity();
    Qf_.setIdentity();
    R_.setIdentity();
    q_diag_.setOnes();
    qf_diag_.setOnes();
    r_diag_.setOnes();
    lux_zero_.setZero();
    set_product_order_weights();
    if constexpr (detail::SupportsKnotPeriods<Model>::value) grid_ = KnotGrid::uniform(model_.dt());
    u_min_.setConstant(-std::numeric_limits<Scalar>::infinity());
    u_max_.setConstant(std::numeric_limits<Scalar>::infinity());
    x0_.setZero();
    reserve_stats();
    if (horizon > 0) reserve(horizon);
  }

  // ---- set-up (may allocate) ----------------------------------------------------------------

  /// Allocates every per-knot array for N knots (N controls, N+1 states) and resets
  /// references, controls and gains to zero. Returns false (and empties the arrays) for N < 1
  /// or, with StaticStorage<K>, N > K.
  bool reserve(int N) {
    ++revision_;
    horizon_ = N > 0 && (kMaxKnots == 0 || N <= kMaxKnots) ? N : 0;
    cached_from_ = horizon_;
    const std::size_t ns = static_cast<std::size_t>(horizon_ + (horizon_ > 0 ? 1 : 0));
    const std::size_t nu = static_cast<std::size_t>(horizon_);
    x_.assign(ns, StateVec::Zero());
    x_trial_.assign(ns, StateVec::Zero());
    xref_.assign(ns, StateVec::Zero());
    u_.assign(nu, InputVec::Zero());
    u_trial_.assign(nu, InputVec::Zero());
    uref_.assign(nu, InputVec::Zero());
    k_.assign(nu, InputVec::Zero());
    K_.assign(nu, GainMat::Zero());
    c_.assign(nu, ConstraintVec::Zero());
    c_trial_.assign(nu, ConstraintVec::Zero());
    lambda_.assign(nu, ConstraintVec::Zero());
    rho_.assign(nu, ConstraintVec::Constant(penalty_init()));
    allocate_cache();
    cost_ = Scalar(0);
    stats_ = IlqrSolveStats{};
    return horizon_ > 0;
  }

  int horizon() const { return horizon_; }
  /// Bytes held by the per-knot arrays (including the linearisation cache): on the heap
  /// with DynamicStorage, inside the object with StaticStorage (whose arrays all have the
  /// capacity of K knots).
  std::size_t memory_bytes() const {
    return (x_.capacity() + x_trial_.capacity() + xref_.capacity()) * sizeof(StateVec) +
           (u_.capacity() + u_trial_.capacity() + uref_.capacity() + k_.capacity()) *
               sizeof(InputVec) +
           K_.capacity() * sizeof(GainMat) +
           (c_.capacity() + c_trial_.capacity() + lambda_.capacity() + rho_.capacity()) *
               sizeof(ConstraintVec) +
           compact_cache_.capacity() * sizeof(CompactCache) +
           A_cache_.capacity() * sizeof(StateMat) + B_cache_.capacity() * sizeof(InputMat);
  }
  /// Heap bytes held (0 with StaticStorage).
  std::size_t heap_bytes() const {
    return x_.heap_bytes() + x_trial_.heap_bytes() + xref_.heap_bytes() + u_.heap_bytes() +
           u_trial_.heap_bytes() + uref_.heap_bytes() + k_.heap_bytes() + K_.heap_bytes() +
           compact_cache_.heap_bytes() + A_cache_.heap_bytes() + B_cache_.heap_bytes() +
           c_.heap_bytes() + c_trial_.heap_bytes() + lambda_.heap_bytes() +
           rho_.heap_bytes() + iter_stats_.heap_bytes();
  }
  /// The cache in use (decided by reserve() / set_options() from the options and the model).
  CacheMode cache_mode() const { return cache_mode_; }
  /// Bytes of linearisation cache per knot in the current mode.
  std::size_t cache_bytes_per_knot() const {
    return cache_mode_ == CacheMode::kCompact ? sizeof(CompactCache)
           : cache_mode_ == CacheMode::kFull  ? sizeof(StateMat) + sizeof(InputMat)
                                              : 0;
  }

  /// Options (resizes the iteration log if max_iterations grew). Returns false (and keeps
  /// the previous options) if invalid; invalid constructor options make solve() return
  /// kInvalidInput.
  bool set_options(const IlqrOptions& o) {
    if (!valid(o)) return false;
    options_ = o;
    box_qp_options_ = box_qp_options(o);
    options_valid_ = true;
    reserve_stats();
    allocate_cache();
    return true;
  }
  const IlqrOptions& options() const { return options_; }
  /// Changes only the iteration budget and the multiplier updates of the next solves (no
  /// storage is touched: nothing allocates; iterations past the log's size are counted, not
  /// logged). The MPC's cold start uses it. Returns false for a budget set_options refuses.
  bool set_budget(int max_iterations, int max_outer_updates) noexcept {
    if (max_iterations < 0 || max_outer_updates < 1) return false;
    options_.max_iterations = max_iterations;
    options_.constraints.max_outer_updates = max_outer_updates;
    return true;
  }

  /// The knots' periods (knot_grid.hpp): a graded grid evaluates knot t's step and
  /// linearisation at grid.period(t) (the model's *_for forms) and scales its stage cost by
  /// grid.stage_weight(t); the terminal cost is not scaled. A uniform grid (the default)
  /// is the model's own period at every knot, bit for bit as without a grid. Returns false
  /// (keeping the grid) when the grid is invalid, its fine period is not the model's
  /// (relative 1e-9), or it is graded and the model has no *_for forms. Not during a solve;
  /// the next solve relinearises every knot.
  bool set_knot_grid(const KnotGrid& grid) {
    if (!grid.valid()) return false;
    if (grid.graded()) {
      if constexpr (detail::SupportsKnotPeriods<Model>::value) {
        const double h = model_.dt();
        if (!(std::abs(grid.fine_dt - h) <= 1e-9 * h)) return false;
      } else {
        return false;
      }
    }
    grid_ = grid;
    graded_ = grid.graded();
    cached_from_ = horizon_;
    return true;
  }
  const KnotGrid& knot_grid() const noexcept { return grid_; }
  /// Whether the knots' periods differ (a graded grid is set).
  bool graded() const noexcept { return graded_; }

  /// Weights Q, Qf (n x n) and R (m x m). Returns false unless all are finite and symmetric and
  /// R is positive definite (Q, Qf >= 0 is the caller's responsibility). Diagonal weights (as
  /// from weights.hpp) switch the cost terms to element-wise products.
  bool set_weights(const StateMat& Q, const InputWeight& R, const StateMat& Qf) {
    if (!Q.allFinite() || !R.allFinite() || !Qf.allFinite()) return false;
    if (!symmetric(Q) || !symmetric(Qf) || !symmetric(R)) return false;
    Eigen::LLT<InputWeight> llt(R);
    if (llt.info() != Eigen::Success) return false;
    Q_ = Q;
    R_ = R;
    Qf_ = Qf;
    diagonal_weights_ = Q.isDiagonal(0.0) && R.isDiagonal(0.0) && Qf.isDiagonal(0.0);
    q_diag_ = Q.diagonal();
    qf_diag_ = Qf.diagonal();
    r_diag_ = R.diagonal();
    set_product_order_weights();
    return true;
  }
  const StateMat& state_weight() const { return Q_; }
  const InputWeight& input_weight() const { return R_; }
  const StateMat& terminal_weight() const { return Qf_; }

  /// Box bounds on every u_t (entries may be +-inf). Returns false unless lower <= upper.
  bool set_input_bounds(const InputVec& lower, const InputVec& upper) {
    for (int i = 0; i < kM; ++i)
      if (!(lower(i) <= upper(i)) || std::isnan(lower(i)) || std::isnan(upper(i))) return false;
    ++revision_;
    u_min_ = lower;
    u_max_ = upper;
    bounded_ = false;
    for (int i = 0; i < kM; ++i)
      bounded_ = bounded_ || std::isfinite(lower(i)) || std::isfinite(upper(i));
    return true;
  }
  void clear_input_bounds() {
    ++revision_;
    u_min_.setConstant(-std::numeric_limits<Scalar>::infinity());
    u_max_.setConstant(std::numeric_limits<Scalar>::infinity());
    bounded_ = false;
  }
  bool has_input_bounds() const { return bounded_; }
  const InputVec& input_lower_bound() const { return u_min_; }
  const InputVec& input_upper_bound() const { return u_max_; }

  /// Reference state xref_t, t = 0..N. Returns false when t is out of range.
  bool set_reference(int t, const StateVec& xref) {
    if (t < 0 || t > horizon_) return false;
    xref_[idx(t)] = xref;
    return true;
  }
  const StateVec& reference(int t) const { return xref_[idx(t)]; }

  /// Input reference uref_t, t = 0..N-1 (per knot) or for every knot.
  bool set_input_reference(int t, const InputVec& uref) {
    if (t < 0 || t >= horizon_) return false;
    uref_[idx(t)] = uref;
    return true;
  }
  void set_input_reference(const InputVec& uref) {
    std::fill(uref_.begin(), uref_.end(), uref);
  }
  const InputVec& input_reference(int t) const { return uref_[idx(t)]; }

  /// Warm start: the control sequence the next solve() starts from (clamped to the bounds
  /// at the start of solve). After a solve it holds u*, so solves chain naturally.
  bool set_control(int t, const InputVec& u) {
    if (t < 0 || t >= horizon_) return false;
    ++revision_;
    u_[idx(t)] = u;
    cached_from_ = horizon_;
    return true;
  }
  void set_controls(const InputVec& u) {
    ++revision_;
    std::fill(u_.begin(), u_.end(), u);
    cached_from_ = horizon_;
  }

  /// An executor for the linearisation of a backward pass's knots (solvers/parallel_for.hpp;
  /// e.g. control/knot_worker.hpp): with the compact cache, the knots not yet cached are
  /// linearised through it before the Riccati recursion, instead of one by one inside it.
  /// The results are bit for bit those without it (each knot's cache is the same function of
  /// its x, u). An empty ParallelFor (the default) turns it off.
  void set_parallel_for(const ParallelFor& p) noexcept { parallel_ = p; }
  const ParallelFor& parallel_for() const noexcept { return parallel_; }

  /// Progress callback (function pointer + user pointer: nothing to allocate).
  void set_progress_callback(IlqrProgressCallback cb, void* user_data = nullptr) {
    callback_ = cb;
    callback_data_ = user_data;
  }

  // ---- stage constraints (constraints.hpp) ----------------------------------------------------

  /// Adds c(x_t, u_t) <= 0 at every knot t = 0 .. N-1. Returns false (and adds nothing) when
  /// the function is null, its rows are < 1, the rows of all constraints would pass
  /// kMaxConstraintRows or kMaxStageConstraints functions are held. Resets the multipliers.
  bool add_constraint(const Constraint& c) {
    if (c.evaluate == nullptr || c.rows < 1 || num_constraints_ >= kMaxStageConstraints ||
        constraint_rows_ + c.rows > kMaxConstraintRows)
      return false;
    ++revision_;
    constraints_[num_constraints_] = c;
    constraint_row0_[num_constraints_] = constraint_rows_;
    ++num_constraints_;
    constraint_rows_ += c.rows;
    reset_multipliers();
    return true;
  }
  void clear_constraints() {
    ++revision_;
    num_constraints_ = 0;
    constraint_rows_ = 0;
    reset_multipliers();
  }
  int num_constraints() const { return num_constraints_; }
  int num_constraint_rows() const { return constraint_rows_; }
  const Constraint& constraint(int j) const { return constraints_[j]; }
  /// First row of constraint j in the per-knot vectors.
  int constraint_row(int j) const { return constraint_row0_[j]; }
  /// lambda = 0 and rho = penalty_init at every knot.
  void reset_multipliers() {
    std::fill(lambda_.begin(), lambda_.end(), ConstraintVec::Zero());
    std::fill(rho_.begin(), rho_.end(), ConstraintVec::Constant(penalty_init()));
  }
  /// Moves the multipliers and penalties `shift` knots ahead (a receding horizon:
  /// lambda_i <- lambda(shift + i), linear between knots, the last knot's past the end).
  void shift_constraint_state(double shift) {
    if (!(shift > 0.0) || horizon_ < 1) return;
    shift_constraint_state_to([shift](int i) { return shift + static_cast<double>(i); });
  }
  /// Knot i takes the multipliers at position s_of(i) of the current ones (increasing in i).
  template <class PositionOf>
  void shift_constraint_state_to(const PositionOf& s_of) {
    const int N = horizon_;
    for (int i = 0; i < N; ++i) {
      const double s = s_of(i);
      const long j = static_cast<long>(s + 1e-9);
      if (j >= N - 1) {
        lambda_[idx(i)] = lambda_[idx(N - 1)];
        rho_[idx(i)] = rho_[idx(N - 1)];
        continue;
      }
      const Scalar w = static_cast<Scalar>(s - static_cast<double>(j));
      const std::size_t a = static_cast<std::size_t>(j);
      lambda_[idx(i)] = (Scalar(1) - w) * lambda_[a] + w * lambda_[a + 1];
      rho_[idx(i)] = rho_[a].cwiseMax(rho_[a + 1]);
    }
  }
  /// c, lambda and rho at knot t = 0 .. N-1 (rows 0 .. num_constraint_rows() - 1; c of the
  /// current trajectory).
  const ConstraintVec& constraint_value(int t) const { return c_[idx(t)]; }
  const ConstraintVec& multiplier(int t) const { return lambda_[idx(t)]; }
  const ConstraintVec& penalty(int t) const { return rho_[idx(t)]; }
  /// Evaluates every constraint at (x, u) of knot t into out (rows 0 .. rows - 1).
  void evaluate_constraints(int t, const StateVec& x, const InputVec& u, bool jacobian,
                            ConstraintEval& out) const {
    for (int j = 0; j < num_constraints_; ++j)
      constraints_[j].evaluate(constraints_[j], model_, t, x, u, jacobian, constraint_row0_[j],
                               out);
  }

  // ---- solve (no heap allocation) -----------------------------------------------------------

  /// Optimises the controls from the initial state x0, warm-started from the stored control
  /// sequence. Allocation free, exception free.
  IlqrStatus solve(const StateVec& x0);  // defined below the class

  /// Building blocks of solve(), public for tools and benchmarks (allocation free):
  /// rollout() simulates the stored controls open loop from x0 (clamped to the bounds) and
  /// returns J (NaN on a non-finite state); compute_gains() runs one backward pass at the
  /// current trajectory (time-varying LQR about it) and returns false if Quu + mu I is not PD
  /// or a value is non-finite. With bounds the box QP is used unless `unconstrained`.
  Scalar rollout(const StateVec& x0) {
    ++revision_;
    x0_ = x0;
    for (int t = 0; t < horizon_; ++t) clamp_input(u_[idx(t)]);
    cost_ = horizon_ > 0 ? rollout_open_loop() : Scalar(0);
    cached_from_ = horizon_;
    return cost_;
  }
  bool compute_gains(double mu = 0.0, bool unconstrained = false) {
    if (horizon_ < 1) return false;
    ++revision_;
    last_backward_ = backward_pass(mu, unconstrained);
    return last_backward_.ok;
  }
  /// Expected decrease -dJ(alpha) of the last compute_gains().
  Scalar expected_decrease(Scalar alpha) const {
    return -(alpha * last_backward_.dV1 + alpha * alpha * last_backward_.dV2);
  }

  /// The line search's closed-loop trial rollout at step alpha with the gains of the last
  /// backward pass, into the trial arrays (the trajectory and the cache are unchanged);
  /// returns its cost (NaN when it diverges). For benchmarks and diagnostics.
  Scalar trial_rollout(Scalar alpha) { return rollout_closed_loop(alpha); }

  // ---- results --------------------------------------------------------------------------------

  IlqrStatus status() const { return stats_.status; }
  /// Changes whenever the plan (x*, u*, K, the bounds) may have changed: every solve(),
  /// reserve(), set_control(s), set_input_bounds, rollout() and compute_gains() increments
  /// it. A controller flying the plan (PlanController) compares it with the value it armed.
  std::uint64_t revision() const noexcept { return revision_; }
  /// J of the current trajectory (x*, u* after a solve), with the augmented-Lagrangian terms
  /// of the current multipliers when constraints are set (constraint_cost()).
  Scalar cost() const { return cost_; }
  const IlqrSolveStats& stats() const { return stats_; }
  /// Entries of the iteration log: the iterations of the last solve, or with StaticStorage's
  /// log of L entries the first L of them (stats().iterations counts them all).
  int num_iteration_stats() const {
    const int logged = static_cast<int>(iter_stats_.size());
    return num_iter_stats_ < logged ? num_iter_stats_ : logged;
  }
  /// Entry i < num_iteration_stats() of the log.
  const IlqrIterationStats& iteration(int i) const { return iter_stats_[static_cast<std::size_t>(i)]; }
  const StateVec& initial_state() const { return x0_; }
  /// x*_t, t = 0..N.
  const StateVec& state(int t) const { return x_[idx(t)]; }
  /// u*_t, t = 0..N-1.
  const InputVec& control(int t) const { return u_[idx(t)]; }
  /// K_t (m x n) and k_t (m) of the last backward pass, t = 0..N-1.
  const GainMat& gain(int t) const { return K_[idx(t)]; }
  const InputVec& feedforward(int t) const { return k_[idx(t)]; }
  /// Closed-loop law u = clamp(u*_t + K_t (x - x*_t)).
  void feedback_control(int t, const StateVec& x, InputVec& u) const {
    u = u_[idx(t)];
    u.noalias() += K_[idx(t)] * (x - x_[idx(t)]);
    clamp_input(u);
  }
  const Model& model() const { return model_; }
  /// Sum over the knots of the augmented-Lagrangian terms in cost() (0 without constraints).
  Scalar constraint_cost() const {
    Scalar J = Scalar(0);
    for (int t = 0; t < horizon_; ++t) J += knot_penalty(idx(t), c_[idx(t)]);
    return J;
  }
  /// The model, to change what it may change between solves (the MPC's disturbance estimate:
  /// BasicSlungLoadDiscrete::set_external_forces); not during a solve.
  Model& mutable_model() noexcept { return model_; }

  /// Stage cost l_t(x, u) and terminal cost l_N(x) with the stored weights and references.
  /// On a graded grid the stage cost is scaled by the knot's stage_weight (knot_grid.hpp).
  Scalar stage_cost(int t, const StateVec& x, const InputVec& u) const {
    const StateVec e = x - xref_[idx(t)];
    const InputVec du = u - uref_[idx(t)];
    Scalar l;
    if (diagonal_weights_)
      l = Scalar(0.5) * e.dot(q_diag_.cwiseProduct(e)) +
          Scalar(0.5) * du.dot(r_diag_.cwiseProduct(du));
    else
      l = Scalar(0.5) * e.dot(Q_.lazyProduct(e)) + Scalar(0.5) * du.dot(R_.lazyProduct(du));
    return graded_ ? knot_weight(t) * l : l;
  }
  /// w_t = grid.stage_weight(t) (1 on a uniform grid).
  Scalar knot_weight(int t) const noexcept {
    return graded_ ? static_cast<Scalar>(grid_.stage_weight(t)) : Scalar(1);
  }
  Scalar terminal_cost(const StateVec& x) const {
    const StateVec e = x - xref_[idx(horizon_)];
    if (diagonal_weights_) return Scalar(0.5) * e.dot(qf_diag_.cwiseProduct(e));
    return Scalar(0.5) * e.dot(Qf_.lazyProduct(e));
  }

 private:
  struct BackwardResult {
    bool ok = false;
    bool non_finite = false;
    Scalar dV1 = Scalar(0);  ///< first-order term of the expected change dJ(alpha)
    Scalar dV2 = Scalar(0);  ///< second-order term
    Scalar feedforward_norm = Scalar(0);
    int clamped = 0;
  };

  static std::size_t idx(int t) { return static_cast<std::size_t>(t); }
  Scalar penalty_init() const { return static_cast<Scalar>(options_.constraints.penalty_init); }

  /// Sum of phi over the rows of knot i for the values c.
  Scalar knot_penalty(std::size_t i, const ConstraintVec& c) const {
    Scalar J = Scalar(0);
    for (int r = 0; r < constraint_rows_; ++r) J += al_penalty(c(r), lambda_[i](r), rho_[i](r));
    return J;
  }
  /// c of knot t at (x, u) into c; returns phi's sum (NaN when c is not finite).
  Scalar constrained_penalty(int t, const StateVec& x, const InputVec& u, ConstraintVec& c) {
    evaluate_constraints(t, x, u, false, cw_);
    c = cw_.c;
    for (int r = 0; r < constraint_rows_; ++r)
      if (!std::isfinite(c(r))) return std::numeric_limits<Scalar>::quiet_NaN();
    return knot_penalty(idx(t), c);
  }
  /// The violation statistics of the current trajectory into stats_; returns max c (0 when
  /// every row is satisfied).
  double constraint_statistics() {
    double vmax = 0.0, rho_max = 0.0, lam_max = 0.0;
    int active = 0;
    for (int j = 0; j < num_constraints_; ++j)
      stats_.constraint_max[j] = -std::numeric_limits<double>::infinity();
    for (int t = 0; t < horizon_; ++t) {
      const std::size_t i = idx(t);
      for (int j = 0; j < num_constraints_; ++j)
        for (int r = constraint_row0_[j]; r < constraint_row0_[j] + constraints_[j].rows; ++r) {
          const double c = static_cast<double>(c_[i](r));
          stats_.constraint_max[j] = std::max(stats_.constraint_max[j], c);
          vmax = std::max(vmax, c);
          if (c > 0.0 || lambda_[i](r) > Scalar(0)) ++active;
          rho_max = std::max(rho_max, static_cast<double>(rho_[i](r)));
          lam_max = std::max(lam_max, static_cast<double>(lambda_[i](r)));
        }
    }
    stats_.max_constraint_violation = vmax;
    stats_.active_constraints = active;
    stats_.max_penalty = rho_max;
    stats_.max_multiplier = lam_max;
    return vmax;
  }
  /// max over knots and rows of c at the current trajectory (0 without constraints).
  double max_violation() const {
    double vmax = 0.0;
    for (int t = 0; t < horizon_; ++t)
      for (int r = 0; r < constraint_rows_; ++r)
        vmax = std::max(vmax, static_cast<double>(c_[idx(t)](r)));
    return vmax;
  }
  /// The inner solve's budget at its end: extended once by extra_iterations when a
  /// constraint is still violated by more than extra_iteration_violation (constraints.hpp).
  bool extend_budget(int& budget, bool& extended) const {
    const IlqrConstraintOptions& o = options_.constraints;
    if (extended || constraint_rows_ == 0 || o.extra_iterations <= 0 ||
        !(max_violation() > o.extra_iteration_violation))
      return false;
    budget += o.extra_iterations;
    extended = true;
    return true;
  }
  /// One multiplier and penalty update at the current trajectory (see constraints.hpp), then
  /// cost_ with the new multipliers.
  void update_multipliers() {
    const IlqrConstraintOptions& o = options_.constraints;
    const Scalar lam_max = static_cast<Scalar>(o.multiplier_max);
    const Scalar rho_max = static_cast<Scalar>(o.penalty_max);
    const Scalar factor = static_cast<Scalar>(o.penalty_factor);
    const Scalar tol = static_cast<Scalar>(o.tolerance);
    Scalar J = Scalar(0);
    for (int t = 0; t < horizon_; ++t) {
      const std::size_t i = idx(t);
      for (int r = 0; r < constraint_rows_; ++r) {
        const Scalar c = c_[i](r);
        if (!std::isfinite(c)) continue;  // no rollout reached it (the solve reports it)
        lambda_[i](r) = std::min(std::max(Scalar(0), lambda_[i](r) + rho_[i](r) * c), lam_max);
        if (c > tol) rho_[i](r) = std::min(rho_[i](r) * factor, rho_max);
      }
      J += stage_cost(t, x_[i], u_[i]) + knot_penalty(i, c_[i]);
    }
    cost_ = J + terminal_cost(x_[idx(horizon_)]);
  }
  template <typename Derived>
  static bool symmetric(const Eigen::MatrixBase<Derived>& W) {
    const Scalar scale = std::max(Scalar(1), W.cwiseAbs().maxCoeff());
    const Scalar tol = std::max(static_cast<Scalar>(1e-12),
                                Scalar(16) * std::numeric_limits<Scalar>::epsilon());
    return (W - W.transpose()).cwiseAbs().maxCoeff() <= tol * scale;
  }
  static bool valid(const IlqrOptions& o) {
    return o.max_iterations >= 0 && o.max_line_search >= 1 && o.ls_factor > 0.0 &&
           o.ls_factor < 1.0 && o.armijo >= 0.0 && o.armijo < 1.0 && o.mu_init >= 0.0 &&
           o.mu_min > 0.0 && o.mu_max >= o.mu_min && o.mu_factor > 1.0 &&
           o.cost_tolerance >= 0.0 && o.feedforward_tolerance >= 0.0 &&
           o.box_qp.max_iterations >= 1 && o.box_qp.step_factor > 0.0 &&
           o.box_qp.step_factor < 1.0 && o.constraints.max_outer_updates >= 1 &&
           o.constraints.tolerance >= 0.0 && o.constraints.penalty_init > 0.0 &&
           o.constraints.penalty_factor >= 1.0 &&
           o.constraints.penalty_max >= o.constraints.penalty_init &&
           o.constraints.multiplier_max > 0.0 && o.constraints.extra_iterations >= 0 &&
           o.constraints.extra_iteration_violation >= 0.0;
  }
  static double seconds(typename Clock::time_point a, typename Clock::time_point b) {
    return std::chrono::duration<double>(b - a).count();
  }
  static BoxQpOptions<Scalar> box_qp_options(const IlqrOptions& o) {
    BoxQpOptions<Scalar> b;
    b.max_iterations = o.box_qp.max_iterations;
    b.gradient_tolerance = static_cast<Scalar>(o.box_qp.gradient_tolerance);
    b.relative_improvement_tolerance = static_cast<Scalar>(o.box_qp.relative_improvement_tolerance);
    b.step_factor = static_cast<Scalar>(o.box_qp.step_factor);
    b.min_step = static_cast<Scalar>(o.box_qp.min_step);
    b.armijo = static_cast<Scalar>(o.box_qp.armijo);
    return b;
  }

  /// The iteration log: max_iterations + 1 entries (DynamicStorage) or the static capacity
  /// (later iterations are counted in stats().iterations but not logged).
  void reserve_stats() {
    std::size_t need = static_cast<std::size_t>(options_.max_iterations) + 1;
    if (need > iter_stats_.capacity() && !decltype(iter_stats_)::kDynamic)
      need = iter_stats_.capacity();
    if (iter_stats_.size() < need) iter_stats_.resize(need);
  }

  void clamp_input(InputVec& u) const {
    if (bounded_) u = u.cwiseMax(u_min_).cwiseMin(u_max_);
  }

  IlqrStatus finish(IlqrStatus s, typename Clock::time_point t0) {
    stats_.status = s;
    stats_.final_cost = cost_;
    stats_.iterations = num_iter_stats_;
    stats_.solve_time_s = seconds(t0, Clock::now());
    return s;
  }

  /// Appends an iteration record and calls the callback; false when the callback says stop.
  bool record(const IlqrIterationStats& it) {
    if (static_cast<std::size_t>(num_iter_stats_) < iter_stats_.size())
      iter_stats_[static_cast<std::size_t>(num_iter_stats_)] = it;
    ++num_iter_stats_;
    stats_.iterations = num_iter_stats_;
    if (callback_ != nullptr) return callback_(it, callback_data_);
    return true;
  }

  void increase_mu(double& mu, double& dmu) const {
    dmu = std::max(dmu * options_.mu_factor, options_.mu_factor);
    mu = std::max(mu * dmu, options_.mu_min);
  }
  void decrease_mu(double& mu, double& dmu) const {
    dmu = std::min(dmu / options_.mu_factor, 1.0 / options_.mu_factor);
    mu *= dmu;
    if (mu < options_.mu_min) mu = 0.0;
  }

  /// x_{t+1} = step(x_t, u_t) from x0 with the stored controls; returns J.
  Scalar rollout_open_loop() {
    x_[0] = x0_;
    Scalar J = Scalar(0);
    for (int t = 0; t < horizon_; ++t) {
      J += stage_cost(t, x_[idx(t)], u_[idx(t)]);
      if (constraint_rows_ > 0) J += constrained_penalty(t, x_[idx(t)], u_[idx(t)], c_[idx(t)]);
      step_knot(t, x_[idx(t)], u_[idx(t)], x_[idx(t + 1)]);
    }
    J += terminal_cost(x_[idx(horizon_)]);
    if (!x_[idx(horizon_)].allFinite()) return std::numeric_limits<Scalar>::quiet_NaN();
    return J;
  }

  /// Trial trajectory into x_trial_, u_trial_ with the feedback law of step alpha; returns J.
  Scalar rollout_closed_loop(Scalar alpha) {
    x_trial_[0] = x0_;
    Scalar J = Scalar(0);
    for (int t = 0; t < horizon_; ++t) {
      const std::size_t i = idx(t);
      InputVec& u = u_trial_[i];
      u = u_[i] + alpha * k_[i];
      u.noalias() += K_[i] * (x_trial_[i] - x_[i]);
      clamp_input(u);
      J += stage_cost(t, x_trial_[i], u);
      if (constraint_rows_ > 0) J += constrained_penalty(t, x_trial_[i], u, c_trial_[i]);
      step_knot(t, x_trial_[i], u, x_trial_[i + 1]);
      if (!std::isfinite(J)) return std::numeric_limits<Scalar>::quiet_NaN();
    }
    J += terminal_cost(x_trial_[idx(horizon_)]);
    if (!x_trial_[idx(horizon_)].allFinite()) return std::numeric_limits<Scalar>::quiet_NaN();
    return J;
  }

  /// (Re)allocates the linearisation cache for the current horizon, options and model.
  void allocate_cache() {
    CacheMode mode = CacheMode::kNone;
    if (options_.cache_linearization && horizon_ > 0)
      mode = model_compact_cacheable() ? CacheMode::kCompact : CacheMode::kFull;
    const std::size_t nu = static_cast<std::size_t>(horizon_);
    if (mode != cache_mode_ || (mode == CacheMode::kCompact && compact_cache_.size() != nu) ||
        (mode == CacheMode::kFull && A_cache_.size() != nu)) {
      compact_cache_.release();
      A_cache_.release();
      B_cache_.release();
      // StaticStorage without room for the cache (see storage.hpp): relinearise instead
      if (mode == CacheMode::kCompact && !compact_cache_.resize(nu)) mode = CacheMode::kNone;
      if (mode == CacheMode::kFull && !(A_cache_.resize(nu) && B_cache_.resize(nu))) {
        A_cache_.release();
        B_cache_.release();
        mode = CacheMode::kNone;
      }
      cache_mode_ = mode;
    }
    cached_from_ = horizon_;
  }

  bool model_compact_cacheable() const {
    if constexpr (kHasCompactCache) {
      return model_.linearization_cacheable();
    } else {
      return false;
    }
  }

  /// A_, B_ at knot i of the current trajectory: from the cache when knot i was linearised
  /// since the trajectory last changed (i >= cached_from_), else by the model (and cached).
  void linearize_knot(std::size_t i) {
    const bool cached = static_cast<int>(i) >= cached_from_;
    const int t = static_cast<int>(i);
    if constexpr (kHasCompactCache) {
      if (cache_mode_ == CacheMode::kCompact) {
        const CompactCache& c = knot_cache(i);
        if constexpr (detail::SupportsKnotPeriods<Model>::value) {
          if (graded_) {
            model_.linearization_from_cache_for(c, grid_.period(t), A_, B_);
            return;
          }
        }
        model_.linearization_from_cache(c, A_, B_);
        return;
      }
    }
    if (cache_mode_ == CacheMode::kFull) {
      if (!cached) {
        linearize_model(t, A_cache_[i], B_cache_[i]);
        ++stats_.linearizations;
      }
      A_ = A_cache_[i];
      B_ = B_cache_[i];
      return;
    }
    linearize_model(t, A_, B_);
    ++stats_.linearizations;
  }

  // ---- the model at knot t: its own period, or the grid's (set_knot_grid) ----------------
  void step_knot(int t, const StateVec& x, const InputVec& u, StateVec& x_next) const {
    if constexpr (detail::SupportsKnotPeriods<Model>::value) {
      if (graded_) {
        model_.step_for(x, u, grid_.period(t), x_next);
        return;
      }
    }
    (void)t;
    model_.step(x, u, x_next);
  }
  /// A, B of knot t at the trajectory's (x_t, u_t).
  void linearize_model(int t, StateMat& A, InputMat& B) {
    const std::size_t i = idx(t);
    if constexpr (detail::SupportsKnotPeriods<Model>::value) {
      if (graded_) {
        model_.linearize_for(x_[i], u_[i], grid_.period(t), x_next_, A, B);
        return;
      }
    }
    model_.linearize(x_[i], u_[i], x_next_, A, B);
  }
  /// The compact cache of knot t at (x, u) (x_next: scratch).
  void cache_knot(int t, const StateVec& x, const InputVec& u, StateVec& x_next,
                  CompactCache& c) const {
    if constexpr (kHasCompactCache) {
      if constexpr (detail::SupportsKnotPeriods<Model>::value) {
        if (graded_) {
          model_.linearize_to_cache_for(x, u, grid_.period(t), x_next, c);
          return;
        }
      }
      model_.linearize_to_cache(x, u, x_next, c);
    } else {
      (void)t;
      (void)x;
      (void)u;
      (void)x_next;
      (void)c;
    }
  }

  /// The compact cache of knot i of the current trajectory (linearised when not cached; with
  /// no cache into a scratch cache). Only for models with the compact cache.
  const CompactCache& knot_cache(std::size_t i) {
    if constexpr (kHasCompactCache) {
      if (cache_mode_ == CacheMode::kCompact) {
        if (static_cast<int>(i) < cached_from_) {
          cache_knot(static_cast<int>(i), x_[i], u_[i], x_next_, compact_cache_[i]);
          ++stats_.linearizations;
        }
        return compact_cache_[i];
      }
      cache_knot(static_cast<int>(i), x_[i], u_[i], x_next_, scratch_cache_);
      ++stats_.linearizations;
    }
    return scratch_cache_;
  }
  const CompactCache& current_cache(std::size_t i) const {
    return cache_mode_ == CacheMode::kCompact ? compact_cache_[i] : scratch_cache_;
  }

  /// The state entry at position k of the structured products' order (discrete.hpp
  /// lq_index); the identity for a model without them.
  static constexpr int lq_index(int k) {
    if constexpr (kHasLqProducts)
      return Model::lq_index(k);
    else
      return k;
  }
  /// Q, Qf and their diagonals in the products' order (the structured backward pass keeps
  /// P, p, the Q-function and the gains of a knot in that order).
  void set_product_order_weights() {
    for (int j = 0; j < kN; ++j) {
      qo_diag_(j) = q_diag_(lq_index(j));
      qfo_diag_(j) = qf_diag_(lq_index(j));
      for (int i = 0; i < kN; ++i) {
        Qo_(i, j) = Q_(lq_index(i), lq_index(j));
        Qfo_(i, j) = Qf_(lq_index(i), lq_index(j));
      }
    }
  }
  /// out(k) = v(lq_index(k)): a state-order vector in the products' order.
  static void to_product_order(const StateVec& v, StateVec& out) {
    for (int k = 0; k < kN; ++k) out(k) = v(lq_index(k));
  }

  /// Linearises knots [begin, end) into the compact cache (a ParallelFor task: each call
  /// writes only its own knots' caches and uses a scratch state of its own).
  static void linearize_range(void* self, int begin, int end) {
    if constexpr (kHasCompactCache) {
      auto* s = static_cast<Ilqr*>(self);
      StateVec x_next;
      for (int t = begin; t < end; ++t) {
        const std::size_t i = static_cast<std::size_t>(t);
        s->cache_knot(t, s->x_[i], s->u_[i], x_next, s->compact_cache_[i]);
      }
    } else {
      (void)self;
      (void)begin;
      (void)end;
    }
  }

  /// qf_ at knot i from the model's structured products with P_, p_ (products' order).
  void structured_q_function(std::size_t i) {
    if constexpr (kHasLqProducts) {
      if constexpr (detail::SupportsKnotPeriods<Model>::value) {
        if (graded_)
          model_.lq_products_for(current_cache(i), grid_.period(static_cast<int>(i)), P_, p_,
                                 lq_H_, lq_g_);
        else
          model_.lq_products(current_cache(i), P_, p_, lq_H_, lq_g_);
      } else {
        model_.lq_products(current_cache(i), P_, p_, lq_H_, lq_g_);
      }
      riccati_q_function_from_products<kN, kM, Scalar>(lq_H_, lq_g_, Qo_, lux_zero_, R_, lx_,
                                                       lu_, qf_);
    } else {
      (void)i;
    }
  }

  /// riccati_expected_change at knot i with A^T p0, B^T p0 from the model's lq_gradient.
  void structured_expected_change(std::size_t i, const GainMat& K, Scalar& d1, Scalar& d2) {
    if constexpr (kHasLqProducts) {
      if constexpr (detail::SupportsKnotPeriods<Model>::value) {
        if (graded_)
          model_.lq_gradient_for(current_cache(i), grid_.period(static_cast<int>(i)), p0_,
                                 lq_g_);
        else
          model_.lq_gradient(current_cache(i), p0_, lq_g_);
      } else {
        model_.lq_gradient(current_cache(i), p0_, lq_g_);
      }
      const StateVec ATp0 = lq_g_.template head<kN>();
      const InputVec BTp0 = lq_g_.template tail<kM>();
      riccati_expected_change_from_products<kN, kM, Scalar>(ATp0, BTp0, lx_, lu_, qf_, K,
                                                            k_[i], p0_, d1, d2);
    } else {
      (void)i;
      (void)K;
      (void)d1;
      (void)d2;
    }
  }

  /// Regularisation scale s (see IlqrRegularization): max(floor, max_i |M_ii|) or 1.
  template <typename Derived>
  Scalar regularization_scale(const Eigen::MatrixBase<Derived>& M) const {
    if (!options_.scale_regularization) return Scalar(1);
    return std::max(static_cast<Scalar>(options_.regularization_scale_floor),
                    M.diagonal().cwiseAbs().maxCoeff());
  }

  /// Backward pass at the current (x_, u_) with regularisation mu; fills K_, k_ (out of the
  /// class, as solve()).
  BackwardResult backward_pass(double mu, bool unconstrained_pass);
  /// The iteration of the top of this file from x0 (stats_ is not reset: solve() does).
  IlqrStatus solve_inner(const StateVec& x0, typename Clock::time_point t_solve);

  static constexpr int kStateKnots = kMaxKnots > 0 ? kMaxKnots + 1 : 0;
  // StaticStorage: the compact cache has K entries when the storage asks for a cache (else a
  // placeholder of 1); the full cache (A, B: 7 kB a knot for the slung load) only for models
  // without the compact one
  static constexpr int kCacheKnots = kMaxKnots > 0 ? Storage::kCacheKnots : 0;
  static constexpr int kFullCacheKnots =
      kMaxKnots > 0 ? (kHasCompactCache ? 1 : Storage::kCacheKnots) : 0;
  template <typename T>
  using StateArray = KnotArray<T, kStateKnots>;  ///< N + 1 entries
  template <typename T>
  using ControlArray = KnotArray<T, kMaxKnots>;  ///< N entries

  Model model_;
  IlqrOptions options_;
  BoxQpOptions<Scalar> box_qp_options_;
  bool options_valid_ = true;
  int horizon_ = 0;
  // cost and bounds
  StateMat Q_, Qf_;
  InputWeight R_;
  bool diagonal_weights_ = true;  ///< Q, Qf, R diagonal: element-wise products on hot paths
  StateVec q_diag_, qf_diag_;
  StateMat Qo_, Qfo_;          ///< Q, Qf in the structured products' order (lq_index)
  StateVec qo_diag_, qfo_diag_;
  InputVec r_diag_;
  GainMat lux_zero_;
  InputVec u_min_, u_max_;
  bool bounded_ = false;
  // per-knot storage
  StateArray<StateVec> x_, x_trial_, xref_;
  ControlArray<InputVec> u_, u_trial_, uref_, k_;
  ControlArray<GainMat> K_;
  // stage constraints: the functions, and per knot c (current and trial), lambda, rho
  Constraint constraints_[kMaxStageConstraints];
  int constraint_row0_[kMaxStageConstraints] = {0, 0, 0, 0};
  int num_constraints_ = 0;
  int constraint_rows_ = 0;
  ControlArray<ConstraintVec> c_, c_trial_, lambda_, rho_;
  ConstraintEval cw_{};
  ConstraintVec al_w_ = ConstraintVec::Zero();  ///< max(0, lambda + rho c) of the knot
  // linearisation cache: knots t >= cached_from_ of the current trajectory are cached
  CacheMode cache_mode_ = CacheMode::kNone;
  KnotArray<CompactCache, kCacheKnots> compact_cache_;
  CompactCache scratch_cache_{};  ///< the knot's cache when no cache is kept
  LqHessian lq_H_;
  LqGradient lq_g_;
  KnotArray<StateMat, kFullCacheKnots> A_cache_;
  KnotArray<InputMat, kFullCacheKnots> B_cache_;
  int cached_from_ = 0;
  std::uint64_t revision_ = 0;
  StateVec x0_;
  Scalar cost_ = Scalar(0);
  // backward-pass workspace
  StateMat A_, P_;
  InputMat B_;
  StateVec x_next_, e_, eo_, lx_, p_, p0_;
  GainMat Ko_;  ///< the knot's gain in the products' order (structured pass)
  InputVec du_, lu_, lo_, hi_;
  InputWeight Huu_;
  GainMat Hux_;
  QFunction<kN, kM, Scalar> qf_, qreg_;
  RiccatiWorkspace<kN, kM, Scalar> ws_;
  BoxQpResult<kM, Scalar> qp_;
  // statistics
  IlqrSolveStats stats_;
  KnotArray<IlqrIterationStats, Storage::kIterationLog> iter_stats_;
  int num_iter_stats_ = 0;
  BackwardResult last_backward_{};
  IlqrProgressCallback callback_ = nullptr;
  void* callback_data_ = nullptr;
  ParallelFor parallel_{};
  KnotGrid grid_{};      ///< the knots' periods (uniform: the model's; set_knot_grid)
  bool graded_ = false;  ///< grid_.graded()
};

// backward_pass() out of the class for the same reason as solve().
template <class Model, class Storage, class Clock>
typename Ilqr<Model, Storage, Clock>::BackwardResult Ilqr<Model, Storage, Clock>::backward_pass(
    double mu, bool unconstrained_pass) {
  BackwardResult r;
  const std::size_t N = idx(horizon_);
  const bool use_box = bounded_ && !unconstrained_pass;
  const bool state_reg = options_.regularization == IlqrRegularization::kState;
  // structured products (discrete.hpp lq_products) when the model offers them; the state
  // regularisation needs A and B themselves and takes the dense path. The structured pass
  // keeps P_, p_, p0_, lx_, the Q-function and the knot's gain Ko_ in the products' order
  // (lq_index: for the slung load (q, qdot) blocks): the state error is permuted in (eo_),
  // the gain out into K_ (state order); the weights were permuted once (Qo_, qo_diag_).
  const bool structured = kHasLqProducts && model_compact_cacheable() && !state_reg;
  const StateMat& Qs = structured ? Qo_ : Q_;
  const StateVec& qs_diag = structured ? qo_diag_ : q_diag_;
  e_ = x_[N] - xref_[N];
  if (structured) {
    to_product_order(e_, eo_);
    P_ = Qfo_;
    if (diagonal_weights_)
      p_ = qfo_diag_.cwiseProduct(eo_);
    else
      p_.noalias() = Qfo_ * eo_;
  } else {
    P_ = Qf_;
    if (diagonal_weights_)
      p_ = qf_diag_.cwiseProduct(e_);
    else
      p_.noalias() = Qf_ * e_;
  }
  p0_ = p_;
  if (structured && cache_mode_ == CacheMode::kCompact && parallel_.enabled() &&
      cached_from_ > 1) {  // the uncached knots 0 .. cached_from_-1 through the executor
    parallel_.run(parallel_.ctx, &Ilqr::linearize_range, this, cached_from_);
    stats_.linearizations += cached_from_;
    cached_from_ = 0;
  }
  for (int t = horizon_ - 1; t >= 0; --t) {
    const std::size_t i = idx(t);
    if (structured)
      knot_cache(i);
    else
      linearize_knot(i);
    if (t < cached_from_ && cache_mode_ != CacheMode::kNone) cached_from_ = t;
    GainMat& K = structured ? Ko_ : K_[i];
    e_ = x_[i] - xref_[i];
    if (structured) {
      to_product_order(e_, eo_);
      e_ = eo_;
    }
    du_ = u_[i] - uref_[i];
    if (diagonal_weights_) {
      lx_ = qs_diag.cwiseProduct(e_);
      lu_ = r_diag_.cwiseProduct(du_);
    } else {
      lx_.noalias() = Qs.lazyProduct(e_);
      lu_.noalias() = R_.lazyProduct(du_);
    }
    // a graded grid's stage weight w (knot_grid.hpp): the gradient here, the Hessian's
    // (w - 1) Q and (w - 1) R after the Q-function below
    const Scalar w_t = knot_weight(t);
    const bool weighted = graded_ && w_t != Scalar(1);
    if (weighted) {
      lx_ *= w_t;
      lu_ *= w_t;
    }
    // augmented Lagrangian (constraints.hpp): the gradient max(0, lambda + rho c) dc into
    // lx, lu; the Gauss-Newton Hessian below, once the Q-function exists
    // (c of the trajectory is the rollout's, c_; the Jacobian is evaluated only at a knot with
    // an active row: most knots of a plan far from its bounds need none)
    int active_rows = 0;
    if (constraint_rows_ > 0) {
      for (int row = 0; row < constraint_rows_; ++row) {
        const Scalar w = lambda_[i](row) + rho_[i](row) * c_[i](row);
        al_w_(row) = w > Scalar(0) ? w : Scalar(0);
        if (w > Scalar(0)) ++active_rows;
      }
      if (active_rows > 0) {
        evaluate_constraints(t, x_[i], u_[i], true, cw_);
        if (structured) {  // the state columns of the Jacobian in the products' order
          for (int row = 0; row < constraint_rows_; ++row) {
            to_product_order(cw_.cx.row(row).transpose(), eo_);
            cw_.cx.row(row) = eo_.transpose();
          }
        }
        for (int row = 0; row < constraint_rows_; ++row) {
          if (!(al_w_(row) > Scalar(0))) continue;
          lx_.noalias() += al_w_(row) * cw_.cx.row(row).transpose();
          lu_.noalias() += al_w_(row) * cw_.cu.row(row).transpose();
        }
      }
    }
    // regularisation of P+ (state) needs P+ before the Q-function consumes it
    const Scalar mu_s = state_reg ? static_cast<Scalar>(mu) * regularization_scale(P_) : Scalar(0);
    if (structured)
      structured_q_function(i);
    else
      riccati_q_function<kN, kM, Scalar>(A_, B_, P_, p_, Q_, lux_zero_, R_, lx_, lu_, qf_, ws_);
    if (weighted) {
      const Scalar dw = w_t - Scalar(1);
      if (diagonal_weights_) {
        qf_.Qxx.diagonal() += dw * qs_diag;
        qf_.Quu.diagonal() += dw * r_diag_;
      } else {
        qf_.Qxx.noalias() += dw * Qs;
        qf_.Quu.noalias() += dw * R_;
      }
    }
    if (active_rows > 0) {
      for (int row = 0; row < constraint_rows_; ++row) {
        if (!(al_w_(row) > Scalar(0))) continue;
        const Scalar rho = rho_[i](row);
        qf_.Qxx.noalias() += rho * (cw_.cx.row(row).transpose() * cw_.cx.row(row));
        qf_.Qux.noalias() += rho * (cw_.cu.row(row).transpose() * cw_.cx.row(row));
        qf_.Quu.noalias() += rho * (cw_.cu.row(row).transpose() * cw_.cu.row(row));
      }
      if (!qf_.Qxx.allFinite() || !qf_.Qux.allFinite() || !lx_.allFinite() ||
          !lu_.allFinite()) {
        r.non_finite = true;
        return r;
      }
    }
    // regularised Hessians Huu_, Hux_ for the gains (Tassa 2012; see ilqr_types.hpp)
    Huu_ = qf_.Quu;
    Hux_ = qf_.Qux;
    if (state_reg) {
      if (mu_s > Scalar(0)) {  // B^T (mu s I) B and B^T (mu s I) A
        Huu_.noalias() += mu_s * (B_.transpose() * B_);
        Hux_.noalias() += mu_s * (B_.transpose() * A_);
      }
    } else {
      Huu_.diagonal().array() += static_cast<Scalar>(mu) * regularization_scale(qf_.Quu);
    }
    if (use_box) {
      lo_ = u_min_ - u_[i];
      hi_ = u_max_ - u_[i];
      const BoxQpStatus s = box_qp<kM, Scalar>(Huu_, qf_.Qu, lo_, hi_, k_[i], box_qp_options_, qp_);
      if (!box_qp_usable(s)) {
        r.non_finite = (s == BoxQpStatus::kNonFinite || s == BoxQpStatus::kInvalidBounds);
        return r;
      }
      k_[i] = qp_.x;
      qp_.solve_free(Hux_, K);
      K = -K;
      r.clamped += kM - qp_.num_free;
    } else {
      qreg_.Quu = Huu_;
      qreg_.Qux = Hux_;
      qreg_.Qu = qf_.Qu;
      const RiccatiStatus s = riccati_gains<kN, kM, Scalar>(qreg_, Scalar(0), K, k_[i], ws_);
      if (s != RiccatiStatus::kOk) {
        r.non_finite = (s == RiccatiStatus::kNonFinite) || !qf_.Quu.allFinite();
        return r;
      }
    }
    // expected change of the LQ model under du = K dx + alpha k (riccati.hpp)
    if (structured)
      structured_expected_change(i, K, r.dV1, r.dV2);
    else
      riccati_expected_change<kN, kM, Scalar>(A_, B_, lx_, lu_, qf_, K, k_[i], p0_, r.dV1,
                                              r.dV2);
    riccati_value<kN, kM, Scalar>(qf_, K, k_[i], P_, p_);
    if (structured)  // the gain in state order
      for (int k = 0; k < kN; ++k) K_[i].col(lq_index(k)) = Ko_.col(k);
    const Scalar ff = k_[i].template lpNorm<Eigen::Infinity>() /
                      (Scalar(1) + u_[i].template lpNorm<Eigen::Infinity>());
    r.feedforward_norm = std::max(r.feedforward_norm, ff);
  }
  if (!P_.allFinite() || !p_.allFinite() || !std::isfinite(r.dV1) || !std::isfinite(r.dV2)) {
    r.non_finite = true;
    return r;
  }
  r.ok = true;
  return r;
}

// solve() out of the class: not inline, so that with SLUNGLOAD_EXTERN_TEMPLATES
// (the end of this file; src/instances) a translation unit does not instantiate it for the
// instance compiled once in the build's slungload_instances library.
template <class Model, class Storage, class Clock>
IlqrStatus Ilqr<Model, Storage, Clock>::solve(const StateVec& x0) {
  const typename Clock::time_point t_solve = Clock::now();
  ++revision_;
  stats_ = IlqrSolveStats{};
  num_iter_stats_ = 0;
  if (horizon_ < 1) return finish(IlqrStatus::kNotReserved, t_solve);
  if (!options_valid_) return finish(IlqrStatus::kInvalidInput, t_solve);
  if (!x0.allFinite()) return finish(IlqrStatus::kNonFinite, t_solve);
  if (constraint_rows_ == 0) return solve_inner(x0, t_solve);
  // augmented Lagrangian (the top of this file): inner solves and multiplier updates
  const double tol = options_.constraints.tolerance;
  for (int outer = 0;; ++outer) {
    const IlqrStatus st = solve_inner(x0, t_solve);
    if (outer == 0)
      stats_.initial_constraint_violation = stats_.max_constraint_violation;  // see below
    const bool usable = st == IlqrStatus::kConverged || st == IlqrStatus::kIterationLimit ||
                        st == IlqrStatus::kStepRejected;
    const double v = constraint_statistics();
    if (!usable) return finish(st, t_solve);
    ++stats_.outer_updates;
    // the update also after the last inner solve: lambda + rho c is the multiplier estimate
    // of the returned trajectory (first-order, PHR), and the warm start of the next solve
    update_multipliers();
    const bool done = st == IlqrStatus::kConverged && v <= tol;
    if (done || outer + 1 >= options_.constraints.max_outer_updates) {
      constraint_statistics();              // the multipliers and penalties after the update
      stats_.max_constraint_violation = v;  // of the returned trajectory
      if (done) return finish(st, t_solve);
      return finish(st == IlqrStatus::kConverged ? IlqrStatus::kConstraintsViolated : st,
                    t_solve);
    }
  }
}

template <class Model, class Storage, class Clock>
IlqrStatus Ilqr<Model, Storage, Clock>::solve_inner(const StateVec& x0,
                                                    typename Clock::time_point t_solve) {
  x0_ = x0;
  for (int t = 0; t < horizon_; ++t) clamp_input(u_[idx(t)]);
  cost_ = rollout_open_loop();
  cached_from_ = horizon_;
  ++stats_.rollouts;
  if (stats_.rollouts == 1) {
    stats_.initial_cost = cost_;
    if (constraint_rows_ > 0)
      stats_.max_constraint_violation = constraint_statistics();  // the start's, for solve()
  }
  if (!std::isfinite(cost_)) return finish(IlqrStatus::kNonFinite, t_solve);

  double mu = options_.mu_init;
  double dmu = 1.0;
  bool cost_converged = false;  // previous accepted step decreased J by < tolerance
  bool stepped = false;         // trajectory changed since the last backward pass
  int budget = options_.max_iterations;  // extended on a violated constraint (extend_budget)
  bool extended = false;
  for (int iter = 0;; ++iter) {
    IlqrIterationStats it;
    it.iteration = iter;
    const typename Clock::time_point t_iter = Clock::now();
    // 1. backward pass, restarted with a larger mu until it succeeds
    // A predicted change -dJ(1) below -floor is an increase predicted by the LQ model (floor:
    // the round-off of J itself, or the cost tolerance if larger).
    const Scalar increase_floor =
        std::max(static_cast<Scalar>(options_.cost_tolerance),
                 Scalar(64) * std::numeric_limits<Scalar>::epsilon()) *
        std::abs(cost_);
    BackwardResult bw;
    Scalar expected_full = Scalar(0);
    const long lin_before = stats_.linearizations;
    for (;;) {
      ++stats_.backward_passes;
      bw = backward_pass(mu, iter < options_.unconstrained_warmup);
      bool predicted_increase = false;
      if (bw.ok) {
        expected_full = -(bw.dV1 + bw.dV2);
        if (expected_full >= -increase_floor) break;
        predicted_increase = true;
      }
      if (bw.non_finite) return finish(IlqrStatus::kNonFinite, t_solve);
      ++it.backward_restarts;
      increase_mu(mu, dmu);
      if (mu > options_.mu_max)
        return finish(predicted_increase ? IlqrStatus::kPredictedIncrease
                                         : IlqrStatus::kBackwardPassFailed,
                      t_solve);
    }
    stepped = false;
    stats_.final_feedforward_norm = bw.feedforward_norm;
    stats_.final_mu = mu;
    const typename Clock::time_point t_bw = Clock::now();
    it.linearizations = static_cast<int>(stats_.linearizations - lin_before);
    it.backward_time_s = seconds(t_iter, t_bw);
    it.mu = mu;
    it.feedforward_norm = bw.feedforward_norm;
    it.clamped_inputs = bw.clamped;
    it.cost = static_cast<double>(cost_);
    it.expected_decrease = static_cast<double>(expected_full);
    // 2. convergence tests on the fresh backward pass
    const bool small_step =
        static_cast<double>(bw.feedforward_norm) <= options_.converged_feedforward_max;
    IlqrConvergence conv = IlqrConvergence::kNone;
    if (cost_converged && small_step)
      conv = IlqrConvergence::kCostDecrease;
    else if (static_cast<double>(bw.feedforward_norm) <= options_.feedforward_tolerance &&
             mu <= options_.convergence_mu_max)
      conv = IlqrConvergence::kFeedforward;
    else if (std::abs(static_cast<double>(expected_full)) <=
                 options_.cost_tolerance * std::abs(static_cast<double>(cost_)) &&
             small_step)
      conv = IlqrConvergence::kExpectedDecrease;
    if (conv != IlqrConvergence::kNone) {
      stats_.convergence = conv;
      it.time_s = seconds(t_iter, Clock::now());
      if (!record(it)) return finish(IlqrStatus::kAborted, t_solve);
      return finish(IlqrStatus::kConverged, t_solve);
    }
    if (iter >= budget) {  // only reached through the gain refresh
      it.time_s = seconds(t_iter, Clock::now());
      if (!record(it)) return finish(IlqrStatus::kAborted, t_solve);
      return finish(IlqrStatus::kIterationLimit, t_solve);
    }
    if (iter >= options_.max_iterations) ++stats_.extra_iterations;
    // 3. forward pass with backtracking line search
    Scalar alpha = Scalar(1);
    const Scalar ls_factor = static_cast<Scalar>(options_.ls_factor);
    const Scalar armijo = static_cast<Scalar>(options_.armijo);
    for (int ls = 0; ls < options_.max_line_search; ++ls, alpha *= ls_factor) {
      const Scalar J_trial = rollout_closed_loop(alpha);
      ++stats_.rollouts;
      ++it.line_search_trials;
      const Scalar expected = -(alpha * bw.dV1 + alpha * alpha * bw.dV2);
      const Scalar actual = cost_ - J_trial;
      it.expected_decrease = static_cast<double>(expected);
      if (std::isfinite(J_trial) && actual > Scalar(0) && actual >= armijo * expected) {
        x_.swap(x_trial_);
        u_.swap(u_trial_);
        if (constraint_rows_ > 0) c_.swap(c_trial_);
        it.accepted = true;
        it.alpha = static_cast<double>(alpha);
        it.cost_decrease = static_cast<double>(actual);
        // only a full step says the model has nothing left to give
        cost_converged = ls == 0 && static_cast<double>(actual) <
                                        options_.cost_tolerance *
                                            std::abs(static_cast<double>(cost_));
        cost_ = J_trial;
        cached_from_ = horizon_;  // new trajectory: its linearisation is not cached yet
        stepped = true;
        break;
      }
    }
    it.cost = static_cast<double>(cost_);
    const typename Clock::time_point t_fw = Clock::now();
    it.forward_time_s = seconds(t_bw, t_fw);
    it.time_s = seconds(t_iter, t_fw);
    if (it.accepted) {
      decrease_mu(mu, dmu);
    } else {
      increase_mu(mu, dmu);
    }
    if (it.accepted) ++stats_.accepted_steps;
    stats_.last_step_rejected = !it.accepted;
    if (!record(it)) return finish(IlqrStatus::kAborted, t_solve);
    if (!it.accepted && mu > options_.mu_max) return finish(IlqrStatus::kNoDescent, t_solve);
    // Last forward pass: stop here, or go round once more for the gain refresh (the loop
    // then ends after the backward pass, at the check iter >= budget above). A last
    // pass that rejected every step says so: the budget ended without improvement.
    // A constraint still violated extends the budget once (extend_budget).
    if (iter + 1 >= budget && extend_budget(budget, extended)) continue;
    if (iter + 1 >= budget && !it.accepted)
      return finish(IlqrStatus::kStepRejected, t_solve);
    if (iter + 1 >= budget && !(options_.refresh_gains && stepped))
      return finish(IlqrStatus::kIterationLimit, t_solve);
  }
}


}  // namespace slungload

#ifdef SLUNGLOAD_EXTERN_TEMPLATES
// The build's own targets (not consumers): the instance compiled once (src/instances).
#include "slungload/model/discrete.hpp"
namespace slungload {
extern template class Ilqr<SlungLoadDiscrete>;
}  // namespace slungload
#endif
