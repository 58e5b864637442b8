// The pieces of a perturbed flight (model.hpp ExternalForces, disturbance.hpp,
// perturbation.hpp, the CVODE plant's external forces), each against an independent oracle.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "slungload/closed_loop/disturbance.hpp"
#include "slungload/model/model.hpp"
#include "slungload/closed_loop/perturbation.hpp"
#include "slungload/reference/reference_paths.hpp"
#include "slungload/sim/cvode_plant.hpp"
#include "support/fixtures.hpp"

namespace slungload {
namespace {

/// A state away from equilibrium with every rate non-zero.
VectorX moving_state() {
  VectorX x = fixtures::hover_configuration();
  for (int i = 0; i < kNq; ++i) x(x_vel(i)) = 0.1 * std::sin(1.0 + i);
  x(x_pos(qi::kPhi1)) = 0.1;
  x(x_pos(qi::kTheta2)) = -0.2;
  return x;
}

// A uniform field of strength g on every body (F_b = m_b g E3) cancels gravity: the
// accelerations equal those of the model with gravity = 0 and no external force.
TEST(ExternalForces, WeightLikeFieldCancelsGravity) {
  const Params p;
  Params p0 = p;
  p0.gravity = 0.0;
  const VectorX x = moving_state();
  const VectorU u = VectorU::Constant(400.0);
  ExternalForces<double> ext;
  ext.payload = Eigen::Vector3d(0, 0, p.payload_mass * p.gravity);
  for (int k = 0; k < kNumQuads; ++k) ext.quad[k] = Eigen::Vector3d(0, 0, p.quad[k].mass * p.gravity);
  VectorX f_ext, f_free;
  dynamics<double>(p, x, u, ext, f_ext);
  dynamics<double>(p0, x, u, f_free);
  EXPECT_LT((f_ext - f_free).cwiseAbs().maxCoeff(), 1e-12);
  // no field: the overload equals the plain model
  VectorX f_none, f_plain;
  dynamics<double>(p, x, u, ExternalForces<double>{}, f_none);
  dynamics<double>(p, x, u, f_plain);
  EXPECT_EQ(f_none, f_plain);
}

// Power balance with the rotors off: d(T + U)/dt = F_P . v_P + sum_k F_k . v_Qk (the rotor
// wrench is zero at u = 0). dE/dt from energies along x_dot (central difference).
TEST(ExternalForces, PowerOfTheExternalForces) {
  const Params p;
  const VectorX x = moving_state();
  const VectorU u = VectorU::Zero();
  ExternalForces<double> ext;
  ext.payload = Eigen::Vector3d(0.3, -0.2, 0.5);
  ext.quad[0] = Eigen::Vector3d(-0.7, 0.4, 0.1);
  ext.quad[1] = Eigen::Vector3d(0.2, 0.9, -0.3);
  VectorX xd;
  dynamics<double>(p, x, u, ext, xd);
  const auto energy = [&](const VectorX& s) {
    VectorQ q, qd;
    split_state<VectorX, double>(s, q, qd);
    return kinetic_energy<double>(p, q, qd) + potential_energy<double>(p, q);
  };
  const double h = 1e-6;
  const double dE = (energy(x + h * xd) - energy(x - h * xd)) / (2.0 * h);
  const Eigen::Vector3d vp(x(x_vel(qi::kXP)), x(x_vel(qi::kYP)), x(x_vel(qi::kZP)));
  double power = ext.payload.dot(vp);
  for (int k = 0; k < kNumQuads; ++k) power += ext.quad[k].dot(quad_velocity(p, x, k));
  EXPECT_NEAR(dE, power, 1e-6 * (1.0 + std::abs(power)));
  EXPECT_GT(std::abs(power), 0.05);  // the test has something to see
}

// quad_velocity against the derivative of quad_position along the state's rates.
TEST(ExternalForces, QuadVelocityIsTheDerivativeOfItsPosition) {
  const Params p;
  const VectorX x = moving_state();
  const auto pos = [&](double s, int k) {
    VectorX y = x;
    for (int i = 0; i < kNq; ++i) y(x_pos(i)) += s * x(x_vel(i));
    VectorQ q, qd;
    split_state<VectorX, double>(y, q, qd);
    return quad_position<double>(p, q, k);
  };
  for (int k = 0; k < kNumQuads; ++k) {
    const Eigen::Vector3d fd = (pos(1e-6, k) - pos(-1e-6, k)) / 2e-6;
    EXPECT_LT((fd - quad_velocity(p, x, k)).norm(), 1e-8);
  }
}

// Drag: F = c |w - v| (w - v) on each body.
TEST(WindDrag, QuadraticInTheRelativeVelocity) {
  const Params p;
  WindSpec w;
  w.steady = Eigen::Vector3d(2.0, -1.0, 0.0);
  const WindDragField field(p, w);
  VectorX x = fixtures::hover_configuration();  // at rest
  ExternalForces<double> f;
  field.forces(0.0, x, f);
  EXPECT_LT((f.payload - w.drag.payload * std::sqrt(5.0) * w.steady).norm(), 1e-15);
  EXPECT_LT((f.quad[1] - w.drag.quad * std::sqrt(5.0) * w.steady).norm(), 1e-15);
  // moving with the wind: no drag
  x(x_vel(qi::kXP)) = 2.0;
  x(x_vel(qi::kYP)) = -1.0;
  field.forces(0.0, x, f);
  EXPECT_LT(f.payload.norm(), 1e-15);
  EXPECT_LT(f.quad[0].norm(), 1e-15);
  // gusts: the sum of the sinusoids
  w.num_gusts = 1;
  w.gusts[0].amplitude = Eigen::Vector3d(1.0, 0.0, 0.5);
  w.gusts[0].angular_rate = 2.0;
  w.gusts[0].phase = 0.3;
  EXPECT_LT((wind_velocity(w, 0.7) - (w.steady + std::sin(1.7) * w.gusts[0].amplitude)).norm(), 1e-15);
}

// The CVODE plant with a field: a uniform horizontal field F_b = m_b a on the hover trim
// translates the whole system rigidly, x_P(t) = a t^2 / 2, every other coordinate at trim
// (in the frame accelerating with a the field is cancelled by the inertial force).
TEST(WindDrag, PlantIntegratesTheExternalForces) {
  struct Uniform final : ExternalForceField {
    Params p;
    Eigen::Vector3d a;
    void forces(double, const VectorX&, ExternalForces<double>& f) const noexcept override {
      f.payload = p.payload_mass * a;
      for (int k = 0; k < kNumQuads; ++k) f.quad[k] = p.quad[k].mass * a;
    }
  };
  Uniform field;
  field.a = Eigen::Vector3d(0.3, -0.2, 0.0);
  const fixtures::Trim tr = fixtures::hover_trim(field.p);
  sim::CvodePlant plant(field.p);
  plant.set_external_forces(&field);
  ASSERT_TRUE(plant.reset(0.0, tr.x).ok());
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(plant.advance(tr.u, 0.01).ok());
  VectorX expect = tr.x;
  expect(x_pos(qi::kXP)) += 0.5 * field.a(0);
  expect(x_pos(qi::kYP)) += 0.5 * field.a(1);
  expect(x_vel(qi::kXP)) += field.a(0);
  expect(x_vel(qi::kYP)) += field.a(1);
  EXPECT_LT((plant.state() - expect).cwiseAbs().maxCoeff(), 1e-6);
  // without the field the trim holds: the field made the difference
  sim::CvodePlant still(field.p);
  ASSERT_TRUE(still.reset(0.0, tr.x).ok());
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(still.advance(tr.u, 0.01).ok());
  EXPECT_LT(std::abs(still.state()(x_pos(qi::kXP))), 1e-6);
}

// Rotor lag: the mean square against a fine Riemann sum of (c + d e^{-s/tau})^2.
TEST(RotorLag, MeanSquareMatchesQuadrature) {
  const double c = 400.0, d = -60.0, tau = 0.03, h = 0.001;
  double sum = 0.0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double s = (i + 0.5) * h / n;
    const double w = c + d * std::exp(-s / tau);
    sum += w * w;
  }
  EXPECT_NEAR(lagged_mean_square(c, d, tau, h), sum / n, 1e-9 * c * c);
  EXPECT_DOUBLE_EQ(lagged_mean_square(c, d, 0.0, h), c * c);
}

struct RecordingPlant {
  struct R {
    bool ok() const { return true; }
  };
  VectorX x = VectorX::Zero();
  Params p;
  std::vector<VectorU> applied;
  R reset(double, const VectorX&) { return {}; }
  R advance(const VectorU& u, double) {
    applied.push_back(u);
    return {};
  }
  const VectorX& state() const { return x; }
  const Params& params() const { return p; }
};

// A step in the command: the rotor speed approaches it as 1 - e^{-t/tau} (the exact
// first-order response at the interval ends), and each applied speed lies between the ends.
TEST(RotorLag, StepResponseIsFirstOrder) {
  RecordingPlant inner;
  const double tau = 0.02, dt = 0.001;
  RotorLagPlant<RecordingPlant> plant(inner, tau);
  plant.set_rotor_speeds(VectorU::Constant(300.0));
  for (int i = 0; i < 50; ++i) plant.advance(VectorU::Constant(500.0), dt);
  const double expect = 500.0 - 200.0 * std::exp(-50 * dt / tau);
  EXPECT_NEAR(plant.rotor_speeds()(3), expect, 1e-9);
  for (int i = 0; i < 50; ++i) {
    const double lo = 500.0 - 200.0 * std::exp(-i * dt / tau);
    const double hi = 500.0 - 200.0 * std::exp(-(i + 1) * dt / tau);
    EXPECT_GT(inner.applied[static_cast<std::size_t>(i)](0), lo);
    EXPECT_LT(inner.applied[static_cast<std::size_t>(i)](0), hi);
  }
}

/// Returns the call number as every rotor speed and remembers what it was given.
struct CountingController {
  int calls = 0;
  VectorX last_x = VectorX::Zero();
  ControlStatus control(double, const VectorX& x, const VectorX&, VectorU& u) {
    last_x = x;
    u = VectorU::Constant(++calls);
    return calls == 2 ? ControlStatus::kLimited : ControlStatus::kOk;
  }
};

TEST(SensorNoiseDelay, CommandsArriveDelaySteps) {
  for (int delay = 0; delay <= 2; ++delay) {
    CountingController inner;
    SensorNoiseDelay<CountingController> c(inner, VectorU::Constant(-1.0), SensorNoise{}, delay, 7);
    VectorU u;
    const VectorX x = VectorX::Constant(0.5);
    for (int k = 1; k <= 6; ++k) {
      const ControlStatus s = c.control(0.0, x, x, u);
      const double expect = k - delay >= 1 ? k - delay : -1.0;
      EXPECT_EQ(u(0), expect) << "delay " << delay << " call " << k;
      EXPECT_EQ(s == ControlStatus::kLimited, k - delay == 2) << "status travels with its command";
    }
    EXPECT_EQ(inner.last_x, x);  // no noise configured: the true state
  }
}

TEST(SensorNoiseDelay, NoiseHasTheStatedDeviationPerGroup) {
  CountingController inner;
  SensorNoise n{0.002, 0.02, 0.003, 0.04};
  SensorNoiseDelay<CountingController> c(inner, VectorU::Zero(), n, 0, 11);
  const VectorX x = VectorX::Zero();
  VectorX s2 = VectorX::Zero();
  const int N = 20000;
  VectorU u;
  for (int k = 0; k < N; ++k) {
    c.control(0.0, x, x, u);
    s2 += inner.last_x.cwiseAbs2();
  }
  for (int i = 0; i < kNx; ++i) {
    const double sigma = std::sqrt(s2(i) / N);
    EXPECT_NEAR(sigma, noise_sigma(n, i), 0.03 * noise_sigma(n, i)) << "entry " << i;
  }
  EXPECT_EQ(noise_sigma(n, x_pos(qi::kZP)), 0.002);
  EXPECT_EQ(noise_sigma(n, x_vel(qi::kYP)), 0.02);
  EXPECT_EQ(noise_sigma(n, x_pos(qi::kBeta2)), 0.003);
  EXPECT_EQ(noise_sigma(n, x_vel(qi::kPsi1)), 0.04);
}

// Draws: a function of the seed alone, inside the stated ranges, and covering them.
TEST(Perturbation, DrawsAreSeededAndInsideTheirRanges) {
  const PerturbationRanges r;
  std::set<int> delays;
  double max_wind = 0.0, max_offset = 0.0, min_pm = 10.0, max_pm = 0.0;
  for (std::uint64_t i = 0; i < 2000; ++i) {
    const std::uint64_t s = run_seed(42, i);
    const RunDraw a = draw_run(s, r), b = draw_run(s, r);
    ASSERT_EQ(a.x_offset, b.x_offset);
    ASSERT_EQ(a.payload_mass_factor, b.payload_mass_factor);
    ASSERT_EQ(a.wind.gusts[2].phase, b.wind.gusts[2].phase);
    EXPECT_LE(std::abs(a.payload_mass_factor - 1.0), r.payload_mass_rel);
    EXPECT_LE(std::abs(a.rope_length_factor[1] - 1.0), r.rope_length_rel);
    EXPECT_LE(std::abs(a.quad_inertia_factor[0] - 1.0), r.quad_inertia_rel);
    EXPECT_LE(a.wind.steady.norm(), r.wind_max_m_s + 1e-12);
    EXPECT_LE(a.gust_amplitude_m_s, r.gust_max_m_s + 1e-12);
    EXPECT_LE(a.rotor_tau_s, r.rotor_tau_max_s);
    const Eigen::Vector3d dp(a.x_offset(x_pos(qi::kXP)), a.x_offset(x_pos(qi::kYP)),
                             a.x_offset(x_pos(qi::kZP)));
    EXPECT_NEAR(dp.norm(), a.offset_position_m, 1e-12);
    EXPECT_LE(dp.norm(), r.offset_position_max_m);
    for (int q = qi::kAlpha1; q < kNq; ++q)
      EXPECT_LE(std::abs(a.x_offset(x_pos(q))), r.offset_angle_max_rad);
    for (int q = 0; q < kNq; ++q) EXPECT_EQ(a.x_offset(x_vel(q)), 0.0);
    delays.insert(a.delay_steps);
    max_wind = std::max(max_wind, a.wind_speed_m_s);
    max_offset = std::max(max_offset, a.offset_position_m);
    min_pm = std::min(min_pm, a.payload_mass_factor);
    max_pm = std::max(max_pm, a.payload_mass_factor);
  }
  EXPECT_EQ(delays, (std::set<int>{0, 1, 2}));
  EXPECT_GT(max_wind, 0.95 * r.wind_max_m_s);
  EXPECT_GT(max_offset, 0.95 * r.offset_position_max_m);
  EXPECT_LT(min_pm, 1.0 - 0.95 * r.payload_mass_rel);
  EXPECT_GT(max_pm, 1.0 + 0.95 * r.payload_mass_rel);
  EXPECT_NE(run_seed(42, 0), run_seed(42, 1));
  EXPECT_NE(run_seed(42, 0), run_seed(43, 0));
}

TEST(Perturbation, GroupsSwitchOffIndependently) {
  PerturbationRanges all, no_wind;
  no_wind.enable_wind = false;
  const RunDraw a = draw_run(99, all), b = draw_run(99, no_wind);
  EXPECT_EQ(b.wind.steady.norm(), 0.0);
  EXPECT_EQ(b.wind.num_gusts, 0);
  EXPECT_EQ(a.payload_mass_factor, b.payload_mass_factor);  // the other draws do not move
  EXPECT_EQ(a.x_offset, b.x_offset);
  EXPECT_EQ(a.delay_steps, b.delay_steps);
  PerturbationRanges none;
  none.enable_model_error = none.enable_wind = none.enable_noise = none.enable_delay =
      none.enable_rotor_lag = none.enable_initial_offset = false;
  const RunDraw z = draw_run(99, none);
  const Params p;
  const Params pz = perturbed_params(p, z);
  EXPECT_EQ(pz.payload_mass, p.payload_mass);
  EXPECT_EQ(pz.quad[1].inertia[2], p.quad[1].inertia[2]);
  EXPECT_EQ(z.x_offset, VectorX::Zero());
  EXPECT_EQ(z.delay_steps, 0);
  EXPECT_EQ(z.rotor_tau_s, 0.0);
  EXPECT_EQ(z.noise.angle_rad, 0.0);
  const Params pa = perturbed_params(p, a);
  EXPECT_DOUBLE_EQ(pa.payload_mass, p.payload_mass * a.payload_mass_factor);
  EXPECT_DOUBLE_EQ(pa.quad[0].rope_length, p.quad[0].rope_length * a.rope_length_factor[0]);
  EXPECT_DOUBLE_EQ(pa.k_moment, p.k_moment * a.k_moment_factor);
}

// The model oracle (the campaign's --oracle): each flag tells exactly its parameter's draw,
// the others stay nominal; none is the nominal model, all the plant's.
TEST(Perturbation, TheOracleTellsExactlyTheParametersItNames) {
  const RunDraw a = draw_run(99, PerturbationRanges{});
  ASSERT_NE(a.payload_mass_factor, 1.0);
  ASSERT_NE(a.k_thrust_factor, 1.0);
  const Params p;
  const Params none = told_params(p, a, ModelOracle{});
  EXPECT_EQ(none.payload_mass, p.payload_mass);
  EXPECT_EQ(none.k_thrust, p.k_thrust);
  EXPECT_EQ(none.quad[0].rope_length, p.quad[0].rope_length);
  ModelOracle two;
  two.payload_mass = two.k_thrust = true;
  const Params t = told_params(p, a, two);
  EXPECT_DOUBLE_EQ(t.payload_mass, p.payload_mass * a.payload_mass_factor);
  EXPECT_DOUBLE_EQ(t.k_thrust, p.k_thrust * a.k_thrust_factor);
  EXPECT_EQ(t.k_moment, p.k_moment);
  for (int k = 0; k < kNumQuads; ++k) {
    EXPECT_EQ(t.quad[k].mass, p.quad[k].mass);
    EXPECT_EQ(t.quad[k].rope_length, p.quad[k].rope_length);
    EXPECT_EQ(t.quad[k].inertia[0], p.quad[k].inertia[0]);
  }
  // all: every drawn factor scaled in (checked against the draws, not against
  // perturbed_params, which is told_params(all) itself)
  const Params all = told_params(p, a, ModelOracle::all());
  EXPECT_DOUBLE_EQ(all.payload_mass, p.payload_mass * a.payload_mass_factor);
  EXPECT_DOUBLE_EQ(all.k_thrust, p.k_thrust * a.k_thrust_factor);
  EXPECT_DOUBLE_EQ(all.k_moment, p.k_moment * a.k_moment_factor);
  for (int k = 0; k < kNumQuads; ++k) {
    EXPECT_DOUBLE_EQ(all.quad[k].mass, p.quad[k].mass * a.quad_mass_factor[k]);
    EXPECT_DOUBLE_EQ(all.quad[k].rope_length, p.quad[k].rope_length * a.rope_length_factor[k]);
    for (std::size_t j = 0; j < 3; ++j)
      EXPECT_DOUBLE_EQ(all.quad[k].inertia[j], p.quad[k].inertia[j] * a.quad_inertia_factor[k]);
  }
}

// Hold, then follow: the start held at rest, then the inner reference shifted by the hold.
TEST(HoldThenReference, HoldsTheStartThenFollows) {
  const FigureEightReference fig(FigureEightSpec{}, Eigen::Vector3d(0, 0, 1));
  const HoldThenReference r(fig, 4.0);
  PayloadSample a, b;
  r.sample(1.0, a);
  fig.sample(0.0, b);
  EXPECT_EQ(a.position, b.position);
  EXPECT_EQ(a.velocity, Eigen::Vector3d::Zero());
  r.sample(7.5, a);
  fig.sample(3.5, b);
  EXPECT_EQ(a.position, b.position);
  EXPECT_EQ(a.velocity, b.velocity);
  EXPECT_GT(b.velocity.norm(), 0.1);
}

}  // namespace
}  // namespace slungload
