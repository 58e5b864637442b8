// The linearisation contract (discrete.hpp) against independent oracles:
//  * continuous_jacobians vs central differences of dynamics(),
//  * SlungLoadDiscrete::linearize vs central differences of step(), both methods,
//  * LQR gains from the discrete models vs gains from the exact zero-order hold
//    (Ad, Bd) = blocks of exp([[A_c, B_c], [0, 0]] dt) at the hover trim.
//
// Central differences: D_j F = (F(z + h e_j) - F(z - h e_j)) / (2 h) has truncation error
// h^2/6 |F'''| and round-off ~eps |F| / h; h = eps^(1/3) max(1, |z_j|) balances the two at
// ~eps^(2/3) (|F| + s^3 |F'''|) ~ 4e-11 x scale. The scale is that of the summands, not of
// the (possibly cancelled) result: max(|F|_inf, g) for the accelerations (thrust against
// gravity at the trim), |x_next|_inf for step(). The tolerance 2e-8 (1 + scale) leaves a
// factor ~500 over eps^(2/3) for the third-derivative constants (trigonometric in the angles,
// quadratic in the rotor speeds: bounded by the function scale times small factors).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <vector>

#include <unsupported/Eigen/MatrixFunctions>

#include "slungload/control/lqr.hpp"
#include "support/fixtures.hpp"

namespace {
using namespace slungload;

constexpr double kDt = 1e-3;

using fixtures::hover_trim;  // the closed form of hover.hpp (test/support/fixtures.hpp)

// A generic point away from the trim: every angle offset, every rate non-zero, rotors unequal
// (so velocity-product terms, the hub forces and the yaw torque all contribute).
void generic_point(const Params& p, VectorX& x, VectorU& u) {
  hover_trim(p, x, u);
  for (int i = 0; i < kNq; ++i) {
    x(x_pos(i)) += 0.05 * (i % 5) - 0.1;
    x(x_vel(i)) = 0.3 * std::sin(1.0 + i);
  }
  const double du[kNu] = {10, -20, 30, -5, 15, -25, 5, 20};
  for (int j = 0; j < kNu; ++j) u(j) += du[j];
}

const double kEps = std::numeric_limits<double>::epsilon();
double fd_step(double z) { return std::cbrt(kEps) * std::max(1.0, std::abs(z)); }
double fd_tolerance(double f_scale) { return 2e-8 * (1.0 + f_scale); }

// Central differences of a map (x, u) -> y (26) with respect to x and u.
template <class F>
void central_differences(const F& f, const VectorX& x, const VectorU& u, MatrixXX& A,
                         MatrixXU& B) {
  VectorX yp, ym;
  for (int j = 0; j < kNx; ++j) {
    const double h = fd_step(x(j));
    VectorX xp = x, xm = x;
    xp(j) += h;
    xm(j) -= h;
    f(xp, u, yp);
    f(xm, u, ym);
    A.col(j) = (yp - ym) / ((xp(j) - xm(j)));  // the representable step
  }
  for (int j = 0; j < kNu; ++j) {
    const double h = fd_step(u(j));
    VectorU up = u, um = u;
    up(j) += h;
    um(j) -= h;
    f(x, up, yp);
    f(x, um, ym);
    B.col(j) = (yp - ym) / ((up(j) - um(j)));
  }
}

struct Point {
  const char* name;
  VectorX x;
  VectorU u;
};

std::vector<Point> test_points(const Params& p) {
  std::vector<Point> pts(2);
  pts[0].name = "hover trim";
  hover_trim(p, pts[0].x, pts[0].u);
  pts[1].name = "generic point";
  generic_point(p, pts[1].x, pts[1].u);
  return pts;
}

TEST(Linearization, ContinuousJacobiansMatchCentralDifferences) {
  const Params p;
  for (const Point& pt : test_points(p)) {
    VectorX f;
    MatrixXX A, Afd;
    MatrixXU B, Bfd;
    continuous_jacobians(p, pt.x, pt.u, f, A, B);
    central_differences([&p](const VectorX& x, const VectorU& u,
                             VectorX& y) { dynamics<double>(p, x, u, y); },
                        pt.x, pt.u, Afd, Bfd);
    VectorX f_direct;
    dynamics<double>(p, pt.x, pt.u, f_direct);
    EXPECT_LE((f - f_direct).lpNorm<Eigen::Infinity>(), 1e-12) << pt.name;
    const double tol = fd_tolerance(std::max(f_direct.lpNorm<Eigen::Infinity>(), p.gravity));
    const double ea = (A - Afd).lpNorm<Eigen::Infinity>();
    const double eb = (B - Bfd).lpNorm<Eigen::Infinity>();
    std::printf("continuous %-13s: max |A - A_fd| %.2e, |B - B_fd| %.2e (tol %.1e)\n", pt.name,
                ea, eb, tol);
    EXPECT_LE(ea, tol) << pt.name;
    EXPECT_LE(eb, tol) << pt.name;
  }
}

TEST(Linearization, DiscreteJacobiansMatchCentralDifferencesOfStep) {
  const Params p;
  for (DiscreteMethod m : {DiscreteMethod::kSemiImplicitEuler, DiscreteMethod::kRk4}) {
    const SlungLoadDiscrete model(p, kDt, m);
    for (const Point& pt : test_points(p)) {
      VectorX xn, xs;
      MatrixXX A, Afd;
      MatrixXU B, Bfd;
      model.linearize(pt.x, pt.u, xn, A, B);
      model.step(pt.x, pt.u, xs);
      EXPECT_LE((xn - xs).lpNorm<Eigen::Infinity>(), 1e-14) << to_string(m);
      central_differences([&model](const VectorX& x, const VectorU& u,
                                   VectorX& y) { model.step(x, u, y); },
                          pt.x, pt.u, Afd, Bfd);
      const double tol = fd_tolerance(xs.lpNorm<Eigen::Infinity>());
      const double ea = (A - Afd).lpNorm<Eigen::Infinity>();
      const double eb = (B - Bfd).lpNorm<Eigen::Infinity>();
      std::printf("discrete %-19s %-13s: max |A - A_fd| %.2e, |B - B_fd| %.2e (tol %.1e)\n",
                  to_string(m), pt.name, ea, eb, tol);
      EXPECT_LE(ea, tol) << to_string(m) << " " << pt.name;
      EXPECT_LE(eb, tol) << to_string(m) << " " << pt.name;
    }
  }
}

// The RK4 Jacobian (the chain rule through the four stages, discrete.hpp) against forward-mode
// autodiff through rk4_step itself (34 directions: x and u): two independent derivations of
// the same derivative, equal to rounding. Tolerance 1e-12 (1 + |A|_inf): the chain rule sums
// ~100 products per entry, each with relative error ~eps.
TEST(Linearization, Rk4ChainRuleEqualsAutodiffThroughTheStages) {
  const Params p;
  ExternalForces<double> ext;  // a wind-like load: 0.4 N on the payload, 0.6 N per quadrotor
  ext.payload << 0.3, -0.2, 0.1;
  ext.quad[0] << 0.5, 0.2, -0.1;
  ext.quad[1] << -0.4, 0.3, 0.2;
  for (const bool with_ext : {false, true}) {
    for (const double dt : {kDt, 0.02}) {
      SlungLoadDiscrete model(p, dt, DiscreteMethod::kRk4);
      if (with_ext) model.set_external_forces(ext);
      for (const Point& pt : test_points(p)) {
        VectorX xn;
        MatrixXX A;
        MatrixXU B;
        model.linearize(pt.x, pt.u, xn, A, B);
        VecX<AutoDiffXU> xa, ya;
        VecU<AutoDiffXU> ua;
        for (int i = 0; i < kNx; ++i) {
          xa(i).value() = pt.x(i);
          xa(i).derivatives() = AutoDiffXU::DerType::Unit(i);
        }
        for (int j = 0; j < kNu; ++j) {
          ua(j).value() = pt.u(j);
          ua(j).derivatives() = AutoDiffXU::DerType::Unit(kNx + j);
        }
        if (with_ext) {
          ExternalForces<AutoDiffXU> ea;  // constants: zero derivatives
          for (int i = 0; i < 3; ++i) {
            ea.payload(i) = AutoDiffXU(ext.payload(i));
            for (int k = 0; k < kNumQuads; ++k) ea.quad[k](i) = AutoDiffXU(ext.quad[k](i));
          }
          rk4_step<AutoDiffXU>(p, xa, ua, ea, AutoDiffXU(dt), ya);
        } else {
          rk4_step<AutoDiffXU>(p, xa, ua, AutoDiffXU(dt), ya);
        }
        MatrixXX Aad;
        MatrixXU Bad;
        VectorX xad;
        for (int i = 0; i < kNx; ++i) {
          xad(i) = ya(i).value();
          Aad.row(i) = ya(i).derivatives().head<kNx>().transpose();
          Bad.row(i) = ya(i).derivatives().tail<kNu>().transpose();
        }
        const double ea_ = (A - Aad).lpNorm<Eigen::Infinity>();
        const double eb_ = (B - Bad).lpNorm<Eigen::Infinity>();
        std::printf("rk4 %s dt %.3f %-13s: |A - A_ad| %.2e, |B - B_ad| %.2e\n",
                    with_ext ? "ext" : "nominal", dt, pt.name, ea_, eb_);
        EXPECT_LE(ea_, 1e-12 * (1.0 + Aad.lpNorm<Eigen::Infinity>())) << pt.name;
        EXPECT_LE(eb_, 1e-12 * (1.0 + Bad.lpNorm<Eigen::Infinity>())) << pt.name;
        EXPECT_LE((xn - xad).lpNorm<Eigen::Infinity>(),
                  1e-13 * (1.0 + xad.lpNorm<Eigen::Infinity>()));
        VectorX xs;
        model.step(pt.x, pt.u, xs);
        EXPECT_EQ((xn - xs).lpNorm<Eigen::Infinity>(), 0.0) << "linearize's x_next is step()'s";
      }
    }
  }
}

// Exact zero-order hold of the continuous linearisation: exp([[A_c, B_c], [0, 0]] dt).
void zero_order_hold(const MatrixXX& Ac, const MatrixXU& Bc, double dt, MatrixXX& Ad,
                     MatrixXU& Bd) {
  Eigen::MatrixXd Mz = Eigen::MatrixXd::Zero(kNx + kNu, kNx + kNu);
  Mz.topLeftCorner(kNx, kNx) = Ac * dt;
  Mz.topRightCorner(kNx, kNu) = Bc * dt;
  const Eigen::MatrixXd E = Mz.exp();
  Ad = E.topLeftCorner(kNx, kNx);
  Bd = E.topRightCorner(kNx, kNu);
}

struct GainComparison {
  double euler = 0.0, rk4 = 0.0;  // |K - K_zoh|_F / |K_zoh|_F
  double omega_max = 0.0;         // fastest continuous closed-loop rate |s| of A_c - B_c K_zoh
};

GainComparison compare_gains(const Params& p, double dt, SlungLoadDareSolver& solver) {
  VectorX x, f;
  VectorU u;
  hover_trim(p, x, u);
  MatrixXX Ac, Ad;
  MatrixXU Bc, Bd;
  continuous_jacobians(p, x, u, f, Ac, Bc);
  zero_order_hold(Ac, Bc, dt, Ad, Bd);
  const TrackingWeights w;
  const MatrixXX Q = state_weight_matrix(w);
  const auto R = input_weight_matrix(w);
  DareResult<kNx, kNu> zoh;
  EXPECT_EQ(solver.solve(Ad, Bd, Q, R, zoh), DareStatus::kOk);
  GainComparison g;
  const MatrixXX Acl = Ac - Bc * zoh.K;
  g.omega_max = Eigen::EigenSolver<MatrixXX>(Acl, false).eigenvalues().cwiseAbs().maxCoeff();
  for (DiscreteMethod m : {DiscreteMethod::kSemiImplicitEuler, DiscreteMethod::kRk4}) {
    const SlungLoadDiscrete model(p, dt, m);
    SlungLoadLqr lqr;
    EXPECT_EQ(design_lqr(lqr, model, x, u, w, solver), DareStatus::kOk);
    const double d = (lqr.gain() + zoh.K).norm() / zoh.K.norm();  // gain = -K_dare
    (m == DiscreteMethod::kRk4 ? g.rk4 : g.euler) = d;
  }
  return g;
}

TEST(Linearization, DiscreteGainsAgreeWithZeroOrderHold) {
  const Params p;
  auto solver = std::make_unique<SlungLoadDareSolver>();
  const GainComparison g = compare_gains(p, kDt, *solver);
  std::printf("LQR gains at dt = %g s: |K - K_zoh| / |K_zoh| = %.3e (semi-implicit Euler), "
              "%.3e (RK4); fastest closed-loop rate %.1f 1/s\n",
              kDt, g.euler, g.rk4, g.omega_max);
  // Semi-implicit Euler is first order: its map differs from the ZOH by O(dt^2) per step
  // (the h^2 qdd term is h^2 instead of h^2/2, the h^2/2 Av qd term is missing), i.e. a
  // relative O(dt) perturbation of the generator (A - I)/dt. The gain error is then
  // ~ dt x (the rate the closed loop actually uses), bounded by dt * omega_max, the fastest
  // continuous closed-loop rate (Taylor remainder factor 1/2 left as margin).
  EXPECT_LE(g.euler, kDt * g.omega_max);
  EXPECT_GT(g.euler, 0.0);
  // RK4 of a linear system with held input is the degree-4 Taylor polynomial of the ZOH:
  // (omega dt)^5 / 120 ~ 1e-10 relative here; the bound allows DARE conditioning on top.
  EXPECT_LE(g.rk4, 1e-6);
  EXPECT_LT(g.rk4, g.euler);
}

TEST(Linearization, EulerGainErrorIsFirstOrder) {
  // Halving dt halves the semi-implicit Euler gain error (ratio 2 for a first-order method).
  const Params p;
  auto solver = std::make_unique<SlungLoadDareSolver>();
  const double e1 = compare_gains(p, 2 * kDt, *solver).euler;
  const double e2 = compare_gains(p, kDt, *solver).euler;
  const double e3 = compare_gains(p, 0.5 * kDt, *solver).euler;
  std::printf("Euler gain error: dt 2 ms %.3e, 1 ms %.3e, 0.5 ms %.3e (ratios %.3f, %.3f)\n", e1,
              e2, e3, e1 / e2, e2 / e3);
  EXPECT_NEAR(e1 / e2, 2.0, 0.3);
  EXPECT_NEAR(e2 / e3, 2.0, 0.3);
}

}  // namespace
