// Tests of the box QP and the iLQR solver, each against an oracle written here:
//  - box QP: brute-force enumeration of active sets, and the KKT conditions;
//  - iLQR on a linear model with quadratic cost: a plain finite-horizon Riccati recursion
//    (absolute coordinates, envelope-theorem form, independent of riccati.hpp);
//  - iLQR on the slung load (SlungLoadDiscrete, dt = 1 ms, spiral from the trim): cost
//    monotonicity and the vanishing (projected) gradient by an adjoint recursion.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

#include <Eigen/Dense>

#include "slungload/solvers/box_qp.hpp"
#include "slungload/model/discrete.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/control/weights.hpp"
#include "support/fixtures.hpp"
#include "support/lq_problem.hpp"

namespace {
using namespace slungload;

constexpr double kInf = std::numeric_limits<double>::infinity();

// ================================================================================================
// Box QP
// ================================================================================================

template <int M>
struct RandomQp {
  Eigen::Matrix<double, M, M> H;
  Eigen::Matrix<double, M, 1> g, lo, hi;
};

template <int M>
RandomQp<M> random_qp(std::mt19937& rng, double cond_scale = 1.0) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> w(0.1, 2.0);
  RandomQp<M> q;
  Eigen::Matrix<double, M, M> G;
  for (int i = 0; i < M; ++i)
    for (int j = 0; j < M; ++j) G(i, j) = n(rng);
  q.H = G * G.transpose() * cond_scale + 0.1 * Eigen::Matrix<double, M, M>::Identity();
  for (int i = 0; i < M; ++i) {
    q.g(i) = 3.0 * n(rng);
    const double c = n(rng);
    q.lo(i) = c - w(rng);
    q.hi(i) = c + w(rng);
  }
  return q;
}

template <int M>
double qp_value(const RandomQp<M>& q, const Eigen::Matrix<double, M, 1>& x) {
  return 0.5 * x.dot(q.H * x) + q.g.dot(x);
}

/// Global minimiser by enumeration of all 3^M assignments (free / at lower / at upper): for
/// each, the free entries solve the reduced stationarity H_ff x_f = -(g + H_fc x_c)_f; the
/// feasible candidate with the smallest value is the global minimiser of the convex QP.
template <int M>
Eigen::Matrix<double, M, 1> brute_force(const RandomQp<M>& q) {
  int total = 1;
  for (int i = 0; i < M; ++i) total *= 3;
  double best = kInf;
  Eigen::Matrix<double, M, 1> xbest = Eigen::Matrix<double, M, 1>::Zero();
  for (int code = 0; code < total; ++code) {
    int c = code;
    int state[M];
    std::vector<int> fr;
    Eigen::Matrix<double, M, 1> x = Eigen::Matrix<double, M, 1>::Zero();
    for (int i = 0; i < M; ++i) {
      state[i] = c % 3;
      c /= 3;
      if (state[i] == 0) fr.push_back(i);
      if (state[i] == 1) x(i) = q.lo(i);
      if (state[i] == 2) x(i) = q.hi(i);
    }
    const int nf = static_cast<int>(fr.size());
    if (nf > 0) {
      Eigen::MatrixXd Hff(nf, nf);
      Eigen::VectorXd r(nf);
      const Eigen::Matrix<double, M, 1> Hx = q.H * x;
      for (int a = 0; a < nf; ++a) {
        r(a) = -(q.g(fr[static_cast<std::size_t>(a)]) + Hx(fr[static_cast<std::size_t>(a)]));
        for (int b = 0; b < nf; ++b)
          Hff(a, b) = q.H(fr[static_cast<std::size_t>(a)], fr[static_cast<std::size_t>(b)]);
      }
      const Eigen::VectorXd xf = Hff.ldlt().solve(r);
      for (int a = 0; a < nf; ++a) x(fr[static_cast<std::size_t>(a)]) = xf(a);
    }
    bool feasible = true;
    for (int i = 0; i < M; ++i)
      feasible = feasible && x(i) >= q.lo(i) - 1e-12 && x(i) <= q.hi(i) + 1e-12;
    if (!feasible) continue;
    const double v = qp_value(q, x);
    if (v < best) {
      best = v;
      xbest = x;
    }
  }
  return xbest;
}

template <int M>
void expect_kkt(const RandomQp<M>& q, const BoxQpResult<M>& r, double tol) {
  const Eigen::Matrix<double, M, 1> grad = q.H * r.x + q.g;
  const double scale = std::max(1.0, q.g.template lpNorm<Eigen::Infinity>());
  for (int i = 0; i < M; ++i) {
    ASSERT_GE(r.x(i), q.lo(i));
    ASSERT_LE(r.x(i), q.hi(i));
    if (r.x(i) > q.lo(i) && r.x(i) < q.hi(i)) {
      EXPECT_NEAR(grad(i), 0.0, tol * scale) << "interior entry " << i;
    } else if (r.x(i) == q.lo(i)) {
      EXPECT_GE(grad(i), -tol * scale) << "entry " << i << " at lower bound";
    } else {
      EXPECT_LE(grad(i), tol * scale) << "entry " << i << " at upper bound";
    }
  }
}

template <int M>
void run_brute_force_suite(unsigned seed, int trials) {
  std::mt19937 rng(seed);
  BoxQpOptions<double> opt;
  BoxQpResult<M> r;
  int active = 0;
  for (int k = 0; k < trials; ++k) {
    const RandomQp<M> q = random_qp<M>(rng);
    const Eigen::Matrix<double, M, 1> x0 = Eigen::Matrix<double, M, 1>::Zero();
    const BoxQpStatus s = box_qp<M>(q.H, q.g, q.lo, q.hi, x0, opt, r);
    ASSERT_TRUE(box_qp_usable(s)) << to_string(s);
    const Eigen::Matrix<double, M, 1> xb = brute_force<M>(q);
    // The QP is strictly convex (H >= 0.1 I): the minimiser is unique, so the iterate must
    // agree with enumeration to round-off of the reduced solves (cond(H) <~ 1e3 here).
    EXPECT_LE((r.x - xb).template lpNorm<Eigen::Infinity>(), 1e-9 * (1.0 + xb.norm()))
        << "trial " << k;
    EXPECT_LE(qp_value(q, r.x), qp_value(q, xb) + 1e-12 * (1.0 + std::abs(qp_value(q, xb))));
    expect_kkt<M>(q, r, 1e-9);
    active += M - r.num_free;
  }
  EXPECT_GT(active, 0) << "the random suite should exercise active bounds";
}

TEST(BoxQp, MatchesBruteForceM2) { run_brute_force_suite<2>(1u, 300); }
TEST(BoxQp, MatchesBruteForceM4) { run_brute_force_suite<4>(2u, 300); }
TEST(BoxQp, MatchesBruteForceM6) { run_brute_force_suite<6>(3u, 150); }

TEST(BoxQp, KktOnRandomM8WithWarmStarts) {
  std::mt19937 rng(7u);
  std::normal_distribution<double> n(0.0, 1.0);
  BoxQpOptions<double> opt;
  BoxQpResult<8> r, r2;
  for (int k = 0; k < 200; ++k) {
    const RandomQp<8> q = random_qp<8>(rng, k % 2 == 0 ? 1.0 : 100.0);
    Eigen::Matrix<double, 8, 1> x0;
    for (int i = 0; i < 8; ++i) x0(i) = 5.0 * n(rng);  // infeasible on purpose: gets clamped
    ASSERT_TRUE(box_qp_usable(box_qp<8>(q.H, q.g, q.lo, q.hi, x0, opt, r)));
    expect_kkt<8>(q, r, 1e-9);
    // a cold start reaches the same unique minimiser
    ASSERT_TRUE(box_qp_usable(
        box_qp<8>(q.H, q.g, q.lo, q.hi, Eigen::Matrix<double, 8, 1>::Zero(), opt, r2)));
    EXPECT_LE((r.x - r2.x).lpNorm<Eigen::Infinity>(), 1e-9 * (1.0 + r.x.norm()));
  }
}

TEST(BoxQp, UnboundedIsNewtonStep) {
  std::mt19937 rng(11u);
  const RandomQp<8> q = random_qp<8>(rng);
  const Eigen::Matrix<double, 8, 1> lo = Eigen::Matrix<double, 8, 1>::Constant(-kInf);
  const Eigen::Matrix<double, 8, 1> hi = Eigen::Matrix<double, 8, 1>::Constant(kInf);
  BoxQpResult<8> r;
  const BoxQpStatus s =
      box_qp<8>(q.H, q.g, lo, hi, Eigen::Matrix<double, 8, 1>::Zero(), BoxQpOptions<double>{}, r);
  EXPECT_EQ(s, BoxQpStatus::kGradientSmall) << to_string(s);
  const Eigen::Matrix<double, 8, 1> xs = -q.H.inverse() * q.g;
  EXPECT_LE((r.x - xs).lpNorm<Eigen::Infinity>(), 1e-11 * (1.0 + xs.norm()));
  EXPECT_EQ(r.num_free, 8);
}

TEST(BoxQp, SolveFreeIsInverseOfFreeBlock) {
  std::mt19937 rng(5u);
  BoxQpResult<6> r;
  for (int k = 0; k < 50; ++k) {
    RandomQp<6> q = random_qp<6>(rng);
    q.g *= 10.0;  // push several entries onto bounds
    box_qp<6>(q.H, q.g, q.lo, q.hi, Eigen::Matrix<double, 6, 1>::Zero(), BoxQpOptions<double>{}, r);
    ASSERT_TRUE(box_qp_usable(r.status));
    std::vector<int> fr;
    for (int i = 0; i < 6; ++i)
      if (r.free(i)) fr.push_back(i);
    const int nf = static_cast<int>(fr.size());
    Eigen::Matrix<double, 6, 3> rhs = Eigen::Matrix<double, 6, 3>::Random(), out;
    r.solve_free(rhs, out);
    Eigen::Matrix<double, 6, 3> expect = Eigen::Matrix<double, 6, 3>::Zero();
    if (nf > 0) {
      Eigen::MatrixXd Hff(nf, nf), Rf(nf, 3);
      for (int a = 0; a < nf; ++a) {
        Rf.row(a) = rhs.row(fr[static_cast<std::size_t>(a)]);
        for (int b = 0; b < nf; ++b)
          Hff(a, b) = q.H(fr[static_cast<std::size_t>(a)], fr[static_cast<std::size_t>(b)]);
      }
      const Eigen::MatrixXd Xf = Hff.inverse() * Rf;
      for (int a = 0; a < nf; ++a) expect.row(fr[static_cast<std::size_t>(a)]) = Xf.row(a);
    }
    EXPECT_LE((out - expect).lpNorm<Eigen::Infinity>(), 1e-10 * (1.0 + expect.norm()));
  }
}

TEST(BoxQp, AllClampedAndFailures) {
  Eigen::Matrix<double, 3, 3> H = Eigen::Matrix<double, 3, 3>::Identity();
  Eigen::Matrix<double, 3, 1> g(10.0, -10.0, 10.0), lo(-1.0, -1.0, -1.0), hi(1.0, 1.0, 1.0);
  BoxQpResult<3> r;
  const BoxQpOptions<double> opt;
  EXPECT_EQ(box_qp<3>(H, g, lo, hi, Eigen::Vector3d::Zero(), opt, r), BoxQpStatus::kAllClamped);
  EXPECT_EQ(r.x, Eigen::Vector3d(-1.0, 1.0, -1.0));
  EXPECT_EQ(r.num_free, 0);
  Eigen::Matrix<double, 3, 2> rhs = Eigen::Matrix<double, 3, 2>::Ones(), out;
  r.solve_free(rhs, out);
  EXPECT_EQ(out, (Eigen::Matrix<double, 3, 2>::Zero()));
  // invalid bounds
  Eigen::Matrix<double, 3, 1> bad_hi(1.0, -2.0, 1.0);
  EXPECT_EQ(box_qp<3>(H, g, lo, bad_hi, Eigen::Vector3d::Zero(), opt, r),
            BoxQpStatus::kInvalidBounds);
  // indefinite Hessian with an unbounded free direction
  Eigen::Matrix<double, 3, 3> Hn = H;
  Hn(1, 1) = -1.0;
  Eigen::Matrix<double, 3, 1> g0(0.1, 0.1, 0.1), lo_inf = Eigen::Vector3d::Constant(-kInf),
                              hi_inf = Eigen::Vector3d::Constant(kInf);
  EXPECT_EQ(box_qp<3>(Hn, g0, lo_inf, hi_inf, Eigen::Vector3d::Zero(), opt, r),
            BoxQpStatus::kNotPositiveDefinite);
  Eigen::Matrix<double, 3, 1> g_nan(0.1, std::nan(""), 0.1);
  EXPECT_EQ(box_qp<3>(H, g_nan, lo, hi, Eigen::Vector3d::Zero(), opt, r), BoxQpStatus::kNonFinite);
  for (int s = 0; s <= static_cast<int>(BoxQpStatus::kInvalidBounds); ++s)
    EXPECT_STRNE(to_string(static_cast<BoxQpStatus>(s)), "unknown");
}

// ================================================================================================
// Linear model + quadratic cost: one iteration is the finite-horizon LQ optimum
// ================================================================================================

using fixtures::LinearModel;

constexpr int kLn = 4;
constexpr int kLm = 2;
using Lin = LinearModel<kLn, kLm>;
using LinSolver = Ilqr<Lin>;

using fixtures::LqProblem;
using fixtures::make_lq;

/// The optimum by the textbook backward recursion in absolute coordinates:
///   V_t(x) = 1/2 x^T S_t x + s_t^T x + const,  S_N = Qf,  s_N = -Qf xr_N
///   G = R + B^T S B,  u_t = L_t x + l_t,  L = -G^-1 B^T S A,  l = -G^-1 (B^T (S c + s) - R ur)
///   S_t = Q + A^T S (A + B L),  s_t = -Q xr + A^T (S (B l + c) + s)    (envelope theorem)
struct LqSolution {
  std::vector<Eigen::Matrix<double, 2, 4>> L;
  std::vector<Eigen::Vector2d> u;
  std::vector<Eigen::Vector4d> x;
  double J = 0.0;
};

LqSolution riccati_oracle(const LqProblem& p) {
  const auto& A = p.model.A;
  const auto& B = p.model.B;
  const auto& c = p.model.c;
  LqSolution s;
  s.L.resize(static_cast<std::size_t>(p.N));
  std::vector<Eigen::Vector2d> l(static_cast<std::size_t>(p.N));
  Eigen::Matrix4d S = p.Qf;
  Eigen::Vector4d sv = -p.Qf * p.xr[static_cast<std::size_t>(p.N)];
  for (int t = p.N - 1; t >= 0; --t) {
    const std::size_t i = static_cast<std::size_t>(t);
    const Eigen::Matrix2d G = p.R + B.transpose() * S * B;
    s.L[i] = -G.ldlt().solve(B.transpose() * S * A);
    l[i] = -G.ldlt().solve(B.transpose() * (S * c + sv) - p.R * p.ur[i]);
    const Eigen::Matrix4d Sn = p.Q + A.transpose() * S * (A + B * s.L[i]);
    sv = -p.Q * p.xr[i] + A.transpose() * (S * (B * l[i] + c) + sv);
    S = 0.5 * (Sn + Sn.transpose());
  }
  s.x.push_back(p.x0);
  for (int t = 0; t < p.N; ++t) {
    const std::size_t i = static_cast<std::size_t>(t);
    s.u.push_back(s.L[i] * s.x[i] + l[i]);
    s.x.push_back(A * s.x[i] + B * s.u[i] + c);
    const Eigen::Vector4d e = s.x[i] - p.xr[i];
    const Eigen::Vector2d du = s.u[i] - p.ur[i];
    s.J += 0.5 * e.dot(p.Q * e) + 0.5 * du.dot(p.R * du);
  }
  const Eigen::Vector4d eN = s.x.back() - p.xr.back();
  s.J += 0.5 * eN.dot(p.Qf * eN);
  return s;
}

void setup_lq(LinSolver& s, const LqProblem& p) {
  ASSERT_TRUE(s.set_weights(p.Q, p.R, p.Qf));
  for (int t = 0; t <= p.N; ++t) ASSERT_TRUE(s.set_reference(t, p.xr[static_cast<std::size_t>(t)]));
  for (int t = 0; t < p.N; ++t)
    ASSERT_TRUE(s.set_input_reference(t, p.ur[static_cast<std::size_t>(t)]));
}

TEST(IlqrLinear, OneIterationIsTheFiniteHorizonRiccatiSolution) {
  for (unsigned seed : {1u, 2u, 3u}) {
    const LqProblem p = make_lq(seed, 40);
    const LqSolution ref = riccati_oracle(p);
    IlqrOptions o;
    o.max_iterations = 1;
    LinSolver s(p.model, p.N, o);
    setup_lq(s, p);
    // warm start far from the optimum: the LQ step is exact whatever the nominal
    s.set_controls(Eigen::Vector2d(3.0, -2.0));
    const IlqrStatus st = s.solve(p.x0);
    EXPECT_TRUE(st == IlqrStatus::kConverged || st == IlqrStatus::kIterationLimit) << to_string(st);
    ASSERT_GE(s.num_iteration_stats(), 1);
    EXPECT_TRUE(s.iteration(0).accepted);
    EXPECT_EQ(s.iteration(0).alpha, 1.0);
    EXPECT_EQ(s.iteration(0).line_search_trials, 1);
    double uscale = 1.0, xscale = 1.0, Lscale = 1.0;
    for (int t = 0; t < p.N; ++t) {
      uscale = std::max(uscale, ref.u[static_cast<std::size_t>(t)].lpNorm<Eigen::Infinity>());
      Lscale = std::max(Lscale, ref.L[static_cast<std::size_t>(t)].lpNorm<Eigen::Infinity>());
    }
    for (int t = 0; t <= p.N; ++t)
      xscale = std::max(xscale, ref.x[static_cast<std::size_t>(t)].lpNorm<Eigen::Infinity>());
    for (int t = 0; t < p.N; ++t) {
      const std::size_t i = static_cast<std::size_t>(t);
      EXPECT_LE((s.control(t) - ref.u[i]).lpNorm<Eigen::Infinity>(), 1e-10 * uscale) << "t=" << t;
      EXPECT_LE((s.gain(t) - ref.L[i]).lpNorm<Eigen::Infinity>(), 1e-10 * Lscale) << "t=" << t;
    }
    for (int t = 0; t <= p.N; ++t)
      EXPECT_LE((s.state(t) - ref.x[static_cast<std::size_t>(t)]).lpNorm<Eigen::Infinity>(),
                1e-10 * xscale);
    EXPECT_NEAR(s.cost(), ref.J, 1e-10 * std::abs(ref.J));
    // the expected decrease of the LQ model is exact for a linear model
    EXPECT_NEAR(s.iteration(0).expected_decrease, s.iteration(0).cost_decrease,
                1e-9 * s.stats().initial_cost);
  }
}

TEST(IlqrLinear, FullSolveConvergesAfterTheExactStep) {
  const LqProblem p = make_lq(4u, 60);
  const LqSolution ref = riccati_oracle(p);
  LinSolver s(p.model, p.N);
  setup_lq(s, p);
  EXPECT_EQ(s.solve(p.x0), IlqrStatus::kConverged);
  EXPECT_LE(s.stats().iterations, 2);  // the exact step, then a pass that finds k = 0
  EXPECT_NEAR(s.cost(), ref.J, 1e-10 * std::abs(ref.J));
  // re-solving from the optimum is a single backward pass
  EXPECT_EQ(s.solve(p.x0), IlqrStatus::kConverged);
  EXPECT_EQ(s.stats().iterations, 1);
  EXPECT_EQ(s.stats().backward_passes, 1);
}

/// Gradient of J w.r.t. u_t by the adjoint recursion on a trajectory re-simulated here:
///   lambda_N = Qf e_N;  g_t = R du_t + B_t^T lambda_{t+1};  lambda_t = Q e_t + A_t^T lambda_{t+1}
/// and its projection onto the box (entries at a bound keep only the inward-pointing part).
template <class Model>
struct AdjointGradient {
  std::vector<typename Model::InputVec> g;
  double max_abs = 0.0;            ///< ||g||_inf over all knots
  double max_projected = 0.0;      ///< ||P(g)||_inf
  double max_state_mismatch = 0.0; ///< solver's x*_t vs the re-simulated one
};

template <class Model>
AdjointGradient<Model> adjoint_gradient(const Model& m, const Ilqr<Model>& s,
                                        const typename Model::StateVec& x0,
                                        const std::vector<typename Model::InputVec>& u) {
  using SV = typename Model::StateVec;
  using IV = typename Model::InputVec;
  const int N = s.horizon();
  std::vector<SV> x(static_cast<std::size_t>(N + 1));
  x[0] = x0;
  for (int t = 0; t < N; ++t)
    m.step(x[static_cast<std::size_t>(t)], u[static_cast<std::size_t>(t)],
           x[static_cast<std::size_t>(t + 1)]);
  AdjointGradient<Model> r;
  r.g.resize(static_cast<std::size_t>(N));
  SV lambda = s.terminal_weight() * (x[static_cast<std::size_t>(N)] - s.reference(N));
  typename Model::StateMat A;
  typename Model::InputMat B;
  SV xn;
  const IV lo = s.input_lower_bound(), hi = s.input_upper_bound();
  for (int t = N - 1; t >= 0; --t) {
    const std::size_t i = static_cast<std::size_t>(t);
    m.linearize(x[i], u[i], xn, A, B);
    r.g[i] = s.input_weight() * (u[i] - s.input_reference(t)) + B.transpose() * lambda;
    lambda = s.state_weight() * (x[i] - s.reference(t)) + A.transpose() * lambda;
    for (int j = 0; j < Model::kInputs; ++j) {
      double pg = r.g[i](j);
      if (u[i](j) <= lo(j)) pg = std::min(pg, 0.0);  // at lower: only a negative g could move u
      if (u[i](j) >= hi(j)) pg = std::max(pg, 0.0);
      r.max_projected = std::max(r.max_projected, std::abs(pg));
      r.max_abs = std::max(r.max_abs, std::abs(r.g[i](j)));
    }
  }
  for (int t = 0; t <= N; ++t)
    r.max_state_mismatch = std::max(
        r.max_state_mismatch,
        (x[static_cast<std::size_t>(t)] - s.state(t)).template lpNorm<Eigen::Infinity>());
  return r;
}

template <class Model>
std::vector<typename Model::InputVec> controls_of(const Ilqr<Model>& s) {
  std::vector<typename Model::InputVec> u;
  for (int t = 0; t < s.horizon(); ++t) u.push_back(s.control(t));
  return u;
}

TEST(IlqrLinear, BoundedSolutionSatisfiesProjectedGradient) {
  const LqProblem p = make_lq(9u, 50);
  const LqSolution ref = riccati_oracle(p);
  // bounds that cut into the unconstrained optimum
  double umax = 0.0;
  for (const auto& u : ref.u) umax = std::max(umax, u.lpNorm<Eigen::Infinity>());
  const Eigen::Vector2d hi = Eigen::Vector2d::Constant(0.4 * umax), lo = -hi;
  IlqrOptions o;
  o.cost_tolerance = 1e-15;
  o.feedforward_tolerance = 1e-13;
  LinSolver s(p.model, p.N, o);
  setup_lq(s, p);
  ASSERT_TRUE(s.set_input_bounds(lo, hi));
  const IlqrStatus st = s.solve(p.x0);
  EXPECT_EQ(st, IlqrStatus::kConverged) << to_string(st);
  int at_bound = 0;
  for (int t = 0; t < p.N; ++t)
    for (int j = 0; j < 2; ++j) {
      ASSERT_GE(s.control(t)(j), lo(j));
      ASSERT_LE(s.control(t)(j), hi(j));
      at_bound += (s.control(t)(j) == lo(j) || s.control(t)(j) == hi(j)) ? 1 : 0;
    }
  EXPECT_GT(at_bound, 0);
  EXPECT_GT(s.cost(), ref.J);  // the bounds cost something
  // gradient at the initial (zero) controls as the scale
  std::vector<Eigen::Vector2d> u0(static_cast<std::size_t>(p.N), Eigen::Vector2d::Zero());
  const auto g0 = adjoint_gradient<Lin>(p.model, s, p.x0, u0);
  const auto g = adjoint_gradient<Lin>(p.model, s, p.x0, controls_of(s));
  EXPECT_LE(g.max_state_mismatch, 1e-12 * (1.0 + s.state(p.N).norm()));
  EXPECT_LE(g.max_projected, 1e-9 * g0.max_abs);
  // clamped inputs carry no feedback
  for (int t = 0; t < p.N; ++t)
    for (int j = 0; j < 2; ++j)
      if ((s.control(t)(j) == lo(j) || s.control(t)(j) == hi(j)) &&
          std::abs(g.g[static_cast<std::size_t>(t)](j)) > 1e-6 * g0.max_abs) {
        EXPECT_EQ(s.gain(t).row(j).norm(), 0.0) << "t=" << t << " j=" << j;
      }
}

// ================================================================================================
// Statuses, options, callback
// ================================================================================================

TEST(Ilqr, StatusesAndInputValidation) {
  const LqProblem p = make_lq(3u, 10);
  LinSolver empty(p.model);
  EXPECT_EQ(empty.solve(p.x0), IlqrStatus::kNotReserved);
  EXPECT_FALSE(empty.reserve(0));
  LinSolver s(p.model, p.N);
  setup_lq(s, p);
  Eigen::Vector4d xnan = p.x0;
  xnan(2) = std::nan("");
  EXPECT_EQ(s.solve(xnan), IlqrStatus::kNonFinite);
  EXPECT_FALSE(s.set_reference(p.N + 1, p.x0));
  EXPECT_FALSE(s.set_reference(-1, p.x0));
  EXPECT_FALSE(s.set_control(p.N, Eigen::Vector2d::Zero()));
  EXPECT_FALSE(s.set_input_bounds(Eigen::Vector2d(1.0, 0.0), Eigen::Vector2d(0.0, 1.0)));
  Eigen::Matrix2d Rbad = -Eigen::Matrix2d::Identity();
  EXPECT_FALSE(s.set_weights(p.Q, Rbad, p.Qf));
  Eigen::Matrix4d Qasym = p.Q;
  Qasym(0, 1) += 1.0;
  EXPECT_FALSE(s.set_weights(Qasym, p.R, p.Qf));
  IlqrOptions bad;
  bad.ls_factor = 1.5;
  EXPECT_FALSE(s.set_options(bad));
  LinSolver sb(p.model, p.N, bad);
  EXPECT_EQ(sb.solve(p.x0), IlqrStatus::kInvalidInput);
  for (int k = 0; k <= static_cast<int>(IlqrStatus::kNotSolved); ++k)
    EXPECT_STRNE(to_string(static_cast<IlqrStatus>(k)), "unknown");
  EXPECT_STREQ(to_string(IlqrStatus::kConverged), "converged");
  EXPECT_EQ(Ilqr<SlungLoadDiscrete>::bytes_per_knot(), 8u * (3 * 26 + 4 * 8 + 8 * 26));
}

struct CallbackLog {
  int calls = 0;
  int stop_after = 1000;
  std::vector<double> costs;
};

bool log_progress(const IlqrIterationStats& it, void* user) {
  auto* log = static_cast<CallbackLog*>(user);
  ++log->calls;
  log->costs.push_back(it.cost);
  return log->calls < log->stop_after;
}

TEST(Ilqr, CallbackSeesEveryIterationAndCanAbort) {
  const LqProblem p = make_lq(6u, 30);
  LinSolver s(p.model, p.N);
  setup_lq(s, p);
  CallbackLog log;
  log.costs.reserve(64);
  s.set_progress_callback(&log_progress, &log);
  EXPECT_EQ(s.solve(p.x0), IlqrStatus::kConverged);
  EXPECT_EQ(log.calls, s.stats().iterations);
  CallbackLog stop;
  stop.stop_after = 1;
  stop.costs.reserve(8);
  s.set_controls(Eigen::Vector2d::Zero());
  s.set_progress_callback(&log_progress, &stop);
  EXPECT_EQ(s.solve(p.x0), IlqrStatus::kAborted);
  EXPECT_EQ(stop.calls, 1);
}

// ================================================================================================
// Slung load: spiral segment from the trim
// ================================================================================================

using fixtures::Trim;
using fixtures::hover_trim;
using SlSolver = Ilqr<SlungLoadDiscrete>;

void setup_spiral(SlSolver& s, const Trim& tr, const Params& p, double t0, double dt) {
  ASSERT_TRUE(fixtures::setup_spiral(s, tr, p, t0, dt).ok);
}

TEST(IlqrSlungLoad, TrimIsAnEquilibrium) {
  const Params p;
  const Trim tr = hover_trim(p);
  VectorX xd;
  dynamics<double>(p, tr.x, tr.u, xd);
  EXPECT_LE(xd.lpNorm<Eigen::Infinity>(), 1e-12);
  EXPECT_NEAR(tr.u(0), 735.687, 1e-3);
  EXPECT_NEAR(tr.x(x_pos(qi::kTheta1)), -0.15264932, 1e-8);
}

// Tolerance of the gradient tests. The solver stops when the predicted decrease of J falls to
// cost_tolerance |J| = 1e-15 |J|, i.e. to the round-off floor of J itself (J - J_new cannot be
// resolved below ~eps |J|). Near the optimum dJ ~ g^T H^-1 g / 2, so a cost resolved to
// eps |J| determines the gradient only to ~sqrt(2 eps |J| ||H||) ~ 1e-8 of the gradient at the
// trim warm start for this problem (|J| ~ 1e3, reduced Hessian ~ 1e-4..1e-2). We require
// 1e-6, two orders above that floor so FMA / -march builds pass too.
constexpr double kGradRel = 1e-6;

TEST(IlqrSlungLoad, SpiralSegmentConvergesWithMonotoneCostAndZeroGradient) {
  const Params p;
  const Trim tr = hover_trim(p);
  const SlungLoadDiscrete model(p, 1e-3);
  constexpr int N = 300;
  IlqrOptions o;
  o.cost_tolerance = 1e-15;
  o.feedforward_tolerance = 1e-12;
  o.max_iterations = 60;
  SlSolver s(model, N, o);
  setup_spiral(s, tr, p, 0.0, 1e-3);
  CallbackLog log;
  log.costs.reserve(128);
  s.set_progress_callback(&log_progress, &log);
  std::vector<VectorU> u_trim(N, tr.u);
  const auto g0 = adjoint_gradient<SlungLoadDiscrete>(model, s, tr.x, u_trim);
  const IlqrStatus st = s.solve(tr.x);
  ASSERT_EQ(st, IlqrStatus::kConverged) << to_string(st);
  // cost never increases: initial -> every iteration
  double prev = s.stats().initial_cost;
  for (int i = 0; i < s.num_iteration_stats(); ++i) {
    EXPECT_LE(s.iteration(i).cost, prev) << "iteration " << i;
    prev = s.iteration(i).cost;
  }
  EXPECT_LT(s.cost(), s.stats().initial_cost);
  // the cost reported equals the cost evaluated here on the re-simulated trajectory
  const auto g = adjoint_gradient<SlungLoadDiscrete>(model, s, tr.x, controls_of(s));
  EXPECT_LE(g.max_state_mismatch, 1e-12);
  double J = 0.0;
  {
    VectorX x = tr.x, xn;
    const TrackingWeights w;
    const MatrixXX Q = state_weight_matrix(w);
    for (int t = 0; t < N; ++t) {
      const VectorX e = x - s.reference(t);
      const VectorU du = s.control(t) - tr.u;
      J += 0.5 * e.dot(Q * e) + 0.5 * w.rotor * du.squaredNorm();
      model.step(x, s.control(t), xn);
      x = xn;
    }
    const VectorX e = x - s.reference(N);
    J += 0.5 * e.dot(Q * e);
  }
  EXPECT_NEAR(s.cost(), J, 1e-12 * J);
  EXPECT_GT(g0.max_abs, 0.0);
  std::printf("[ info ] %d iterations, |P(g)|/|g0| = %.3e\n", s.stats().iterations,
              g.max_projected / g0.max_abs);
  EXPECT_LE(g.max_projected, kGradRel * g0.max_abs)
      << "g0 " << g0.max_abs << " iterations " << s.stats().iterations;
  for (int t = 0; t < N; ++t) {
    EXPECT_TRUE((s.control(t).array() >= p.rotor_speed_min).all());
    EXPECT_TRUE((s.control(t).array() <= p.rotor_speed_max).all());
  }
}

TEST(IlqrSlungLoad, TightRotorBoundsBindAndProjectedGradientVanishes) {
  Params p;
  const Trim tr = hover_trim(p);
  p.rotor_speed_max = tr.u(0) + 5.0;  // a few rad/s of authority upwards: the climb saturates
  const SlungLoadDiscrete model(p, 1e-3);
  constexpr int N = 300;
  IlqrOptions o;
  o.cost_tolerance = 1e-15;
  o.feedforward_tolerance = 1e-12;
  o.max_iterations = 100;
  SlSolver s(model, N, o);
  setup_spiral(s, tr, p, 0.0, 1e-3);
  std::vector<VectorU> u_trim(N, tr.u);
  const auto g0 = adjoint_gradient<SlungLoadDiscrete>(model, s, tr.x, u_trim);
  const IlqrStatus st = s.solve(tr.x);
  ASSERT_EQ(st, IlqrStatus::kConverged) << to_string(st);
  double prev = s.stats().initial_cost;
  for (int i = 0; i < s.num_iteration_stats(); ++i) {
    EXPECT_LE(s.iteration(i).cost, prev);
    prev = s.iteration(i).cost;
  }
  int at_upper = 0;
  for (int t = 0; t < N; ++t) {
    ASSERT_TRUE((s.control(t).array() >= p.rotor_speed_min).all());
    ASSERT_TRUE((s.control(t).array() <= p.rotor_speed_max).all());
    at_upper += static_cast<int>((s.control(t).array() == p.rotor_speed_max).count());
  }
  EXPECT_GT(at_upper, 0) << "the tight bound should be active";
  const auto g = adjoint_gradient<SlungLoadDiscrete>(model, s, tr.x, controls_of(s));
  std::printf("[ info ] %d iterations, %d entries at the upper bound, |P(g)|/|g0| = %.3e\n",
              s.stats().iterations, at_upper, g.max_projected / g0.max_abs);
  EXPECT_LE(g.max_projected, kGradRel * g0.max_abs)
      << "g0 " << g0.max_abs << " raw max " << g.max_abs << " iterations "
      << s.stats().iterations;
  EXPECT_GT(g.max_abs, 1e3 * g.max_projected) << "the raw gradient is nonzero at active bounds";
}

/// Largest relative deviation of the solver's K_t from the finite-horizon LQR gains of the
/// linearisation along the solver's (x_t, u_t), computed here by the plain recursion
///   S_N = Qf,  G = R + B^T S B,  L = -G^-1 B^T S A,  S = Q + A^T S (A + B L)
/// on Jacobians evaluated in the test (valid when no bound is active and mu = 0).
double tvlqr_gain_mismatch(const SlungLoadDiscrete& model, const SlSolver& s) {
  const TrackingWeights w;
  const MatrixXX Q = state_weight_matrix(w);
  const Eigen::Matrix<double, 8, 8> R = input_weight_matrix(w);
  MatrixXX S = Q, A;
  MatrixXU B;
  VectorX xn;
  double worst = 0.0;
  for (int t = s.horizon() - 1; t >= 0; --t) {
    model.linearize(s.state(t), s.control(t), xn, A, B);
    const Eigen::Matrix<double, 8, 8> G = R + B.transpose() * S * B;
    const Eigen::Matrix<double, 8, 26> L = -G.ldlt().solve(B.transpose() * S * A);
    const MatrixXX Sn = Q + A.transpose() * S * (A + B * L);
    S = 0.5 * (Sn + Sn.transpose());
    worst = std::max(worst, (s.gain(t) - L).lpNorm<Eigen::Infinity>() /
                                L.lpNorm<Eigen::Infinity>());
  }
  return worst;
}

TEST(IlqrSlungLoad, GainsAreTheTimeVaryingLqrOfTheOptimum) {
  // After convergence, K_t must be the LQR gains of the linearisation along (x*, u*)
  // (default bounds, inactive here).
  const Params p;
  const Trim tr = hover_trim(p);
  const SlungLoadDiscrete model(p, 1e-3);
  constexpr int N = 400;
  SlSolver s(model, N);
  setup_spiral(s, tr, p, 0.0, 1e-3);
  ASSERT_EQ(s.solve(tr.x), IlqrStatus::kConverged);
  for (int t = 0; t < N; ++t) {
    ASSERT_TRUE((s.control(t).array() > p.rotor_speed_min).all());
    ASSERT_TRUE((s.control(t).array() < p.rotor_speed_max).all());
  }
  // two Riccati recursions in different algebraic forms over 400 steps: round-off level
  EXPECT_LE(tvlqr_gain_mismatch(model, s), 1e-9);
}

TEST(IlqrSlungLoad, IterationLimitStillReturnsGainsOfTheReturnedTrajectory) {
  // With refresh_gains (default) the solver ends an iteration-limited solve with one more
  // backward pass, so K_t belong to the returned (x, u), not to the previous iterate.
  const Params p;
  const Trim tr = hover_trim(p);
  const SlungLoadDiscrete model(p, 1e-3);
  constexpr int N = 300;
  IlqrOptions o;
  o.max_iterations = 2;
  SlSolver s(model, N, o);
  setup_spiral(s, tr, p, 0.0, 1e-3);
  ASSERT_EQ(s.solve(tr.x), IlqrStatus::kIterationLimit);
  EXPECT_EQ(s.stats().backward_passes, 3);
  EXPECT_EQ(s.num_iteration_stats(), 3);
  EXPECT_LE(tvlqr_gain_mismatch(model, s), 1e-9);
  // without the refresh the gains are those of the previous iterate: measurably different
  o.refresh_gains = false;
  ASSERT_TRUE(s.set_options(o));
  s.set_controls(tr.u);
  ASSERT_EQ(s.solve(tr.x), IlqrStatus::kIterationLimit);
  EXPECT_EQ(s.stats().backward_passes, 2);
  EXPECT_GT(tvlqr_gain_mismatch(model, s), 1e-7);
}

}  // namespace
