// Faults and bad input (issue 10, section 2; the table is in docs/faults.md): for each
// controller (Lqr, PlanController, Mpc) and each fault, the documented status, a finite
// command inside the bounds equal to an independently computed one, and recovery; and
// through run_closed_loop on the CVODE plant, a rope going slack and a singular configuration
// reported with their time.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "slungload/closed_loop/closed_loop.hpp"
#include "slungload/control/controller.hpp"
#include "slungload/closed_loop/discrete_plant.hpp"
#include "slungload/model/hover.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/control/mpc.hpp"
#include "slungload/control/plan_controller.hpp"
#include "slungload/reference/reference_paths.hpp"
#include "slungload/sim/cvode_plant.hpp"

#include "support/fixtures.hpp"

namespace {
using namespace slungload;
using Plan = Ilqr<SlungLoadDiscrete>;
using SlMpc = Mpc<SlungLoadDiscrete>;
constexpr double kDt = 1e-3;
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

struct Fixture {
  Params p;
  HoverTrim tr = symmetric_hover_trim(p);
  SlungLoadDiscrete model{p, kDt};
  SlungLoadDiscrete knot_model{p, 0.01};
  std::unique_ptr<SlungLoadDareSolver> dare = std::make_unique<SlungLoadDareSolver>();
  SlungLoadLqr lqr;
  MatrixXX Qf;
  VectorU lo = VectorU::Constant(p.rotor_speed_min), hi = VectorU::Constant(p.rotor_speed_max);
  Fixture() {
    EXPECT_EQ(design_lqr(lqr, model, tr.x, tr.u, TrackingWeights{}, *dare), DareStatus::kOk);
    SlungLoadLqr knot_lqr;
    EXPECT_EQ(design_lqr(knot_lqr, knot_model, tr.x, tr.u, TrackingWeights{}, *dare),
              DareStatus::kOk);
    Qf = knot_lqr.dare().P;
    Qf = (0.5 * (Qf + Qf.transpose())).eval();
  }
  std::unique_ptr<SlMpc> make_mpc(const PayloadReference& ref, MpcOptions o = MpcOptions{}) const {
    o.horizon = 20;  // 0.2 s ahead: short keeps the test fast
    auto m = std::make_unique<SlMpc>(knot_model, o);
    const TrackingWeights w;
    EXPECT_TRUE(m->set_weights(state_weight_matrix(w), input_weight_matrix(w), Qf));
    EXPECT_TRUE(m->set_input_bounds(lo, hi));
    m->set_reference(ref, tr.x, tr.u);
    m->set_fallback(&lqr);
    EXPECT_TRUE(m->valid());
    return m;
  }
  /// sat(v) computed here, entry by entry (the oracle of every fallback command).
  VectorU sat(const VectorU& v) const {
    VectorU r;
    for (int i = 0; i < kNu; ++i) r(i) = std::min(std::max(v(i), lo(i)), hi(i));
    return r;
  }
  bool inside(const VectorU& u) const {
    return u.allFinite() && (u - lo).minCoeff() >= 0.0 && (hi - u).minCoeff() >= 0.0;
  }
};

/// One bad measurement: how it is made from a good one and what the check must say.
struct Fault {
  std::string name;
  std::function<void(VectorX&)> apply;
  MeasurementStatus status;
  int index;  ///< in x
};

std::vector<Fault> faults() {
  return {
      {"nan_rate", [](VectorX& x) { x(x_vel(qi::kZP)) = kNan; }, MeasurementStatus::kNonFinite,
       x_vel(qi::kZP)},
      {"inf_yaw", [](VectorX& x) { x(x_pos(qi::kPsi2)) = -kInf; }, MeasurementStatus::kNonFinite,
       x_pos(qi::kPsi2)},
      {"velocity_1000", [](VectorX& x) { x(x_vel(qi::kXP)) = 1e3; },
       MeasurementStatus::kOutOfRange, x_vel(qi::kXP)},
      {"position_20km", [](VectorX& x) { x(x_pos(qi::kYP)) = -2e4; },
       MeasurementStatus::kOutOfRange, x_pos(qi::kYP)},
      {"rope_rate_500", [](VectorX& x) { x(x_vel(qi::kAlpha2)) = 500.0; },
       MeasurementStatus::kOutOfRange, x_vel(qi::kAlpha2)},
      {"beta1_89.4deg", [](VectorX& x) { x(x_pos(qi::kBeta1)) = kPi / 2 - 0.01; },
       MeasurementStatus::kSingular, x_pos(qi::kBeta1)},
      {"theta2_-88.9deg", [](VectorX& x) { x(x_pos(qi::kTheta2)) = -(kPi / 2 - 0.02); },
       MeasurementStatus::kSingular, x_pos(qi::kTheta2)},
  };
}

// ---- the check itself -------------------------------------------------------------------

TEST(MeasurementCheck, SlungLoadEnvelopeAgreesWithCheckState) {
  // Oracle: model.hpp check_state (the plant's rule) on random states with beta_k, theta_k
  // drawn around +-90 deg and around 0 (mod 180): the verdicts agree (the index in x is
  // x_pos of check_state's index in q) in double and in float away from the margin's edge.
  const MeasurementCheck<kNx, double> c = slung_load_measurement_check();
  const MeasurementCheck<kNx, float> cf = slung_load_measurement_check<float>();
  ASSERT_TRUE(c.valid());
  ASSERT_TRUE(cf.valid());
  EXPECT_EQ(c.singular_margin_rad, kDefaultSingularMarginRad);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> near(-0.2, 0.2);
  std::uniform_int_distribution<int> which(0, 3), turn(-2, 2);
  const int angle[4] = {qi::kBeta1, qi::kTheta1, qi::kBeta2, qi::kTheta2};
  int singular = 0, regular = 0;
  for (int n = 0; n < 4000; ++n) {
    VectorX x = fixtures::hover_configuration();
    const int a = angle[which(rng)];
    x(x_pos(a)) = kPi / 2 + kPi * turn(rng) + near(rng);
    const StateCheck ref = check_state(x);
    const MeasurementVerdict v = c.check(x);
    if (ref.ok()) {
      EXPECT_TRUE(v.ok()) << x(x_pos(a));
      ++regular;
    } else {
      EXPECT_EQ(v.status, MeasurementStatus::kSingular);
      EXPECT_EQ(v.index, x_pos(ref.index));
      ++singular;
    }
    const double edge = std::abs(std::abs(std::cos(x(x_pos(a)))) - std::sin(c.singular_margin_rad));
    if (edge > 1e-5) {
      EXPECT_EQ(cf.check(x.cast<float>()).status, v.status);
    }
  }
  EXPECT_GT(singular, 1000);
  EXPECT_GT(regular, 1000);
  // non-finite: the first offending entry, as check_state reports it
  VectorX x = fixtures::hover_configuration();
  x(17) = kNan;
  x(3) = kInf;
  EXPECT_EQ(c.check(x).status, MeasurementStatus::kNonFinite);
  EXPECT_EQ(c.check(x).index, check_state(x).index);
}

TEST(MeasurementCheck, BoxValidityAndTheFiniteOnlyDefault) {
  const MeasurementCheck<kNx, double> c = slung_load_measurement_check();
  const SlungLoadMeasurementLimits lim;
  VectorX x = fixtures::hover_configuration();
  EXPECT_TRUE(c.check(x).ok());
  // exactly at a bound is inside, just past it is out (the documented numbers)
  x(x_pos(qi::kXP)) = lim.max_position_m;
  EXPECT_TRUE(c.check(x).ok());
  x(x_pos(qi::kXP)) = std::nextafter(lim.max_position_m, kInf);
  EXPECT_EQ(c.check(x).status, MeasurementStatus::kOutOfRange);
  EXPECT_EQ(c.check(x).index, x_pos(qi::kXP));
  x = fixtures::hover_configuration();
  x(x_vel(qi::kPhi1)) = -100.5;
  EXPECT_EQ(c.check(x).index, x_vel(qi::kPhi1));
  // the default check rejects only non-finite entries
  const MeasurementCheck<kNx, double> finite_only;
  x(x_pos(qi::kBeta1)) = kPi / 2;
  x(x_vel(qi::kXP)) = 1e30;
  EXPECT_TRUE(finite_only.valid());
  EXPECT_TRUE(finite_only.check(x).ok());
  x(0) = kNan;
  EXPECT_EQ(finite_only.check(x).status, MeasurementStatus::kNonFinite);
  // malformed checks are refused by every controller
  MeasurementCheck<kNx, double> bad = c;
  bad.lower(3) = 1.0;
  bad.upper(3) = 0.0;
  EXPECT_FALSE(bad.valid());
  bad = c;
  bad.singular_angle[2] = kNx;
  EXPECT_FALSE(bad.valid());
  bad = c;
  bad.singular_margin_rad = kPi / 2;
  EXPECT_FALSE(bad.valid());
  Fixture f;
  EXPECT_FALSE(f.lqr.set_measurement_check(bad));
  EXPECT_EQ(f.lqr.measurement_check().singular_margin_rad, kDefaultSingularMarginRad);
  PlanController<Plan> pc(f.tr.u);
  EXPECT_FALSE(pc.set_measurement_check(bad));
  // the controllers of the slung-load model start with the slung-load envelope
  EXPECT_EQ(pc.measurement_check().num_singular_angles, 4);
  EXPECT_EQ(pc.check_measurement(x).status, MeasurementStatus::kNonFinite);
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  auto mpc = f.make_mpc(hover);
  EXPECT_FALSE(mpc->set_measurement_check(bad));
  EXPECT_EQ(mpc->measurement_check().upper(x_vel(qi::kXP)), lim.max_velocity_m_s);
}

// ---- per controller and fault -----------------------------------------------------------

TEST(Faults, LqrHoldsTheTrimAndRecovers) {
  Fixture f;
  const SpiralReference spiral;
  VectorX good = f.tr.x, x_ref;
  good(x_pos(qi::kXP)) += 0.05;
  good(x_vel(qi::kBeta2)) -= 0.2;
  reference_state(spiral, f.tr.x, 0.3, x_ref);
  const VectorU u_trim_sat = f.sat(f.tr.u);
  for (const Fault& fault : faults()) {
    SCOPED_TRACE(fault.name);
    VectorX bad = good;
    fault.apply(bad);
    const MeasurementVerdict v = f.lqr.check_measurement(bad);
    EXPECT_EQ(v.status, fault.status);
    EXPECT_EQ(v.index, fault.index);
    VectorU u = VectorU::Constant(kNan);
    EXPECT_EQ(f.lqr.control(0.3, bad, x_ref, u), ControlStatus::kFallback);
    EXPECT_TRUE(f.inside(u));
    EXPECT_EQ(u, u_trim_sat);
    // the next good measurement: the gain law again, u = sat(u_trim + K (x - x_ref))
    const ControlStatus s = f.lqr.control(0.301, good, x_ref, u);
    EXPECT_TRUE(nominal(s));
    EXPECT_LE((u - f.sat(f.tr.u + f.lqr.gain() * (good - x_ref))).lpNorm<Eigen::Infinity>(),
              1e-9);
  }
  // a non-finite reference is a fault too (the state is fine)
  VectorU u;
  VectorX ref_bad = x_ref;
  ref_bad(5) = kNan;
  EXPECT_EQ(f.lqr.control(0.3, good, ref_bad, u), ControlStatus::kFallback);
  EXPECT_EQ(u, u_trim_sat);
  // a wider margin rejects a state the default accepts; set_measurement_check survives a
  // redesign
  SlungLoadMeasurementLimits lim;
  lim.singular_margin_rad = 20.0 * kDegToRad;
  ASSERT_TRUE(f.lqr.set_measurement_check(slung_load_measurement_check(lim)));
  ASSERT_EQ(design_lqr(f.lqr, f.model, f.tr.x, f.tr.u, TrackingWeights{}, *f.dare), DareStatus::kOk);
  VectorX tilted = good;
  tilted(x_pos(qi::kTheta1)) = 75.0 * kDegToRad;
  EXPECT_EQ(f.lqr.check_measurement(tilted).status, MeasurementStatus::kSingular);
  EXPECT_EQ(f.lqr.control(0.3, tilted, x_ref, u), ControlStatus::kFallback);
  EXPECT_EQ(u, u_trim_sat);
}

TEST(Faults, PlanControllerFliesThePlansOpenLoopAndRecovers) {
  Fixture f;
  constexpr int N = 200;
  auto plan = std::make_unique<Plan>(f.model, N);
  ASSERT_TRUE(fixtures::setup_spiral(*plan, fixtures::Trim{f.tr.x, f.tr.u}, f.p, 0.0, kDt).ok);
  ASSERT_EQ(plan->solve(f.tr.x), IlqrStatus::kConverged);
  VectorU u_safe = f.tr.u;
  u_safe(2) = kNan;  // a broken safe command never reaches u
  PlanController<Plan> pc(u_safe);
  VectorU u;
  EXPECT_EQ(pc.control(0.0, f.tr.x, f.tr.x, u), ControlStatus::kFailed);
  EXPECT_TRUE(u.allFinite());
  ASSERT_TRUE(pc.arm(*plan, 0.0, kDt));
  constexpr int i = 120;
  const double t = i * kDt + 0.3 * kDt;
  VectorX good = plan->state(i);
  good(x_pos(qi::kZP)) -= 0.01;
  for (const Fault& fault : faults()) {
    SCOPED_TRACE(fault.name);
    VectorX bad = good;
    fault.apply(bad);
    EXPECT_EQ(pc.check_measurement(bad).status, fault.status);
    EXPECT_EQ(pc.check_measurement(bad).index, fault.index);
    u.setConstant(kNan);
    EXPECT_EQ(pc.control(t, bad, f.tr.x, u), ControlStatus::kFallback);
    EXPECT_TRUE(f.inside(u));
    EXPECT_EQ(u, f.sat(plan->control(i)));  // the plan's open-loop command at knot i
    EXPECT_TRUE(nominal(pc.control(t, good, f.tr.x, u)));
    EXPECT_LE((u - f.sat(plan->control(i) + plan->gain(i) * (good - plan->state(i))))
                  .lpNorm<Eigen::Infinity>(),
              1e-9);
  }
}

TEST(Faults, MpcRefusesToReplanFromABadMeasurementAndRecovers) {
  Fixture f;
  const SpiralReference spiral;
  VectorX x = f.tr.x;
  VectorU u;
  for (const Fault& fault : faults()) {
    SCOPED_TRACE(fault.name);
    auto mpc = f.make_mpc(spiral);
    // before any plan: the trim, no replan
    VectorX bad = x;
    fault.apply(bad);
    EXPECT_EQ(mpc->check_measurement(bad).status, fault.status);
    u.setConstant(kNan);
    EXPECT_EQ(mpc->control(0.0, bad, x, u), ControlStatus::kFallback);
    EXPECT_EQ(u, f.sat(f.tr.u));
    EXPECT_EQ(mpc->stats().replans, 0);
    // a good measurement replans at once
    ASSERT_TRUE(nominal(mpc->control(0.001, x, x, u)));
    ASSERT_EQ(mpc->stats().replans, 1);
    EXPECT_EQ(mpc->plan_start(), 0.001);
    // bad measurements from 2 ms to 20 ms, across the replan instant at 11 ms: no replan;
    // u = sat(u*_i) of the plan in force, i the knot (10 ms) containing t
    for (int k = 2; k <= 20; ++k) {
      const double t = k * kDt;
      u.setConstant(kNan);
      ASSERT_EQ(mpc->control(t, bad, x, u), ControlStatus::kFallback) << t;
      const int knot = static_cast<int>((t - 0.001) / 0.01 + 1e-6);
      EXPECT_EQ(u, f.sat(mpc->plan_control(knot))) << t;
      EXPECT_TRUE(f.inside(u));
    }
    EXPECT_EQ(mpc->stats().replans, 1);
    EXPECT_EQ(mpc->stats().rejected_measurements, 20);
    EXPECT_EQ(mpc->stats().last_rejected.status, fault.status);
    EXPECT_EQ(mpc->stats().last_rejected.index, fault.index);
    EXPECT_EQ(mpc->stats().fallback_steps, 20);
    // the first good measurement past the replan instant replans there and is nominal
    EXPECT_TRUE(nominal(mpc->control(0.021, x, x, u)));
    EXPECT_EQ(mpc->stats().replans, 2);
    EXPECT_EQ(mpc->plan_start(), 0.021);
    EXPECT_TRUE(mpc->plan_fresh());
  }
  // a non-finite time is rejected like a bad measurement
  auto mpc = f.make_mpc(spiral);
  EXPECT_EQ(mpc->control(kNan, x, x, u), ControlStatus::kFallback);
  EXPECT_EQ(u, f.sat(f.tr.u));
  EXPECT_EQ(mpc->stats().replans, 0);
}

TEST(Faults, MpcReplanOutOfBudgetFliesTheLqrUntilOneConverges) {
  // With accept_iteration_limit = false a replan that ends at its budget (here 2 iterations)
  // without converging is a failed replan. From a 10 cm offset two iterations do not converge
  // at first: the command is exactly the fallback LQR's (oracle: the LQR alone for that state
  // and the MPC's reference), flagged kFallback; the LQR brings the load towards the hover,
  // where two iterations converge, and from that replan on the MPC flies its own plans.
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  MpcOptions o;
  o.iterations = 2;
  o.cold_start_iterations = 0;  // the first replan too: the 2-iteration budget under test
  o.accept_iteration_limit = false;
  auto mpc = f.make_mpc(hover, o);
  DiscretePlant<SlungLoadDiscrete> plant(f.model);
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kXP)) += 0.1;
  ASSERT_TRUE(plant.reset(0.0, x0).ok());
  VectorU u, u_lqr;
  VectorX x_ref;
  int lqr_steps = 0, after = 0, nominal_after = 0;
  double t_recovered = -1.0;
  for (int k = 0; k < 6000; ++k) {
    const double t = k * kDt;
    const ControlStatus s = mpc->control(t, plant.state(), f.tr.x, u);
    ASSERT_TRUE(f.inside(u)) << t;
    if (!mpc->has_plan()) {
      ASSERT_EQ(s, ControlStatus::kFallback) << t;
      ASSERT_EQ(mpc->stats().last_solve, IlqrStatus::kIterationLimit) << t;
      reference_state(hover, f.tr.x, t, x_ref);
      f.lqr.control(t, plant.state(), x_ref, u_lqr);
      ASSERT_EQ(u, u_lqr) << t;
      ++lqr_steps;
    } else {
      if (t_recovered < 0.0) {
        t_recovered = t;
        EXPECT_EQ(mpc->stats().last_solve, IlqrStatus::kConverged);
        EXPECT_EQ(mpc->plan_start(), t);
      }
      ++after;
      nominal_after += nominal(s) ? 1 : 0;
    }
    ASSERT_TRUE(plant.advance(u, kDt).ok()) << t;
  }
  std::printf("2-iteration budget: %ld of %ld replans failed, LQR flown %d steps, own plan "
              "from %.3f s, nominal %d of %d steps after\n",
              mpc->stats().failed_replans, mpc->stats().replans, lqr_steps, t_recovered,
              nominal_after, after);
  EXPECT_GT(lqr_steps, 100);
  EXPECT_GT(t_recovered, 0.1);
  EXPECT_LT(t_recovered, 5.0);
  EXPECT_GE(nominal_after, after * 9 / 10);
  EXPECT_EQ(mpc->stats().fallback_steps, lqr_steps + (after - nominal_after));
  EXPECT_LT((plant.state() - f.tr.x).lpNorm<Eigen::Infinity>(), 1e-3);
  // the same start with the defaults is nominal from the first call: the cold start
  // (MpcOptions::cold_start_iterations) converges the first plan, and the next replan is the
  // real-time iteration (one iteration, its iteration limit accepted)
  auto rti = f.make_mpc(hover);
  EXPECT_TRUE(nominal(rti->control(0.0, x0, f.tr.x, u)));
  EXPECT_EQ(rti->stats().last_solve, IlqrStatus::kConverged);
  EXPECT_GT(rti->stats().iterations_last, 2);
  for (int k = 1; k <= 10; ++k)
    EXPECT_TRUE(nominal(rti->control(k * kDt, x0, f.tr.x, u)));
  EXPECT_EQ(rti->stats().replans, 2);
  EXPECT_EQ(rti->stats().iterations_last, 1);
}

// ---- through the closed loop on the CVODE plant -------------------------------------------

struct LastRecord final : ClosedLoopObserver {
  std::vector<ControlStatus> status;
  std::vector<VectorU> u;
  std::vector<double> t, tmin;
  bool on_step(const StepRecord& r) override {
    status.push_back(r.status);
    u.push_back(*r.u);
    t.push_back(r.t);
    tmin.push_back(std::min(r.tensions(0), r.tensions(1)));
    return true;
  }
};

/// Flies the LQR, then from t_cut stops quadrotor 1's rotors (a motor failure).
struct CutQuad1 {
  const SlungLoadLqr* lqr;
  double t_cut;
  ControlStatus control(double t, const VectorX& x, const VectorX& x_ref, VectorU& u) const noexcept {
    const ControlStatus s = lqr->control(t, x, x_ref, u);
    if (t >= t_cut - 1e-12) u.head<kRotorsPerQuad>().setZero();
    return s;
  }
};

TEST(FaultsClosedLoop, ACommandThatUnloadsARopeStopsTheRunAtThatTime) {
  // Premise (the model, independent of the plant): at the hover with quadrotor 1's rotors
  // stopped, rope 1 would have to push (T_1 < 0) while rope 2 still pulls.
  Fixture f;
  VectorU u_cut = f.tr.u;
  u_cut.head<kRotorsPerQuad>().setZero();
  const Eigen::Vector2d T = tensions_at(f.p, f.tr.x, u_cut);
  ASSERT_LT(T(0), 0.0);
  ASSERT_GT(T(1), 0.0);
  sim::CvodePlant plant(f.p);
  const CutQuad1 c{&f.lqr, 0.05};
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  ClosedLoopOptions o;
  o.duration = 0.2;
  LastRecord rec;
  const auto res = run_closed_loop(plant, c, hover, f.tr.x, f.tr.x, f.tr.u, o, {&rec});
  EXPECT_EQ(res.status, ClosedLoopStatus::kPlantFailed);
  EXPECT_EQ(res.plant_report.status, sim::PlantStatus::kRopeSlack) << res.plant_report.message;
  EXPECT_EQ(res.plant_report.index, 0);
  EXPECT_NEAR(res.plant_report.t, 0.05, 1e-12);  // at the start of the unloading interval
  EXPECT_EQ(res.steps_flown, 50);
  ASSERT_EQ(rec.t.size(), 51u);
  EXPECT_LE(rec.tmin.back(), plant.options().min_tension);  // the record's model tensions
  EXPECT_GT(*std::min_element(rec.tmin.begin(), rec.tmin.end() - 1), 1.0);
  // the controller has no slack status (docs/faults.md): its law was nominal throughout
  for (ControlStatus s : rec.status) EXPECT_TRUE(nominal(s));
}

TEST(FaultsClosedLoop, TheLqrLosesARopeOnTheFigureEightAndTheRootIsReported) {
  // The LQR has no feed-forward: on the 5 m/s, 8 m/s^2 figure-eight it swings a rope slack
  // within seconds (README). The plant stops either at the start of an interval whose new
  // command unloads the rope, or at the root of T_k - min_tension inside it: the model's
  // tension at the plant's state there with the held command is <= min_tension, or equal to
  // it (oracle: model.hpp, not CVODE), and every earlier record was taut. The LQR here takes
  // its angle errors raw (no periodic entries in its check): a quadrotor rolls past 180 deg,
  // and unwinding the whole turn swings a rope slack; with the errors taken modulo
  // 2 pi (the default) the same LQR ends in an Euler singularity instead, which is not what
  // this test is about (the plant's report of a slack rope).
  Fixture f;
  sim::CvodePlant plant(f.p);
  MeasurementCheck<kNx, double> raw = f.lqr.measurement_check();
  raw.num_periodic = 0;
  ASSERT_TRUE(f.lqr.set_measurement_check(raw));
  const FigureEightReference fig8;
  ClosedLoopOptions o;
  o.duration = 12.0;
  LastRecord rec;
  const auto res = run_closed_loop(plant, f.lqr, fig8, f.tr.x, f.tr.x, f.tr.u, o, {&rec});
  ASSERT_EQ(res.status, ClosedLoopStatus::kPlantFailed);
  ASSERT_EQ(res.plant_report.status, sim::PlantStatus::kRopeSlack) << res.plant_report.message;
  const int k = res.plant_report.index;
  ASSERT_TRUE(k == 0 || k == 1);
  std::printf("LQR figure-eight: rope %d slack at t = %.4f s (%d steps flown)\n", k + 1,
              res.plant_report.t, res.steps_flown);
  // t_end is t0 + k dt + dt, the plant's time its own sum of the intervals: equal to 1e-9
  EXPECT_GE(res.plant_report.t, res.t_end - 1e-9);
  EXPECT_LE(res.plant_report.t, res.t_end + o.dt + 1e-9);
  EXPECT_EQ(plant.time(), res.plant_report.t);
  const Eigen::Vector2d T = tensions_at(f.p, plant.state(), rec.u.back());
  if (std::abs(res.plant_report.t - res.t_end) < 1e-9) {
    // the new command unloaded the rope at once: nothing integrated, and the runner's last
    // record (the model's T(x_k, u_k)) already shows it
    EXPECT_LE(T(k), plant.options().min_tension);
    EXPECT_EQ(rec.tmin.back(), std::min(T(0), T(1)));
  } else {
    EXPECT_NEAR(T(k), plant.options().min_tension, 1e-3);  // the root inside the interval
  }
  for (std::size_t i = 0; i + 1 < rec.tmin.size(); ++i) ASSERT_GT(rec.tmin[i], 0.0) << rec.t[i];
  for (const VectorU& u : rec.u) ASSERT_TRUE(f.inside(u));
}

TEST(FaultsClosedLoop, ControllersHoldTheTrimIntoASingularityAndThePlantReportsIt) {
  // Quadrotor 1 pitched at 81.4 deg, pitching at 3 rad/s. The controllers' check has a 10 deg
  // margin (wider than the plant's 5 deg), so every measurement is rejected: kFallback, u =
  // the trim (equal rotor speeds: no torque). The pitch then grows exactly as theta0 + w t,
  // and the plant must report theta1 at the end of the interval containing
  // t* = (pi/2 - 5 deg - theta0) / w. (Rope slack is off: with the thrust near horizontal
  // rope 1 unloads, which is not what this test is about.)
  Fixture f;
  SlungLoadMeasurementLimits lim;
  lim.singular_margin_rad = 10.0 * kDegToRad;
  const MeasurementCheck<kNx, double> wide = slung_load_measurement_check(lim);
  sim::PlantOptions po;
  po.check_tension = false;
  VectorX x0 = f.tr.x;
  const double theta0 = kPi / 2 - 0.15, w = 3.0;
  x0(x_pos(qi::kTheta1)) = theta0;
  x0(x_vel(qi::kTheta1)) = w;
  const double t_star = (kPi / 2 - po.singular_margin_rad - theta0) / w;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  ClosedLoopOptions o;
  o.duration = 0.1;
  ASSERT_TRUE(f.lqr.set_measurement_check(wide));
  auto mpc = f.make_mpc(hover);
  ASSERT_TRUE(mpc->set_measurement_check(wide));
  for (int which = 0; which < 2; ++which) {
    SCOPED_TRACE(which == 0 ? "lqr" : "mpc");
    sim::CvodePlant plant(f.p, po);
    LastRecord rec;
    const auto res = which == 0 ? run_closed_loop(plant, f.lqr, hover, f.tr.x, x0, f.tr.u, o, {&rec})
                                : run_closed_loop(plant, *mpc, hover, f.tr.x, x0, f.tr.u, o, {&rec});
    EXPECT_EQ(res.status, ClosedLoopStatus::kPlantFailed);
    EXPECT_EQ(res.plant_report.status, sim::PlantStatus::kSingularConfiguration)
        << res.plant_report.message;
    EXPECT_EQ(res.plant_report.index, qi::kTheta1);
    EXPECT_GE(res.plant_report.t, t_star);
    EXPECT_LE(res.plant_report.t, t_star + o.dt + 1e-12);
    ASSERT_FALSE(rec.status.empty());
    for (std::size_t i = 0; i < rec.status.size(); ++i) {
      EXPECT_EQ(rec.status[i], ControlStatus::kFallback) << rec.t[i];
      EXPECT_EQ(rec.u[i], f.sat(f.tr.u)) << rec.t[i];
    }
  }
  EXPECT_EQ(mpc->stats().replans, 0);
  EXPECT_EQ(mpc->stats().last_rejected.status, MeasurementStatus::kSingular);
  EXPECT_EQ(mpc->stats().last_rejected.index, x_pos(qi::kTheta1));
}

}  // namespace
