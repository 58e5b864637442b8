#pragma once
// Iterative LQR (Li & Todorov 2004; section 3 of the paper) with the input bounds inside the
// optimisation (control-limited iLQR, Tassa, Mansard & Todorov 2014), for any discrete model D
// of the linearisation contract of discrete.hpp (n = D::kStates, m = D::kInputs).
//
// Problem, horizon N (N controls u_0..u_{N-1}, N+1 states x_0..x_N, x_0 given):
//   minimise  J = sum_{t=0}^{N-1} [ 1/2 e_t^T Q e_t + 1/2 du_t^T R du_t ] + 1/2 e_N^T Qf e_N
//   e_t = x_t - xref_t (n),  du_t = u_t - uref_t (m),  x_{t+1} = D.step(x_t, u_t),
//   u_min <= u_t <= u_max (optional; entries may be infinite).
//
// One iteration:
//  1. Backward pass, t = N-1 .. 0, starting from V_N = 1/2 e^T Qf e (P = Qf, p = Qf e_N):
//       (A_t, B_t) = D.linearize(x_t, u_t)       (n x n, n x m; recomputed, never stored)
//       Q-function by riccati_q_function with lxx = Q, lux = 0, luu = R, lx = Q e_t, lu = R du_t
//       bounded:   k_t = argmin 1/2 k^T (Quu + mu I) k + Qu^T k  s.t. u_min - u_t <= k <= u_max - u_t
//                  (box_qp, warm-started from the previous k_t); K_t = -(Quu + mu I)_ff^-1 Qux_f
//                  on the free rows, 0 on the clamped rows (Tassa et al. 2014)
//       unbounded: K_t, k_t from riccati_gains (LLT of Quu + mu I)
//       V_t by riccati_value (exact for the clamped policy, with the unregularised Quu)
//       expected change of the LQ model under du = K dx + alpha k, with p = p0 + p1 split into
//       the nominal's closed-loop costate p0 (p0_t = lx + A^T p0_{t+1} + K^T Qu0, Qu0 = lu + B^T p0_{t+1})
//       and the k-driven rest p1:
//         dJ(alpha) = alpha sum_t k^T Qu0 + alpha^2 sum_t [k^T (Qu - Qu0) + 1/2 k^T Quu k]
//       (Tassa's alpha sum k^T Qu + alpha^2/2 sum k^T Quu k is the special case p1 = 0, which
//       holds only for unclamped, unregularised gains; with clamped rows it gets the slope wrong)
//     With bounds, the first `unconstrained_warmup` iterations use riccati_gains instead of the
//     box QP (see IlqrOptions).
//  2. Forward pass with feedback, alpha = 1, beta, beta^2, ...:
//       xh_0 = x_0,  uh_t = clamp(u_t + alpha k_t + K_t (xh_t - x_t)),  xh_{t+1} = D.step(xh_t, uh_t)
//       accepted when  J - Jh > 0  and  J - Jh >= c (-dJ(alpha))  (Armijo on the expected decrease).
//  3. Levenberg-Marquardt regularisation mu on Quu (schedule of Tassa, Erez & Todorov 2012):
//       raise:  dmu = max(dmu f, f),   mu = max(mu dmu, mu_min)     (Quu not PD or no step accepted)
//       lower:  dmu = min(dmu / f, 1/f), mu = mu dmu, 0 below mu_min (after an accepted step)
//  Converged when, after a backward pass, any of: the relative feedforward
//  max_t ||k_t||_inf / (1 + ||u_t||_inf) <= feedforward_tolerance (and mu <= convergence_mu_max);
//  the expected decrease -dJ(1) <= cost_tolerance |J|; or the previous accepted step decreased J by
//  less than cost_tolerance |J|. Every exit therefore leaves gains K_t from a backward pass at
//  the returned trajectory (x*, u*), except kIterationLimit with refresh_gains = false.
//
// Storage: allocated once by the constructor or reserve(N); solve() performs no heap
// allocation, throws nothing and does no I/O. Per knot: x, x_trial, xref (n each), u, u_trial,
// uref, k (m each), K (m x n): bytes_per_knot() = 8 (3n + 4m + mn) = 2544 B for n = 26, m = 8.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "slungload/box_qp.hpp"
#include "slungload/riccati.hpp"

namespace slungload {

enum class IlqrStatus {
  kConverged = 0,        ///< a convergence test passed
  kIterationLimit,       ///< max_iterations forward passes without convergence
  kNoDescent,            ///< no step accepted even with mu = mu_max
  kBackwardPassFailed,   ///< Quu + mu I not PD (or box QP failed) even with mu = mu_max
  kNonFinite,            ///< NaN/inf in x0, in the initial rollout or in the backward pass
  kNotReserved,          ///< no horizon reserved (reserve(N) with N >= 1 first)
  kInvalidInput,         ///< invalid weights / bounds / options
  kAborted,              ///< the progress callback asked to stop
  kNotSolved,            ///< solve() has not run yet
};

inline const char* to_string(IlqrStatus s) {
  switch (s) {
    case IlqrStatus::kConverged: return "converged";
    case IlqrStatus::kIterationLimit: return "iteration limit";
    case IlqrStatus::kNoDescent: return "no descent (line search failed at maximal regularisation)";
    case IlqrStatus::kBackwardPassFailed: return "backward pass failed at maximal regularisation";
    case IlqrStatus::kNonFinite: return "non-finite value";
    case IlqrStatus::kNotReserved: return "horizon not reserved";
    case IlqrStatus::kInvalidInput: return "invalid input";
    case IlqrStatus::kAborted: return "aborted by the progress callback";
    case IlqrStatus::kNotSolved: return "not solved";
  }
  return "unknown";
}

/// Which convergence test ended the solve.
enum class IlqrConvergence { kNone = 0, kFeedforward, kExpectedDecrease, kCostDecrease };

inline const char* to_string(IlqrConvergence c) {
  switch (c) {
    case IlqrConvergence::kNone: return "none";
    case IlqrConvergence::kFeedforward: return "feedforward norm";
    case IlqrConvergence::kExpectedDecrease: return "expected decrease";
    case IlqrConvergence::kCostDecrease: return "relative cost decrease";
  }
  return "unknown";
}

struct IlqrOptions {
  int max_iterations = 50;               ///< forward passes (each after one backward pass)
  double cost_tolerance = 1e-9;          ///< relative cost decrease / expected decrease
  double feedforward_tolerance = 1e-7;   ///< max_t ||k_t||_inf / (1 + ||u_t||_inf)
  double convergence_mu_max = 1e-6;      ///< feedforward test only when mu <= this
  // Levenberg-Marquardt regularisation of Quu (same units as Quu).
  double mu_init = 0.0;
  double mu_min = 1e-8;
  double mu_max = 1e10;
  double mu_factor = 1.6;
  // Backtracking line search: alpha = 1, ls_factor, ls_factor^2, ... (max_line_search trials).
  int max_line_search = 10;
  double ls_factor = 0.5;
  double armijo = 0.1;                   ///< accept when actual >= armijo * expected decrease
  /// After kIterationLimit, run one more backward pass so K_t belongs to (x*, u*).
  bool refresh_gains = true;
  /// With bounds: the first `unconstrained_warmup` iterations compute K, k without the bounds
  /// (riccati_gains, full feedback) and only clamp u in the forward pass. Far from the optimum
  /// the box QP clamps most inputs and zeroes their feedback rows; long rollouts of an
  /// open-loop unstable plant then diverge for all but tiny alpha. One unconstrained pass brings
  /// the trajectory near the reference, after which the box QP takes over.
  int unconstrained_warmup = 1;
  BoxQpOptions<double> box_qp{};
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
  double initial_cost = 0.0;
  double final_cost = 0.0;
  double solve_time_s = 0.0;
};

/// Progress callback: called after every iteration from inside solve() (no allocation on
/// the solver's side). Return false to stop the solve with IlqrStatus::kAborted.
using IlqrProgressCallback = bool (*)(const IlqrIterationStats& stats, void* user_data);

template <class Model>
class Ilqr {
 public:
  static constexpr int kN = Model::kStates;
  static constexpr int kM = Model::kInputs;
  using StateVec = Eigen::Matrix<double, kN, 1>;
  using InputVec = Eigen::Matrix<double, kM, 1>;
  using StateMat = Eigen::Matrix<double, kN, kN>;
  using InputMat = Eigen::Matrix<double, kN, kM>;   ///< B (n x m), as in the contract
  using InputWeight = Eigen::Matrix<double, kM, kM>;
  using GainMat = Eigen::Matrix<double, kM, kN>;
  static_assert(std::is_same<typename Model::StateVec, StateVec>::value, "StateVec: n x 1 double");
  static_assert(std::is_same<typename Model::InputVec, InputVec>::value, "InputVec: m x 1 double");
  static_assert(std::is_same<typename Model::StateMat, StateMat>::value, "StateMat: n x n double");
  static_assert(std::is_same<typename Model::InputMat, InputMat>::value, "InputMat: n x m double");

  /// Bytes of per-knot storage (x, x_trial, xref, u, u_trial, uref, k, K).
  static constexpr std::size_t bytes_per_knot() {
    return 3 * sizeof(StateVec) + 4 * sizeof(InputVec) + sizeof(GainMat);
  }

  /// Q = Qf = I, R = I, no bounds, zero references and controls. horizon > 0 reserves.
  explicit Ilqr(const Model& model, int horizon = 0, const IlqrOptions& options = IlqrOptions{})
      : model_(model), options_(options), options_valid_(valid(options)) {
    Q_.setIdentity();
    Qf_.setIdentity();
    R_.setIdentity();
    q_diag_.setOnes();
    qf_diag_.setOnes();
    r_diag_.setOnes();
    lux_zero_.setZero();
    u_min_.setConstant(-std::numeric_limits<double>::infinity());
    u_max_.setConstant(std::numeric_limits<double>::infinity());
    x0_.setZero();
    reserve_stats();
    if (horizon > 0) reserve(horizon);
  }

  // ---- set-up (may allocate) ----------------------------------------------------------------

  /// Allocates every per-knot array for N knots (N controls, N+1 states) and resets
  /// references, controls and gains to zero. Returns false (and empties the arrays) for N < 1.
  bool reserve(int N) {
    horizon_ = N > 0 ? N : 0;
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
    cost_ = 0.0;
    stats_ = IlqrSolveStats{};
    return horizon_ > 0;
  }

  int horizon() const { return horizon_; }
  /// Bytes held by the per-knot arrays.
  std::size_t memory_bytes() const {
    return (x_.capacity() + x_trial_.capacity() + xref_.capacity()) * sizeof(StateVec) +
           (u_.capacity() + u_trial_.capacity() + uref_.capacity() + k_.capacity()) *
               sizeof(InputVec) +
           K_.capacity() * sizeof(GainMat);
  }

  /// Options (resizes the iteration log if max_iterations grew). Returns false (and keeps
  /// the previous options) if invalid; invalid constructor options make solve() return
  /// kInvalidInput.
  bool set_options(const IlqrOptions& o) {
    if (!valid(o)) return false;
    options_ = o;
    options_valid_ = true;
    reserve_stats();
    return true;
  }
  const IlqrOptions& options() const { return options_; }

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
    return true;
  }
  const StateMat& state_weight() const { return Q_; }
  const InputWeight& input_weight() const { return R_; }
  const StateMat& terminal_weight() const { return Qf_; }

  /// Box bounds on every u_t (entries may be +-inf). Returns false unless lower <= upper.
  bool set_input_bounds(const InputVec& lower, const InputVec& upper) {
    for (int i = 0; i < kM; ++i)
      if (!(lower(i) <= upper(i)) || std::isnan(lower(i)) || std::isnan(upper(i))) return false;
    u_min_ = lower;
    u_max_ = upper;
    bounded_ = false;
    for (int i = 0; i < kM; ++i)
      bounded_ = bounded_ || std::isfinite(lower(i)) || std::isfinite(upper(i));
    return true;
  }
  void clear_input_bounds() {
    u_min_.setConstant(-std::numeric_limits<double>::infinity());
    u_max_.setConstant(std::numeric_limits<double>::infinity());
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
    u_[idx(t)] = u;
    return true;
  }
  void set_controls(const InputVec& u) { std::fill(u_.begin(), u_.end(), u); }

  /// Progress callback (function pointer + user pointer: nothing to allocate).
  void set_progress_callback(IlqrProgressCallback cb, void* user_data = nullptr) {
    callback_ = cb;
    callback_data_ = user_data;
  }

  // ---- solve (no heap allocation) -----------------------------------------------------------

  /// Optimises the controls from the initial state x0, warm-started from the stored control
  /// sequence. Allocation free, exception free.
  IlqrStatus solve(const StateVec& x0) {
    using Clock = std::chrono::steady_clock;
    const Clock::time_point t_solve = Clock::now();
    stats_ = IlqrSolveStats{};
    num_iter_stats_ = 0;
    if (horizon_ < 1) return finish(IlqrStatus::kNotReserved, t_solve);
    if (!options_valid_) return finish(IlqrStatus::kInvalidInput, t_solve);
    if (!x0.allFinite()) return finish(IlqrStatus::kNonFinite, t_solve);
    x0_ = x0;
    for (int t = 0; t < horizon_; ++t) clamp_input(u_[idx(t)]);
    cost_ = rollout_open_loop();
    ++stats_.rollouts;
    stats_.initial_cost = cost_;
    if (!std::isfinite(cost_)) return finish(IlqrStatus::kNonFinite, t_solve);

    double mu = options_.mu_init;
    double dmu = 1.0;
    bool cost_converged = false;  // previous accepted step decreased J by < tolerance
    bool stepped = false;         // trajectory changed since the last backward pass
    for (int iter = 0;; ++iter) {
      IlqrIterationStats it;
      it.iteration = iter;
      const Clock::time_point t_iter = Clock::now();
      // 1. backward pass, restarted with a larger mu until it succeeds
      BackwardResult bw;
      for (;;) {
        ++stats_.backward_passes;
        bw = backward_pass(mu, iter < options_.unconstrained_warmup);
        if (bw.ok) break;
        if (bw.non_finite) return finish(IlqrStatus::kNonFinite, t_solve);
        ++it.backward_restarts;
        increase_mu(mu, dmu);
        if (mu > options_.mu_max) return finish(IlqrStatus::kBackwardPassFailed, t_solve);
      }
      stepped = false;
      const Clock::time_point t_bw = Clock::now();
      it.backward_time_s = seconds(t_iter, t_bw);
      it.mu = mu;
      it.feedforward_norm = bw.feedforward_norm;
      it.clamped_inputs = bw.clamped;
      it.cost = cost_;
      const double expected_full = -(bw.dV1 + bw.dV2);
      it.expected_decrease = expected_full;
      // 2. convergence tests on the fresh backward pass
      IlqrConvergence conv = IlqrConvergence::kNone;
      if (cost_converged)
        conv = IlqrConvergence::kCostDecrease;
      else if (bw.feedforward_norm <= options_.feedforward_tolerance &&
               mu <= options_.convergence_mu_max)
        conv = IlqrConvergence::kFeedforward;
      else if (expected_full <= options_.cost_tolerance * std::abs(cost_))
        conv = IlqrConvergence::kExpectedDecrease;
      if (conv != IlqrConvergence::kNone) {
        stats_.convergence = conv;
        it.time_s = seconds(t_iter, Clock::now());
        if (!record(it)) return finish(IlqrStatus::kAborted, t_solve);
        return finish(IlqrStatus::kConverged, t_solve);
      }
      if (iter >= options_.max_iterations) {  // only reached through the gain refresh
        it.time_s = seconds(t_iter, Clock::now());
        if (!record(it)) return finish(IlqrStatus::kAborted, t_solve);
        return finish(IlqrStatus::kIterationLimit, t_solve);
      }
      // 3. forward pass with backtracking line search
      double alpha = 1.0;
      for (int ls = 0; ls < options_.max_line_search; ++ls, alpha *= options_.ls_factor) {
        const double J_trial = rollout_closed_loop(alpha);
        ++stats_.rollouts;
        ++it.line_search_trials;
        const double expected = -(alpha * bw.dV1 + alpha * alpha * bw.dV2);
        const double actual = cost_ - J_trial;
        it.expected_decrease = expected;
        if (std::isfinite(J_trial) && actual > 0.0 && actual >= options_.armijo * expected) {
          std::swap(x_, x_trial_);
          std::swap(u_, u_trial_);
          it.accepted = true;
          it.alpha = alpha;
          it.cost_decrease = actual;
          cost_converged = actual < options_.cost_tolerance * std::abs(cost_);
          cost_ = J_trial;
          stepped = true;
          break;
        }
      }
      it.cost = cost_;
      const Clock::time_point t_fw = Clock::now();
      it.forward_time_s = seconds(t_bw, t_fw);
      it.time_s = seconds(t_iter, t_fw);
      if (it.accepted) {
        decrease_mu(mu, dmu);
      } else {
        increase_mu(mu, dmu);
      }
      if (!record(it)) return finish(IlqrStatus::kAborted, t_solve);
      if (!it.accepted && mu > options_.mu_max) return finish(IlqrStatus::kNoDescent, t_solve);
      // Last forward pass: stop here, or go round once more for the gain refresh (the loop
      // then ends after the backward pass, at the check iter >= max_iterations above).
      if (iter + 1 >= options_.max_iterations && !(options_.refresh_gains && stepped))
        return finish(IlqrStatus::kIterationLimit, t_solve);
    }
  }

  /// Building blocks of solve(), public for tools and benchmarks (allocation free):
  /// rollout() simulates the stored controls open loop from x0 (clamped to the bounds) and
  /// returns J (NaN on a non-finite state); compute_gains() runs one backward pass at the
  /// current trajectory (time-varying LQR about it) and returns false if Quu + mu I is not PD
  /// or a value is non-finite. With bounds the box QP is used unless `unconstrained`.
  double rollout(const StateVec& x0) {
    x0_ = x0;
    for (int t = 0; t < horizon_; ++t) clamp_input(u_[idx(t)]);
    cost_ = horizon_ > 0 ? rollout_open_loop() : 0.0;
    return cost_;
  }
  bool compute_gains(double mu = 0.0, bool unconstrained = false) {
    if (horizon_ < 1) return false;
    last_backward_ = backward_pass(mu, unconstrained);
    return last_backward_.ok;
  }
  /// Expected decrease -dJ(alpha) of the last compute_gains().
  double expected_decrease(double alpha) const {
    return -(alpha * last_backward_.dV1 + alpha * alpha * last_backward_.dV2);
  }

  // ---- results --------------------------------------------------------------------------------

  IlqrStatus status() const { return stats_.status; }
  /// J of the current trajectory (x*, u* after a solve).
  double cost() const { return cost_; }
  const IlqrSolveStats& stats() const { return stats_; }
  int num_iteration_stats() const { return num_iter_stats_; }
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

  /// Stage cost l_t(x, u) and terminal cost l_N(x) with the stored weights and references.
  double stage_cost(int t, const StateVec& x, const InputVec& u) const {
    const StateVec e = x - xref_[idx(t)];
    const InputVec du = u - uref_[idx(t)];
    if (diagonal_weights_)
      return 0.5 * e.dot(q_diag_.cwiseProduct(e)) + 0.5 * du.dot(r_diag_.cwiseProduct(du));
    return 0.5 * e.dot(Q_.lazyProduct(e)) + 0.5 * du.dot(R_.lazyProduct(du));
  }
  double terminal_cost(const StateVec& x) const {
    const StateVec e = x - xref_[idx(horizon_)];
    if (diagonal_weights_) return 0.5 * e.dot(qf_diag_.cwiseProduct(e));
    return 0.5 * e.dot(Qf_.lazyProduct(e));
  }

 private:
  struct BackwardResult {
    bool ok = false;
    bool non_finite = false;
    double dV1 = 0.0;  ///< first-order term of the expected change dJ(alpha)
    double dV2 = 0.0;  ///< second-order term
    double feedforward_norm = 0.0;
    int clamped = 0;
  };

  static std::size_t idx(int t) { return static_cast<std::size_t>(t); }
  template <typename Derived>
  static bool symmetric(const Eigen::MatrixBase<Derived>& W) {
    const double scale = std::max(1.0, W.cwiseAbs().maxCoeff());
    return (W - W.transpose()).cwiseAbs().maxCoeff() <= 1e-12 * scale;
  }
  static bool valid(const IlqrOptions& o) {
    return o.max_iterations >= 0 && o.max_line_search >= 1 && o.ls_factor > 0.0 &&
           o.ls_factor < 1.0 && o.armijo >= 0.0 && o.armijo < 1.0 && o.mu_init >= 0.0 &&
           o.mu_min > 0.0 && o.mu_max >= o.mu_min && o.mu_factor > 1.0 &&
           o.cost_tolerance >= 0.0 && o.feedforward_tolerance >= 0.0 &&
           o.box_qp.max_iterations >= 1 && o.box_qp.step_factor > 0.0 &&
           o.box_qp.step_factor < 1.0;
  }
  static double seconds(std::chrono::steady_clock::time_point a,
                        std::chrono::steady_clock::time_point b) {
    return std::chrono::duration<double>(b - a).count();
  }

  void reserve_stats() {
    const std::size_t need = static_cast<std::size_t>(options_.max_iterations) + 1;
    if (iter_stats_.size() < need) iter_stats_.resize(need);
  }

  void clamp_input(InputVec& u) const {
    if (bounded_) u = u.cwiseMax(u_min_).cwiseMin(u_max_);
  }

  IlqrStatus finish(IlqrStatus s, std::chrono::steady_clock::time_point t0) {
    stats_.status = s;
    stats_.final_cost = cost_;
    stats_.iterations = num_iter_stats_;
    stats_.solve_time_s = seconds(t0, std::chrono::steady_clock::now());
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
  double rollout_open_loop() {
    x_[0] = x0_;
    double J = 0.0;
    for (int t = 0; t < horizon_; ++t) {
      J += stage_cost(t, x_[idx(t)], u_[idx(t)]);
      model_.step(x_[idx(t)], u_[idx(t)], x_[idx(t + 1)]);
    }
    J += terminal_cost(x_[idx(horizon_)]);
    if (!x_[idx(horizon_)].allFinite()) return std::numeric_limits<double>::quiet_NaN();
    return J;
  }

  /// Trial trajectory into x_trial_, u_trial_ with the feedback law of step alpha; returns J.
  double rollout_closed_loop(double alpha) {
    x_trial_[0] = x0_;
    double J = 0.0;
    for (int t = 0; t < horizon_; ++t) {
      const std::size_t i = idx(t);
      InputVec& u = u_trial_[i];
      u = u_[i] + alpha * k_[i];
      u.noalias() += K_[i] * (x_trial_[i] - x_[i]);
      clamp_input(u);
      J += stage_cost(t, x_trial_[i], u);
      model_.step(x_trial_[i], u, x_trial_[i + 1]);
      if (!std::isfinite(J)) return std::numeric_limits<double>::quiet_NaN();
    }
    J += terminal_cost(x_trial_[idx(horizon_)]);
    if (!x_trial_[idx(horizon_)].allFinite()) return std::numeric_limits<double>::quiet_NaN();
    return J;
  }

  /// Backward pass at the current (x_, u_) with regularisation mu; fills K_, k_.
  BackwardResult backward_pass(double mu, bool unconstrained_pass) {
    BackwardResult r;
    const std::size_t N = idx(horizon_);
    e_ = x_[N] - xref_[N];
    P_ = Qf_;
    if (diagonal_weights_)
      p_ = qf_diag_.cwiseProduct(e_);
    else
      p_.noalias() = Qf_ * e_;
    p0_ = p_;
    const bool use_box = bounded_ && !unconstrained_pass;
    for (int t = horizon_ - 1; t >= 0; --t) {
      const std::size_t i = idx(t);
      model_.linearize(x_[i], u_[i], x_next_, A_, B_);
      e_ = x_[i] - xref_[i];
      du_ = u_[i] - uref_[i];
      if (diagonal_weights_) {
        lx_ = q_diag_.cwiseProduct(e_);
        lu_ = r_diag_.cwiseProduct(du_);
      } else {
        lx_.noalias() = Q_.lazyProduct(e_);
        lu_.noalias() = R_.lazyProduct(du_);
      }
      riccati_q_function<kN, kM, double>(A_, B_, P_, p_, Q_, lux_zero_, R_, lx_, lu_, qf_, ws_);
      if (use_box) {
        Huu_ = qf_.Quu;
        Huu_.diagonal().array() += mu;
        lo_ = u_min_ - u_[i];
        hi_ = u_max_ - u_[i];
        const BoxQpStatus s = box_qp<kM, double>(Huu_, qf_.Qu, lo_, hi_, k_[i], options_.box_qp, qp_);
        if (!box_qp_usable(s)) {
          r.non_finite = (s == BoxQpStatus::kNonFinite || s == BoxQpStatus::kInvalidBounds);
          return r;
        }
        k_[i] = qp_.x;
        qp_.solve_free(qf_.Qux, K_[i]);
        K_[i] = -K_[i];
        r.clamped += kM - qp_.num_free;
      } else {
        const RiccatiStatus s = riccati_gains<kN, kM, double>(qf_, mu, K_[i], k_[i], ws_);
        if (s != RiccatiStatus::kOk) {
          r.non_finite = (s == RiccatiStatus::kNonFinite) || !qf_.Quu.allFinite();
          return r;
        }
      }
      // Expected change of the LQ model under du = K dx + alpha k (exact also for clamped K):
      // split the value gradient p = p0 + p1, p0 = costate of the nominal under the feedback K,
      // p1 = the part driven by k (zero for unconstrained, unregularised gains).
      //   dJ(alpha) = alpha sum k^T Qu0 + alpha^2 sum [k^T (Qu - Qu0) + 1/2 k^T Quu k]
      //   Qu0 = lu + B^T p0+,  p0 = lx + A^T p0+ + K^T Qu0
      Qu0_ = lu_;
      Qu0_.noalias() += B_.transpose().lazyProduct(p0_);
      Qx0_ = lx_;
      Qx0_.noalias() += A_.transpose().lazyProduct(p0_);
      p0_ = Qx0_;
      p0_.noalias() += K_[i].transpose().lazyProduct(Qu0_);
      r.dV1 += k_[i].dot(Qu0_);
      r.dV2 += k_[i].dot(qf_.Qu - Qu0_) + 0.5 * k_[i].dot(qf_.Quu * k_[i]);
      riccati_value<kN, kM, double>(qf_, K_[i], k_[i], P_, p_);
      const double ff = k_[i].template lpNorm<Eigen::Infinity>() /
                        (1.0 + u_[i].template lpNorm<Eigen::Infinity>());
      r.feedforward_norm = std::max(r.feedforward_norm, ff);
    }
    if (!P_.allFinite() || !p_.allFinite() || !std::isfinite(r.dV1) || !std::isfinite(r.dV2)) {
      r.non_finite = true;
      return r;
    }
    r.ok = true;
    return r;
  }

  template <typename T>
  using AlignedVector = std::vector<T, Eigen::aligned_allocator<T>>;

  Model model_;
  IlqrOptions options_;
  bool options_valid_ = true;
  int horizon_ = 0;
  // cost and bounds
  StateMat Q_, Qf_;
  InputWeight R_;
  bool diagonal_weights_ = true;  ///< Q, Qf, R diagonal: element-wise products on hot paths
  StateVec q_diag_, qf_diag_;
  InputVec r_diag_;
  GainMat lux_zero_;
  InputVec u_min_, u_max_;
  bool bounded_ = false;
  // per-knot storage
  AlignedVector<StateVec> x_, x_trial_, xref_;
  AlignedVector<InputVec> u_, u_trial_, uref_, k_;
  AlignedVector<GainMat> K_;
  StateVec x0_;
  double cost_ = 0.0;
  // backward-pass workspace
  StateMat A_, P_;
  InputMat B_;
  StateVec x_next_, e_, lx_, p_, p0_, Qx0_;
  InputVec du_, lu_, lo_, hi_, Qu0_;
  InputWeight Huu_;
  QFunction<kN, kM, double> qf_;
  RiccatiWorkspace<kN, kM, double> ws_;
  BoxQpResult<kM, double> qp_;
  // statistics
  IlqrSolveStats stats_;
  std::vector<IlqrIterationStats> iter_stats_;
  int num_iter_stats_ = 0;
  BackwardResult last_backward_{};
  IlqrProgressCallback callback_ = nullptr;
  void* callback_data_ = nullptr;
};

}  // namespace slungload
