// The receding-horizon MPC (mpc.hpp): closed loop on the discrete plant against the LQR,
// fallback and recovery, non-finite measurements, and no allocation over 100,000 calls.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <memory>
#include <new>

#include "slungload/closed_loop.hpp"
#include "slungload/discrete_plant.hpp"
#include "slungload/hover.hpp"
#include "slungload/lqr.hpp"
#include "slungload/mpc.hpp"

#include "support/alloc_counter.hpp"


namespace {
using namespace slungload;
using SlMpc = Mpc<SlungLoadDiscrete>;

struct Fixture {
  Params p;
  HoverTrim tr = symmetric_hover_trim(p);
  SlungLoadDiscrete plant_model{p, 1e-3};
  SlungLoadDiscrete knot_model{p, 0.01};
  std::unique_ptr<SlungLoadDareSolver> dare = std::make_unique<SlungLoadDareSolver>();
  SlungLoadLqr lqr;
  MatrixXX Qf;  ///< terminal weight: the DARE solution at the knot period (stabilising)
  Fixture() {
    EXPECT_EQ(design_lqr(lqr, plant_model, tr.x, tr.u, TrackingWeights{}, *dare), DareStatus::kOk);
    SlungLoadLqr knot_lqr;
    EXPECT_EQ(design_lqr(knot_lqr, knot_model, tr.x, tr.u, TrackingWeights{}, *dare), DareStatus::kOk);
    Qf = knot_lqr.dare().P;
    Qf = (0.5 * (Qf + Qf.transpose())).eval();
  }
  std::unique_ptr<SlMpc> make_mpc(const PayloadReference& ref, int horizon = 100) const {
    MpcOptions o;
    o.horizon = horizon;
    auto m = std::make_unique<SlMpc>(knot_model, o);
    const TrackingWeights w;
    EXPECT_TRUE(m->set_weights(state_weight_matrix(w), input_weight_matrix(w), Qf));
    EXPECT_TRUE(m->set_input_bounds(VectorU::Constant(p.rotor_speed_min),
                                    VectorU::Constant(p.rotor_speed_max)));
    m->set_reference(ref, tr.x, tr.u);
    m->set_fallback(&lqr);
    EXPECT_TRUE(m->valid());
    return m;
  }
};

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

TEST(Mpc, NoAllocationOver100000ControlSteps) {
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  auto mpc = f.make_mpc(hover, 20);  // a short horizon keeps the test fast
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kXP)) += 0.3;
  ASSERT_TRUE(plant.reset(0.0, x0).ok());
  VectorU u;
  const long before = g_operator_new_calls.load();
  Eigen::internal::set_is_malloc_allowed(false);
  int not_nominal = 0;
  for (int k = 0; k < 100000; ++k) {
    const ControlStatus s = mpc->control(k * 1e-3, plant.state(), f.tr.x, u);
    not_nominal += nominal(s) ? 0 : 1;
    if (!plant.advance(u, 1e-3).ok()) break;
  }
  Eigen::internal::set_is_malloc_allowed(true);
  EXPECT_EQ(g_operator_new_calls.load() - before, 0);
  EXPECT_EQ(not_nominal, 0);
  EXPECT_EQ(mpc->stats().calls, 100000);
  EXPECT_EQ(mpc->stats().replans, 10000);
  EXPECT_LT(std::abs(plant.state()(x_pos(qi::kXP))), 1e-3);  // settled over the hover point
}

}  // namespace
