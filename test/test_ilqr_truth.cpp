// An iLQR that tells the truth: tests on small models, each against an oracle written here.
//  - riccati_value returns an exactly symmetric P (==);
//  - the clamped-gain expected decrease dJ(alpha) equals the exact change of the LQ model
//    (a linear model with quadratic cost, rolled out here without clamping) for several alpha,
//    with bounds active, where Tassa's simpler formula (p1 = 0) is measurably wrong;
//  - convergence is only declared beside a small feedforward, and a cost-decrease exit
//    follows a full step;
//  - regularisation: a nonconvex problem whose unregularised backward pass fails converges
//    with control or state regularisation; a badly scaled copy converges only with the
//    scaled (relative) mu;
//  - the linearisation cache: a rejected line search or a regularisation increase does not
//    linearise again (calls counted by a wrapper model), and results are identical to the
//    uncached path.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

#include <Eigen/Dense>

#include "slungload/solvers/ilqr.hpp"
#include "slungload/solvers/riccati.hpp"
#include "support/fixtures.hpp"
#include "support/lq_problem.hpp"

namespace {
using namespace slungload;

// ================================================================================================
// Models of the linearisation contract
// ================================================================================================

using fixtures::LinearModel;

/// x+ = tanh(x + u) (one state, one input): bounded, so a cost that rewards |x| has a minimum,
/// while the Gauss-Newton Quu = r + B^2 P is indefinite where P < 0 and B = 1 - x+^2 ~ 1.
struct TanhModel {
  static constexpr int kStates = 1;
  static constexpr int kInputs = 1;
  using StateVec = Eigen::Matrix<double, 1, 1>;
  using InputVec = Eigen::Matrix<double, 1, 1>;
  using StateMat = Eigen::Matrix<double, 1, 1>;
  using InputMat = Eigen::Matrix<double, 1, 1>;
  void step(const StateVec& x, const InputVec& u, StateVec& x_next) const {
    x_next(0) = std::tanh(x(0) + u(0));
  }
  void linearize(const StateVec& x, const InputVec& u, StateVec& x_next, StateMat& A,
                 InputMat& B) const {
    step(x, u, x_next);
    A(0, 0) = 1.0 - x_next(0) * x_next(0);
    B(0, 0) = A(0, 0);
  }
};

/// Counts linearize() calls of any model (no compact cache: the solver stores A, B).
template <class Base>
struct CountingModel {
  static constexpr int kStates = Base::kStates;
  static constexpr int kInputs = Base::kInputs;
  using StateVec = typename Base::StateVec;
  using InputVec = typename Base::InputVec;
  using StateMat = typename Base::StateMat;
  using InputMat = typename Base::InputMat;
  Base base;
  long* calls = nullptr;
  void step(const StateVec& x, const InputVec& u, StateVec& x_next) const {
    base.step(x, u, x_next);
  }
  void linearize(const StateVec& x, const InputVec& u, StateVec& x_next, StateMat& A,
                 InputMat& B) const {
    ++*calls;
    base.linearize(x, u, x_next, A, B);
  }
};

// ================================================================================================
// 6. riccati_value: P exactly symmetric
// ================================================================================================

TEST(Riccati, ValueFunctionIsExactlySymmetric) {
  std::mt19937 rng(3u);
  std::normal_distribution<double> n(0.0, 1.0);
  constexpr int N = 7, M = 3;
  int asymmetric_inputs = 0;
  for (int trial = 0; trial < 50; ++trial) {
    QFunction<N, M, double> qf;
    Eigen::Matrix<double, N + M, N + M> G;
    for (int i = 0; i < N + M; ++i)
      for (int j = 0; j < N + M; ++j) G(i, j) = n(rng);
    Eigen::Matrix<double, N + M, N + M> H = G * G.transpose();
    // products as the backward pass forms them are symmetric only to round-off: perturb the
    // upper triangle by a few ulps so the input is not exactly symmetric
    for (int i = 0; i < N + M; ++i)
      for (int j = i + 1; j < N + M; ++j) H(i, j) *= 1.0 + 4e-16 * n(rng);
    qf.Qxx = H.topLeftCorner<N, N>();
    qf.Qux = H.bottomLeftCorner<M, N>();
    qf.Quu = H.bottomRightCorner<M, M>();
    for (int i = 0; i < N; ++i) qf.Qx(i) = n(rng);
    for (int i = 0; i < M; ++i) qf.Qu(i) = n(rng);
    Eigen::Matrix<double, M, N> K;
    Eigen::Matrix<double, M, 1> k;
    RiccatiWorkspace<N, M, double> ws;
    const RiccatiStatus gs = riccati_gains<N, M, double>(qf, 0.0, K, k, ws);
    ASSERT_EQ(gs, RiccatiStatus::kOk);
    Eigen::Matrix<double, N, N> P;
    Eigen::Matrix<double, N, 1> p;
    riccati_value<N, M, double>(qf, K, k, P, p);
    // the unsymmetrised value Qxx + K^T Quu K + K^T Qux + Qux^T K is asymmetric here
    const Eigen::Matrix<double, N, N> Praw =
        qf.Qxx + K.transpose() * qf.Quu * K + K.transpose() * qf.Qux + qf.Qux.transpose() * K;
    if (!(Praw == Praw.transpose())) ++asymmetric_inputs;
    for (int i = 0; i < N; ++i)
      for (int j = 0; j < N; ++j) ASSERT_EQ(P(i, j), P(j, i)) << i << "," << j;
    // and it is the symmetric part of the raw value (to round-off)
    EXPECT_LE((P - 0.5 * (Praw + Eigen::Matrix<double, N, N>(Praw.transpose()))).norm(),
              1e-12 * Praw.norm());
  }
  EXPECT_GT(asymmetric_inputs, 0) << "the test should see asymmetric raw values";
}

// ================================================================================================
// 7. The clamped-gain expected decrease against the exact change of the LQ model
// ================================================================================================

constexpr int kLn = 4;
constexpr int kLm = 2;
using Lin = LinearModel<kLn, kLm>;

using fixtures::LqProblem;
using fixtures::make_lq;

template <class Solver>
void setup_lq(Solver& s, const LqProblem& p) {
  ASSERT_TRUE(s.set_weights(p.Q, p.R, p.Qf));
  for (int t = 0; t <= p.N; ++t) ASSERT_TRUE(s.set_reference(t, p.xr[static_cast<std::size_t>(t)]));
  s.set_input_reference(Eigen::Vector2d::Zero());
}

/// J of the policy u = u_t + alpha k_t + K_t (x' - x_t), rolled out WITHOUT clamping: for a
/// linear model and a quadratic cost this is the LQ model itself.
double policy_cost(const LqProblem& p, const Ilqr<Lin>& s, double alpha) {
  Eigen::Vector4d x = p.x0;
  double J = 0.0;
  for (int t = 0; t < p.N; ++t) {
    const Eigen::Vector2d u =
        s.control(t) + alpha * s.feedforward(t) + s.gain(t) * (x - s.state(t));
    const Eigen::Vector4d e = x - p.xr[static_cast<std::size_t>(t)];
    J += 0.5 * e.dot(p.Q * e) + 0.5 * u.dot(p.R * u);
    x = p.model.A * x + p.model.B * u + p.model.c;
  }
  const Eigen::Vector4d e = x - p.xr.back();
  return J + 0.5 * e.dot(p.Qf * e);
}

TEST(IlqrExpectedDecrease, ClampedGainsPredictTheExactLqChange) {
  for (unsigned seed : {5u, 6u, 7u}) {
    const LqProblem p = make_lq(seed, 30);
    Ilqr<Lin> s(p.model, p.N);
    setup_lq(s, p);
    // tight bounds around a warm start that sits on them: the box QP clamps many entries
    const Eigen::Vector2d hi(0.3, 0.3), lo(-0.3, -0.3);
    ASSERT_TRUE(s.set_input_bounds(lo, hi));
    for (int t = 0; t < p.N; ++t)
      s.set_control(t, Eigen::Vector2d(t % 2 == 0 ? 0.3 : -0.3, 0.1));
    const double J0 = s.rollout(p.x0);
    ASSERT_TRUE(s.compute_gains(0.0, false));
    int clamped_rows = 0;
    for (int t = 0; t < p.N; ++t)
      for (int j = 0; j < kLm; ++j) clamped_rows += s.gain(t).row(j).norm() == 0.0 ? 1 : 0;
    ASSERT_GT(clamped_rows, 0) << "bounds must be active for this test";
    // Tassa's formula alpha sum k^T Qu + alpha^2 / 2 sum k^T Quu k, on a backward recursion
    // of the value of the solver's own (K, k) written here:
    //   Qu = R u + B^T p+, Quu = R + B^T P+ B, Qux = B^T P+ A, Qxx = Q + A^T P+ A, Qx = Q e + A^T p+
    //   P = Qxx + K^T Quu K + K^T Qux + Qux^T K,  p = Qx + K^T Quu k + K^T Qu + Qux^T k
    double t1 = 0.0, t2 = 0.0;
    {
      const auto& A = p.model.A;
      const auto& B = p.model.B;
      Eigen::Matrix4d P = p.Qf;
      Eigen::Vector4d pv = p.Qf * (s.state(p.N) - p.xr.back());
      for (int t = p.N - 1; t >= 0; --t) {
        const Eigen::Matrix<double, 2, 4>& K = s.gain(t);
        const Eigen::Vector2d& k = s.feedforward(t);
        const Eigen::Vector2d Qu = p.R * s.control(t) + B.transpose() * pv;
        const Eigen::Matrix2d Quu = p.R + B.transpose() * P * B;
        const Eigen::Matrix<double, 2, 4> Qux = B.transpose() * P * A;
        const Eigen::Matrix4d Qxx = p.Q + A.transpose() * P * A;
        const Eigen::Vector4d Qx =
            p.Q * (s.state(t) - p.xr[static_cast<std::size_t>(t)]) + A.transpose() * pv;
        t1 += k.dot(Qu);
        t2 += 0.5 * k.dot(Quu * k);
        P = Qxx + K.transpose() * Quu * K + K.transpose() * Qux + Qux.transpose() * K;
        pv = Qx + K.transpose() * Quu * k + K.transpose() * Qu + Qux.transpose() * k;
      }
    }
    for (double alpha : {1.0, 0.5, 0.25, 0.1}) {
      const double exact = policy_cost(p, s, alpha) - J0;           // dJ(alpha) of the LQ model
      const double predicted = -s.expected_decrease(alpha);         // the solver's dJ(alpha)
      const double tassa = alpha * t1 + alpha * alpha * t2;
      const double scale = std::max(1.0, std::abs(J0));
      std::printf("[ info ] seed %u alpha %.2f: exact %.9e predicted %.9e Tassa %.9e\n", seed,
                  alpha, exact, predicted, tassa);
      EXPECT_NEAR(predicted, exact, 1e-10 * scale) << "alpha " << alpha;
      // the extra term is what makes it exact for alpha < 1: the simple formula gets the
      // slope wrong (at alpha = 1 the two totals coincide, the split between d1 and d2 differs)
      if (alpha < 1.0) {
        EXPECT_GT(std::abs(tassa - exact), 1e-3 * std::abs(exact)) << alpha;
      }
    }
  }
}

// ================================================================================================
// 1. Convergence only beside a small feedforward; cost-decrease exits follow full steps
// ================================================================================================

TEST(IlqrConvergence, LooseCostToleranceDoesNotStopAtALargeStep) {
  // cost_tolerance = 0.9: the expected-decrease and cost-decrease tests pass at once (any
  // decrease is below 0.9 |J|). A solver that trusts them stops at the warm start; this one
  // requires the feedforward to be small too, and so reaches the LQ optimum (one exact step).
  const LqProblem p = make_lq(4u, 40);
  IlqrOptions o;
  o.cost_tolerance = 0.9;
  Ilqr<Lin> s(p.model, p.N, o);
  setup_lq(s, p);
  s.set_controls(Eigen::Vector2d(3.0, -2.0));
  ASSERT_EQ(s.solve(p.x0), IlqrStatus::kConverged);
  EXPECT_LE(s.stats().final_feedforward_norm, o.converged_feedforward_max);
  EXPECT_GE(s.stats().final_feedforward_norm, 0.0);
  // the optimum: one more exact LQ step changes nothing
  Ilqr<Lin> ref(p.model, p.N);
  setup_lq(ref, p);
  ASSERT_EQ(ref.solve(p.x0), IlqrStatus::kConverged);
  EXPECT_NEAR(s.cost(), ref.cost(), 1e-9 * std::abs(ref.cost()));
  EXPECT_LT(s.cost(), 0.5 * s.stats().initial_cost);
}

/// Checks the invariants of an ended solve: a converged status stands beside a small
/// feedforward, and a cost-decrease exit follows an accepted full step.
template <class Solver>
void expect_truthful(const Solver& s) {
  if (s.status() != IlqrStatus::kConverged) return;
  const IlqrOptions& o = s.options();
  EXPECT_LE(s.stats().final_feedforward_norm, o.converged_feedforward_max);
  if (s.stats().convergence == IlqrConvergence::kCostDecrease) {
    ASSERT_GE(s.num_iteration_stats(), 2);
    const IlqrIterationStats& last_step = s.iteration(s.num_iteration_stats() - 2);
    EXPECT_TRUE(last_step.accepted);
    EXPECT_EQ(last_step.alpha, 1.0);
  }
  if (s.stats().convergence == IlqrConvergence::kFeedforward) {
    EXPECT_LE(s.stats().final_feedforward_norm, o.feedforward_tolerance);
  }
}

// ================================================================================================
// 2. Regularisation on a nonconvex problem and on its badly scaled copy
// ================================================================================================

using TanhSolver = Ilqr<TanhModel>;
constexpr int kTanhN = 12;

/// J = sum_t [-1/2 q x_t^2 + 1/2 r u_t^2] - 1/2 q x_N^2 (reward for |x|, bounded by tanh),
/// from x0 = 0.1 (off the symmetric saddle at 0) with u = 0.
void setup_tanh(TanhSolver& s, double scale) {
  Eigen::Matrix<double, 1, 1> Q, R;
  Q(0, 0) = -1.0 * scale;
  R(0, 0) = 0.1 * scale;
  ASSERT_TRUE(s.set_weights(Q, R, Q));
  s.set_controls(Eigen::Matrix<double, 1, 1>::Zero());
}

/// The gradient of J by the adjoint recursion on the
/// solver's trajectory, dJ/du_t = r u_t + B_t lambda_{t+1}, relative to its value at u = 0.
double gradient_norm(const TanhSolver& s, double scale) {
  const TanhModel m;
  double lambda = -scale * s.state(kTanhN)(0), g = 0.0;
  for (int t = kTanhN - 1; t >= 0; --t) {
    TanhModel::StateVec xn;
    TanhModel::StateMat A;
    TanhModel::InputMat B;
    m.linearize(s.state(t), s.control(t), xn, A, B);
    g = std::max(g, std::abs(0.1 * scale * s.control(t)(0) + B(0, 0) * lambda));
    lambda = -scale * s.state(t)(0) + A(0, 0) * lambda;
  }
  return g;
}

TEST(IlqrRegularization, UnregularisedStepFailsOnANonconvexProblem) {
  const Eigen::Matrix<double, 1, 1> x0 = Eigen::Matrix<double, 1, 1>::Constant(0.1);
  // "unregularised": mu can only reach 1e-300
  IlqrOptions none;
  none.mu_min = 1e-300;
  none.mu_max = 1e-300;
  TanhSolver s0(TanhModel{}, kTanhN, none);
  setup_tanh(s0, 1.0);
  EXPECT_EQ(s0.solve(x0), IlqrStatus::kBackwardPassFailed) << to_string(s0.status());
  for (IlqrRegularization reg : {IlqrRegularization::kControl, IlqrRegularization::kState}) {
    IlqrOptions o;
    o.regularization = reg;
    o.feedforward_tolerance = 1e-10;
    o.cost_tolerance = 1e-14;
    TanhSolver s(TanhModel{}, kTanhN, o);
    setup_tanh(s, 1.0);
    const IlqrStatus st = s.solve(x0);
    ASSERT_EQ(st, IlqrStatus::kConverged) << to_string(reg) << ": " << to_string(st);
    expect_truthful(s);
    int restarts = 0;
    for (int i = 0; i < s.num_iteration_stats(); ++i) restarts += s.iteration(i).backward_restarts;
    EXPECT_GT(restarts, 0) << "mu must have been raised";
    EXPECT_LT(s.cost(), s.stats().initial_cost);
    EXPECT_GT(std::abs(s.state(kTanhN)(0)), 0.5) << "moved away from the saddle";
    EXPECT_LE(gradient_norm(s, 1.0), 1e-6) << to_string(reg);
    std::printf("[ info ] %s: %d iterations, J %.6f -> %.6f\n", to_string(reg),
                s.stats().iterations, s.stats().initial_cost, s.cost());
  }
}

TEST(IlqrRegularization, ScaledMuConvergesOnABadlyScaledCopyWhereAbsoluteMuFails) {
  // The same problem with the cost times 1e6: Quu ~ -1e6 at the start. With mu_max = 1e3 an
  // absolute mu cannot make Quu + mu I positive definite; mu relative to max diag Quu can.
  const Eigen::Matrix<double, 1, 1> x0 = Eigen::Matrix<double, 1, 1>::Constant(0.1);
  const double scale = 1e6;
  IlqrOptions o;
  o.mu_max = 1e3;
  o.feedforward_tolerance = 1e-10;
  o.cost_tolerance = 1e-14;
  o.scale_regularization = false;
  TanhSolver abs_mu(TanhModel{}, kTanhN, o);
  setup_tanh(abs_mu, scale);
  EXPECT_EQ(abs_mu.solve(x0), IlqrStatus::kBackwardPassFailed) << to_string(abs_mu.status());
  o.scale_regularization = true;
  TanhSolver rel_mu(TanhModel{}, kTanhN, o);
  setup_tanh(rel_mu, scale);
  ASSERT_EQ(rel_mu.solve(x0), IlqrStatus::kConverged) << to_string(rel_mu.status());
  expect_truthful(rel_mu);
  // the minimiser does not depend on the cost's scale: compare with the unit-scale solve
  IlqrOptions o1 = o;
  TanhSolver unit(TanhModel{}, kTanhN, o1);
  setup_tanh(unit, 1.0);
  ASSERT_EQ(unit.solve(x0), IlqrStatus::kConverged);
  for (int t = 0; t < kTanhN; ++t)
    EXPECT_NEAR(rel_mu.control(t)(0), unit.control(t)(0), 1e-6) << "t=" << t;
}

// ================================================================================================
// 3. The linearisation cache
// ================================================================================================

template <class Model>
void expect_identical(const Ilqr<Model>& a, const Ilqr<Model>& b) {
  ASSERT_EQ(a.status(), b.status());
  ASSERT_EQ(a.stats().iterations, b.stats().iterations);
  EXPECT_EQ(a.cost(), b.cost());
  for (int t = 0; t < a.horizon(); ++t) {
    EXPECT_TRUE(a.control(t) == b.control(t)) << "t=" << t;
    EXPECT_TRUE(a.gain(t) == b.gain(t)) << "t=" << t;
    EXPECT_TRUE(a.feedforward(t) == b.feedforward(t)) << "t=" << t;
  }
  for (int t = 0; t <= a.horizon(); ++t) EXPECT_TRUE(a.state(t) == b.state(t)) << "t=" << t;
}

/// Every iteration linearises the horizon exactly when its trajectory is new (iteration 0,
/// or after an accepted step), and never for a restart or after a rejected line search.
template <class Solver>
void expect_linearized_once_per_trajectory(const Solver& s, long calls) {
  long expected = 0;
  for (int i = 0; i < s.num_iteration_stats(); ++i) {
    const bool fresh = i == 0 || s.iteration(i - 1).accepted;
    EXPECT_EQ(s.iteration(i).linearizations, fresh ? s.horizon() : 0) << "iteration " << i;
    expected += fresh ? s.horizon() : 0;
  }
  EXPECT_EQ(s.stats().linearizations, expected);
  EXPECT_EQ(calls, expected);
}

TEST(IlqrCache, RejectedStepsAndRestartsDoNotRelinearise) {
  using CM = CountingModel<TanhModel>;
  const Eigen::Matrix<double, 1, 1> x0 = Eigen::Matrix<double, 1, 1>::Constant(0.1);
  long calls_cached = 0, calls_plain = 0;
  IlqrOptions o;
  o.feedforward_tolerance = 1e-10;
  o.cost_tolerance = 1e-14;
  o.max_line_search = 2;  // short line searches: some iterations are rejected outright
  o.max_iterations = 300;
  CM m_cached{TanhModel{}, &calls_cached}, m_plain{TanhModel{}, &calls_plain};
  Ilqr<CM> cached(m_cached, kTanhN, o);
  o.cache_linearization = false;
  Ilqr<CM> plain(m_plain, kTanhN, o);
  EXPECT_EQ(cached.cache_mode(), Ilqr<CM>::CacheMode::kFull);
  EXPECT_EQ(plain.cache_mode(), Ilqr<CM>::CacheMode::kNone);
  Eigen::Matrix<double, 1, 1> Q, R;
  Q(0, 0) = -1.0;
  R(0, 0) = 0.1;
  for (Ilqr<CM>* s : {&cached, &plain}) {
    ASSERT_TRUE(s->set_weights(Q, R, Q));
    s->set_controls(Eigen::Matrix<double, 1, 1>::Zero());
  }
  const IlqrStatus st = cached.solve(x0);
  plain.solve(x0);
  ASSERT_EQ(st, IlqrStatus::kConverged) << to_string(st);
  int rejected = 0, restarts = 0;
  for (int i = 0; i < cached.num_iteration_stats(); ++i) {
    rejected += cached.iteration(i).accepted ? 0 : 1;
    restarts += cached.iteration(i).backward_restarts;
  }
  EXPECT_GT(restarts, 0) << "the test must exercise regularisation increases";
  std::printf("[ info ] %d iterations, %d rejected, %d restarts; linearize calls %ld cached vs "
              "%ld uncached\n",
              cached.stats().iterations, rejected, restarts, calls_cached, calls_plain);
  expect_linearized_once_per_trajectory(cached, calls_cached);
  EXPECT_GT(calls_plain, calls_cached);
  expect_identical(cached, plain);
}

TEST(IlqrCache, EachTrajectoryIsLinearisedOnce) {
  // A linear model started far away with a large initial mu: several short (regularised)
  // steps, so several trajectories; each is linearised once.
  using CM = CountingModel<Lin>;
  const LqProblem p = make_lq(8u, 25);
  long calls = 0;
  CM m{p.model, &calls};
  IlqrOptions o;
  o.mu_init = 1e3;  // a large start: steps are short, several are needed, mu falls again
  Ilqr<CM> s(m, p.N, o);
  ASSERT_TRUE(s.set_weights(p.Q, p.R, p.Qf));
  for (int t = 0; t <= p.N; ++t) ASSERT_TRUE(s.set_reference(t, p.xr[static_cast<std::size_t>(t)]));
  s.set_controls(Eigen::Vector2d(5.0, -5.0));
  ASSERT_EQ(s.solve(p.x0), IlqrStatus::kConverged);
  expect_truthful(s);
  expect_linearized_once_per_trajectory(s, calls);
}

}  // namespace
