// Tests of slungload::sim::CvodePlant against independent oracles:
//   - physics: energy conservation with the rotors off, dE/dt = Q(q,u)^T qdot with thrust,
//     static rope tension at hover, free fall (zero tension), a constant pitch rate;
//   - a second integrator: fixed-step RK4 (discrete.hpp) with the same zero-order hold;
//   - the contract: statuses, indices and field names for bad input.
//
// Tolerances: CVODE keeps each local error below rtol*|x_i| + atol (WRMS norm <= 1). The
// global error of such a tolerance-controlled multistep method is that local tolerance times
// a growth factor; we allow kGrowth = 100 for a run of 1e3-1e4 steps, and for a run restarted
// at every update one local tolerance per restarted interval (the order-1 restart steps are
// the ones that reach the tolerance). Each bound below is written out where it is used.
#include "slungload/model/hover.hpp"
#include "slungload/sim/cvode_plant.hpp"  // first: discrete.hpp needs Eigen/Core before it

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "slungload/model/constants.hpp"
#include "slungload/model/discrete.hpp"

namespace {

using namespace slungload;
using slungload::sim::CvodePlant;
using slungload::sim::Method;
using slungload::sim::PlantOptions;
using slungload::sim::PlantStatus;
using slungload::sim::StepReport;

constexpr double kGrowth = 100.0;  // global / local error factor (see the file comment)
constexpr double kHoverSpeed = 735.687;
constexpr double kUpdate = 1e-3;   // controller period [s]

/// The hover trim of the default parameters (closed form, hover.hpp).
VectorX hover_state() { return symmetric_hover_trim(Params{}).x; }

VectorU hover_input() { return symmetric_hover_trim(Params{}).u; }

/// Hover trim plus small sinusoids of different frequency and phase on every rotor, sampled
/// at the start of update interval k (held for kUpdate).
VectorU perturbed_input(int k, double amplitude = 5.0) {
  const double t = k * kUpdate;
  VectorU u;
  for (int j = 0; j < kNu; ++j)
    u(j) = kHoverSpeed + amplitude * std::sin(2 * kPi * (0.7 + 0.3 * j) * t + 0.9 * j);
  return u;
}

double energy(const Params& p, const VectorX& x) {
  VectorQ q, qd;
  split_state<VectorX, double>(x, q, qd);
  return kinetic_energy<double>(p, q, qd) + potential_energy<double>(p, q);
}

/// T + |U|: the scale of the energy error (T is quadratic in rates, U linear in heights, so
/// relative state errors of size e give |dE| <~ e (2T + |U|)).
double energy_scale(const Params& p, const VectorX& x) {
  VectorQ q, qd;
  split_state<VectorX, double>(x, q, qd);
  return 2.0 * kinetic_energy<double>(p, q, qd) + std::abs(potential_energy<double>(p, q));
}

/// Power of the rotor forces P = Q(q, u)^T qdot (eq. 6).
double rotor_power(const Params& p, const VectorX& x, const VectorU& u) {
  VectorQ q, qd, Q;
  split_state<VectorX, double>(x, q, qd);
  generalized_forces<double>(p, q, u, Q);
  return Q.dot(qd);
}

/// Fixed-step RK4 of the same model with u held on each update interval; the switch falls
/// exactly on the update because kUpdate is a whole number of substeps.
VectorX rk4_reference(const Params& p, VectorX x, const std::vector<VectorU>& inputs,
                      double interval, int substeps) {
  const double h = interval / substeps;
  VectorX xn;
  for (const VectorU& u : inputs)
    for (int s = 0; s < substeps; ++s) {
      rk4_step<double>(p, x, u, h, xn);
      x = xn;
    }
  return x;
}

double max_abs_diff(const VectorX& a, const VectorX& b) { return (a - b).cwiseAbs().maxCoeff(); }

void expect_ok(const StepReport& r) { ASSERT_TRUE(r.ok()) << to_string(r.status) << ": " << r.message; }

// ------------------------------------------------------------------------------------------
// Physics oracles

// Rotors off: no non-conservative force, so E = T + U is a first integral of the ODE. With
// u = 0 the whole system is in free fall and both rope tensions vanish (the rigid-rope model
// keeps them as bilateral constraints), so the tension check is switched off: this is a pure
// ODE-energy test. The configuration swings: ropes displaced from the hover angles with
// rope rates, payload thrown, both quadrotors spinning (mostly yaw, so that the torque-free
// precession keeps theta well away from 90 deg; the plant would report it otherwise).
TEST(PlantPhysics, EnergyConservedWithRotorsOff) {
  const Params p;
  PlantOptions o;
  o.check_tension = false;
  CvodePlant plant(p, o);

  VectorX x0 = hover_state();
  x0(x_pos(qi::kAlpha1)) += 0.3;
  x0(x_pos(qi::kBeta1)) -= 0.25;
  x0(x_pos(qi::kAlpha2)) -= 0.2;
  x0(x_pos(qi::kBeta2)) += 0.3;
  x0(x_pos(qi::kPhi1)) = 0.2;
  x0(x_pos(qi::kTheta1)) = -0.3;
  x0(x_pos(qi::kPsi1)) = 0.5;
  x0(x_pos(qi::kPhi2)) = -0.1;
  x0(x_pos(qi::kTheta2)) = 0.25;
  x0(x_pos(qi::kPsi2)) = -0.4;
  x0(x_vel(qi::kXP)) = 0.4;
  x0(x_vel(qi::kYP)) = -0.3;
  x0(x_vel(qi::kZP)) = 20.0;
  x0(x_vel(qi::kAlpha1)) = 0.8;
  x0(x_vel(qi::kBeta1)) = -0.3;
  x0(x_vel(qi::kAlpha2)) = -0.6;
  x0(x_vel(qi::kBeta2)) = 0.3;
  x0(x_vel(qi::kPhi1)) = 0.3;
  x0(x_vel(qi::kTheta1)) = -0.2;
  x0(x_vel(qi::kPsi1)) = 2.0;
  x0(x_vel(qi::kPhi2)) = -0.25;
  x0(x_vel(qi::kTheta2)) = 0.15;
  x0(x_vel(qi::kPsi2)) = -1.5;

  expect_ok(plant.reset(0.0, x0));
  const VectorU u = VectorU::Zero();
  const double e0 = energy(p, x0);
  double scale = energy_scale(p, x0), max_drift = 0.0;
  for (int k = 0; k < 10000; ++k) {  // 10 s at the 1 ms controller period
    const StepReport r = plant.advance(u, kUpdate);
    ASSERT_TRUE(r.ok()) << r.message;
    const VectorX& x = plant.state();
    scale = std::max(scale, energy_scale(p, x));
    max_drift = std::max(max_drift, std::abs(energy(p, x) - e0));
  }
  EXPECT_NEAR(plant.time(), 10.0, 1e-9);
  {  // not a trivial invariant: thousands of joules move from U to T during the fall
    VectorQ q0, qd0, q1, qd1;
    split_state<VectorX, double>(x0, q0, qd0);
    split_state<VectorX, double>(plant.state(), q1, qd1);
    EXPECT_GT(potential_energy<double>(p, q0) - potential_energy<double>(p, q1), 1000.0);
  }
  // Same input throughout: one restart (after reset), then one continuous integration.
  EXPECT_EQ(plant.stats().restarts, 1);
  // |dE| <~ kGrowth * rtol * (2T + |U|)  (atol * |grad E| is far smaller here).
  const double bound = kGrowth * o.rtol * scale;
  EXPECT_LT(max_drift, bound) << "E0 = " << e0 << " J, scale = " << scale << " J";
  // The drift is integration error, not a modelling one: it shrinks with the tolerance. One
  // 10 s advance (CVODE free to take long high-order steps) at 1000x tighter tolerances.
  PlantOptions tight = o;
  tight.rtol = 1e-11;
  tight.atol = 1e-13;
  CvodePlant precise(p, tight);
  expect_ok(precise.reset(0.0, x0));
  expect_ok(precise.advance(u, 10.0));
  EXPECT_LT(std::abs(energy(p, precise.state()) - e0), kGrowth * tight.rtol * scale);
}

// With thrust: dE/dt = Q(q, u)^T qdot. Over each update interval u is constant and P(t) is
// smooth, so Simpson's rule on [t, t + dt/2, t + dt] integrates it to O(dt^5 P''''/2880)
// (~1e-18 J per interval here); E(t1) - E(t0) must equal the sum.
struct WorkBalance {
  double de = 0, work = 0, abs_work = 0, scale = 0;
  long restarts = 0;
};

WorkBalance work_balance(const PlantOptions& o, int n) {
  const Params p;
  CvodePlant plant(p, o);
  VectorX x0 = hover_state();
  x0(x_vel(qi::kXP)) = 0.5;
  x0(x_vel(qi::kYP)) = 0.2;
  x0(x_vel(qi::kZP)) = 0.3;
  x0(x_vel(qi::kAlpha1)) = 0.4;
  x0(x_vel(qi::kBeta2)) = -0.3;
  x0(x_vel(qi::kPhi1)) = 0.5;
  x0(x_vel(qi::kPsi2)) = -0.7;
  WorkBalance b;
  b.scale = energy_scale(p, x0);
  EXPECT_TRUE(plant.reset(0.0, x0).ok());
  for (int k = 0; k < n; ++k) {
    const VectorU u = perturbed_input(k, 20.0);
    const double p0 = rotor_power(p, plant.state(), u);
    EXPECT_TRUE(plant.advance(u, 0.5 * kUpdate).ok());
    const double pm = rotor_power(p, plant.state(), u);
    EXPECT_TRUE(plant.advance(u, 0.5 * kUpdate).ok());  // same input: no restart
    const double p1 = rotor_power(p, plant.state(), u);
    b.work += kUpdate / 6.0 * (p0 + 4.0 * pm + p1);
    b.abs_work += kUpdate / 6.0 * (std::abs(p0) + 4.0 * std::abs(pm) + std::abs(p1));
    b.scale = std::max(b.scale, energy_scale(p, plant.state()));
  }
  b.de = energy(p, plant.state()) - energy(p, x0);
  b.restarts = plant.stats().restarts;
  return b;
}

TEST(PlantPhysics, EnergyChangeEqualsRotorWork) {
  const int n = 2000;  // 2 s
  const PlantOptions o;
  const WorkBalance b = work_balance(o, n);
  EXPECT_EQ(b.restarts, n);  // restarted at every input change, not at the mid-points
  ASSERT_GT(b.abs_work, 1.0) << "the rotors must do work for this test to mean anything";
  // n restarted intervals, one local tolerance each: |error| <~ n * rtol * (2T + |U|).
  EXPECT_NEAR(b.de, b.work, n * o.rtol * b.scale) << "|work| " << b.abs_work << " J";
  // A modelling inconsistency (Q not the virtual work of the forces in f) leaves a residual
  // that does not shrink with the tolerance; integration error does.
  PlantOptions tight;
  tight.rtol = 1e-10;
  tight.atol = 1e-12;
  const WorkBalance t = work_balance(tight, n);
  EXPECT_NEAR(t.de, t.work, n * tight.rtol * t.scale) << "|work| " << t.abs_work << " J";
}

// Static equilibrium of the payload at hover: T1 rho1 + T2 rho2 = m_P g E3 with
// rho1,2 = (-+sin 45, 0, cos 45), so T1 = T2 = m_P g / (2 cos 45 deg) = 1.387 N.
TEST(PlantPhysics, HoverTensionsMatchStatics) {
  const Params p;
  CvodePlant plant(p);
  expect_ok(plant.reset(0.0, hover_state()));
  EXPECT_TRUE(std::isnan(plant.tensions()(0)));  // no input applied yet
  expect_ok(plant.advance(hover_input(), kUpdate));
  const double expected = p.payload_mass * p.gravity / (2.0 * std::cos(kPi / 4));
  // The closed-form trim is exact: the tension after one 1 ms interval is static to round-off.
  EXPECT_NEAR(plant.tensions()(0), expected, 1e-5);
  EXPECT_NEAR(plant.tensions()(1), expected, 1e-5);
  EXPECT_LT(max_abs_diff(plant.state(), hover_state()), 1e-8);  // and it stays there
}

// ------------------------------------------------------------------------------------------
// A second integrator as oracle

// RK4 at 1e-4 s (10 substeps per update): its own error is checked against 5e-5 s below.
TEST(PlantVsRk4, HeldInputSequenceTwoSeconds) {
  const Params p;
  const int n = 2000;
  std::vector<VectorU> inputs;
  for (int k = 0; k < n; ++k) inputs.push_back(perturbed_input(k));
  const VectorX ref = rk4_reference(p, hover_state(), inputs, kUpdate, 10);
  const VectorX ref_fine = rk4_reference(p, hover_state(), inputs, kUpdate, 20);
  // RK4's global error is O(h^4): halving h cuts it 16x, so |ref - exact| ~ |ref - fine|.
  ASSERT_LT(max_abs_diff(ref, ref_fine), 1e-10);

  for (Method m : {Method::kAdamsFixedPoint, Method::kAdamsNewton, Method::kBdfNewton}) {
    SCOPED_TRACE(sim::to_string(m));
    PlantOptions o;
    o.method = m;
    CvodePlant plant(p, o);
    expect_ok(plant.reset(0.0, hover_state()));
    for (int k = 0; k < n; ++k) expect_ok(plant.advance(inputs[static_cast<size_t>(k)], kUpdate));
    EXPECT_NEAR(plant.time(), n * kUpdate, 1e-12);
    EXPECT_EQ(plant.stats().restarts, n);
    // One local tolerance per restarted interval: n * (rtol |x|_inf + atol).
    const double xs = std::max(1.0, ref.cwiseAbs().maxCoeff());
    EXPECT_LT(max_abs_diff(plant.state(), ref), n * (o.rtol * xs + o.atol));
  }
  // Tolerance proportionality: 100x tighter tolerances, 100x smaller bound.
  PlantOptions tight;
  tight.rtol = 1e-10;
  tight.atol = 1e-12;
  CvodePlant plant(p, tight);
  expect_ok(plant.reset(0.0, hover_state()));
  for (int k = 0; k < n; ++k) expect_ok(plant.advance(inputs[static_cast<size_t>(k)], kUpdate));
  const double xs = std::max(1.0, ref.cwiseAbs().maxCoeff());
  EXPECT_LT(max_abs_diff(plant.state(), ref), n * (tight.rtol * xs + tight.atol));
}

// Zero-order hold: u1 on [0, 50 ms], u2 on [50, 100 ms]. A large step in the rotor speeds
// (quadrotor 1 +-40 rad/s differential, quadrotor 2 +30 rad/s collective) makes the switch
// time visible: a reference switching 1 ms late must differ by far more than the tolerance.
TEST(PlantVsRk4, ZeroOrderHoldSwitchesExactlyAtTheUpdate) {
  const Params p;
  const VectorU u1 = hover_input();
  VectorU u2 = hover_input();
  u2(u_rotor(0, 0)) += 40.0;
  u2(u_rotor(0, 2)) -= 40.0;
  for (int j = 0; j < kRotorsPerQuad; ++j) u2(u_rotor(1, j)) += 30.0;

  const double t_switch = 0.05;
  // RK4 at 1e-4 s: 500 substeps before the switch, 500 after.
  const VectorX ref = rk4_reference(p, rk4_reference(p, hover_state(), {u1}, t_switch, 500),
                                    {u2}, t_switch, 500);
  const VectorX late = rk4_reference(p, rk4_reference(p, hover_state(), {u1}, 0.051, 510),
                                     {u2}, 0.049, 490);

  CvodePlant plant(p);
  expect_ok(plant.reset(0.0, hover_state()));
  expect_ok(plant.advance(u1, t_switch));
  expect_ok(plant.advance(u2, t_switch));
  EXPECT_EQ(plant.stats().restarts, 2);
  // Two restarted intervals of many steps: kGrowth local tolerances.
  const double tol = kGrowth * (plant.options().rtol * std::max(1.0, ref.cwiseAbs().maxCoeff()) +
                                plant.options().atol);
  EXPECT_LT(max_abs_diff(plant.state(), ref), tol);
  EXPECT_GT(max_abs_diff(late, ref), 100.0 * tol) << "the test cannot see a misplaced switch";

  // The same hold split into 1 ms updates (restart only at the real change) agrees too.
  CvodePlant stepped(p);
  expect_ok(stepped.reset(0.0, hover_state()));
  for (int k = 0; k < 100; ++k) expect_ok(stepped.advance(k < 50 ? u1 : u2, kUpdate));
  EXPECT_EQ(stepped.stats().restarts, 2);
  EXPECT_LT(max_abs_diff(stepped.state(), ref), tol);
  EXPECT_NEAR(stepped.time(), 0.1, 1e-12);
}

TEST(PlantVsRk4, NewtonWithDifferenceQuotientJacobian) {
  const Params p;
  const int n = 200;
  std::vector<VectorU> inputs;
  for (int k = 0; k < n; ++k) inputs.push_back(perturbed_input(k));
  const VectorX ref = rk4_reference(p, hover_state(), inputs, kUpdate, 10);
  PlantOptions o;
  o.method = Method::kBdfNewton;
  o.analytic_jacobian = false;
  CvodePlant plant(p, o);
  expect_ok(plant.reset(0.0, hover_state()));
  for (int k = 0; k < n; ++k) expect_ok(plant.advance(inputs[static_cast<size_t>(k)], kUpdate));
  EXPECT_LT(max_abs_diff(plant.state(), ref), n * (o.rtol * 2.0 + o.atol));
  EXPECT_GE(plant.stats().jac_evals, n);  // a new Jacobian after every restart
  EXPECT_GT(plant.stats().rhs_evals, kNx * plant.stats().jac_evals);  // 26 per DQ Jacobian
}

// ------------------------------------------------------------------------------------------
// Contract: bad input, statuses, RAII

TEST(PlantContract, InvalidParamsNameTheField) {
  Params p;
  p.payload_mass = -1.0;
  try {
    CvodePlant plant(p);
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("payload_mass"), std::string::npos) << e.what();
  }
  Params q;
  q.quad[1].rope_length = std::numeric_limits<double>::quiet_NaN();
  try {
    CvodePlant plant(q);
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("quad[1].rope_length"), std::string::npos) << e.what();
  }
}

TEST(PlantContract, InvalidOptionsNameTheField) {
  const Params p;
  struct Case {
    const char* field;
    PlantOptions o;
  };
  std::vector<Case> cases;
  auto add = [&](const char* f, auto mutate) {
    PlantOptions o;
    mutate(o);
    cases.push_back({f, o});
  };
  add("rtol", [](PlantOptions& o) { o.rtol = 0.0; });
  add("rtol", [](PlantOptions& o) { o.rtol = std::numeric_limits<double>::infinity(); });
  add("atol", [](PlantOptions& o) { o.atol = -1e-10; });
  add("max_steps", [](PlantOptions& o) { o.max_steps = 0; });
  add("singular_margin_rad", [](PlantOptions& o) { o.singular_margin_rad = 2.0; });
  add("min_tension", [](PlantOptions& o) { o.min_tension = std::nan(""); });
  add("max_order", [](PlantOptions& o) {
    o.method = Method::kBdfNewton;
    o.max_order = 6;
  });
  add("anderson_depth", [](PlantOptions& o) { o.anderson_depth = -1; });
  add("method", [](PlantOptions& o) { o.method = static_cast<Method>(42); });
  for (const Case& c : cases) {
    SCOPED_TRACE(c.field);
    try {
      CvodePlant plant(p, c.o);
      ADD_FAILURE() << "expected std::invalid_argument";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
    }
  }
}

TEST(PlantContract, NonFiniteStateAtResetGivesIndex) {
  CvodePlant plant{Params{}};
  VectorX x0 = hover_state();
  x0(x_vel(qi::kTheta2)) = std::numeric_limits<double>::quiet_NaN();
  const StepReport r = plant.reset(0.0, x0);
  EXPECT_EQ(r.status, PlantStatus::kNonFiniteState);
  EXPECT_EQ(r.index, x_vel(qi::kTheta2));
  EXPECT_NE(r.message.find("qdot theta2"), std::string::npos) << r.message;
  // Unusable until a good reset.
  EXPECT_FALSE(plant.advance(hover_input(), kUpdate).ok());
  expect_ok(plant.reset(0.0, hover_state()));
  expect_ok(plant.advance(hover_input(), kUpdate));

  EXPECT_EQ(plant.reset(std::numeric_limits<double>::infinity(), hover_state()).status,
            PlantStatus::kNonFiniteInput);
}

TEST(PlantContract, NonFiniteInputRejectedBeforeIntegrating) {
  CvodePlant plant{Params{}};
  expect_ok(plant.reset(0.25, hover_state()));
  VectorU u = hover_input();
  u(5) = std::numeric_limits<double>::quiet_NaN();
  const StepReport r = plant.advance(u, kUpdate);
  EXPECT_EQ(r.status, PlantStatus::kNonFiniteInput);
  EXPECT_EQ(r.index, 5);
  EXPECT_NE(r.message.find("u[5]"), std::string::npos) << r.message;
  EXPECT_EQ(plant.time(), 0.25);
  EXPECT_EQ(plant.state(), hover_state());
  EXPECT_EQ(plant.stats().steps, 0);
  // Not sticky: the caller may send a good input next.
  expect_ok(plant.advance(hover_input(), kUpdate));
  EXPECT_EQ(plant.advance(hover_input(), std::nan("")).status, PlantStatus::kNonFiniteInput);
  EXPECT_EQ(plant.advance(hover_input(), 0.0).status, PlantStatus::kInvalidArgument);
  EXPECT_EQ(plant.advance(hover_input(), -1e-3).status, PlantStatus::kInvalidArgument);
}

TEST(PlantContract, AdvanceBeforeResetIsRefused) {
  CvodePlant plant{Params{}};
  EXPECT_EQ(plant.advance(hover_input(), kUpdate).status, PlantStatus::kInvalidArgument);
}

TEST(PlantContract, SingularConfigurationAtReset) {
  CvodePlant plant{Params{}};
  VectorX x = hover_state();
  x(x_pos(qi::kBeta1)) = kPi / 2 - 0.05;  // rope 1 almost along -x: inside the 5 deg margin
  StepReport r = plant.reset(0.0, x);
  EXPECT_EQ(r.status, PlantStatus::kSingularConfiguration);
  EXPECT_EQ(r.index, qi::kBeta1);
  EXPECT_NE(r.message.find("beta1"), std::string::npos) << r.message;

  x = hover_state();
  x(x_pos(qi::kTheta2)) = -(kPi / 2 - 0.01);
  r = plant.reset(0.0, x);
  EXPECT_EQ(r.status, PlantStatus::kSingularConfiguration);
  EXPECT_EQ(r.index, qi::kTheta2);

  x = hover_state();
  x(x_pos(qi::kBeta1)) = kPi / 2 - 0.1;  // just outside the margin (0.0873 rad): accepted
  expect_ok(plant.reset(0.0, x));
}

// Pitching through the Euler singularity. With only theta1_dot != 0, phi1 = 0 and equal
// rotor speeds, the body rate is (0, theta_dot, 0) about a principal axis with no torque, so
// theta1(t) = theta0 + w t exactly: it enters the margin at t* = (pi/2 - margin - theta0)/w,
// and the plant must say so at the end of the update interval containing t*.
TEST(PlantContract, SingularConfigurationDuringIntegration) {
  PlantOptions o;
  o.check_tension = false;  // the rope tension is irrelevant here
  CvodePlant plant(Params{}, o);
  VectorX x = hover_state();
  const double theta0 = kPi / 2 - 0.15, w = 3.0;
  x(x_pos(qi::kTheta1)) = theta0;
  x(x_vel(qi::kTheta1)) = w;
  expect_ok(plant.reset(0.0, x));
  const double t_star = (kPi / 2 - o.singular_margin_rad - theta0) / w;
  StepReport r;
  for (int k = 0; k < 100 && r.ok(); ++k) r = plant.advance(hover_input(), kUpdate);
  ASSERT_EQ(r.status, PlantStatus::kSingularConfiguration) << r.message;
  EXPECT_EQ(r.index, qi::kTheta1);
  EXPECT_GE(r.t, t_star);
  EXPECT_LE(r.t, t_star + kUpdate + 1e-12);
  EXPECT_NE(r.message.find("theta1"), std::string::npos) << r.message;
  // Sticky until reset.
  EXPECT_EQ(plant.advance(hover_input(), kUpdate).status, PlantStatus::kSingularConfiguration);
}

// Rotors off from hover: everything falls freely with the same acceleration -g, so the ropes
// carry no load (T = 0 up to round-off, at or below min_tension): slack.
// The ropes unload the instant the rotors stop (the tensions jump with u): reported at the
// start of that interval, t = 1 ms, with nothing integrated.
TEST(PlantContract, RopeSlackWhenRotorsStop) {
  CvodePlant plant{Params{}};
  expect_ok(plant.reset(0.0, hover_state()));
  expect_ok(plant.advance(hover_input(), kUpdate));
  const VectorX x_before = plant.state();
  const StepReport r = plant.advance(VectorU::Zero(), kUpdate);
  ASSERT_EQ(r.status, PlantStatus::kRopeSlack) << r.message;
  EXPECT_EQ(r.index, 0);
  EXPECT_NEAR(r.t, kUpdate, 1e-12);
  EXPECT_EQ(plant.time(), r.t);
  EXPECT_EQ(plant.state(), x_before);
  EXPECT_NE(r.message.find("rope 1"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("start of the interval"), std::string::npos) << r.message;
  EXPECT_LT(plant.tensions().cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_EQ(plant.advance(hover_input(), kUpdate).status, PlantStatus::kRopeSlack);  // sticky

  PlantOptions o;
  o.check_tension = false;
  CvodePlant unchecked(Params{}, o);
  expect_ok(unchecked.reset(0.0, hover_state()));
  expect_ok(unchecked.advance(VectorU::Zero(), kUpdate));
}

// Quadrotor 1 pitched so its thrust points towards the payload (thrust direction
// (sin th, 0, cos th) at th = 1.2 rad, rope direction rho1 = (-sin 45, 0, cos 45): the
// thrust component along the rope is 6.45 N * (cos 1.2 - sin 1.2) cos 45 = -2.6 N, more
// than the 1.4 N the rope carries at hover): the rope would have to push.
TEST(PlantContract, RopeSlackWhenThrustPushesTowardsPayload) {
  CvodePlant plant{Params{}};
  VectorX x = hover_state();
  x(x_pos(qi::kTheta1)) = 1.2;
  expect_ok(plant.reset(0.0, x));
  const StepReport r = plant.advance(hover_input(), kUpdate);
  ASSERT_EQ(r.status, PlantStatus::kRopeSlack) << r.message;
  EXPECT_EQ(r.index, 0);
  EXPECT_LT(plant.tensions()(0), 0.0);
}

// ------------------------------------------------------------------------------------------
// Slack inside one interval: CVODE's root finding on g_k = T_k - min_tension

double rope_tension(const Params& p, const VectorX& x, const VectorU& u, int k) {
  VectorQ q, qd, qdd;
  Eigen::Vector2d T;
  split_state<VectorX, double>(x, q, qd);
  accelerations_and_tensions<double>(p, q, qd, u, qdd, T);
  return T(k);
}

/// The scenario: quadrotor 1 at the hover trim but pitching towards the payload at 18 rad/s,
/// with a strong restoring pitch torque held for one 250 ms interval (rotor 1 +450 rad/s,
/// rotor 3 -450 rad/s: tau_y = L kF (w3^2 - w1^2) = -0.34 N m, 77 rad/s^2). The pitch swings
/// out to ~+0.95 rad and back: the thrust turns towards the payload, rope 1 unloads, goes
/// slack (T_1 < 0) near 0.1 s and is taut again (T_1 ~ 2 N) at 0.25 s.
struct DipScenario {
  VectorX x0;
  VectorU u;
  double interval = 0.25;
};

DipScenario dip_scenario() {
  DipScenario d;
  d.x0 = hover_state();
  d.x0(x_vel(qi::kTheta1)) = 18.0;
  d.u = hover_input();
  d.u(u_rotor(0, 0)) += 450.0;
  d.u(u_rotor(0, 2)) -= 450.0;
  return d;
}

/// Independent estimate of the event: fixed-step RK4 (h = 1e-5 s) of the same held input,
/// scanning T_1 for its first crossing of `threshold` from above, then bisection on the RK4
/// sub-step length inside the bracketing step (an RK4 step of length s <= h is accurate to
/// O(s^5), ~1e-14 in x here), so the crossing time of the RK4 solution is resolved to 1e-13 s.
struct Crossing {
  bool found = false;
  double t = 0;
  VectorX x;               ///< RK4 state at the crossing
  double min_other = 1e9;  ///< smallest T_2 before the crossing
  double slope = 0;        ///< dT_1/dt at the crossing [N/s] (difference over the bracket)
};

Crossing rk4_crossing(const Params& p, const DipScenario& d, double threshold) {
  const double h = 1e-5;
  const int n = static_cast<int>(std::lround(d.interval / h));
  Crossing c;
  VectorX x = d.x0, xn;
  for (int i = 0; i < n; ++i) {
    c.min_other = std::min(c.min_other, rope_tension(p, x, d.u, 1));
    rk4_step<double>(p, x, d.u, h, xn);
    const double t0 = rope_tension(p, x, d.u, 0), t1 = rope_tension(p, xn, d.u, 0);
    if (t0 > threshold && !(t1 > threshold)) {
      double lo = 0, hi = h;
      VectorX xs;
      for (int it = 0; it < 60; ++it) {
        const double mid = 0.5 * (lo + hi);
        rk4_step<double>(p, x, d.u, mid, xs);
        (rope_tension(p, xs, d.u, 0) > threshold ? lo : hi) = mid;
      }
      rk4_step<double>(p, x, d.u, hi, c.x);
      c.found = true;
      c.t = i * h + hi;
      c.slope = (t1 - t0) / h;
      return c;
    }
    x = xn;
  }
  return c;
}

// The event lies wholly inside one interval, so a check at t + dt alone passes it (asserted
// on the oracle: T_1 > threshold at both ends). Two thresholds: the default min_tension
// (a true slack, T_1 = 1e-6 N) and a margin of 1 N.
//
// Tolerance of the time: CVODE keeps each local error below rtol |x| + atol; the global error
// after one restarted interval of ~100 steps is bounded by kGrowth (rtol |x|_inf + atol) in x
// (|x|_inf = 18 rad/s here). T_1 moves by at most ~20 N per unit of x (the largest
// sensitivity, to the pitch rate through the centripetal and thrust-direction terms, is
// m_Q L |omega| ~ 0.55 * 1 * 2 * 18 = 20 N s/rad), so |dT| <= 20 * kGrowth (rtol |x| + atol)
// and |dt| <= |dT| / |dT_1/dt|. CVODE's root is located to ~1e-14 s on its own solution.
// Reporting at the end of CVODE's step instead of the root would be off by a step (~1e-3 s).
// (Measured: the root agrees with the RK4 crossing to 5e-12 s at 1e-6 N and 1e-15 s at 1 N,
// far inside the bound, which is a guarantee, not an estimate.)
TEST(PlantRopeSlack, DipAndRecoveryInsideOneIntervalIsFoundAtTheRoot) {
  const Params p;
  const DipScenario d = dip_scenario();
  for (double threshold : {PlantOptions{}.min_tension, 1.0}) {
    SCOPED_TRACE(threshold);
    const Crossing c = rk4_crossing(p, d, threshold);
    // The oracle says: taut at both ends, below the threshold in between, rope 2 taut.
    ASSERT_TRUE(c.found);
    ASSERT_GT(rope_tension(p, d.x0, d.u, 0), threshold + 0.1);
    const VectorX x_end = rk4_reference(p, d.x0, {d.u}, d.interval, 25000);
    ASSERT_GT(rope_tension(p, x_end, d.u, 0), threshold + 0.1);
    ASSERT_GT(c.min_other, threshold + 0.1);
    ASSERT_GT(c.t, 0.01);
    ASSERT_LT(c.t, d.interval - 0.01);

    PlantOptions o;
    o.min_tension = threshold;
    CvodePlant plant(p, o);
    expect_ok(plant.reset(0.0, d.x0));
    const StepReport r = plant.advance(d.u, d.interval);
    ASSERT_EQ(r.status, PlantStatus::kRopeSlack) << r.message;
    EXPECT_EQ(r.index, 0);
    EXPECT_NE(r.message.find("inside the control interval"), std::string::npos) << r.message;
    EXPECT_EQ(plant.time(), r.t);  // the integration stopped at the root
    const double xs = d.x0.cwiseAbs().maxCoeff();
    const double dT = 20.0 * kGrowth * (o.rtol * xs + o.atol);
    EXPECT_NEAR(r.t, c.t, dT / std::abs(c.slope)) << "slope " << c.slope << " N/s";
    EXPECT_LT(max_abs_diff(plant.state(), c.x), kGrowth * (o.rtol * xs + o.atol));
    EXPECT_NEAR(plant.tensions()(0), threshold, dT);
    EXPECT_GT(plant.tensions()(1), threshold);
    // Sticky until reset().
    EXPECT_EQ(plant.advance(d.u, d.interval).status, PlantStatus::kRopeSlack);
  }
}

// The same interval without the tension check: no root function, CVODE integrates through the
// event to t + dt and agrees with RK4 there. This is what an end-of-interval check sees: a
// taut rope.
TEST(PlantRopeSlack, WithoutTheCheckTheIntervalRunsThrough) {
  const Params p;
  const DipScenario d = dip_scenario();
  PlantOptions o;
  o.check_tension = false;
  CvodePlant plant(p, o);
  expect_ok(plant.reset(0.0, d.x0));
  expect_ok(plant.advance(d.u, d.interval));
  EXPECT_NEAR(plant.time(), d.interval, 1e-15);
  const VectorX x_end = rk4_reference(p, d.x0, {d.u}, d.interval, 25000);
  const double xs = d.x0.cwiseAbs().maxCoeff();
  EXPECT_LT(max_abs_diff(plant.state(), x_end), kGrowth * (o.rtol * xs + o.atol));
  EXPECT_GT(plant.tensions()(0), PlantOptions{}.min_tension + 0.1);
}

TEST(PlantContract, IntegratorFailureCarriesCvodeReason) {
  PlantOptions o;
  o.max_steps = 5;
  CvodePlant plant(Params{}, o);
  expect_ok(plant.reset(0.0, hover_state()));
  const StepReport r = plant.advance(perturbed_input(3), 1.0);
  ASSERT_EQ(r.status, PlantStatus::kIntegratorFailure) << r.message;
  EXPECT_NE(r.message.find("CV_TOO_MUCH_WORK"), std::string::npos) << r.message;
  EXPECT_GT(r.t, 0.0);
  EXPECT_LT(r.t, 1.0);
  EXPECT_EQ(plant.time(), r.t);
  EXPECT_TRUE(plant.state().allFinite());
}

// A vector field that overflows (absurd yaw rate: the gyroscopic terms are ~1e400) must not
// leak NaNs into the state: CVODE is told the evaluation failed and the plant reports it.
TEST(PlantContract, NonFiniteVectorFieldIsReportedNotPropagated) {
  CvodePlant plant{Params{}};
  VectorX x = hover_state();
  x(x_vel(qi::kPsi1)) = 1e200;
  x(x_vel(qi::kPhi1)) = 1e200;
  expect_ok(plant.reset(0.0, x));
  const StepReport r = plant.advance(hover_input(), kUpdate);
  ASSERT_EQ(r.status, PlantStatus::kIntegratorFailure) << r.message;
  EXPECT_NE(r.message.find("RHSFUNC"), std::string::npos) << r.message;
  EXPECT_TRUE(plant.state().allFinite());
}

TEST(PlantContract, RestartsOnlyWhenTheInputChanges) {
  CvodePlant plant{Params{}};
  expect_ok(plant.reset(0.0, hover_state()));
  for (int k = 0; k < 5; ++k) expect_ok(plant.advance(perturbed_input(k), kUpdate));
  EXPECT_EQ(plant.stats().restarts, 5);
  for (int k = 0; k < 5; ++k) expect_ok(plant.advance(perturbed_input(4), kUpdate));
  EXPECT_EQ(plant.stats().restarts, 5);
  expect_ok(plant.reset(0.0, hover_state()));  // a reset always restarts
  expect_ok(plant.advance(perturbed_input(4), kUpdate));
  EXPECT_EQ(plant.stats().restarts, 6);
  const CvodePlant::Stats s = plant.stats();
  EXPECT_GT(s.steps, 0);
  EXPECT_GE(s.rhs_evals, s.steps);
  EXPECT_EQ(s.jac_evals, 0);  // fixed-point iteration: no Jacobian
}

TEST(PlantContract, MovableNotCopyable) {
  static_assert(!std::is_copy_constructible<CvodePlant>::value, "");
  static_assert(!std::is_copy_assignable<CvodePlant>::value, "");
  static_assert(std::is_nothrow_move_constructible<CvodePlant>::value, "");
  static_assert(std::is_nothrow_move_assignable<CvodePlant>::value, "");
  const Params p;
  CvodePlant a(p), reference(p);
  expect_ok(a.reset(0.0, hover_state()));
  expect_ok(reference.reset(0.0, hover_state()));
  for (int k = 0; k < 10; ++k) {
    expect_ok(a.advance(perturbed_input(k), kUpdate));
    expect_ok(reference.advance(perturbed_input(k), kUpdate));
  }
  CvodePlant b(std::move(a));  // CVODE's user data must follow the move
  CvodePlant c(p);
  c = std::move(b);
  for (int k = 10; k < 20; ++k) {
    expect_ok(c.advance(perturbed_input(k), kUpdate));
    expect_ok(reference.advance(perturbed_input(k), kUpdate));
  }
  EXPECT_EQ(c.state(), reference.state());  // bitwise: same computation
  EXPECT_EQ(c.time(), reference.time());
}

TEST(PlantContract, StatusNames) {
  EXPECT_STREQ(sim::to_string(PlantStatus::kOk), "ok");
  EXPECT_STREQ(sim::to_string(PlantStatus::kRopeSlack), "rope slack");
  EXPECT_STREQ(sim::to_string(PlantStatus::kSingularConfiguration), "singular configuration");
  EXPECT_STREQ(sim::to_string(Method::kAdamsFixedPoint), "adams-fixed-point");
}

}  // namespace
