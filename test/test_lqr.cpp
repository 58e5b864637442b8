// Slung-load LQR (lqr.hpp) at the hover trim, with oracles independent of the solver:
// the DARE residual and gain by the explicit textbook formula, the closed-loop spectrum,
// PBH rank tests by SVD, an analytic unobservable mode for the paper's weights, and the
// saturation arithmetic. Also checks that design and control do not touch the heap (the
// heap guard of test/support/heap_guard.hpp: every malloc-family call of the process).

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <memory>
#include <new>
#include <vector>

#include <Eigen/SVD>

#include "slungload/control/lqr.hpp"
#include "support/fixtures.hpp"

#include "support/heap_guard.hpp"

namespace {
using namespace slungload;
using Complex = std::complex<double>;
using MatrixUU = Eigen::Matrix<double, kNu, kNu>;

constexpr double kDt = 1e-3;  // the paper's sampling time

using fixtures::hover_trim;  // the closed form of hover.hpp (test/support/fixtures.hpp)

// The paper's printed weights (section 4): 1000 on payload positions, 100 on payload
// velocities, 0 on every angle; the rate entries as printed (100 on alpha1_dot, 1000 on the
// other nine rates). R as printed, alternating 1e-4 / 1e-3 (the list is cut off after four
// entries; the alternation is continued).
void paper_weights(MatrixXX& Q, MatrixUU& R) {
  VectorX q = VectorX::Zero();
  for (int i = qi::kXP; i <= qi::kZP; ++i) {
    q(x_pos(i)) = 1000.0;
    q(x_vel(i)) = 100.0;
  }
  for (int i = qi::kAlpha1; i < kNq; ++i) q(x_vel(i)) = (i == qi::kAlpha1) ? 100.0 : 1000.0;
  Q = q.asDiagonal();
  R.setZero();
  for (int j = 0; j < kNu; ++j) R(j, j) = (j % 2 == 0) ? 1e-4 : 1e-3;
}

// Smallest singular value of [X1; X2] (blocks normalised to unit Frobenius norm), by SVD.
double pbh_sigma_min(const Eigen::MatrixXcd& X1, const Eigen::MatrixXcd& X2) {
  Eigen::MatrixXcd X(X1.rows() + X2.rows(), X1.cols());
  X << X1 / X1.norm(), X2 / X2.norm();
  Eigen::JacobiSVD<Eigen::MatrixXcd> svd(X);
  return svd.singularValues()(svd.singularValues().size() - 1);
}

// PBH points: every computed eigenvalue with |lambda| >= 1 - 1e-8 and lambda = 1 itself (the
// hover linearisation has an exact eigenvalue 1 of multiplicity 18: payload translation and
// attitude are double integrators; its computed copies are split by ~sqrt(eps h)).
std::vector<Complex> marginal_eigenvalues(const MatrixXX& A) {
  std::vector<Complex> pts{Complex(1.0, 0.0)};
  const Eigen::EigenSolver<MatrixXX> es(A, false);
  for (int i = 0; i < kNx; ++i)
    if (std::abs(es.eigenvalues()(i)) >= 1.0 - 1e-8) pts.push_back(es.eigenvalues()(i));
  return pts;
}

// Rank decision for the normalised pencils. A rank deficiency at an eigenvalue computed with
// error d gives sigma_min <= d / |A - lambda I|_F ~ 1e-9 / 3.5e-2 even at the split defective
// eigenvalue (and ~1e-16 at lambda = 1 exactly); a full-rank pencil of this model is O(1e-2).
constexpr double kRankTol = 1e-6;

struct HoverLqr : ::testing::Test {
  void SetUp() override {
    hover_trim(params, x_trim, u_trim);
    solver = std::make_unique<SlungLoadDareSolver>();
    lqr = std::make_unique<SlungLoadLqr>();
  }
  Params params;
  VectorX x_trim;
  VectorU u_trim;
  SlungLoadDiscrete model{params, kDt};
  std::unique_ptr<SlungLoadDareSolver> solver;
  std::unique_ptr<SlungLoadLqr> lqr;
};

TEST_F(HoverLqr, TrimIsAnEquilibrium) {
  VectorX xdot;
  dynamics<double>(params, x_trim, u_trim, xdot);
  EXPECT_LE(xdot.lpNorm<Eigen::Infinity>(), 1e-12);
  EXPECT_NEAR(u_trim(0), 735.687, 1e-3);  // the value quoted with the closed form
}

TEST_F(HoverLqr, DareResidualGainAndLyapunovIdentity) {
  const TrackingWeights w;
  ASSERT_EQ(design_lqr(*lqr, model, x_trim, u_trim, w, *solver), DareStatus::kOk);
  EXPECT_TRUE(lqr->designed());
  EXPECT_LE(lqr->trim_defect(), 1e-14);
  const MatrixXX& A = lqr->A();
  const MatrixXU& B = lqr->B();
  const MatrixXX& P = lqr->dare().P;
  const MatrixXX Q = state_weight_matrix(w);
  const MatrixUU R = input_weight_matrix(w);
  std::printf("DARE: %d doubling steps, reported residual %.3e\n", lqr->dare().iterations,
              lqr->dare().residual);
  EXPECT_LE(lqr->dare().residual, 1e-9);
  // Residual by the textbook formula with an explicit inverse (not the shared Riccati step).
  const MatrixUU S = R + B.transpose() * P * B;
  const Eigen::Matrix<double, kNu, kNx> BtPA = B.transpose() * P * A;
  const MatrixXX ric = A.transpose() * P * A - BtPA.transpose() * S.inverse() * BtPA + Q;
  const double residual = (P - ric).norm() / P.norm();
  std::printf("DARE: independent relative residual %.3e, |P|_F = %.4e\n", residual, P.norm());
  EXPECT_LE(residual, 1e-9);
  // Gain K = S^-1 B'PA.
  const Eigen::Matrix<double, kNu, kNx> K = S.inverse() * BtPA;
  EXPECT_LE((lqr->gain() + K).norm(), 1e-9 * K.norm());  // u = u_trim + gain (x - x_ref): gain = -K
  // P symmetric positive definite (Q > 0).
  EXPECT_LE((P - P.transpose()).norm(), 1e-14 * P.norm());
  const Eigen::SelfAdjointEigenSolver<MatrixXX> pe(P);
  EXPECT_GT(pe.eigenvalues().minCoeff(), 0.0);
  // Lyapunov form of the DARE: P = Acl' P Acl + Q + K' R K with Acl = A - B K.
  const MatrixXX Acl = A + B * lqr->gain();
  const MatrixXX lyap =
      Acl.transpose() * P * Acl + Q + lqr->gain().transpose() * R * lqr->gain();
  EXPECT_LE((P - lyap).norm(), 1e-9 * P.norm());
}

TEST_F(HoverLqr, ClosedLoopIsStable) {
  ASSERT_EQ(design_lqr(*lqr, model, x_trim, u_trim, TrackingWeights{}, *solver), DareStatus::kOk);
  const MatrixXX Acl = lqr->A() + lqr->B() * lqr->gain();
  const Eigen::EigenSolver<MatrixXX> es(Acl, false);
  const double rho = es.eigenvalues().cwiseAbs().maxCoeff();
  std::printf("closed loop: spectral radius %.9f (slowest mode %.3f 1/s)\n", rho,
              -std::log(rho) / kDt);
  EXPECT_LT(rho, 1.0);
  // Open loop has every eigenvalue on the unit circle (undamped); the LQR moves all inside.
  const Eigen::EigenSolver<MatrixXX> eo(lqr->A(), false);
  EXPECT_GE(eo.eigenvalues().cwiseAbs().maxCoeff(), 1.0 - 1e-9);
}

TEST_F(HoverLqr, ControllableAtTrim) {
  VectorX xn;
  MatrixXX A;
  MatrixXU B;
  model.linearize(x_trim, u_trim, xn, A, B);
  const Eigen::MatrixXcd Bh = B.transpose().cast<Complex>();
  double worst = 1.0;
  for (const Complex& l : marginal_eigenvalues(A)) {
    // rank [A - l I, B] = N  <=>  [(A - l I)^H; B^H] has full column rank.
    Eigen::MatrixXcd AmlH = A.cast<Complex>().adjoint();
    AmlH.diagonal().array() -= std::conj(l);
    worst = std::min(worst, pbh_sigma_min(AmlH, Bh));
  }
  std::printf("PBH controllability: smallest normalised sigma_min %.3e\n", worst);
  EXPECT_GT(worst, kRankTol);
  // The solver's own check agrees.
  EXPECT_TRUE(solver->is_stabilizable(A, B));
}

TEST_F(HoverLqr, PaperWeightsDetectabilityDecidesTheStatus) {
  MatrixXX Q;
  MatrixUU R;
  paper_weights(Q, R);
  VectorX xn;
  MatrixXX A;
  MatrixXU B;
  model.linearize(x_trim, u_trim, xn, A, B);
  // Detectability by PBH on [A - l I; Q] (same null space as Q^1/2), decided here.
  const Eigen::MatrixXcd Qc = Q.cast<Complex>();
  double worst = 1.0;
  for (const Complex& l : marginal_eigenvalues(A)) {
    Eigen::MatrixXcd Aml = A.cast<Complex>();
    Aml.diagonal().array() -= l;
    worst = std::min(worst, pbh_sigma_min(Aml, Qc));
  }
  const bool detectable = worst > kRankTol;
  std::printf("paper weights: PBH detectability sigma_min %.3e -> %s\n", worst,
              detectable ? "detectable" : "NOT detectable");
  const DareStatus st = design_lqr(*lqr, model, x_trim, u_trim, Q, R, *solver);
  if (detectable) {
    ASSERT_EQ(st, DareStatus::kOk);
    const MatrixXX Acl = A + B * lqr->gain();
    EXPECT_LT(Eigen::EigenSolver<MatrixXX>(Acl, false).eigenvalues().cwiseAbs().maxCoeff(), 1.0);
  } else {
    EXPECT_EQ(st, DareStatus::kNotDetectable);
    EXPECT_NEAR(std::abs(lqr->dare().failing_eigenvalue - 1.0), 0.0, 1e-6);
  }
  // Why: a rotation of quadrotor k about its own thrust axis, d eta = W^-1 e3 = (tan theta, 0,
  // 1/cos theta) at phi = 0, leaves the thrust direction R e3 (first order), the body
  // torques and every acceleration unchanged: A v = v, and Q v = 0 because angles are
  // unweighted. An unobservable mode on the unit circle: the paper's Q is not detectable.
  for (int k = 0; k < kNumQuads; ++k) {
    const double theta = x_trim(x_pos(qi::eta(k) + 1));
    VectorX v = VectorX::Zero();
    v(x_pos(qi::eta(k))) = std::tan(theta);
    v(x_pos(qi::eta(k) + 2)) = 1.0 / std::cos(theta);
    EXPECT_LE((A * v - v).norm(), 1e-12 * v.norm()) << "quadrotor " << k;
    EXPECT_EQ((Q * v).norm(), 0.0);
  }
  EXPECT_FALSE(detectable);
}

TEST_F(HoverLqr, ControlSaturatesAndReportsIt) {
  ASSERT_EQ(design_lqr(*lqr, model, x_trim, u_trim, TrackingWeights{}, *solver), DareStatus::kOk);
  const MatrixXU K = -lqr->gain().transpose();  // textbook sign, for the arithmetic below
  VectorU u;
  // At the reference: u = u_trim, nothing limited.
  EXPECT_EQ(lqr->control(0.0, x_trim, x_trim, u), ControlStatus::kOk);
  EXPECT_LE((u - u_trim).norm(), 1e-12);
  // Small error: the linear law, unclamped.
  VectorX x = x_trim;
  x(x_pos(qi::kZP)) -= 1e-3;
  x(x_vel(qi::kPhi1)) += 1e-3;
  EXPECT_EQ(lqr->control(0.0, x, x_trim, u), ControlStatus::kOk);
  const VectorU lin = u_trim - K.transpose() * (x - x_trim);
  EXPECT_LE((u - lin).norm(), 1e-9 * lin.norm());
  // Payload 5 m below its reference: the law asks for more than rotor_speed_max.
  x = x_trim;
  x(x_pos(qi::kZP)) -= 5.0;
  const VectorU big = u_trim - K.transpose() * (x - x_trim);
  ASSERT_GT(big.maxCoeff(), params.rotor_speed_max);  // premise of the test
  EXPECT_EQ(lqr->control(0.0, x, x_trim, u), ControlStatus::kLimited);
  for (int j = 0; j < kNu; ++j) {
    const double expected = std::min(std::max(big(j), params.rotor_speed_min), params.rotor_speed_max);
    EXPECT_EQ(u(j), expected) << "rotor " << j;
  }
  // Far above: the law asks for negative speeds, clamped to rotor_speed_min.
  x(x_pos(qi::kZP)) = x_trim(x_pos(qi::kZP)) + 5.0;
  EXPECT_EQ(lqr->control(0.0, x, x_trim, u), ControlStatus::kLimited);
  EXPECT_GE(u.minCoeff(), params.rotor_speed_min);
  EXPECT_EQ(u.minCoeff(), params.rotor_speed_min);
  // Non-finite state: the trim input, reported as a fallback (never a NaN command).
  x = x_trim;
  x(3) = std::nan("");
  EXPECT_EQ(lqr->control(0.0, x, x_trim, u), ControlStatus::kFallback);
  EXPECT_EQ(u, u_trim);
  // Non-finite reference: the same.
  EXPECT_EQ(lqr->control(0.0, x_trim, x, u), ControlStatus::kFallback);
  EXPECT_EQ(u, u_trim);
  // Before any design: kFailed, u = the (zero) trim inside the bounds.
  const SlungLoadLqr fresh;
  EXPECT_EQ(fresh.control(0.0, x_trim, x_trim, u), ControlStatus::kFailed);
  EXPECT_TRUE(u.allFinite());
}

TEST_F(HoverLqr, InvalidTrackingWeights) {
  TrackingWeights w;
  w.rotor = 0.0;
  EXPECT_EQ(design_lqr(*lqr, model, x_trim, u_trim, w, *solver), DareStatus::kInvalidWeights);
  w = TrackingWeights{};
  w.yaw = -1.0;
  EXPECT_EQ(design_lqr(*lqr, model, x_trim, u_trim, w, *solver), DareStatus::kInvalidWeights);
  EXPECT_FALSE(lqr->designed());
}

TEST_F(HoverLqr, DesignAndControlDoNotAllocate) {
  const TrackingWeights w;
  VectorU u;
  VectorX x = x_trim;
  x(x_pos(qi::kXP)) += 0.1;
  VectorX x_bad = x;
  x_bad(x_pos(qi::kBeta1)) = std::numeric_limits<double>::quiet_NaN();
  test_support::HeapGuard guard;
  const DareStatus st = design_lqr(*lqr, model, x_trim, u_trim, w, *solver);
  bool limited = false;
  int fallbacks = 0;
  for (int i = 0; i < 1000; ++i) {
    limited = lqr->control(0.0, x, x_trim, u) != ControlStatus::kOk || limited;
    // the fallback path: a rejected measurement holds the trim
    fallbacks += lqr->control(0.0, x_bad, x_trim, u) == ControlStatus::kFallback ? 1 : 0;
  }
  guard.stop();
  EXPECT_EQ(st, DareStatus::kOk);
  EXPECT_FALSE(limited);
  EXPECT_EQ(fallbacks, 1000);
  std::printf("workspace: sizeof(SlungLoadDareSolver) = %zu B, sizeof(SlungLoadLqr) = %zu B\n",
              sizeof(SlungLoadDareSolver), sizeof(SlungLoadLqr));
  EXPECT_EQ(guard.calls().total(), 0) << "heap calls (" << test_support::heap_guard_route()
                                       << ")";
  // Control experiment: the guard does see a heap allocation by Eigen (the buffer's address
  // escapes into a volatile, or clang would elide the allocation and the control would fail).
  test_support::HeapGuard control;
  {
    Eigen::MatrixXd heap(4, 4);
    heap.setZero();
    double* volatile escape = heap.data();
    (void)escape;
  }
  control.stop();
  EXPECT_GT(control.calls().allocations, 0);
}

}  // namespace
