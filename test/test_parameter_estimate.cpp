// The disturbance observer's estimate of the payload mass and the thrust coefficient
// (control/disturbance_observer.hpp, "Parameter estimate"), alone and inside the MPC.
// Oracles: the model's own mass matrix and forcing (for the regressor), and the parameters of
// a plant the test builds (for the estimate).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "support/mpc_fixture.hpp"
#include "slungload/closed_loop/closed_loop.hpp"
#include "slungload/closed_loop/discrete_plant.hpp"
#include "slungload/control/disturbance_observer.hpp"
#include "slungload/reference/reference_paths.hpp"

namespace slungload {
namespace {

using Fixture = test::MpcFixture;

/// The translational rows (xi_P, alpha_k, beta_k) of e(theta; a) = M(theta) a - f(theta),
/// from the model's mass matrix and forcing (model.hpp) with the parameters scaled.
Eigen::Matrix<double, 7, 1> residual_rows(const Params& nominal, const ParameterFactors& f,
                                          const VectorQ& q, const VectorQ& qd, const VectorU& u,
                                          const VectorQ& a) {
  const Params p = scaled(nominal, f);
  MatrixQ M;
  mass_matrix<double>(p, q, M);
  VectorQ fo;
  forcing<double>(p, q, qd, u, fo);
  const VectorQ e = M * a - fo;
  Eigen::Matrix<double, 7, 1> r;
  r << e(qi::kXP), e(qi::kXP + 1), e(qi::kXP + 2), e(qi::alpha(0)), e(qi::beta(0)),
      e(qi::alpha(1)), e(qi::beta(1));
  return r;
}

TEST(ParameterEstimate, TheRegressorIsTheModelsDerivativeInTheTwoFactors) {
  // The claim the estimate rests on: the translational rows of M a - f are linear in the
  // payload mass and the thrust coefficient, with the hand-derived Y(a) as the coefficient.
  // Checked against M and f themselves at random states, inputs, accelerations and factors
  // (exact: the residual of the linearity is rounding only).
  Fixture fx;
  const DisturbanceObserver<double> obs(fx.p, DisturbanceObserverOptions{});
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> angle(-0.6, 0.6), rate(-2.0, 2.0), speed(300.0, 900.0),
      acc(-8.0, 8.0), factor(0.6, 1.4);
  for (int trial = 0; trial < 50; ++trial) {
    VectorQ q, qd, a;
    for (int i = 0; i < kNq; ++i) {
      q(i) = angle(rng);
      qd(i) = rate(rng);
      a(i) = acc(rng);
    }
    q(qi::beta(0)) += 0.8;  // near the hover's beta = pi/4, away from cos(beta) = 0
    q(qi::beta(1)) -= 0.8;
    VectorU u;
    for (int j = 0; j < kNu; ++j) u(j) = speed(rng);
    DisturbanceObserver<double>::Mat72 Y;
    obs.regressor(q, u, a, Y);
    const ParameterFactors f{factor(rng), factor(rng)};
    const Eigen::Matrix<double, 7, 1> lhs =
        residual_rows(fx.p, f, q, qd, u, a) - residual_rows(fx.p, ParameterFactors{}, q, qd, u, a);
    const Eigen::Matrix<double, 7, 1> rhs =
        Y * Eigen::Vector2d(f.payload_mass - 1.0, f.k_thrust - 1.0);
    EXPECT_LT((lhs - rhs).norm(), 1e-9 * (1.0 + lhs.norm()))
        << "trial " << trial << ": " << lhs.transpose() << " vs " << rhs.transpose();
  }
}

/// The MPC on a 1 ms plant whose payload mass and thrust coefficient are `truth` x the
/// model's, along the campaign's figure-eight (5 m/s, 8 m/s^2) for `duration` seconds.
struct Flight {
  ClosedLoopMetrics metrics;
  ParameterFactors estimate;
  long failed_replans = 0;
};
Flight fly_eight(const Fixture& fx, const ParameterFactors& truth, const MpcOptions& o,
                 double duration) {
  const Vector3 p0(fx.tr.x(x_pos(qi::kXP)), fx.tr.x(x_pos(qi::kXP + 1)),
                   fx.tr.x(x_pos(qi::kXP + 2)));
  const FigureEightReference eight(FigureEightSpec{}, p0);
  auto mpc = fx.make_mpc(eight, o);
  DiscretePlant<SlungLoadDiscrete> plant(SlungLoadDiscrete(scaled(fx.p, truth), 1e-3));
  ClosedLoopOptions co;
  co.duration = duration;
  MetricsObserver m(1.0);
  const auto res = run_closed_loop(plant, *mpc, eight, fx.tr.x, fx.tr.x, fx.tr.u, co, {&m});
  EXPECT_TRUE(res.ok()) << to_string(res.status);
  return {m.metrics(), mpc->disturbance_observer().parameter_factors(),
          mpc->stats().failed_replans};
}

TEST(ParameterEstimate, TheMpcFindsThePlantsPayloadMassAndThrust) {
  // Oracle: the plant's parameters. The failure corner of the campaign (README, "Taut
  // ropes"): a payload 25 % lighter and a thrust coefficient 7 % higher than the model's. The
  // plant is the model's own 1 ms step, noise-free. With a negligible prior
  // (parameter_noise_density 1e-5) the regression alone must find both: what is left is the
  // applied estimate's 1 s lag and that prior. With the default prior (sized for the
  // campaign's noise and wind) the estimate is pulled toward the nominal values along the
  // direction the data hardly tell apart (at hover both are a vertical force): it must still
  // be nearer the truth than the nominal model by half at least. Either way the MPC must
  // track better than with the estimate off: the estimate removes the error a force held
  // constant over the horizon leaves.
  Fixture fx;
  const ParameterFactors truth{0.75, 1.07};
  MpcOptions on;
  on.horizon = 60;
  MpcOptions weak = on;
  weak.parameter_noise_density = 1e-5;
  MpcOptions off = on;
  off.estimate_parameters = false;
  const Flight w = fly_eight(fx, truth, weak, 10.0);
  const Flight d = fly_eight(fx, truth, on, 10.0);
  const Flight without = fly_eight(fx, truth, off, 10.0);
  std::printf("figure-eight 10 s, plant m_P x%.2f, kF x%.2f: estimate m_P x%.4f, kF x%.4f "
              "(weak prior), x%.4f, x%.4f (default); rms %.4f m, %.4f m, %.4f m without "
              "(failed replans %ld, %ld, %ld)\n",
              truth.payload_mass, truth.k_thrust, w.estimate.payload_mass, w.estimate.k_thrust,
              d.estimate.payload_mass, d.estimate.k_thrust, w.metrics.rms_error_m,
              d.metrics.rms_error_m, without.metrics.rms_error_m, w.failed_replans,
              d.failed_replans, without.failed_replans);
  EXPECT_NEAR(w.estimate.payload_mass, truth.payload_mass, 0.02);
  EXPECT_NEAR(w.estimate.k_thrust, truth.k_thrust, 0.005);
  EXPECT_LT(std::abs(d.estimate.payload_mass - truth.payload_mass),
            0.5 * std::abs(1.0 - truth.payload_mass));
  EXPECT_LT(std::abs(d.estimate.k_thrust - truth.k_thrust), 0.5 * std::abs(1.0 - truth.k_thrust));
  EXPECT_DOUBLE_EQ(without.estimate.payload_mass, 1.0);  // off: the nominal model throughout
  EXPECT_DOUBLE_EQ(without.estimate.k_thrust, 1.0);
  EXPECT_LT(w.metrics.rms_error_m, without.metrics.rms_error_m);
  EXPECT_LT(d.metrics.rms_error_m, without.metrics.rms_error_m);
}

TEST(ParameterEstimate, TheNominalPlantKeepsTheNominalModel) {
  // No parameter error (the plant is the model): the estimate must stay at the nominal
  // values, so that turning it on costs nothing where the model is right.
  Fixture fx;
  MpcOptions on;
  on.horizon = 60;
  const Flight f = fly_eight(fx, ParameterFactors{}, on, 6.0);
  std::printf("nominal plant: estimate m_P x%.5f, kF x%.5f, rms %.4f m\n",
              f.estimate.payload_mass, f.estimate.k_thrust, f.metrics.rms_error_m);
  EXPECT_NEAR(f.estimate.payload_mass, 1.0, 0.01);
  EXPECT_NEAR(f.estimate.k_thrust, 1.0, 0.002);
}

TEST(ParameterEstimate, BadOptionsAreRefusedAndABoundOfZeroFixesTheFactor) {
  Fixture fx;
  DisturbanceObserverOptions o;
  o.estimate_parameters = true;
  EXPECT_TRUE(DisturbanceObserver<double>(fx.p, o).valid());
  auto bad = o;
  bad.parameter_highpass_time_constant = bad.parameter_filter_time_constant;  // not slower
  EXPECT_FALSE(DisturbanceObserver<double>(fx.p, bad).valid());
  bad = o;
  bad.payload_mass_bound = 1.0;  // a factor of 0
  EXPECT_FALSE(DisturbanceObserver<double>(fx.p, bad).valid());
  bad = o;
  bad.parameter_window = 0.0;
  EXPECT_FALSE(DisturbanceObserver<double>(fx.p, bad).valid());
  bad = o;
  bad.parameter_noise_density = -1.0;
  EXPECT_FALSE(DisturbanceObserver<double>(fx.p, bad).valid());
  bad.estimate_parameters = false;  // not checked when off
  EXPECT_TRUE(DisturbanceObserver<double>(fx.p, bad).valid());

  // k_thrust_bound = 0: only the payload mass is estimated; kF stays the model's exactly
  MpcOptions mo;
  mo.horizon = 60;
  mo.k_thrust_bound = 0.0;
  const Flight f = fly_eight(fx, ParameterFactors{0.8, 1.05}, mo, 4.0);
  EXPECT_DOUBLE_EQ(f.estimate.k_thrust, 1.0);
  EXPECT_NE(f.estimate.payload_mass, 1.0);
}

}  // namespace
}  // namespace slungload
