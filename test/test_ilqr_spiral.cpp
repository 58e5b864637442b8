// The iLQR on the slung load's spiral (SlungLoadDiscrete, dt = 1 ms), set up by the shared
// fixture (set_tracking_reference):
//  - from an initial offset of 0.5 m on the payload and 10 deg on every attitude angle, the
//    iLQR converges from the LQR closed-loop warm start (ilqr_warm_start.hpp); the trim start
//    is measured beside it;
//  - Qf = P_inf (the DARE at the final reference) against Qf = Q: the plan's payload error
//    over the last 300 knots;
//  - the compact linearisation cache of the semi-implicit Euler step gives results identical
//    to the uncached path and linearises each trajectory once (calls counted by a wrapper).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>

#include <Eigen/Dense>

#include "slungload/model/discrete.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/control/ilqr_warm_start.hpp"
#include "slungload/control/lqr.hpp"
#include "support/fixtures.hpp"

namespace {
using namespace slungload;
using fixtures::Trim;
using fixtures::hover_trim;
using SlSolver = Ilqr<SlungLoadDiscrete>;
constexpr double kDt = 1e-3;

/// RMS payload position error of the plan x* against its reference over knots [t0, t1].
template <class Solver>
double plan_rms_error(const Solver& s, int t0, int t1) {
  double sum = 0.0;
  for (int t = t0; t <= t1; ++t) {
    Vector3 e;
    for (int i = 0; i < 3; ++i)
      e(i) = s.state(t)(x_pos(qi::kXP + i)) - s.reference(t)(x_pos(qi::kXP + i));
    sum += e.squaredNorm();
  }
  return std::sqrt(sum / static_cast<double>(t1 - t0 + 1));
}

TEST(IlqrWarmStart, ConvergesFromTheLqrRolloutAfterALargeOffset) {
  const Params p;
  const Trim tr = hover_trim(p);
  const SlungLoadDiscrete model(p, kDt);
  constexpr int N = 2500;  // 2.5 s
  VectorX x0 = tr.x;
  x0(x_pos(qi::kXP)) += 0.5;
  for (int k = 0; k < kNumQuads; ++k)
    for (int a = 0; a < 3; ++a) x0(x_pos(qi::eta(k) + a)) += 10.0 * kDegToRad;
  IlqrOptions o;
  o.max_iterations = 60;
  // LQR start
  auto lqr_solver = std::make_unique<SlSolver>(model, N, o);
  ASSERT_TRUE(fixtures::setup_spiral(*lqr_solver, tr, p, 0.0, kDt).ok);
  auto dare = std::make_unique<SlungLoadDareSolver>();
  SlungLoadLqr lqr;
  ASSERT_EQ(design_lqr(lqr, model, tr.x, tr.u, TrackingWeights{}, *dare), DareStatus::kOk);
  const WarmStartResult ws = closed_loop_warm_start(*lqr_solver, model, lqr, x0, kDt);
  EXPECT_TRUE(ws.ok);
  const IlqrStatus st = lqr_solver->solve(x0);
  const IlqrSolveStats a = lqr_solver->stats();
  std::printf("[ info ] LQR start: %s (%s) after %d iterations, %.2f s, J %.4e -> %.4e, ff %.2e, "
              "warm start max |e| %.3f, %d limited knots\n",
              to_string(st), to_string(a.convergence), a.iterations, a.solve_time_s,
              a.initial_cost, a.final_cost, a.final_feedforward_norm, ws.max_error_inf,
              ws.limited_steps);
  ASSERT_EQ(st, IlqrStatus::kConverged) << to_string(st);
  EXPECT_LE(a.final_feedforward_norm, o.converged_feedforward_max);
  // the plan ends on the reference: the last 500 knots track to well under the offset
  EXPECT_LE(plan_rms_error(*lqr_solver, N - 500, N), 0.05);
  // trim start, same problem
  auto trim_solver = std::make_unique<SlSolver>(model, N, o);
  ASSERT_TRUE(fixtures::setup_spiral(*trim_solver, tr, p, 0.0, kDt).ok);
  const IlqrStatus st_trim = trim_solver->solve(x0);
  const IlqrSolveStats b = trim_solver->stats();
  std::printf("[ info ] trim start: %s (%s) after %d iterations, %.2f s, J %.4e -> %.4e, ff %.2e\n",
              to_string(st_trim), to_string(b.convergence), b.iterations, b.solve_time_s,
              b.initial_cost, b.final_cost, b.final_feedforward_norm);
  // the LQR start is no worse: it begins far lower, and it converges
  EXPECT_LT(a.initial_cost, b.initial_cost);
  if (st_trim == IlqrStatus::kConverged) {
    EXPECT_LE(a.final_cost, b.final_cost * (1.0 + 1e-6));
  }
}

TEST(IlqrTerminalCost, DareTerminalWeightTracksTheLastKnotsBetter) {
  const Params p;
  const Trim tr = hover_trim(p);
  const SlungLoadDiscrete model(p, kDt);
  constexpr int N = 3000;  // 3 s
  constexpr int kTail = 300;
  IlqrOptions o;
  o.max_iterations = 60;
  // Qf = Q
  auto sq = std::make_unique<SlSolver>(model, N, o);
  const fixtures::SpiralSetup setup = fixtures::setup_spiral(*sq, tr, p, 0.0, kDt);
  ASSERT_TRUE(setup.ok);
  ASSERT_EQ(sq->solve(tr.x), IlqrStatus::kConverged);
  // Qf = P_inf at the final reference with the trim input
  auto dare = std::make_unique<SlungLoadDareSolver>();
  auto res = std::make_unique<DareResult<kNx, kNu, double>>();
  MatrixXX Qf = setup.Q;
  ASSERT_EQ(dare_terminal_weight(model, sq->reference(N), tr.u, setup.Q, setup.R, *dare, *res, Qf),
            DareStatus::kOk);
  EXPECT_TRUE(Qf == Qf.transpose());
  // P_inf >= Q (the DARE adds the cost-to-go): its smallest eigenvalue exceeds Q's
  const Eigen::SelfAdjointEigenSolver<MatrixXX> eig(Qf - setup.Q);
  EXPECT_GE(eig.eigenvalues().minCoeff(), -1e-9 * Qf.norm());
  auto sp = std::make_unique<SlSolver>(model, N, o);
  ASSERT_TRUE(fixtures::setup_spiral(*sp, tr, p, 0.0, kDt, true, &Qf).ok);
  ASSERT_EQ(sp->solve(tr.x), IlqrStatus::kConverged);
  const double e_q = plan_rms_error(*sq, N - kTail, N);
  const double e_p = plan_rms_error(*sp, N - kTail, N);
  const double f_q = plan_rms_error(*sq, N, N);
  const double f_p = plan_rms_error(*sp, N, N);
  std::printf("[ info ] last %d knots of a %d-knot spiral plan: rms payload error Qf = Q %.4e m, "
              "Qf = P_inf %.4e m; at the final knot %.4e vs %.4e m; iterations %d vs %d\n",
              kTail, N, e_q, e_p, f_q, f_p, sq->stats().iterations, sp->stats().iterations);
  EXPECT_LT(e_p, e_q);
}

/// SlungLoadDiscrete with every linearisation counted, the compact cache forwarded.
struct CountingSlungLoad {
  static constexpr int kStates = kNx;
  static constexpr int kInputs = kNu;
  using StateVec = VectorX;
  using InputVec = VectorU;
  using StateMat = MatrixXX;
  using InputMat = MatrixXU;
  using LinearizationCache = SlungLoadDiscrete::LinearizationCache;
  SlungLoadDiscrete base;
  long* calls;
  void step(const VectorX& x, const VectorU& u, VectorX& xn) const { base.step(x, u, xn); }
  void linearize(const VectorX& x, const VectorU& u, VectorX& xn, MatrixXX& A,
                 MatrixXU& B) const {
    ++*calls;
    base.linearize(x, u, xn, A, B);
  }
  bool linearization_cacheable() const { return base.linearization_cacheable(); }
  void linearize_to_cache(const VectorX& x, const VectorU& u, VectorX& xn,
                          LinearizationCache& c) const {
    ++*calls;
    base.linearize_to_cache(x, u, xn, c);
  }
  void linearization_from_cache(const LinearizationCache& c, MatrixXX& A, MatrixXU& B) const {
    base.linearization_from_cache(c, A, B);
  }
};

TEST(IlqrCache, CompactSlungLoadCacheIsIdenticalToTheUncachedPath) {
  Params p;
  const Trim tr = hover_trim(p);
  p.rotor_speed_max = tr.u(0) + 5.0;  // tight bound: clamping, rejected steps and restarts
  constexpr int N = 300;
  long calls_c = 0, calls_u = 0;
  using S = Ilqr<CountingSlungLoad>;
  IlqrOptions o;
  o.max_iterations = 100;
  o.max_line_search = 3;
  S cached(CountingSlungLoad{SlungLoadDiscrete(p, kDt), &calls_c}, N, o);
  o.cache_linearization = false;
  S plain(CountingSlungLoad{SlungLoadDiscrete(p, kDt), &calls_u}, N, o);
  EXPECT_EQ(cached.cache_mode(), S::CacheMode::kCompact);
  EXPECT_EQ(cached.cache_bytes_per_knot(), sizeof(double) * kNq * kNumAccelInputs);
  for (S* s : {&cached, &plain}) ASSERT_TRUE(fixtures::setup_spiral(*s, tr, p, 0.0, kDt).ok);
  const IlqrStatus st = cached.solve(tr.x);
  plain.solve(tr.x);
  EXPECT_EQ(st, IlqrStatus::kConverged) << to_string(st);
  int redone = 0;  // backward passes on an already linearised trajectory
  long expected = 0;
  for (int i = 0; i < cached.num_iteration_stats(); ++i) {
    const bool fresh = i == 0 || cached.iteration(i - 1).accepted;
    redone += cached.iteration(i).backward_restarts + (fresh ? 0 : 1);
    expected += fresh ? N : 0;
    EXPECT_EQ(cached.iteration(i).linearizations, fresh ? N : 0) << "iteration " << i;
  }
  std::printf("[ info ] %d iterations, %d backward passes on a cached trajectory; linearize "
              "calls %ld cached vs %ld uncached\n",
              cached.stats().iterations, redone, calls_c, calls_u);
  EXPECT_EQ(calls_c, expected);
  EXPECT_EQ(calls_u, static_cast<long>(N) * plain.stats().backward_passes);
  ASSERT_EQ(cached.status(), plain.status());
  ASSERT_EQ(cached.stats().iterations, plain.stats().iterations);
  EXPECT_EQ(cached.cost(), plain.cost());
  for (int t = 0; t < N; ++t) {
    EXPECT_TRUE(cached.control(t) == plain.control(t)) << "t=" << t;
    EXPECT_TRUE(cached.gain(t) == plain.gain(t)) << "t=" << t;
  }
}

TEST(IlqrCache, CompactCacheReproducesTheLinearisation) {
  // linearize == linearize_to_cache + linearization_from_cache, bit for bit, off the trim
  const Params p;
  const Trim tr = hover_trim(p);
  const SlungLoadDiscrete model(p, kDt);
  VectorX x = tr.x;
  for (int i = 0; i < kNx; ++i) x(i) += 0.01 * std::sin(1.0 + i);
  VectorU u = tr.u;
  for (int j = 0; j < kNu; ++j) u(j) += 3.0 * std::cos(2.0 + j);
  VectorX xa, xb;
  MatrixXX A1, A2;
  MatrixXU B1, B2;
  model.linearize(x, u, xa, A1, B1);
  SlungLoadDiscrete::LinearizationCache c;
  model.linearize_to_cache(x, u, xb, c);
  model.linearization_from_cache(c, A2, B2);
  EXPECT_TRUE(xa == xb);
  EXPECT_TRUE(A1 == A2);
  EXPECT_TRUE(B1 == B2);
  // and against the RK4-free definition: xi_P columns of A are the identity blocks only
  VectorX xs;
  model.step(x, u, xs);
  EXPECT_TRUE(xs == xa);
}

}  // namespace
