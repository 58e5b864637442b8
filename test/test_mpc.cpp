// The receding-horizon MPC (mpc.hpp): closed loop on the discrete plant against the LQR,
// fallback and recovery, non-finite measurements, every replan failure driven through the
// solver itself (no descent, a backward pass failing at maximal regularisation, a cost above
// max_cost), wrapped angles, and no heap call over 100,000 calls and on every fallback path.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <memory>
#include <new>
#include <string>
#include <random>

#include "slungload/closed_loop/closed_loop.hpp"
#include "slungload/closed_loop/discrete_plant.hpp"
#include "slungload/control/disturbance_observer.hpp"
#include "slungload/model/hover.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/control/mpc.hpp"
#include "slungload/control/plan_controller.hpp"
#include "slungload/reference/reference_paths.hpp"

#include "support/heap_guard.hpp"
#include "support/mpc_fixture.hpp"


namespace {
using namespace slungload;
using SlMpc = Mpc<SlungLoadDiscrete>;

std::string fmt(const Vector3& v) {
  char b[96];
  std::snprintf(b, sizeof b, "(%.4f, %.4f, %.4f)", v(0), v(1), v(2));
  return b;
}

using Fixture = slungload::test::MpcFixture;

template <class C>
ClosedLoopMetrics fly(const Fixture& f, C& c, const PayloadReference& ref, double duration,
                      const VectorX& x0) {
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  ClosedLoopOptions o;
  o.duration = duration;
  MetricsObserver m(1.0);
  const auto res = run_closed_loop(plant, c, ref, f.tr.x, x0, f.tr.u, o, {&m});
  EXPECT_TRUE(res.ok()) << to_string(res.status);
  return m.metrics();
}

TEST(Mpc, TracksTheSpiralBetterThanTheLqr) {
  // The MPC previews the reference (1 s ahead), the LQR regulates about one hover trim with no
  // feed-forward: on the accelerating spiral the MPC's error must be several times smaller.
  Fixture f;
  const SpiralReference spiral;
  auto mpc = f.make_mpc(spiral);
  const ClosedLoopMetrics m = fly(f, *mpc, spiral, 4.0, f.tr.x);
  const ClosedLoopMetrics l = fly(f, f.lqr, spiral, 4.0, f.tr.x);
  std::printf("4 s spiral: MPC rms %.5f m (final 1 s %.5f), LQR rms %.5f m; replans %ld, "
              "failed %ld, fallback steps %ld, max replan %.2f ms\n",
              m.rms_error_m, m.final_rms_error_m, l.rms_error_m, mpc->stats().replans,
              mpc->stats().failed_replans, mpc->stats().fallback_steps,
              1e3 * mpc->stats().replan_time_max_s);
  EXPECT_EQ(mpc->stats().failed_replans, 0);
  EXPECT_EQ(m.fallback_steps, 0);
  EXPECT_EQ(mpc->stats().replans, 400);  // every 10 ms
  EXPECT_LT(m.final_rms_error_m, 0.25 * l.final_rms_error_m);
  EXPECT_GT(m.min_tension_n, 0.0);
}

// A constraint a flight stack adds itself (solvers/constraints.hpp; the README's example):
// a ceiling z_P <= z_max on the payload, c = z_P - z_max with its Jacobian. Asked to climb
// 0.5 m to a hover above the ceiling, the MPC without it climbs past the ceiling; with it the
// flight stays under the ceiling (within 1 cm: the constraint binds the plan's knots, the
// feedback between them) and holds the payload just below it.
void ceiling_rows(const StageConstraint<SlungLoadDiscrete>& self, const SlungLoadDiscrete&,
                  int /*knot*/, const VectorX& x, const VectorU& /*u*/, bool jacobian, int row0,
                  StageConstraint<SlungLoadDiscrete>::Rows& out) {
  out.c(row0) = x(x_pos(qi::kZP)) - self.param[0];
  if (jacobian) {
    out.cx.row(row0).setZero();
    out.cu.row(row0).setZero();
    out.cx(row0, x_pos(qi::kZP)) = 1.0;
  }
}

TEST(Mpc, AUserConstraintKeepsThePayloadUnderACeiling) {
  Fixture f;
  const HoverReference above(Vector3(0.0, 0.0, 1.5));
  const double z_max = 1.25;
  double z_top[2] = {0.0, 0.0};
  for (int with : {0, 1}) {
    MpcOptions o;
    o.horizon = 50;
    auto mpc = f.make_mpc(above, o);
    if (with == 1) {
      StageConstraint<SlungLoadDiscrete> ceiling;
      ceiling.evaluate = &ceiling_rows;
      ceiling.rows = 1;
      ceiling.param[0] = z_max;
      ceiling.name = "payload_ceiling";
      ASSERT_TRUE(mpc->add_constraint(ceiling));
    }
    DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
    ASSERT_TRUE(plant.reset(0.0, f.tr.x).ok());
    VectorU u;
    for (int k = 0; k < 3000; ++k) {
      const double t = k * 1e-3;
      mpc->control(t, plant.state(), f.tr.x, u);
      ASSERT_TRUE(plant.advance(u, 1e-3).ok()) << t;
      z_top[with] = std::max(z_top[with], plant.state()(x_pos(qi::kZP)));
    }
    EXPECT_EQ(mpc->stats().failed_replans, 0) << with;
    if (with == 1) {
      // a real-time iteration's plan is one multiplier update from its predecessor: its far
      // knots may still cross the ceiling (measured 0.084 m; the free plan's: 0.25 m), the
      // near ones, which the flight follows, do not
      std::printf("[ info ] largest violation of a plan flown: %.4f m\n",
                  mpc->stats().plan_max_constraint_violation);
      EXPECT_LE(mpc->stats().plan_max_constraint_violation, 0.15);
      EXPECT_GT(plant.state()(x_pos(qi::kZP)), z_max - 0.05);  // held just below it
      // the plans that cross the ceiling by more than constraint_extra_violation (0.05 m
      // here) ran extra iterations (one each, up to five in the cold start's five updates)
      std::printf("[ info ] replans with an extra iteration: %lld of %lld\n",
                  static_cast<long long>(mpc->stats().constraint_extra_replans),
                  static_cast<long long>(mpc->stats().replans));
      EXPECT_GT(mpc->stats().constraint_extra_replans, 0);
      EXPECT_GE(mpc->stats().constraint_extra_iterations, mpc->stats().constraint_extra_replans);
    } else {
      EXPECT_EQ(mpc->stats().constraint_extra_replans, 0);  // nothing to violate
    }
  }
  std::printf("[ info ] highest payload altitude: %.4f m free, %.4f m under the %.2f m ceiling\n",
              z_top[0], z_top[1], z_max);
  EXPECT_GT(z_top[0], 1.4);
  EXPECT_LE(z_top[1], z_max + 0.01);
}

TEST(Mpc, TheQuasiStaticReferenceTracksTheFigureEightCloserThanTheTrimReference) {
  // The figure-eight of the campaign (5 m/s, 8 m/s^2 peaks, across the rope plane). With the
  // trim's angles as the reference the cost pulls the quadrotors and ropes back to hover
  // while the path needs them tilted by up to ~40 deg; the quasi-static shape
  // (reference_shape.hpp) asks for the tilt the acceleration needs, so the payload error
  // must be clearly smaller. Nominal model, discrete plant, 6 s (the ramp and most of the
  // first loop).
  Fixture f;
  FigureEightSpec spec;
  spec.heading = kPi / 2.0;
  const FigureEightReference eight(spec, Vector3(0.0, 0.0, 1.0));
  double rms[2] = {0.0, 0.0};
  for (int shape = 0; shape < 2; ++shape) {
    MpcOptions o;
    o.reference_shape = shape == 1 ? ReferenceShape::kQuasiStatic : ReferenceShape::kTrim;
    auto mpc = f.make_mpc(eight, o);
    ASSERT_TRUE(mpc->valid());
    const ClosedLoopMetrics m = fly(f, *mpc, eight, 6.0, f.tr.x);
    rms[shape] = m.rms_error_m;
    std::printf("figure-eight 6 s, %s reference: rms %.4f m, max %.4f m, failed replans %ld\n",
                to_string(o.reference_shape), m.rms_error_m, m.max_error_m,
                mpc->stats().failed_replans);
    EXPECT_EQ(mpc->stats().failed_replans, 0);
  }
  EXPECT_LT(rms[1], 0.7 * rms[0]);
}

/// A reference that is NaN on [t_bad0, t_bad1): the replans in that window must fail.
struct GappyReference final : PayloadReference {
  SpiralReference spiral;
  double t_bad0, t_bad1;
  GappyReference(double a, double b) : t_bad0(a), t_bad1(b) {}
  void sample(double t, PayloadSample& s) const noexcept override {
    spiral.sample(t, s);
    if (t >= t_bad0 && t < t_bad1) s.position(0) = std::numeric_limits<double>::quiet_NaN();
  }
  const char* name() const noexcept override { return "gappy"; }
};

TEST(Mpc, AFailedReplanFallsBackToTheLastPlanThenTheLqrAndRecovers) {
  // The reference is NaN on [1.5, 1.7) s. A replan at t samples [t, t + 1 s], so the replans at
  // t = 0.50 .. 1.69 s fail (~120 of them). The last good plan (t = 0.49 s) covers t < 1.49 s:
  // flown as a fallback; then the fallback LQR until the replan at 1.70 s recovers.
  Fixture f;
  const GappyReference ref(1.5, 1.7);
  auto mpc = f.make_mpc(ref);
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  ASSERT_TRUE(plant.reset(0.0, f.tr.x).ok());
  VectorX x_ref;
  VectorU u, u_lqr;
  int stale = 0, lqr = 0, recovered = 0;
  for (int k = 0; k < 2500; ++k) {
    const double t = k * 1e-3;
    const ControlStatus s = mpc->control(t, plant.state(), x_ref, u);
    ASSERT_TRUE(u.allFinite());
    if (t < 0.495) {
      EXPECT_TRUE(nominal(s)) << t;
    }
    if (t > 0.505 && t < 1.485) {
      EXPECT_EQ(s, ControlStatus::kFallback) << t;
      EXPECT_TRUE(mpc->has_plan());
      EXPECT_FALSE(mpc->plan_fresh());
      ++stale;
    }
    if (t > 1.495 && t < 1.695) {
      EXPECT_EQ(s, ControlStatus::kFallback) << t;
      reference_state(ref, f.tr.x, t, x_ref);  // the MPC's LQR tracks the MPC's reference
      f.lqr.control(t, plant.state(), x_ref, u_lqr);
      EXPECT_EQ(u, u_lqr) << t;
      ++lqr;
    }
    if (t > 1.715) {
      EXPECT_TRUE(nominal(s)) << t;
      ++recovered;
    }
    ASSERT_TRUE(plant.advance(u, 1e-3).ok()) << t;
  }
  EXPECT_GT(stale, 970);
  EXPECT_GT(lqr, 190);
  EXPECT_GT(recovered, 780);
  EXPECT_NEAR(static_cast<double>(mpc->stats().failed_replans), 120.0, 1.0);
  EXPECT_TRUE(mpc->plan_fresh());
}

TEST(Mpc, WithoutAPlanTheFallbackIsTheLqrCommand) {
  // Every replan fails from the start (the reference is NaN everywhere): the command must be
  // exactly the fallback LQR's, reported as kFallback.
  Fixture f;
  const GappyReference ref(0.0, 1e9);
  auto mpc = f.make_mpc(ref);
  const SpiralReference spiral;
  VectorX x = f.tr.x;
  x(x_pos(qi::kXP)) += 0.05;
  VectorU u, u_lqr;
  VectorX x_ref;
  for (double t : {0.0, 0.001, 0.02}) {
    EXPECT_EQ(mpc->control(t, x, x, u), ControlStatus::kFallback);
    reference_state(ref, f.tr.x, t, x_ref);  // NaN reference: the LQR holds the trim
    f.lqr.control(t, x, x_ref, u_lqr);
    EXPECT_EQ(u, u_lqr);
  }
  EXPECT_FALSE(mpc->has_plan());
  (void)spiral;
}

TEST(Mpc, ANonFiniteMeasurementGivesAFiniteFallbackAndNoReplan) {
  Fixture f;
  const SpiralReference spiral;
  auto mpc = f.make_mpc(spiral);
  VectorU u;
  ASSERT_TRUE(nominal(mpc->control(0.0, f.tr.x, f.tr.x, u)));
  const long replans = mpc->stats().replans;
  VectorX bad = f.tr.x;
  bad(7) = std::numeric_limits<double>::infinity();
  for (int k = 1; k < 30; ++k) {
    EXPECT_EQ(mpc->control(k * 1e-3, bad, f.tr.x, u), ControlStatus::kFallback);
    EXPECT_TRUE(u.allFinite());
    EXPECT_EQ(u, mpc->plan_control(k / 10));  // the plan's open-loop command
  }
  EXPECT_EQ(mpc->stats().replans, replans);
  // recovers at the next good measurement
  EXPECT_TRUE(nominal(mpc->control(0.03, f.tr.x, f.tr.x, u)));
}

#ifndef SLUNGLOAD_NOALLOC_STEPS
#define SLUNGLOAD_NOALLOC_STEPS 100000
#endif

TEST(Mpc, NoAllocationOver100000ControlSteps) {
  // The heap guard (test/support/heap_guard.hpp) sees every malloc-family call of the process
  // (Eigen's, the standard library's, the solver's in slungload_instances). Nominal flight.
  // (The sanitizer build flies SLUNGLOAD_NOALLOC_STEPS = 20,000: scripts/sanitize.sh.)
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  auto mpc = f.make_mpc(hover, 20);  // a short horizon keeps the test fast
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kXP)) += 0.3;
  ASSERT_TRUE(plant.reset(0.0, x0).ok());
  VectorU u;
  constexpr int kSteps = SLUNGLOAD_NOALLOC_STEPS;
  int not_nominal = 0;
  test_support::HeapGuard guard;
  for (int k = 0; k < kSteps; ++k) {
    const ControlStatus s = mpc->control(k * 1e-3, plant.state(), f.tr.x, u);
    not_nominal += nominal(s) ? 0 : 1;
    if (!plant.advance(u, 1e-3).ok()) break;
  }
  guard.stop();
  EXPECT_EQ(guard.calls().total(), 0) << test_support::heap_guard_route();
  EXPECT_EQ(not_nominal, 0);
  EXPECT_EQ(mpc->stats().calls, kSteps);
  EXPECT_EQ(mpc->stats().replans, kSteps / 10);
  EXPECT_LT(std::abs(plant.state()(x_pos(qi::kXP))), 1e-3);  // settled over the hover point
}

TEST(Mpc, NoAllocationOnTheFallbackPaths) {
  // Every path that is not the nominal law, each under the heap guard: failed replans (stale
  // plan, then the fallback LQR, then recovery: the gappy reference), replans failing in the
  // solver (a negative terminal weight: backward pass failed), rejected measurements (NaN,
  // out of range) and the LQR fallback with no plan at all.
  Fixture f;
  const GappyReference gappy(0.2, 0.5);
  MpcOptions o;
  o.horizon = 20;
  IlqrOptions il;
  il.mu_max = 1e-6;  // so that the negative terminal weight fails the backward pass
  auto mpc = f.make_mpc(gappy, o, il);
  const GappyReference never(0.0, 1e9);
  auto no_plan = f.make_mpc(never, 20);
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  ASSERT_TRUE(plant.reset(0.0, f.tr.x).ok());
  const TrackingWeights w;
  const MatrixXX Qf_bad = -1e6 * MatrixXX::Identity();
  VectorX bad = f.tr.x;
  VectorU u, u2;
  std::int64_t fallbacks = 0, solver_failures = 0;
  test_support::HeapGuard guard;
  for (int k = 0; k < 1500; ++k) {
    const double t = k * 1e-3;
    if (k == 800) mpc->set_weights(state_weight_matrix(w), input_weight_matrix(w), Qf_bad);
    if (k == 1100) mpc->set_weights(state_weight_matrix(w), input_weight_matrix(w), f.Qf);
    if (k % 7 == 3) {  // a rejected measurement
      bad = plant.state();
      bad(x_pos(qi::kTheta2)) = (k % 2 == 0) ? std::numeric_limits<double>::quiet_NaN() : 1e5;
      fallbacks += mpc->control(t, bad, f.tr.x, u) == ControlStatus::kFallback ? 1 : 0;
    } else {
      fallbacks += mpc->control(t, plant.state(), f.tr.x, u) == ControlStatus::kFallback ? 1 : 0;
    }
    if (mpc->stats().last_solve == IlqrStatus::kBackwardPassFailed) ++solver_failures;
    no_plan->control(t, plant.state(), f.tr.x, u2);
    if (!plant.advance(u, 1e-3).ok()) break;
  }
  guard.stop();
  EXPECT_EQ(guard.calls().total(), 0) << test_support::heap_guard_route();
  EXPECT_GT(mpc->stats().failed_replans, 30);   // the gap and the bad terminal weight
  EXPECT_GT(solver_failures, 0);
  EXPECT_GT(mpc->stats().rejected_measurements, 200);
  EXPECT_GT(fallbacks, 500);
  EXPECT_EQ(no_plan->stats().fallback_steps, 1500);
  EXPECT_TRUE(mpc->plan_fresh());  // recovered after the weights were restored
}

// ---- replan failures driven through the solver itself --------------------------------------

/// Flies `mpc` on the 1 ms discrete plant from x0 for `steps` calls; returns the statuses.
struct FlightCount {
  int nominal = 0, fallback = 0, failed = 0;
};
FlightCount fly_count(const Fixture& f, SlMpc& mpc, const VectorX& x0, int steps,
                      bool compare_with_lqr) {
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  EXPECT_TRUE(plant.reset(0.0, x0).ok());
  FlightCount c;
  VectorU u, u_lqr;
  for (int k = 0; k < steps; ++k) {
    const double t = k * 1e-3;
    const ControlStatus s = mpc.control(t, plant.state(), f.tr.x, u);
    EXPECT_TRUE(u.allFinite());
    c.nominal += nominal(s) ? 1 : 0;
    c.fallback += s == ControlStatus::kFallback ? 1 : 0;
    c.failed += s == ControlStatus::kFailed ? 1 : 0;
    if (compare_with_lqr && !mpc.has_plan()) {  // no plan was ever accepted: the LQR flies
      f.lqr.control(t, plant.state(), f.tr.x, u_lqr);
      EXPECT_EQ(u, u_lqr) << t;
    }
    if (!plant.advance(u, 1e-3).ok()) break;
  }
  return c;
}

VectorX hover_offset(const Fixture& f) {
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kXP)) += 0.4;
  x0(x_pos(qi::kZP)) -= 0.2;
  x0(x_pos(qi::kPhi1)) += 0.2;
  x0(x_pos(qi::kTheta2)) -= 0.2;
  return x0;
}

TEST(MpcSolverFailures, ACostAboveMaxCostIsAFailedReplan) {
  // max_cost below the cost of any plan from an offset: every replan is refused, whatever
  // the solver's status, and the fallback LQR flies (kFallback), never the refused plan.
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  MpcOptions o;
  o.horizon = 20;
  o.max_cost = 1e-3;
  auto mpc = f.make_mpc(hover, o);
  const FlightCount c = fly_count(f, *mpc, hover_offset(f), 200, true);
  EXPECT_EQ(c.nominal, 0);
  EXPECT_EQ(c.fallback, 200);
  EXPECT_FALSE(mpc->has_plan());
  EXPECT_EQ(mpc->stats().failed_replans, mpc->stats().replans);
  EXPECT_EQ(mpc->stats().replans, 20);
}

TEST(MpcSolverFailures, ABackwardPassFailingAtMaximalRegularisationIsAFailedReplan) {
  // A negative definite terminal weight makes Quu = R + B^T P B indefinite at the last
  // knots; with mu_max small the regularisation cannot repair it and the solver returns
  // kBackwardPassFailed: the MPC refuses the replan.
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  MpcOptions o;
  o.horizon = 20;
  IlqrOptions il;
  il.mu_min = 1e-8;
  il.mu_max = 1e-6;
  auto mpc = f.make_mpc(hover, o, il);
  const TrackingWeights w;
  ASSERT_TRUE(mpc->set_weights(state_weight_matrix(w), input_weight_matrix(w),
                               -1e6 * MatrixXX::Identity()));
  const FlightCount c = fly_count(f, *mpc, hover_offset(f), 200, true);
  EXPECT_EQ(mpc->stats().last_solve, IlqrStatus::kBackwardPassFailed)
      << to_string(mpc->stats().last_solve);
  EXPECT_EQ(c.nominal, 0);
  EXPECT_EQ(c.fallback, 200);
  EXPECT_EQ(mpc->stats().failed_replans, mpc->stats().replans);
}

TEST(MpcSolverFailures, AReplanWhoseLineSearchRejectsEveryStepIsAFailedReplan) {
  // One real-time iteration whose only trial (max_line_search = 1, alpha = 1) must realise
  // 99.99999 % of the LQ model's predicted decrease: from a large offset the nonlinear
  // rollout never does, so the line search rejects the step. The solver says so
  // (kStepRejected; before, kIterationLimit, which the MPC flew as a fresh plan) and the
  // MPC refuses the replan. With 3 iterations and mu_max reached: kNoDescent, refused too.
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  for (int iterations : {1, 3}) {
    MpcOptions o;
    o.horizon = 20;
    o.iterations = iterations;
    o.cold_start_iterations = 0;  // the first replan too: the budget under test
    IlqrOptions il;
    il.max_line_search = 1;
    il.armijo = 0.9999999;
    il.mu_min = 1e-8;
    il.mu_max = 1e-7;
    auto mpc = f.make_mpc(hover, o, il);
    const FlightCount c = fly_count(f, *mpc, hover_offset(f), 1, true);
    const IlqrStatus st = mpc->stats().last_solve;
    EXPECT_EQ(st, iterations == 1 ? IlqrStatus::kStepRejected : IlqrStatus::kNoDescent)
        << iterations << ": " << to_string(st);
    EXPECT_TRUE(mpc->solver().stats().last_step_rejected);
    EXPECT_EQ(mpc->stats().failed_replans, 1);
    EXPECT_FALSE(mpc->has_plan());
    EXPECT_EQ(c.fallback, 1);
  }
}

TEST(MpcSolverFailures, AFailingSolverAfterAGoodPlanFliesTheStalePlanThenTheLqrThenRecovers) {
  // 0.3 s of good replans, then the terminal weight turns negative (every replan fails in the
  // backward pass): the last accepted plan is flown while it covers t (20 knots x 10 ms =
  // 0.2 s, kFallback), then the LQR; restoring the weight at 0.8 s recovers at the next replan.
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  MpcOptions o;
  o.horizon = 20;
  IlqrOptions il;
  il.mu_max = 1e-6;
  auto mpc = f.make_mpc(hover, o, il);
  const TrackingWeights w;
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kXP)) += 0.05;
  ASSERT_TRUE(plant.reset(0.0, x0).ok());
  VectorU u, u_lqr;
  int stale = 0, lqr = 0, recovered = 0;
  for (int k = 0; k < 1200; ++k) {
    const double t = k * 1e-3;
    if (k == 300) {
      ASSERT_TRUE(mpc->set_weights(state_weight_matrix(w), input_weight_matrix(w),
                                   -1e6 * MatrixXX::Identity()));
    }
    if (k == 800) {
      ASSERT_TRUE(mpc->set_weights(state_weight_matrix(w), input_weight_matrix(w), f.Qf));
    }
    const ControlStatus s = mpc->control(t, plant.state(), f.tr.x, u);
    if (t < 0.2995) {
      EXPECT_TRUE(nominal(s)) << t;
    }
    if (t > 0.3005 && t < 0.4885) {  // the plan of 0.29 s covers t < 0.49 s
      EXPECT_EQ(s, ControlStatus::kFallback) << t;
      EXPECT_FALSE(mpc->plan_fresh());
      ++stale;
    }
    if (t > 0.4905 && t < 0.7995) {
      EXPECT_EQ(s, ControlStatus::kFallback) << t;
      f.lqr.control(t, plant.state(), f.tr.x, u_lqr);
      EXPECT_EQ(u, u_lqr) << t;
      ++lqr;
    }
    if (t > 0.8005) {
      EXPECT_TRUE(nominal(s)) << t;
      ++recovered;
    }
    ASSERT_TRUE(plant.advance(u, 1e-3).ok()) << t;
  }
  EXPECT_TRUE(ilqr_plan_accepted(mpc->stats().last_solve, true))
      << to_string(mpc->stats().last_solve);
  EXPECT_GT(stale, 180);
  EXPECT_GT(lqr, 300);
  EXPECT_GT(recovered, 390);
}

// ---- the command is finite and inside the bounds whatever happens ---------------------------

TEST(MpcCommand, ANonFiniteTrimIsRefusedAndEveryFallbackStaysFiniteInsideTheBounds) {
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  auto mpc = f.make_mpc(hover, 20);
  VectorX x_nan = f.tr.x;
  x_nan(3) = std::numeric_limits<double>::quiet_NaN();
  VectorU u_nan = f.tr.u;
  u_nan(2) = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(mpc->set_reference(hover, x_nan, f.tr.u));
  EXPECT_FALSE(mpc->set_reference(hover, f.tr.x, u_nan));
  EXPECT_FALSE(mpc->set_reference(hover, f.tr.x, f.tr.u, std::nan("")));
  // the refused calls changed nothing: the MPC flies as before
  VectorU u;
  EXPECT_TRUE(nominal(mpc->control(0.0, f.tr.x, f.tr.x, u)));
  // a trim outside the rotor bounds, with no fallback LQR and a measurement rejected: the
  // fallback command is the trim clamped into the bounds
  auto m2 = f.make_mpc(hover, 20);
  m2->set_fallback(nullptr);
  VectorU u_high = VectorU::Constant(5000.0);
  ASSERT_TRUE(m2->set_reference(hover, f.tr.x, u_high));
  VectorX bad = f.tr.x;
  bad(0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(m2->control(0.0, bad, f.tr.x, u), ControlStatus::kFallback);
  EXPECT_TRUE(u.allFinite());
  EXPECT_EQ(u, VectorU::Constant(f.p.rotor_speed_max));
}

TEST(MpcCommand, AHugeFiniteTimeGivesAFiniteCommandInsideTheBounds) {
  // (t - t_plan) / h of a huge t would overflow the integer knot index: the range is checked
  // before every cast (UBSan in scripts/sanitize.sh would report the overflow).
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  auto mpc = f.make_mpc(hover, 20);
  VectorU u;
  ASSERT_TRUE(nominal(mpc->control(0.0, f.tr.x, f.tr.x, u)));
  for (double t : {1e12, 1e300, 0.01, 1e18 + 0.01}) {
    const ControlStatus s = mpc->control(t, f.tr.x, f.tr.x, u);
    EXPECT_TRUE(u.allFinite()) << t;
    for (int i = 0; i < kNu; ++i) {
      EXPECT_GE(u(i), f.p.rotor_speed_min) << t;
      EXPECT_LE(u(i), f.p.rotor_speed_max) << t;
    }
    (void)s;
  }
}

// ---- wrapped angles ------------------------------------------------------------------------

/// Every angle of x (rope angles, Euler angles) moved into [0, 2 pi): an estimator's other
/// convention. The physical state is the same.
VectorX wrapped_to_0_2pi(VectorX x) {
  for (int i = qi::kAlpha1; i < kNq; ++i) {
    double a = std::fmod(x(x_pos(i)), 2.0 * kPi);
    if (a < 0.0) a += 2.0 * kPi;
    x(x_pos(i)) = a;
  }
  return x;
}

TEST(WrappedAngles, EveryControllerFliesAWrappedMeasurementAsTheSameState) {
  // Oracle: the physics is 2 pi periodic in every angle, so a measurement whose angles are
  // reported in [0, 2 pi) (beta_2 = -45 deg reads 315 deg, a small negative yaw reads
  // ~6.28 rad) is the same state: every controller must fly the same trajectory as with the
  // unwrapped measurement (up to the rounding of the wrap), where a raw difference would be
  // a 2 pi error and a saturated command. The LQR, the plan controller (an iLQR plan of the
  // hover) and the MPC, 2 s from a yaw offset that crosses zero.
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kPsi1)) = -0.05;
  x0(x_vel(qi::kPsi1)) = 0.2;  // crosses yaw 0 (and so 2 pi in [0, 2 pi)) within 0.3 s
  x0(x_pos(qi::kXP)) += 0.05;
  constexpr int kSteps = 2000;
  // the iLQR plan of the hover from x0 (flown by the plan controller)
  Ilqr<SlungLoadDiscrete> plan(f.plant_model, kSteps);
  const TrackingWeights w;
  ASSERT_TRUE(plan.set_weights(state_weight_matrix(w), input_weight_matrix(w),
                               state_weight_matrix(w)));
  ASSERT_TRUE(plan.set_input_bounds(VectorU::Constant(f.p.rotor_speed_min),
                                    VectorU::Constant(f.p.rotor_speed_max)));
  for (int t = 0; t <= kSteps; ++t) plan.set_reference(t, f.tr.x);
  plan.set_input_reference(f.tr.u);
  plan.set_controls(f.tr.u);
  const IlqrStatus ps = plan.solve(x0);
  ASSERT_TRUE(ilqr_plan_accepted(ps, true)) << to_string(ps);
  for (int c = 0; c < 3; ++c) {
    double max_diff = 0.0, max_du = 0.0;
    std::unique_ptr<SlMpc> mpc[2];
    std::unique_ptr<PlanController<Ilqr<SlungLoadDiscrete>>> pc[2];
    DiscretePlant<SlungLoadDiscrete> plant[2] = {DiscretePlant<SlungLoadDiscrete>(f.plant_model),
                                                 DiscretePlant<SlungLoadDiscrete>(f.plant_model)};
    for (int r = 0; r < 2; ++r) {
      ASSERT_TRUE(plant[r].reset(0.0, x0).ok());
      mpc[r] = f.make_mpc(hover, 20);
      pc[r] = std::make_unique<PlanController<Ilqr<SlungLoadDiscrete>>>(f.tr.u);
      ASSERT_TRUE(pc[r]->arm(plan, 0.0, 1e-3));
    }
    VectorU u[2];
    for (int k = 0; k < kSteps; ++k) {
      const double t = k * 1e-3;
      for (int r = 0; r < 2; ++r) {
        const VectorX xm = r == 0 ? plant[r].state() : wrapped_to_0_2pi(plant[r].state());
        ControlStatus s = ControlStatus::kFailed;
        if (c == 0) s = f.lqr.control(t, xm, f.tr.x, u[r]);
        if (c == 1) s = pc[r]->control(t, xm, f.tr.x, u[r]);
        if (c == 2) s = mpc[r]->control(t, xm, f.tr.x, u[r]);
        EXPECT_TRUE(nominal(s)) << c << " " << r << " " << t;
        ASSERT_TRUE(plant[r].advance(u[r], 1e-3).ok()) << c << " " << r << " " << t;
      }
      max_du = std::max(max_du, (u[0] - u[1]).cwiseAbs().maxCoeff());
      max_diff = std::max(max_diff, (plant[0].state() - plant[1].state()).cwiseAbs().maxCoeff());
    }
    std::printf("controller %d: max |u - u_wrapped| %.2e rad/s, max state difference %.2e\n", c,
                max_du, max_diff);
    EXPECT_GT(wrapped_to_0_2pi(x0)(x_pos(qi::kPsi1)), 6.0);  // the wrap really happens
    // the rounding of the wrap (~1e-15 rad) amplified by the unstable loop over 2 s
    EXPECT_LT(max_du, 1e-6) << c;
    EXPECT_LT(max_diff, 1e-8) << c;
  }
}

// ---- offset-free MPC: the external forces of the discrete model and the observer ------------

/// A steady force like a 3 m/s wind along x (drag c v^2 with disturbance.hpp's coefficients:
/// payload 0.0029, quadrotors 0.018 N s^2/m^2), plus a vertical and a lateral part so that
/// every direction is exercised.
ExternalForces<double> windy_forces() {
  ExternalForces<double> e;
  e.payload = Vector3(0.026, 0.01, -0.02);
  e.quad[0] = Vector3(0.16, -0.04, 0.03);
  e.quad[1] = Vector3(0.16, 0.05, 0.0);
  return e;
}

TEST(OffsetFree, DiscreteModelJacobianWithExternalForcesMatchesFiniteDifferences) {
  // Oracle: central differences of step() with the forces set. The exact Jacobian with ext
  // (model_jacobian.hpp) must match to difference accuracy; the nominal Jacobian (ext
  // ignored) must not: a constant Cartesian force changes the Jacobian through the ropes.
  Fixture f;
  for (DiscreteMethod method : {DiscreteMethod::kSemiImplicitEuler, DiscreteMethod::kRk4}) {
    SlungLoadDiscrete m(f.p, 0.01, method);
    ExternalForces<double> e = windy_forces();
    for (int k = 0; k < 2; ++k) e.quad[k] *= 10.0;  // large, so that the effect is clear
    e.payload *= 10.0;
    VectorX x = f.tr.x;
    x(x_pos(qi::kAlpha1)) += 0.2;
    x(x_vel(qi::kBeta2)) += 0.3;
    x(x_pos(qi::kTheta1)) += 0.1;
    VectorU u = f.tr.u;
    u(1) += 20.0;
    MatrixXX A, A0;
    MatrixXU B, B0;
    VectorX xn, xn0;
    m.linearize(x, u, xn0, A0, B0);  // nominal
    m.set_external_forces(e);
    ASSERT_TRUE(m.has_external_forces());
    m.linearize(x, u, xn, A, B);
    VectorX xs;
    m.step(x, u, xs);
    if (method == DiscreteMethod::kSemiImplicitEuler)
      EXPECT_EQ(xs, xn);  // the cache path is step() bit for bit
    else
      EXPECT_LT((xs - xn).cwiseAbs().maxCoeff(), 1e-13);  // autodiff rounds differently
    EXPECT_GT((xn - xn0).norm(), 1e-5);
    MatrixXX Afd;
    const double eps = 1e-6;
    for (int j = 0; j < kNx; ++j) {
      VectorX xp = x, xm = x, yp, ym;
      xp(j) += eps;
      xm(j) -= eps;
      m.step(xp, u, yp);
      m.step(xm, u, ym);
      Afd.col(j) = (yp - ym) / (2.0 * eps);
    }
    MatrixXU Bfd;
    for (int j = 0; j < kNu; ++j) {
      VectorU up = u, um = u;
      VectorX yp, ym;
      up(j) += eps * 100.0;
      um(j) -= eps * 100.0;
      m.step(x, up, yp);
      m.step(x, um, ym);
      Bfd.col(j) = (yp - ym) / (2.0 * eps * 100.0);
    }
    const double errA = (A - Afd).cwiseAbs().maxCoeff();
    const double errA0 = (A0 - Afd).cwiseAbs().maxCoeff();
    const double errB = (B - Bfd).cwiseAbs().maxCoeff();
    std::printf("%s: |A - A_fd| %.2e, nominal |A0 - A_fd| %.2e, |B - B_fd| %.2e\n",
                to_string(method), errA, errA0, errB);
    EXPECT_LT(errA, 1e-7);
    EXPECT_LT(errB, 1e-9);
    EXPECT_GT(errA0, 100.0 * errA);  // ignoring the force's Jacobian would be visible
    m.clear_external_forces();
    m.linearize(x, u, xn, A, B);
    EXPECT_EQ(xn, xn0);  // back to the nominal model bit for bit
    EXPECT_EQ(A, A0);
  }
}

/// Flies `c` (control(t, x_meas, x_ref, u)) on the 1 ms discrete plant with forces `e` and
/// the campaign's sensor noise times `noise` (0: none) from the trim; calls `each(t, x)`.
template <class Controller, class Each>
void fly_windy(const Fixture& f, Controller& c, const ExternalForces<double>& e, double noise,
               double duration, Each each) {
  SlungLoadDiscrete model = f.plant_model;
  model.set_external_forces(e);
  DiscretePlant<SlungLoadDiscrete> plant(model);
  ASSERT_TRUE(plant.reset(0.0, f.tr.x).ok());
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n01(0.0, 1.0);
  VectorU u;
  const long steps = std::lround(duration / 1e-3);
  for (long k = 0; k < steps; ++k) {
    const double t = static_cast<double>(k) * 1e-3;
    VectorX xm = plant.state();
    for (int i = 0; i < kNx; ++i) {
      const int q = i / 2;
      const bool rate = i % 2 == 1;
      const double sigma = q <= qi::kZP ? (rate ? 0.02 : 0.002) : (rate ? 0.02 : 0.0035);
      xm(i) += noise * sigma * n01(rng);
    }
    c(t, xm, u);
    ASSERT_TRUE(u.allFinite());
    ASSERT_TRUE(plant.advance(u, 1e-3).ok());
    each(t + 1e-3, plant.state());
  }
}

/// The identifiable part of a force set at the state x: the total force (the payload's
/// generalised force) and each quadrotor force's part perpendicular to its rope.
void expect_same_identifiable_forces(const ExternalForces<double>& est,
                                     const ExternalForces<double>& truth, const VectorX& x,
                                     double tol) {
  const Vector3 total_e = est.payload + est.quad[0] + est.quad[1];
  const Vector3 total_t = truth.payload + truth.quad[0] + truth.quad[1];
  EXPECT_LT((total_e - total_t).norm(), tol) << total_e.transpose() << " vs " << total_t.transpose();
  for (int k = 0; k < kNumQuads; ++k) {
    RopeGeometry<double> g;
    rope_geometry<double>(x(x_pos(qi::alpha(k))), x(x_pos(qi::beta(k))), g);
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - g.rho * g.rho.transpose();
    EXPECT_LT((P * (est.quad[k] - truth.quad[k])).norm(), tol)
        << "quad " << k << ": " << (P * est.quad[k]).transpose() << " vs "
        << (P * truth.quad[k]).transpose();
  }
}

TEST(OffsetFree, ObserverConvergesToAKnownConstantForce) {
  // Oracle: the force set on the plant. Under the LQR (which leaves a steady offset: the
  // state settles), with and without the campaign's sensor noise. Noise-free the residual is
  // exact (the plant is the model's own step at 1 ms), so only the filter's lag remains
  // after 5 tau; with noise the estimate's error is about m sigma_v / tau (the telescoping
  // velocity noise, see disturbance_observer.hpp) times the second stage's attenuation:
  // m = 1.3 kg, sigma_v = 0.02 m/s, tau = 0.3 s -> 0.09 N before the second stage; 0.03 N
  // is about three times the measured spread.
  Fixture f;
  const ExternalForces<double> truth = windy_forces();
  for (double noise : {0.0, 1.0}) {
    DisturbanceObserverOptions oo;
    oo.time_constant = 0.3;  // the tolerance below is for this tau (the default is faster)
    DisturbanceObserver<double> obs(f.p, oo);
    ASSERT_TRUE(obs.valid());
    VectorX x_last = f.tr.x;
    const auto lqr = [&](double t, const VectorX& xm, VectorU& u) {
      obs.update(t, xm);
      f.lqr.control(t, xm, f.tr.x, u);
      obs.set_command(u);
    };
    fly_windy(f, lqr, truth, noise, 4.0, [&](double, const VectorX& x) { x_last = x; });
    std::printf("noise %.0f: estimate P %s, Q1 %s, Q2 %s (updates %ld, rejected %ld)\n", noise,
                fmt(obs.estimate().payload).c_str(), fmt(obs.estimate().quad[0]).c_str(),
                fmt(obs.estimate().quad[1]).c_str(), obs.updates(), obs.rejected_updates());
    EXPECT_EQ(obs.rejected_updates(), 0);
    expect_same_identifiable_forces(obs.estimate(), truth, x_last, noise > 0.0 ? 0.03 : 1e-3);
  }
}

TEST(OffsetFree, TheActuatorModelRemovesThePhantomForceOfADelayedLaggingRotor) {
  // No force on the plant, but its rotors get the LQR's command two control periods late
  // and follow it with a 30 ms first-order lag, simulated on its own terms: the plant steps
  // at 0.1 ms and the rotor speeds are advanced exactly over each 0.1 ms (a discretisation
  // other than the observer's mean over 1 ms). From an initial offset the commands keep
  // changing. An observer that predicts with the command as computed reads the difference
  // as a force; one told the delay and the lag must see (almost) none.
  Fixture f;
  const SlungLoadDiscrete fine(f.p, 1e-4);
  DisturbanceObserverOptions plain_o;
  plain_o.time_constant = 0.1;
  DisturbanceObserverOptions told_o = plain_o;
  told_o.delay_steps = 2;
  told_o.rotor_time_constant = 0.03;
  DisturbanceObserver<double> plain(f.p, plain_o), told(f.p, told_o);
  ASSERT_TRUE(plain.valid());
  ASSERT_TRUE(told.valid());
  DisturbanceObserverOptions bad = plain_o;
  bad.delay_steps = kMaxObserverDelaySteps + 1;
  EXPECT_FALSE(DisturbanceObserver<double>(f.p, bad).valid());
  bad = plain_o;
  bad.rotor_time_constant = -0.01;
  EXPECT_FALSE(DisturbanceObserver<double>(f.p, bad).valid());

  VectorX x = f.tr.x;
  x(x_pos(qi::kXP)) += 0.15;
  x(x_pos(qi::kZP)) -= 0.1;
  VectorU queue[3] = {f.tr.u, f.tr.u, f.tr.u};  // queue[i]: the command i periods old
  VectorU w = f.tr.u;                            // the rotor speeds
  const double e_sub = std::exp(-1e-4 / 0.03);
  double worst_plain = 0.0, worst_told = 0.0;
  for (long k = 0; k < 3000; ++k) {
    const double t = static_cast<double>(k) * 1e-3;
    plain.update(t, x);
    told.update(t, x);
    VectorU u;
    f.lqr.control(t, x, f.tr.x, u);
    plain.set_command(u);
    told.set_command(u);
    queue[2] = queue[1];
    queue[1] = queue[0];
    queue[0] = u;
    for (int j = 0; j < 10; ++j) {
      const VectorU w0 = w;
      w = queue[2] + e_sub * (w0 - queue[2]);
      VectorX xn;
      fine.step(x, 0.5 * (w0 + w), xn);  // the substep's mean speed (trapezoid)
      x = xn;
    }
    ASSERT_TRUE(x.allFinite());
    if (t >= 0.5) {
      const auto size = [](const ExternalForces<double>& d) {
        return (d.payload + d.quad[0] + d.quad[1]).norm() + d.quad[0].norm() + d.quad[1].norm();
      };
      worst_plain = std::max(worst_plain, size(plain.estimate()));
      worst_told = std::max(worst_told, size(told.estimate()));
    }
  }
  std::printf("phantom force after 0.5 s (max of |total| + |F_1| + |F_2|): %.4f N as computed, "
              "%.4f N with the delay and lag\n", worst_plain, worst_told);
  EXPECT_GT(worst_plain, 0.05);  // the effect is there to be removed
  EXPECT_LT(worst_told, 0.2 * worst_plain);
}

TEST(OffsetFree, ANonFiniteMeasurementDoesNotPoisonTheEstimate) {
  Fixture f;
  DisturbanceObserver<double> obs(f.p, DisturbanceObserverOptions{});
  const auto lqr = [&](double t, const VectorX& xm, VectorU& u) {
    obs.update(t, xm);
    f.lqr.control(t, xm, f.tr.x, u);
    obs.set_command(u);
  };
  fly_windy(f, lqr, windy_forces(), 0.0, 2.0, [](double, const VectorX&) {});
  const ExternalForces<double> before = obs.estimate();
  VectorX bad = f.tr.x;
  bad(9) = std::numeric_limits<double>::quiet_NaN();
  VectorU u = f.tr.u;
  for (int k = 0; k < 5; ++k) {
    EXPECT_FALSE(obs.update(2.0 + k * 1e-3, bad));
    obs.set_command(u);
  }
  EXPECT_FALSE(obs.update(2.006, f.tr.x));  // the residual restarts after a bad measurement
  VectorU bad_u = u;
  bad_u(0) = std::numeric_limits<double>::infinity();
  obs.set_command(bad_u);
  EXPECT_FALSE(obs.update(2.007, f.tr.x));  // no command to predict with
  EXPECT_EQ(obs.estimate().payload, before.payload);
  EXPECT_EQ(obs.estimate().quad[0], before.quad[0]);
  // a huge (finite) outlier moves the estimate at most to the stated bound
  obs.set_command(u);
  VectorX jump = f.tr.x;
  jump(x_vel(qi::kXP)) = 1e6;
  EXPECT_TRUE(obs.update(2.008, jump));
  EXPECT_LE(obs.estimate().payload.norm(), obs.options().max_force * (1.0 + 1e-12));
  EXPECT_TRUE(obs.estimate().quad[0].allFinite() && obs.estimate().quad[1].allFinite());

  // through the MPC: NaN measurements are rejected before the observer; the estimate holds
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  auto mpc = f.make_mpc(hover, 30);
  const auto fly_mpc = [&](double t, const VectorX& xm, VectorU& uu) {
    mpc->control(t, xm, f.tr.x, uu);
  };
  fly_windy(f, fly_mpc, windy_forces(), 1.0, 1.0, [](double, const VectorX&) {});
  const ExternalForces<double> held = mpc->disturbance_observer().estimate();
  EXPECT_GT(held.quad[0].norm(), 0.05);
  for (int k = 0; k < 20; ++k) {
    EXPECT_EQ(mpc->control(1.0 + k * 1e-3, bad, f.tr.x, u), ControlStatus::kFallback);
    EXPECT_TRUE(u.allFinite());
  }
  EXPECT_EQ(mpc->disturbance_observer().estimate().quad[0], held.quad[0]);
  EXPECT_EQ(mpc->disturbance_observer().estimate().payload, held.payload);
}

TEST(OffsetFree, EstimationRemovesTheSteadyHoverOffsetUnderConstantWind) {
  // Hover under a steady wind-like force with the campaign's sensor noise. Without the
  // estimate the MPC's nominal model does not know the force and the payload settles away
  // from the hover point (no integral action); with it the offset must vanish up to noise.
  // Three runs: 0 without the estimate, 1 with it, 2 the oracle: the MPC told the true force
  // (its model's external forces set to it, no estimate), the best any estimate can do.
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  double offset[3] = {0.0, 0.0, 0.0};
  for (int with = 0; with < 3; ++with) {
    MpcOptions o;
    o.horizon = 50;
    o.estimate_disturbance = with == 1;
    auto mpc = f.make_mpc(hover, o);
    ASSERT_TRUE(mpc->valid());
    if (with == 2) mpc->solver().mutable_model().set_external_forces(windy_forces());
    const auto c = [&](double t, const VectorX& xm, VectorU& u) {
      EXPECT_TRUE(nominal(mpc->control(t, xm, f.tr.x, u)));
    };
    Vector3 mean = Vector3::Zero();
    int n = 0;
    fly_windy(f, c, windy_forces(), 1.0, 8.0, [&](double t, const VectorX& x) {
      if (t <= 7.0) return;
      for (int i = 0; i < 3; ++i) mean(i) += x(x_pos(qi::kXP + i)) - (i == 2 ? 1.0 : 0.0);
      ++n;
    });
    mean /= n;
    offset[with] = mean.norm();
    static const char* const kName[3] = {"off", "on", "true force given"};
    std::printf("estimate %s: mean payload offset over the last second %s (|.| %.4f m), "
                "failed replans %ld\n", kName[with], fmt(mean).c_str(), offset[with],
                static_cast<long>(mpc->stats().failed_replans));
  }
  // The bounds, none of them from this test's own output:
  //  - the test means something only if the force visibly moves the payload: the offset
  //    without the estimate is at least 5 sigma of the payload position noise (fly_windy:
  //    sigma = 2 mm; the mean over 1000 samples is far less noisy still);
  //  - requirement of an offset-free MPC: the estimate removes at least 3/4 of it;
  //  - oracle: the estimate does as well as the true force, up to 2 sigma of the position
  //    noise (what the estimate cannot do better: the true force is known exactly). What the
  //    true force leaves is the MPC's cost (the reference stays the nominal trim's, so the
  //    tilted steady state the force requires costs something); a steady-state target
  //    selector would remove that too (not done).
  constexpr double kSigma = 0.002;
  EXPECT_GT(offset[0], 5.0 * kSigma);
  EXPECT_LT(offset[1], 0.25 * offset[0]);
  EXPECT_LT(offset[1], offset[2] + 2.0 * kSigma);
}

}  // namespace

// ---- latency, the feedback/replan split (issue 19) ------------------------------------------

namespace latency_tests {
using namespace slungload;
using Fixture = slungload::test::MpcFixture;

/// The plan's law as mpc.hpp writes it, from the plan's arrays (an independent evaluation:
/// the knot, the fraction, x*(t) and the gain product written out here).
VectorU plan_law_by_hand(const SlMpc::Plan& p, double h, int H, double t, const VectorX& x,
                         const VectorU& lo, const VectorU& hi, bool interpolate) {
  const double s = (t - p.t_start) / h + 1e-6;
  const int i = s < 0.0 ? 0 : static_cast<int>(s);
  const std::size_t k = static_cast<std::size_t>(i);
  const double frac = std::min(1.0, std::max(0.0, (t - p.t_start) / h - i));
  VectorU u = p.u[k];
  if (interpolate && i + 1 < H) u += frac * (p.u[k + 1] - p.u[k]);
  u += p.K[k] * (x - p.x[k] - frac * (p.x[k + 1] - p.x[k]));
  return u.cwiseMax(lo).cwiseMin(hi);
}

TEST(MpcLatency, APlanStartsWhereTheModelPredictsTheVehicleWillBeWhenItArrives) {
  // Fixed latency L = 4 ms (kInline): the replan from the measurement at t_k is published at
  // t_k + L, planned from the model rolled out over L with the law in force (the trim before
  // any plan) in control_dt steps. The oracle: that rollout recomputed here with the knot
  // model's step_for and the plan's law written out by hand.
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  MpcOptions o;
  o.horizon = 30;
  o.latency = 0.004;
  o.estimate_disturbance = false;  // the replan's model is then the nominal one
  auto mpc = f.make_mpc(hover, o);
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kXP)) += 0.05;
  x0(x_vel(qi::kYP)) = 0.1;
  ASSERT_TRUE(plant.reset(0.0, x0).ok());
  const VectorU lo = VectorU::Constant(f.p.rotor_speed_min), hi = VectorU::Constant(f.p.rotor_speed_max);
  VectorU u;
  VectorX x_meas_10ms;
  SlMpc::Plan first;
  for (int k = 0; k <= 14; ++k) {
    const double t = k * 1e-3;
    if (k == 10) {
      x_meas_10ms = plant.state();
      first = mpc->plan();  // the plan in force when the second replan is requested
    }
    const ControlStatus st = mpc->control(t, plant.state(), f.tr.x, u);
    if (k < 4) {
      EXPECT_FALSE(mpc->has_plan()) << k;  // the first plan is still "computing"
      EXPECT_EQ(st, ControlStatus::kFallback) << k;
    }
    if (k == 4) {
      ASSERT_TRUE(mpc->has_plan());
      EXPECT_EQ(mpc->plan_start(), 0.004);
      EXPECT_EQ(mpc->plan().t_measured, 0.0);
      // the prediction: 4 steps of 1 ms with sat(u_trim) from x0
      VectorX x = x0, xn;
      const VectorU ut = f.tr.u.cwiseMax(lo).cwiseMin(hi);
      for (int j = 0; j < 4; ++j) {
        f.knot_model.step_for(x, ut, 1e-3, xn);
        x = xn;
      }
      EXPECT_EQ((mpc->plan_state(0) - x).cwiseAbs().maxCoeff(), 0.0);
      EXPECT_GT((x - x0).norm(), 1e-4);  // the prediction moved it
    }
    if (k >= 10 && k < 14) EXPECT_EQ(mpc->plan_start(), 0.004) << k;  // still the first plan
    ASSERT_TRUE(plant.advance(u, 1e-3).ok());
  }
  // the second plan: requested at 10 ms, published at 14 ms, predicted with the first plan's law
  EXPECT_NEAR(mpc->plan_start(), 0.014, 1e-15);
  EXPECT_EQ(mpc->plan().t_measured, 0.010);
  VectorX x = x_meas_10ms, xn;
  for (int j = 0; j < 4; ++j) {
    const double t = 0.010 + j * 1e-3;
    const VectorU uj = plan_law_by_hand(first, 0.01, 30, t, x, lo, hi, false);
    f.knot_model.step_for(x, uj, 1e-3, xn);
    x = xn;
  }
  const double d = (mpc->plan_state(0) - x).cwiseAbs().maxCoeff();
  std::printf("second plan's start against the prediction by hand: %.3e\n", d);
  EXPECT_LT(d, 1e-12);
  EXPECT_EQ(mpc->stats().late_plans, 0);
  EXPECT_NEAR(mpc->stats().latency.quantile(0.5), 0.004, 1e-12);  // the modelled 4 ms
}

TEST(MpcLatency, ALatencyAboveTheReplanPeriodDelaysTheNextReplan) {
  // L = 15 ms against a 10 ms replan period: the replan due at 10 ms waits for the plan being
  // "computed" (5 busy calls), starts at 15 ms when that one is published, and so on: plans
  // start at 15, 30, 45 ms ... (a replanner that cannot keep up replans as often as it can).
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  MpcOptions o;
  o.horizon = 30;
  o.latency = 0.015;
  auto mpc = f.make_mpc(hover, o);
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  ASSERT_TRUE(plant.reset(0.0, f.tr.x).ok());
  VectorU u;
  std::vector<double> starts;
  for (int k = 0; k <= 100; ++k) {
    mpc->control(k * 1e-3, plant.state(), f.tr.x, u);
    if (mpc->has_plan() && (starts.empty() || starts.back() != mpc->plan_start()))
      starts.push_back(mpc->plan_start());
    ASSERT_TRUE(plant.advance(u, 1e-3).ok());
  }
  ASSERT_GE(starts.size(), 6u);
  for (std::size_t i = 0; i < starts.size(); ++i)
    EXPECT_NEAR(starts[i], 0.015 * static_cast<double>(i + 1), 1e-12) << i;
  // replans at 0, 15, ..., 90 ms (7 requests); 5 busy calls (10 .. 14 ms after each) in the
  // 6 waits between them, and the call at 100 ms in the last
  EXPECT_EQ(mpc->stats().requests, 7);
  EXPECT_EQ(mpc->stats().busy_skips, 6 * 5 + 1);
}

TEST(MpcLatency, InterpolatedControlsFollowThePlanInsideAKnot) {
  // On the plan (x = x*(t)) the law is u*(t): held over the knot by default, linear between
  // u*_i and u*_{i+1} with interpolate_controls (no step at the knot).
  Fixture f;
  const HoverReference hover(Vector3(0.3, 0.0, 1.0));  // a plan that moves
  for (const bool interp : {false, true}) {
    MpcOptions o;
    o.horizon = 30;
    o.interpolate_controls = interp;
    o.replan_period = 1.0;  // one plan over the whole check
    auto mpc = f.make_mpc(hover, o);
    VectorU u;
    mpc->control(0.0, f.tr.x, f.tr.x, u);
    ASSERT_TRUE(mpc->has_plan());
    const SlMpc::Plan p = mpc->plan();
    const VectorU lo = VectorU::Constant(f.p.rotor_speed_min), hi = VectorU::Constant(f.p.rotor_speed_max);
    // the jumps of sat(u*_i) at the knots 1 .. 19 (held) and the largest change of u* over
    // a knot, 0 .. 19 (interpolated: a tenth of it per control period at most, sat being
    // 1-Lipschitz)
    double step_at_knot = 0.0, knot_change = 0.0;
    for (std::size_t i = 0; i < 20; ++i) {
      knot_change = std::max(knot_change, (p.u[i + 1] - p.u[i]).cwiseAbs().maxCoeff());
      if (i >= 1)
        step_at_knot = std::max(step_at_knot, (p.u[i].cwiseMax(lo).cwiseMin(hi) -
                                               p.u[i - 1].cwiseMax(lo).cwiseMin(hi))
                                                  .cwiseAbs().maxCoeff());
    }
    double worst = 0.0;
    for (int k = 1; k < 200; ++k) {
      const double t = k * 1e-3;
      const int i = static_cast<int>(t / 0.01 + 1e-6);
      const double frac = t / 0.01 - i;
      const VectorX xs = p.x[static_cast<std::size_t>(i)] +
                         frac * (p.x[static_cast<std::size_t>(i) + 1] - p.x[static_cast<std::size_t>(i)]);
      mpc->control(t, xs, f.tr.x, u);
      VectorU expect = p.u[static_cast<std::size_t>(i)];
      if (interp) expect += frac * (p.u[static_cast<std::size_t>(i) + 1] - p.u[static_cast<std::size_t>(i)]);
      expect = expect.cwiseMax(lo).cwiseMin(hi);
      worst = std::max(worst, (u - expect).cwiseAbs().maxCoeff());
      const VectorU byhand = plan_law_by_hand(p, 0.01, 30, t, xs, lo, hi, interp);
      worst = std::max(worst, (u - byhand).cwiseAbs().maxCoeff());
    }
    std::printf("interpolate_controls %d: largest difference from u*(t) %.3e rad/s, knot step "
                "of sat(u*) %.3f rad/s, max command step %.3f rad/s\n",
                interp ? 1 : 0, worst, step_at_knot, mpc->stats().max_command_step);
    EXPECT_LT(worst, 1e-9);
    EXPECT_GT(step_at_knot, 1.0);  // the plan moves: the comparison below means something
    if (interp)
      EXPECT_LE(mpc->stats().max_command_step, 0.1 * knot_change + 1e-9);
    else
      EXPECT_GE(mpc->stats().max_command_step, step_at_knot - 1e-9);
  }
}

TEST(MpcLatency, TheCooperativeReplannerFliesTheInlinePlansBitForBit) {
  // One code path: kExternal with replan_once() called in the same thread (a main loop beside
  // the feedback's interrupt) against kInline with the same latency L = 2 ms: the same
  // requests, the same observer updates, the same plans published at the same call, so the
  // two flights are identical, command for command. Two main loops: one that replans just
  // before the call at each plan's start, and one that spins (replan_once() before every
  // call: the replan right after its request, held to its start by publish_at_start, and the
  // idle turns consuming the observer's log).
  for (const bool spin : {false, true}) {
  SCOPED_TRACE(spin ? "spinning main loop" : "main loop at the start");
  Fixture f;
  FigureEightSpec spec;
  const FigureEightReference eight(spec, Vector3(0.0, 0.0, 1.0));
  MpcOptions o;
  o.horizon = 40;
  o.latency = 0.002;
  auto inline_mpc = f.make_mpc(eight, o);
  o.execution = MpcExecution::kExternal;
  o.publish_at_start = spin;
  auto coop = f.make_mpc(eight, o);
  DiscretePlant<SlungLoadDiscrete> a(f.plant_model), b(f.plant_model);
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kXP)) += 0.1;
  ASSERT_TRUE(a.reset(0.0, x0).ok());
  ASSERT_TRUE(b.reset(0.0, x0).ok());
  VectorU ua, ub;
  double worst = 0.0;
  std::int64_t replans = 0;
  int requested_at = -100;
  for (int k = 0; k < 1500; ++k) {
    const double t = k * 1e-3;
    // the main loop's turn: the replan ends just before the call at its start t_k + L
    if (spin || k == requested_at + 2) {
      const std::int64_t r0 = coop->stats().replans;
      coop->replan_once();
      replans += coop->stats().replans - r0;
    }
    const std::int64_t before = coop->stats().requests;
    const ControlStatus sa = inline_mpc->control(t, a.state(), f.tr.x, ua);
    const ControlStatus sb = coop->control(t, b.state(), f.tr.x, ub);
    if (coop->stats().requests != before) requested_at = k;
    EXPECT_EQ(sa, sb) << t;
    worst = std::max(worst, (ua - ub).cwiseAbs().maxCoeff());
    ASSERT_TRUE(a.advance(ua, 1e-3).ok());
    ASSERT_TRUE(b.advance(ub, 1e-3).ok());
  }
  EXPECT_EQ(worst, 0.0);
  EXPECT_EQ(replans, 150);
  EXPECT_EQ(coop->stats().replans, inline_mpc->stats().replans);
  EXPECT_EQ(coop->stats().late_plans, 0);
  EXPECT_EQ(coop->stats().plans_received, inline_mpc->stats().plans_received);
  EXPECT_EQ(coop->stats().observer_gaps, 0);
  EXPECT_FALSE(inline_mpc->replan_once());  // kInline: control() replans
  // the observer after every call: an idle turn consumes the rest of the log (nothing to
  // replan); then the same updates in the same order as the inline MPC's
  EXPECT_FALSE(coop->replan_once());
  EXPECT_EQ(coop->disturbance_observer().estimate().payload,
            inline_mpc->disturbance_observer().estimate().payload);
  }
}

TEST(MpcLatency, ABlendedPlanStartsFromTheCommandFlown) {
  // replan_blend = 10 ms: at every call that takes a new plan over the command equals the
  // previous call's (to rounding), and the largest command step of the flight is smaller
  // than without the blend (the replan's step spread over ten calls).
  Fixture f;
  FigureEightSpec spec;
  const FigureEightReference eight(spec, Vector3(0.0, 0.0, 1.0));
  double step[2] = {0.0, 0.0};
  for (const int blend : {0, 1}) {
    MpcOptions o;
    o.horizon = 40;
    o.replan_blend = blend == 1 ? 0.01 : 0.0;
    auto mpc = f.make_mpc(eight, o);
    DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
    VectorX x0 = f.tr.x;
    x0(x_pos(qi::kXP)) += 0.1;
    ASSERT_TRUE(plant.reset(0.0, x0).ok());
    VectorU u, u_prev;
    double at_switch = 0.0;
    int switches = 0;
    for (int k = 0; k < 1000; ++k) {
      const std::int64_t before = mpc->stats().plans_received;
      mpc->control(k * 1e-3, plant.state(), f.tr.x, u);
      if (k > 0 && mpc->stats().plans_received != before) {
        ++switches;
        at_switch = std::max(at_switch, (u - u_prev).cwiseAbs().maxCoeff());
      }
      u_prev = u;
      ASSERT_TRUE(plant.advance(u, 1e-3).ok());
    }
    step[blend] = mpc->stats().max_command_step;
    std::printf("replan_blend %.3f s: %d plan switches, largest step at a switch %.3e rad/s, "
                "largest step %.3f rad/s\n",
                o.replan_blend, switches, at_switch, step[blend]);
    EXPECT_EQ(switches, 99);
    if (blend == 1)
      EXPECT_LT(at_switch, 1e-9);
    else
      EXPECT_GT(at_switch, 1.0);  // without, the switch steps: the check above means something
  }
  EXPECT_LT(step[1], step[0]);
}

TEST(MpcLatency, WithoutItsReplannerTheExternalMpcFliesTheFallback) {
  // kExternal and nobody calls replan_once(): control() never replans (the feedback stays a
  // gain product), the LQR holds the hover, every call says kFallback.
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  MpcOptions o;
  o.horizon = 30;
  o.execution = MpcExecution::kExternal;
  auto mpc = f.make_mpc(hover, o);
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kXP)) += 0.05;
  ASSERT_TRUE(plant.reset(0.0, x0).ok());
  VectorU u;
  for (int k = 0; k < 500; ++k) {
    EXPECT_EQ(mpc->control(k * 1e-3, plant.state(), f.tr.x, u), ControlStatus::kFallback);
    ASSERT_TRUE(plant.advance(u, 1e-3).ok());
  }
  EXPECT_EQ(mpc->stats().replans, 0);
  EXPECT_EQ(mpc->stats().requests, 50);
  EXPECT_FALSE(mpc->has_plan());
  EXPECT_LT(std::abs(plant.state()(x_pos(qi::kXP))), 0.05);  // the LQR pulls it back
  // the replanner's first turn takes the newest request only
  EXPECT_TRUE(mpc->replan_once());
  EXPECT_FALSE(mpc->replan_once());
  EXPECT_EQ(mpc->stats().replans, 1);
}
}  // namespace latency_tests

namespace setup_tests {
using namespace slungload;
using Fixture = slungload::test::MpcFixture;

TEST(MpcSetup, TheFactoryFliesTheMpcBuiltByHand) {
  // make_slung_load_mpc against the suite's own set-up (test/support/mpc_fixture.hpp: the
  // DARE terminal weight from an LQR design at the knot period, the weights, the bounds, the
  // reference, the fallback LQR at 1 ms): the same MPC, so the same commands, to the
  // round-off of the two symmetrisations of the terminal weight.
  Fixture f;
  FigureEightSpec spec;
  const FigureEightReference eight(spec, Vector3(0.0, 0.0, 1.0));
  MpcSetupOptions so;
  so.knot_dt = 0.01;                                       // the fixture's knot model
  so.payload_position_weight = TrackingWeights{}.payload_position;  // and its weights
  so.mpc.horizon = 30;
  MpcSetupStatus st = MpcSetupStatus::kFallbackDesignFailed;
  auto made = make_slung_load_mpc(f.p, f.tr.x, f.tr.u, eight, so, st);
  ASSERT_EQ(st, MpcSetupStatus::kOk) << to_string(st);
  auto by_hand = f.make_mpc(eight, MpcWithFallback<>::mpc_options(so));
  DiscretePlant<SlungLoadDiscrete> a(f.plant_model), b(f.plant_model);
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kYP)) += 0.05;
  ASSERT_TRUE(a.reset(0.0, x0).ok());
  ASSERT_TRUE(b.reset(0.0, x0).ok());
  VectorU ua, ub;
  double worst = 0.0;
  for (int k = 0; k < 500; ++k) {
    const double t = k * 1e-3;
    made->mpc().control(t, a.state(), f.tr.x, ua);
    by_hand->control(t, b.state(), f.tr.x, ub);
    worst = std::max(worst, (ua - ub).cwiseAbs().maxCoeff());
    ASSERT_TRUE(a.advance(ua, 1e-3).ok());
    ASSERT_TRUE(b.advance(ub, 1e-3).ok());
  }
  std::printf("factory against the hand-built MPC: largest command difference %.3e rad/s\n", worst);
  EXPECT_LT(worst, 1e-6);
  EXPECT_GT(made->mpc().stats().replans, 40);
  // its fallback is the fixture's LQR
  EXPECT_LT((made->fallback().gain() - f.lqr.gain()).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(MpcSetup, EachFailureIsNamed) {
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  MpcSetupStatus st = MpcSetupStatus::kOk;
  MpcSetupOptions so;
  so.mpc.horizon = 0;
  (void)make_slung_load_mpc(f.p, f.tr.x, f.tr.u, hover, so, st);
  EXPECT_EQ(st, MpcSetupStatus::kInvalidOptions);
  so = MpcSetupOptions{};
  so.weights.rope_angle = -1.0;
  (void)make_slung_load_mpc(f.p, f.tr.x, f.tr.u, hover, so, st);
  EXPECT_EQ(st, MpcSetupStatus::kInvalidOptions);
  so = MpcSetupOptions{};
  so.knot_dt = std::numeric_limits<double>::quiet_NaN();
  (void)make_slung_load_mpc(f.p, f.tr.x, f.tr.u, hover, so, st);
  EXPECT_EQ(st, MpcSetupStatus::kInvalidOptions);
  so = MpcSetupOptions{};
  VectorX bad = f.tr.x;
  bad(3) = std::numeric_limits<double>::infinity();
  (void)make_slung_load_mpc(f.p, bad, f.tr.u, hover, so, st);
  EXPECT_EQ(st, MpcSetupStatus::kInvalidTrim);
  EXPECT_STREQ(to_string(st), "the trim is not finite");
  so = MpcSetupOptions{};
  so.constraints = true;  // the tension floor and the altitude floor: two functions
  so.constraint_spec.min_payload_altitude = 0.2;
  auto constrained = make_slung_load_mpc(f.p, f.tr.x, f.tr.u, hover, so, st);
  EXPECT_EQ(st, MpcSetupStatus::kOk);
  EXPECT_EQ(constrained->mpc().solver().num_constraints(), 2);
  so = MpcSetupOptions{};
  auto ok = make_slung_load_mpc(f.p, f.tr.x, f.tr.u, hover, so, st);
  EXPECT_EQ(st, MpcSetupStatus::kOk);
  EXPECT_EQ(ok->mpc().options().horizon, 100);  // the README's defaults
  EXPECT_EQ(ok->knot_model().dt(), 0.015);
}
}  // namespace setup_tests
