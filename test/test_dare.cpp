// DARE solver (dare.hpp) against independent oracles on small problems:
//  * the closed-form root of the scalar DARE (embedded in a 2-state problem, below),
//  * a plain Riccati fixed-point sweep (value iteration) written here with explicit inverses,
//  * toy systems whose stabilisability / detectability is known by construction.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <string>

#include "slungload/solvers/dare.hpp"

namespace {
using namespace slungload;

template <int N, int M>
using Result = DareResult<N, M, double>;

template <typename T>
struct Identity {
  using type = T;
};

// solve_dare with N, M deduced from A, B and the result only (Q, R may be expressions).
template <int N, int M>
DareStatus dare(const Eigen::Matrix<double, N, N>& A, const Eigen::Matrix<double, N, M>& B,
                const typename Identity<Eigen::Matrix<double, N, N>>::type& Q,
                const typename Identity<Eigen::Matrix<double, M, M>>::type& R,
                Result<N, M>& res, const DareOptions<double>& opt = DareOptions<double>()) {
  return solve_dare<N, M, double>(A, B, Q, R, res, opt);
}

// Scalar DARE p = a^2 p - a^2 b^2 p^2 / (r + b^2 p) + q  <=>  b^2 p^2 + c p - q r = 0 with
// c = r (1 - a^2) - q b^2; the stabilising solution is the non-negative root (written without
// cancellation for c > 0).
double scalar_dare(double a, double b, double q, double r) {
  const double c = r * (1.0 - a * a) - q * b * b;
  const double disc = std::sqrt(c * c + 4.0 * b * b * q * r);
  return c <= 0.0 ? (-c + disc) / (2.0 * b * b) : 2.0 * q * r / (c + disc);
}

// Value iteration P <- Q + A'PA - A'PB (R + B'PB)^-1 B'PA from P = Q until it stops changing:
// a linearly convergent but independent oracle (explicit inverse, no Riccati step reuse).
template <int N, int M>
Eigen::Matrix<double, N, N> fixed_point_dare(const Eigen::Matrix<double, N, N>& A,
                                             const Eigen::Matrix<double, N, M>& B,
                                             const Eigen::Matrix<double, N, N>& Q,
                                             const Eigen::Matrix<double, M, M>& R) {
  Eigen::Matrix<double, N, N> P = Q;
  for (int it = 0; it < 200000; ++it) {
    const Eigen::Matrix<double, M, M> S = R + B.transpose() * P * B;
    const Eigen::Matrix<double, M, N> BtPA = B.transpose() * P * A;
    Eigen::Matrix<double, N, N> Pn =
        Q + A.transpose() * P * A - BtPA.transpose() * S.inverse() * BtPA;
    Pn = 0.5 * (Pn + Pn.transpose()).eval();
    const double change = (Pn - P).norm();
    P = Pn;
    if (change <= 1e-15 * P.norm()) break;
  }
  return P;
}

template <int N, int M>
double spectral_radius_closed_loop(const Eigen::Matrix<double, N, N>& A,
                                   const Eigen::Matrix<double, N, M>& B,
                                   const Eigen::Matrix<double, M, N>& K) {
  const Eigen::Matrix<double, N, N> Acl = A - B * K;
  return Eigen::EigenSolver<Eigen::Matrix<double, N, N>>(Acl).eigenvalues().cwiseAbs().maxCoeff();
}

// The scalar DARE embedded in a 2-state, 1-input problem (so that the suite instantiates the
// solver for two sizes, 2x1 and 4x2, not three: each DareSolver<N, M> costs tens of seconds of
// compile time): state 1 is the scalar problem (a, b, q, r), state 2 an uncontrolled stable
// mode x2+ = c x2 with weight q2. The cost separates, so the stabilising solution is
// P = diag(p(a, b, q, r), q2 / (1 - c^2)) and K = [k, 0], in closed form.
constexpr double kMode2 = 0.5;    // c
constexpr double kWeight2 = 1.0;  // q2
constexpr double kP22 = kWeight2 / (1.0 - kMode2 * kMode2);

struct Embedded {
  Eigen::Matrix2d A, Q;
  Eigen::Vector2d B;
  Eigen::Matrix<double, 1, 1> R;
};
Embedded embed_scalar(double a, double b, double q, double r) {
  Embedded e;
  e.A << a, 0.0, 0.0, kMode2;
  e.B << b, 0.0;
  e.Q << q, 0.0, 0.0, kWeight2;
  e.R << r;
  return e;
}

TEST(DareScalar, MatchesClosedForm) {
  struct Case {
    double a, b, q, r;
  };
  // Unstable, stable, negative, marginal with a tiny input gain (like a 1 ms discretisation).
  const Case cases[] = {{2.0, 1.0, 1.0, 1.0},   {0.5, 2.0, 3.0, 0.1},    {-1.5, 0.3, 2.0, 5.0},
                        {1.0, 1e-3, 1e3, 1e-4}, {0.999, 1e-5, 100, 1e-4}, {1.2, 1.0, 0.0, 1.0}};
  for (const Case& c : cases) {
    const Embedded e = embed_scalar(c.a, c.b, c.q, c.r);
    Result<2, 1> res;
    if (c.q == 0.0 && std::abs(c.a) >= 1.0) {
      // q = 0 with an unstable a: the mode is unobservable.
      EXPECT_EQ(dare(e.A, e.B, e.Q, e.R, res), DareStatus::kNotDetectable);
      continue;
    }
    ASSERT_EQ(dare(e.A, e.B, e.Q, e.R, res), DareStatus::kOk)
        << "a=" << c.a << " b=" << c.b;
    const double p = scalar_dare(c.a, c.b, c.q, c.r);
    const double k = c.b * p * c.a / (c.r + c.b * c.b * p);
    // SDA converges quadratically to round-off; 1e-11 leaves room for the conditioning of the
    // marginal case (p ~ 3e4 there, 1/(1 - |a - b k|) ~ 3e3).
    EXPECT_NEAR(res.P(0, 0), p, 1e-11 * p) << "a=" << c.a;
    EXPECT_NEAR(res.P(1, 1), kP22, 1e-12 * kP22) << "a=" << c.a;
    EXPECT_NEAR(res.P(0, 1), 0.0, 1e-12 * std::max(p, kP22)) << "a=" << c.a;
    EXPECT_NEAR(res.K(0, 0), k, 1e-11 * std::abs(k) + 1e-15);
    EXPECT_NEAR(res.K(0, 1), 0.0, 1e-12 * std::abs(k) + 1e-15);
    EXPECT_LT(std::abs(c.a - c.b * res.K(0, 0)), 1.0);
    EXPECT_LE(res.residual, 1e-13);
  }
}

TEST(DareScalar, StableUnobservableAndUncontrollable) {
  Result<2, 1> res;
  // q = 0, |a| < 1: P11 = 0, K = 0 (nothing to penalise, nothing to stabilise).
  Embedded e = embed_scalar(0.5, 1.0, 0.0, 1.0);
  ASSERT_EQ(dare(e.A, e.B, e.Q, e.R, res), DareStatus::kOk);
  EXPECT_NEAR(res.P(0, 0), 0.0, 1e-15);
  EXPECT_NEAR(res.P(1, 1), kP22, 1e-13);
  // b = 0, |a| < 1: P11 = q / (1 - a^2), K = 0.
  e = embed_scalar(0.5, 0.0, 2.0, 1.0);
  ASSERT_EQ(dare(e.A, e.B, e.Q, e.R, res), DareStatus::kOk);
  EXPECT_NEAR(res.P(0, 0), 2.0 / 0.75, 1e-13);
  EXPECT_EQ(res.K(0, 0), 0.0);
  EXPECT_EQ(res.K(0, 1), 0.0);
  // b = 0, |a| >= 1: not stabilisable.
  e = embed_scalar(1.0, 0.0, 2.0, 1.0);
  EXPECT_EQ(dare(e.A, e.B, e.Q, e.R, res), DareStatus::kNotStabilizable);
}

TEST(Dare2x2, MatchesFixedPointSweep) {
  Eigen::Matrix2d A;
  A << 1.1, 0.2, 0.0, 0.95;
  Eigen::Vector2d B(0.0, 1.0);
  const Eigen::Matrix2d Q = Eigen::Vector2d(1.0, 0.5).asDiagonal();
  Eigen::Matrix<double, 1, 1> R;
  R << 0.3;
  Result<2, 1> res;
  ASSERT_EQ(dare(A, B, Q, R, res), DareStatus::kOk);
  const Eigen::Matrix2d P = fixed_point_dare(A, B, Q, R);
  // The sweep stops at a 1e-15 step; with rho(A - BK) ~ 0.6 its error is ~2e-15 |P|.
  EXPECT_LE((res.P - P).norm(), 1e-12 * P.norm());
  const Eigen::Matrix<double, 1, 2> K =
      (R + B.transpose() * P * B).inverse() * B.transpose() * P * A;
  EXPECT_LE((res.K - K).norm(), 1e-12 * K.norm());
  EXPECT_LT(spectral_radius_closed_loop(A, B, res.K), 1.0);
  EXPECT_LE(res.residual, 1e-14);
  EXPECT_GE(res.iterations, 1);
  EXPECT_LE(res.iterations, 10);  // doubling: ~log2(log(eps)/log(rho)) steps
}

TEST(Dare4x2, DenseSingularQMatchesFixedPointSweep) {
  // Two inputs, a non-diagonal rank-2 Q (exercises the eigen-decomposition path for Q^1/2).
  Eigen::Matrix4d A;
  A << 1.02, 0.1, 0.0, 0.05,  //
      -0.1, 0.98, 0.02, 0.0,  //
      0.0, 0.03, 0.7, 0.1,    //
      0.01, 0.0, -0.2, 0.6;
  Eigen::Matrix<double, 4, 2> B;
  B << 0.0, 0.1, 0.2, 0.0, 0.0, 0.3, 0.1, 0.1;
  Eigen::Matrix<double, 4, 2> Cq;
  Cq << 1.0, 0.0, 0.5, 1.0, 0.0, 0.3, 0.2, 0.0;
  const Eigen::Matrix4d Q = Cq * Cq.transpose();
  Eigen::Matrix2d R;
  R << 0.5, 0.1, 0.1, 0.8;
  Result<4, 2> res;
  ASSERT_EQ(dare(A, B, Q, R, res), DareStatus::kOk);
  const Eigen::Matrix4d P = fixed_point_dare(A, B, Q, R);
  EXPECT_LE((res.P - P).norm(), 1e-11 * P.norm());
  EXPECT_LT(spectral_radius_closed_loop(A, B, res.K), 1.0);
}

TEST(DareToy, NotStabilizableReal) {
  const Eigen::Matrix2d A = Eigen::Vector2d(1.5, 0.5).asDiagonal();
  const Eigen::Vector2d B(0.0, 1.0);  // the mode 1.5 is not actuated
  Eigen::Matrix<double, 1, 1> R;
  R << 1.0;
  Result<2, 1> res;
  EXPECT_EQ(dare(A, B, Eigen::Matrix2d::Identity(), R, res),
            DareStatus::kNotStabilizable);
  EXPECT_NEAR(res.failing_eigenvalue.real(), 1.5, 1e-12);
  EXPECT_NEAR(res.failing_eigenvalue.imag(), 0.0, 1e-12);
  // The same uncontrollable mode inside the unit circle is harmless.
  const Eigen::Matrix2d As = Eigen::Vector2d(0.9, 1.5).asDiagonal();
  EXPECT_EQ(dare(As, B, Eigen::Matrix2d::Identity(), R, res),
            DareStatus::kOk);
}

TEST(DareToy, NotStabilizableDefectiveOnUnitCircle) {
  // A Jordan block at lambda = 1 (a discrete double integrator) seen through a non-orthogonal
  // similarity T, so that the computed double eigenvalue is split by ~sqrt(eps h). Its left
  // eigenvector is T^-T e2; B = T e1 is orthogonal to it: uncontrollable at lambda = 1.
  Eigen::Matrix2d J;
  J << 1.0, 1e-3, 0.0, 1.0;
  Eigen::Matrix2d T;
  T << 1.0, 0.7, 0.3, 1.3;
  const Eigen::Matrix2d A = T * J * T.inverse();
  const Eigen::Vector2d B = T.col(0);
  Eigen::Matrix<double, 1, 1> R;
  R << 1.0;
  Result<2, 1> res;
  EXPECT_EQ(dare(A, B, Eigen::Matrix2d::Identity(), R, res),
            DareStatus::kNotStabilizable);
  EXPECT_NEAR(std::abs(res.failing_eigenvalue - 1.0), 0.0, 1e-9);
  // Actuating the velocity (B = T e2) makes it stabilisable.
  const Eigen::Vector2d B2 = T.col(1);
  EXPECT_EQ(dare(A, B2, Eigen::Matrix2d::Identity(), R, res),
            DareStatus::kOk);
  EXPECT_LT(spectral_radius_closed_loop(A, B2, res.K), 1.0);
}

// Block-diagonal 4-state toy: a rotation by `angle` scaled by `radius` in states 1-2, then
// the real modes a3, a4. (Few distinct sizes keep this file quick to compile.)
Eigen::Matrix4d rotation_toy(double radius, double angle, double a3, double a4) {
  Eigen::Matrix4d A = Eigen::Matrix4d::Zero();
  A.topLeftCorner<2, 2>() << std::cos(angle), -std::sin(angle), std::sin(angle), std::cos(angle);
  A.topLeftCorner<2, 2>() *= radius;
  A(2, 2) = a3;
  A(3, 3) = a4;
  return A;
}

TEST(DareToy, NotStabilizableComplexPair) {
  // An expanding rotation (|lambda| = 1.2, angle 0.3) in states 1-2; B acts on 3 and 4 only.
  const Eigen::Matrix4d A = rotation_toy(1.2, 0.3, 0.5, 1.3);
  Eigen::Matrix<double, 4, 2> B = Eigen::Matrix<double, 4, 2>::Zero();
  B(2, 0) = 1.0;
  B(3, 1) = 1.0;
  Result<4, 2> res;
  EXPECT_EQ(dare(A, B, Eigen::Matrix4d::Identity(), Eigen::Matrix2d::Identity(), res),
            DareStatus::kNotStabilizable);
  EXPECT_NEAR(std::abs(res.failing_eigenvalue), 1.2, 1e-12);
  EXPECT_NEAR(std::abs(res.failing_eigenvalue.imag()), 1.2 * std::sin(0.3), 1e-12);
  // Actuating state 1 as well makes it stabilisable (the rotation couples 1 and 2).
  B(0, 0) = 1.0;
  ASSERT_EQ(dare(A, B, Eigen::Matrix4d::Identity(), Eigen::Matrix2d::Identity(), res),
            DareStatus::kOk);
  EXPECT_LT(spectral_radius_closed_loop(A, B, res.K), 1.0);
  const Eigen::Matrix4d I4 = Eigen::Matrix4d::Identity();
  const Eigen::Matrix2d I2 = Eigen::Matrix2d::Identity();
  EXPECT_LE((res.P - fixed_point_dare(A, B, I4, I2)).norm(), 1e-11 * res.P.norm());
}

TEST(DareToy, NotDetectable) {
  // Mode 1.5 unweighted (Q = diag(0, 1)) although actuated.
  const Eigen::Matrix2d A = Eigen::Vector2d(1.5, 0.5).asDiagonal();
  const Eigen::Vector2d B(1.0, 1.0);
  const Eigen::Matrix2d Q = Eigen::Vector2d(0.0, 1.0).asDiagonal();
  Eigen::Matrix<double, 1, 1> R;
  R << 1.0;
  Result<2, 1> res;
  EXPECT_EQ(dare(A, B, Q, R, res), DareStatus::kNotDetectable);
  EXPECT_NEAR(res.failing_eigenvalue.real(), 1.5, 1e-12);
  // The same with the unweighted mode stable: detectable, and P matches the sweep.
  const Eigen::Matrix2d As = Eigen::Vector2d(0.5, 1.5).asDiagonal();
  ASSERT_EQ(dare(As, B, Q, R, res), DareStatus::kOk);
  EXPECT_LE((res.P - fixed_point_dare(As, B, Q, R)).norm(), 1e-12 * res.P.norm());
}

TEST(DareToy, NotDetectableOnUnitCircle) {
  // An undamped rotation (|lambda| = 1) that Q (dense, rank 1, weighting states 3 and 4)
  // cannot see; fully actuated.
  const Eigen::Matrix4d A = rotation_toy(1.0, 0.1, 1.1, 0.5);
  Eigen::Matrix<double, 4, 2> B;
  B << 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0;
  const Eigen::Vector4d c(0.0, 0.0, 1.0, 0.5);
  const Eigen::Matrix4d Q = c * c.transpose();
  Result<4, 2> res;
  EXPECT_EQ(dare(A, B, Q, Eigen::Matrix2d::Identity(), res), DareStatus::kNotDetectable);
  EXPECT_NEAR(std::abs(res.failing_eigenvalue), 1.0, 1e-12);
}

TEST(DareInput, InvalidWeightsNonFiniteAndNoConvergence) {
  const Eigen::Matrix2d A = Eigen::Vector2d(1.5, 0.5).asDiagonal();
  const Eigen::Vector2d B(1.0, 1.0);
  const Eigen::Matrix2d I = Eigen::Matrix2d::Identity();
  Eigen::Matrix<double, 1, 1> R;
  R << 1.0;
  Result<2, 1> res;
  // R singular, R negative, Q indefinite (dense), Q not symmetric, Q negative diagonal.
  EXPECT_EQ(dare(A, B, I, Eigen::Matrix<double, 1, 1>::Zero(), res), DareStatus::kInvalidWeights);
  EXPECT_EQ(dare(A, B, I, -R, res), DareStatus::kInvalidWeights);
  Eigen::Matrix2d Qbad;
  Qbad << 1.0, 2.0, 2.0, 1.0;  // eigenvalues 3, -1
  EXPECT_EQ(dare(A, B, Qbad, R, res), DareStatus::kInvalidWeights);
  Qbad << 1.0, 0.1, 0.0, 1.0;
  EXPECT_EQ(dare(A, B, Qbad, R, res), DareStatus::kInvalidWeights);
  EXPECT_EQ(dare(A, B, -I, R, res), DareStatus::kInvalidWeights);
  // Non-finite data.
  Eigen::Matrix2d An = A;
  An(0, 1) = std::nan("");
  EXPECT_EQ(dare(An, B, I, R, res), DareStatus::kNonFinite);
  // One doubling step is not enough for 1e-13.
  DareOptions<double> opt;
  opt.max_iterations = 1;
  EXPECT_EQ(dare(A, B, I, R, res, opt), DareStatus::kNoConvergence);
}

TEST(DareInput, StatusNames) {
  const DareStatus all[] = {DareStatus::kOk,           DareStatus::kNotStabilizable,
                            DareStatus::kNotDetectable, DareStatus::kNoConvergence,
                            DareStatus::kNonFinite,    DareStatus::kInvalidWeights};
  std::set<std::string> names;
  for (DareStatus s : all) names.insert(to_string(s));
  EXPECT_EQ(names.size(), 6u);
  EXPECT_EQ(std::string(to_string(DareStatus::kOk)), "ok");
}

}  // namespace
