// The receding-horizon MPC (mpc.hpp): closed loop on the discrete plant against the LQR,
// fallback and recovery, non-finite measurements, and no allocation over 100,000 calls.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <memory>
#include <new>
#include <string>
#include <random>

#include "slungload/closed_loop.hpp"
#include "slungload/discrete_plant.hpp"
#include "slungload/disturbance_observer.hpp"
#include "slungload/hover.hpp"
#include "slungload/lqr.hpp"
#include "slungload/mpc.hpp"
#include "slungload/reference_paths.hpp"

#include "support/alloc_counter.hpp"


namespace {
using namespace slungload;
using SlMpc = Mpc<SlungLoadDiscrete>;

std::string fmt(const Vector3& v) {
  char b[96];
  std::snprintf(b, sizeof b, "(%.4f, %.4f, %.4f)", v(0), v(1), v(2));
  return b;
}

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
    return make_mpc(ref, o);
  }
  /// The MPC with options `o`, the stage weights, the terminal weight Qf, the rotor bounds,
  /// the reference from the trim and the LQR fallback.
  std::unique_ptr<SlMpc> make_mpc(const PayloadReference& ref, const MpcOptions& o) const {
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
  Fixture f;
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  double offset[2] = {0.0, 0.0};
  for (int with = 0; with < 2; ++with) {
    MpcOptions o;
    o.horizon = 50;
    o.estimate_disturbance = with == 1;
    auto mpc = f.make_mpc(hover, o);
    ASSERT_TRUE(mpc->valid());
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
    std::printf("estimate %s: mean payload offset over the last second %s (|.| %.4f m), "
                "failed replans %ld\n", with ? "on" : "off", fmt(mean).c_str(), offset[with],
                mpc->stats().failed_replans);
  }
  // Measured: 0.024 m without, 0.004 m with (horizon 50). What remains with the estimate is
  // not the observer's (it converges to 1e-3 N, ObserverConvergesToAKnownConstantForce) but
  // the MPC's cost: the reference states and input reference stay the nominal trim's, so
  // the tilted steady state the force requires costs something and the finite horizon and
  // terminal weight P_inf (cross terms between position and angles) trade a few mm of
  // position for it. A steady-state target selector would remove it (not done).
  EXPECT_GT(offset[0], 0.015);
  EXPECT_LT(offset[1], 0.006);
  EXPECT_LT(offset[1], 0.3 * offset[0]);
}

}  // namespace
