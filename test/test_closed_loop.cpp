// The closed-loop layer: runner (closed_loop.hpp), metrics observer, plan controller, the
// discrete plant, and the controller interface as seen by a flight-stack user.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdint>
#include <limits>
#include <cstdio>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <new>
#include <vector>

#include "slungload/closed_loop/closed_loop.hpp"
#include "slungload/closed_loop/discrete_plant.hpp"
#include "slungload/model/hover.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/control/plan_controller.hpp"
#include "slungload/control/tracking.hpp"

#include "support/heap_guard.hpp"


namespace {
using namespace slungload;

constexpr double kDt = 1e-3;

struct Fixture {
  Params p;
  HoverTrim tr = symmetric_hover_trim(p);
  SlungLoadDiscrete model{p, kDt};
  std::unique_ptr<SlungLoadDareSolver> dare = std::make_unique<SlungLoadDareSolver>();
  SlungLoadLqr lqr;
  Fixture() { EXPECT_EQ(design_lqr(lqr, model, tr.x, tr.u, TrackingWeights{}, *dare), DareStatus::kOk); }
};

/// Stores every record (the independent recomputation of the metrics).
struct Recorder final : ClosedLoopObserver {
  std::vector<double> t, err2, tmin;
  std::vector<VectorX> x;
  std::vector<VectorU> u;
  std::vector<ControlStatus> status;
  int starts = 0, finishes = 0;
  ClosedLoopStatus final_status = ClosedLoopStatus::kInvalidInput;
  void on_start(const ClosedLoopRunInfo&) override { ++starts; }
  bool on_step(const StepRecord& r) override {
    t.push_back(r.t);
    Vector3 e;
    for (int j = 0; j < 3; ++j) e(j) = (*r.x)(x_pos(j)) - r.ref->position(j);
    err2.push_back(e.squaredNorm());
    tmin.push_back(std::min(r.tensions(0), r.tensions(1)));
    x.push_back(*r.x);
    u.push_back(*r.u);
    status.push_back(r.status);
    return true;
  }
  void on_finish(ClosedLoopStatus s) override {
    ++finishes;
    final_status = s;
  }
};

TEST(ClosedLoop, LqrHoverRecoversAndMetricsMatchARecomputation) {
  Fixture f;
  DiscretePlant<SlungLoadDiscrete> plant(f.model);
  const HoverReference ref(Vector3(0.0, 0.0, 1.0));
  VectorX x0 = f.tr.x;
  x0(x_pos(qi::kXP)) += 0.2;
  x0(x_pos(qi::kZP)) -= 0.1;
  ClosedLoopOptions o;
  o.duration = 3.0;
  o.dt = kDt;
  MetricsObserver metrics(1.0);
  Recorder rec;
  const auto res = run_closed_loop(plant, f.lqr, ref, f.tr.x, x0, f.tr.u, o, {&metrics, &rec});
  ASSERT_EQ(res.status, ClosedLoopStatus::kCompleted);
  EXPECT_EQ(res.steps_flown, 3000);
  EXPECT_NEAR(res.t_end, 3.0, 1e-12);
  ASSERT_EQ(rec.t.size(), 3001u);  // K + 1 records
  EXPECT_EQ(rec.starts, 1);
  EXPECT_EQ(rec.finishes, 1);
  EXPECT_EQ(rec.final_status, ClosedLoopStatus::kCompleted);
  // the runner's records follow the plant: x_{k+1} = model.step applied to (x_k, u_k)
  VectorX xn;
  for (std::size_t k : {std::size_t{0}, std::size_t{1}, std::size_t{1500}}) {
    f.model.step(rec.x[k], rec.u[k], xn);
    EXPECT_LE((xn - rec.x[k + 1]).lpNorm<Eigen::Infinity>(), 1e-15);
  }
  // the final record repeats the last command (no control call)
  EXPECT_EQ(rec.u[3000], rec.u[2999]);
  // recomputation of the metrics from the stored records
  double se = 0.0, se_win = 0.0, emax = 0.0, tmin = 1e300;
  int n_win = 0;
  for (std::size_t k = 0; k < rec.t.size(); ++k) {
    se += rec.err2[k];
    emax = std::max(emax, std::sqrt(rec.err2[k]));
    tmin = std::min(tmin, rec.tmin[k]);
    if (rec.t[k] >= 2.0 - 1e-12) {
      se_win += rec.err2[k];
      ++n_win;
    }
  }
  const ClosedLoopMetrics& m = metrics.metrics();
  EXPECT_EQ(m.records, 3001);
  EXPECT_EQ(m.control_steps, 3000);
  EXPECT_DOUBLE_EQ(m.rms_error_m, std::sqrt(se / 3001.0));
  EXPECT_DOUBLE_EQ(m.max_error_m, emax);
  EXPECT_EQ(n_win, 1001);
  EXPECT_DOUBLE_EQ(m.final_rms_error_m, std::sqrt(se_win / n_win));
  EXPECT_DOUBLE_EQ(m.min_tension_n, tmin);
  EXPECT_NEAR(m.max_error_m, std::hypot(0.2, 0.1), 1e-12);  // the initial offset
  // the LQR brings the payload back: the last second's error is far below the offset
  EXPECT_LT(m.final_rms_error_m, 0.02);
  EXPECT_EQ(m.fallback_steps, 0);
  EXPECT_EQ(m.failed_steps, 0);
  // hover with an offset: tensions stay near the hover value m_P g / sqrt(2)
  EXPECT_GT(m.min_tension_n, 0.5 * f.tr.tensions(0));
}

/// A clock that advances 1 us per call to now(): every control call then takes exactly 1 us
/// (two calls), so the step-time statistics are known exactly.
struct FakeClock {
  using duration = std::chrono::nanoseconds;
  using rep = duration::rep;
  using period = duration::period;
  using time_point = std::chrono::time_point<FakeClock>;
  [[maybe_unused]] static constexpr bool is_steady = true;  // the Clock requirements
  static long ticks;
  static time_point now() noexcept { return time_point(duration(1000 * ticks++)); }
};
long FakeClock::ticks = 0;

/// Controller whose call pattern drives the fake clock: call k takes (k % 100) + 1 us.
struct TimedController {
  const SlungLoadLqr* lqr;
  int calls = 0;
  ControlStatus control(double t, const VectorX& x, const VectorX& r, VectorU& u) {
    FakeClock::ticks += calls % 100;  // extra microseconds inside the timed region
    ++calls;
    return lqr->control(t, x, r, u);
  }
};

TEST(ClosedLoop, StepTimeStatisticsAreExactQuantiles) {
  Fixture f;
  DiscretePlant<SlungLoadDiscrete> plant(f.model);
  const HoverReference ref(Vector3(0.0, 0.0, 1.0));
  TimedController c{&f.lqr};
  ClosedLoopOptions o;
  o.duration = 1.0;  // 1000 calls: times 1..100 us, each value 10 times
  MetricsObserver m;
  ASSERT_TRUE(run_closed_loop<FakeClock>(plant, c, ref, f.tr.x, f.tr.x, f.tr.u, o, {&m}).ok());
  EXPECT_DOUBLE_EQ(m.metrics().step_time_us_max, 100.0);
  EXPECT_DOUBLE_EQ(m.metrics().step_time_us_mean, 50.5);
  EXPECT_DOUBLE_EQ(m.metrics().step_time_us_median, 51.0);  // nearest rank: sorted[500]
  EXPECT_DOUBLE_EQ(m.metrics().step_time_us_p99, 100.0);    // sorted[990]
}

/// A plant that fails at a given step (a flight stack's simulator would report its own).
struct FailingPlant {
  struct Report {
    bool good = true;
    int step = -1;
    bool ok() const { return good; }
  };
  DiscretePlant<SlungLoadDiscrete> inner;
  int fail_at;
  int advances = 0;
  Report reset(double t0, const VectorX& x0) { return Report{inner.reset(t0, x0).ok(), 0}; }
  Report advance(const VectorU& u, double dt) {
    if (advances == fail_at) return Report{false, advances};
    ++advances;
    return Report{inner.advance(u, dt).ok(), advances};
  }
  const VectorX& state() const { return inner.state(); }
  const Params& params() const { return inner.params(); }
};

TEST(ClosedLoop, PlantFailureStopsTheRunAndIsReported) {
  Fixture f;
  FailingPlant plant{DiscretePlant<SlungLoadDiscrete>(f.model), 37};
  const HoverReference ref(Vector3(0.0, 0.0, 1.0));
  ClosedLoopOptions o;
  o.duration = 0.1;
  Recorder rec;
  const auto res = run_closed_loop(plant, f.lqr, ref, f.tr.x, f.tr.x, f.tr.u, o, {&rec});
  EXPECT_EQ(res.status, ClosedLoopStatus::kPlantFailed);
  EXPECT_EQ(res.steps_flown, 37);
  EXPECT_FALSE(res.plant_report.ok());
  EXPECT_EQ(res.plant_report.step, 37);
  EXPECT_EQ(rec.final_status, ClosedLoopStatus::kPlantFailed);
  EXPECT_EQ(rec.t.size(), 38u);
}

struct NanController {
  int calls = 0;
  ControlStatus control(double, const VectorX&, const VectorX&, VectorU& u) {
    ++calls;
    u.setConstant(calls > 5 ? std::nan("") : 700.0);
    return ControlStatus::kOk;
  }
};

TEST(ClosedLoop, ANonFiniteCommandIsNeverFlown) {
  Fixture f;
  FailingPlant plant{DiscretePlant<SlungLoadDiscrete>(f.model), 1 << 30};
  const HoverReference ref(Vector3(0.0, 0.0, 1.0));
  NanController c;
  ClosedLoopOptions o;
  o.duration = 0.1;
  const auto res = run_closed_loop(plant, c, ref, f.tr.x, f.tr.x, f.tr.u, o);
  EXPECT_EQ(res.status, ClosedLoopStatus::kNonFiniteCommand);
  EXPECT_EQ(plant.advances, 5);
  EXPECT_TRUE(plant.state().allFinite());
}

TEST(ClosedLoop, InvalidOptionsAndStates) {
  Fixture f;
  DiscretePlant<SlungLoadDiscrete> plant(f.model);
  const HoverReference ref(Vector3(0.0, 0.0, 1.0));
  ClosedLoopOptions o;
  o.duration = 0.1;
  o.dt = 0.0;
  EXPECT_EQ(run_closed_loop(plant, f.lqr, ref, f.tr.x, f.tr.x, f.tr.u, o).status,
            ClosedLoopStatus::kInvalidInput);
  o.dt = 0.03;  // 0.1 is not a whole number of periods
  EXPECT_EQ(run_closed_loop(plant, f.lqr, ref, f.tr.x, f.tr.x, f.tr.u, o).status,
            ClosedLoopStatus::kInvalidInput);
  o.dt = kDt;
  VectorX bad = f.tr.x;
  bad(5) = std::nan("");
  EXPECT_EQ(run_closed_loop(plant, f.lqr, ref, f.tr.x, bad, f.tr.u, o).status,
            ClosedLoopStatus::kInvalidInput);
  // a singular initial state is the plant's to refuse
  VectorX sing = f.tr.x;
  sing(x_pos(qi::kBeta1)) = kPi / 2.0;
  const auto res = run_closed_loop(plant, f.lqr, ref, f.tr.x, sing, f.tr.u, o);
  EXPECT_EQ(res.status, ClosedLoopStatus::kPlantFailed);
  EXPECT_EQ(res.plant_report.status, StateStatus::kRopeSingular);
}

struct StopAt final : ClosedLoopObserver {
  int k_stop;
  explicit StopAt(int k) : k_stop(k) {}
  bool on_step(const StepRecord& r) override { return r.k < k_stop; }
};

TEST(ClosedLoop, AnObserverCanStopTheRun) {
  Fixture f;
  DiscretePlant<SlungLoadDiscrete> plant(f.model);
  const HoverReference ref(Vector3(0.0, 0.0, 1.0));
  ClosedLoopOptions o;
  o.duration = 0.1;
  StopAt stop(10);
  const auto res = run_closed_loop(plant, f.lqr, ref, f.tr.x, f.tr.x, f.tr.u, o, {&stop});
  EXPECT_EQ(res.status, ClosedLoopStatus::kAborted);
  EXPECT_EQ(res.steps_flown, 10);
}

TEST(ClosedLoop, ReferenceIsSampledFromTheRunStart) {
  // t0 = 5 s: the spiral must still start at its own t = 0 (no jump at the first record).
  Fixture f;
  DiscretePlant<SlungLoadDiscrete> plant(f.model);
  const SpiralReference ref;
  ClosedLoopOptions o;
  o.t0 = 5.0;
  o.duration = 0.05;
  Recorder rec;
  ASSERT_TRUE(run_closed_loop(plant, f.lqr, ref, f.tr.x, f.tr.x, f.tr.u, o, {&rec}).ok());
  EXPECT_DOUBLE_EQ(rec.t.front(), 5.0);
  EXPECT_LE(rec.err2.front(), 1e-30);  // x0 = trim at (0, 0, 1) = spiral(0)
}

TEST(ClosedLoop, RunnerDoesNotAllocatePerStep) {
  // Allocations of a whole run (MetricsObserver reserves its step-time buffer in on_start)
  // must not depend on the number of steps.
  Fixture f;
  const SpiralReference ref;
  auto count = [&](double duration) {
    DiscretePlant<SlungLoadDiscrete> plant(f.model);
    MetricsObserver m;
    ClosedLoopOptions o;
    o.duration = duration;
    test_support::HeapGuard guard;
    const bool ok = run_closed_loop(plant, f.lqr, ref, f.tr.x, f.tr.x, f.tr.u, o, {&m}).ok();
    guard.stop();
    EXPECT_TRUE(ok);
    return guard.calls().allocations;
  };
  const std::int64_t a = count(0.1), b = count(2.0);
  EXPECT_EQ(a, b);
  EXPECT_LE(b, 1);  // the step-time buffer
}


// ---- the README's example, verbatim: a flight-stack user's own plant -------------------------
// Your simulator (or a hardware-in-the-loop bridge): reset / advance / state / params.
struct MyPlant {
  struct Report {
    bool good = true;
    bool ok() const { return good; }
  };
  DiscretePlant<SlungLoadDiscrete> sim;  // here: the library's discrete model
  Report reset(double t0, const VectorX& x0) { return {sim.reset(t0, x0).ok()}; }
  Report advance(const VectorU& u, double dt) { return {sim.advance(u, dt).ok()}; }
  const VectorX& state() const { return sim.state(); }
  const Params& params() const { return sim.params(); }
};

TEST(ClosedLoop, ReadmeExampleUserPlant) {
  const Params p;
  const HoverTrim trim = symmetric_hover_trim(p);  // or trim::solve_trim (Ipopt)
  const SlungLoadDiscrete model(p, 1e-3);
  auto dare = std::make_unique<SlungLoadDareSolver>();
  SlungLoadLqr lqr;
  ASSERT_EQ(design_lqr(lqr, model, trim.x, trim.u, TrackingWeights{}, *dare), DareStatus::kOk);
  MyPlant plant{DiscretePlant<SlungLoadDiscrete>(model)};
  const SpiralReference spiral;
  ClosedLoopOptions opt;
  opt.duration = 10.0;
  opt.dt = 1e-3;
  MetricsObserver metrics;
  const auto result = run_closed_loop(plant, lqr, spiral, trim.x, trim.x, trim.u, opt, {&metrics});
  std::printf("%s, rms error %.4f m\n", to_string(result.status), metrics.metrics().rms_error_m);
  EXPECT_TRUE(result.ok());
  // the spiral moves at 0.2-0.6 m/s over these 10 s; a hover LQR without feed-forward lags it
  // by centimetres, never by more than the spiral's own radius (2 m at 10 s)
  EXPECT_LT(metrics.metrics().rms_error_m, 0.1);
  EXPECT_GT(metrics.metrics().rms_error_m, 0.0);
}

// ---- the plan controller ----------------------------------------------------------------------
using Solver = Ilqr<SlungLoadDiscrete>;

/// An iLQR of N knots on the spiral from the trim controls (Q = Qf, R, rotor bounds); null
/// when a set-up call is refused.
std::unique_ptr<Solver> spiral_plan_solver(const Fixture& f, int N) {
  auto s = std::make_unique<Solver>(f.model, N);
  const TrackingWeights w;
  static const SpiralReference ref;
  if (!s->set_weights(state_weight_matrix(w), input_weight_matrix(w), state_weight_matrix(w)) ||
      !s->set_input_bounds(VectorU::Constant(f.p.rotor_speed_min),
                           VectorU::Constant(f.p.rotor_speed_max)) ||
      !set_tracking_reference(*s, ref, f.tr.x, f.tr.u, 0.0, kDt))
    return nullptr;
  s->set_controls(f.tr.u);
  return s;
}

TEST(PlanController, FliesAConvergedPlanAndRefusesAFailedOne) {
  Fixture f;
  constexpr int N = 300;
  auto s = spiral_plan_solver(f, N);
  ASSERT_TRUE(s);
  PlanController<Solver> pc(f.tr.u);
  VectorU u;
  EXPECT_EQ(pc.control(0.0, f.tr.x, f.tr.x, u), ControlStatus::kFailed);  // not armed
  EXPECT_EQ(u, f.tr.u);
  EXPECT_FALSE(pc.arm(*s, 0.0, kDt));  // not solved yet
  ASSERT_EQ(s->solve(f.tr.x), IlqrStatus::kConverged);
  ASSERT_TRUE(pc.arm(*s, 0.0, kDt));
  // on the plan, the law returns u*_t exactly; the knot is the one whose period contains t
  for (int k : {0, 1, 150, N - 1}) {
    const double t = k * kDt;
    EXPECT_EQ(pc.control(t, s->state(k), f.tr.x, u), ControlStatus::kOk);
    EXPECT_LE((u - s->control(k)).lpNorm<Eigen::Infinity>(), 1e-12) << k;
    EXPECT_EQ(pc.control(t + 0.6 * kDt, s->state(k), f.tr.x, u), ControlStatus::kOk);
    EXPECT_LE((u - s->control(k)).lpNorm<Eigen::Infinity>(), 1e-12) << k;
  }
  // off the plan: u* + K (x - x*), with the sign convention of controller.hpp
  VectorX x = s->state(100);
  x(x_pos(qi::kZP)) -= 0.01;
  ASSERT_EQ(pc.control(0.1, x, f.tr.x, u), ControlStatus::kOk);
  const VectorU expect = s->control(100) + s->gain(100) * (x - s->state(100));
  EXPECT_LE((u - expect).lpNorm<Eigen::Infinity>(), 1e-9);
  EXPECT_GT((u - s->control(100)).sum(), 0.0);  // payload too low: more total thrust
  // past the end: the last knot's law, flagged as a fallback
  EXPECT_EQ(pc.control(N * kDt + 1.0, s->state(N - 1), f.tr.x, u), ControlStatus::kFallback);
  EXPECT_TRUE(u.allFinite());
  // a non-finite measurement: the plan's open-loop command, a fallback
  x(3) = std::nan("");
  EXPECT_EQ(pc.control(0.1, x, f.tr.x, u), ControlStatus::kFallback);
  EXPECT_EQ(u, s->control(100));
  // a large error saturates: kLimited, inside the bounds
  x = s->state(100);
  x(x_pos(qi::kZP)) -= 50.0;
  EXPECT_EQ(pc.control(0.1, x, f.tr.x, u), ControlStatus::kLimited);
  EXPECT_LE(u.maxCoeff(), f.p.rotor_speed_max);
  // an iteration-limited plan is flown only when accepted
  IlqrOptions o;
  o.max_iterations = 1;
  ASSERT_TRUE(s->set_options(o));
  s->set_controls(f.tr.u);
  ASSERT_EQ(s->solve(f.tr.x), IlqrStatus::kIterationLimit);
  EXPECT_TRUE(pc.arm(*s, 0.0, kDt, true));
  EXPECT_FALSE(pc.arm(*s, 0.0, kDt, false));
  EXPECT_EQ(pc.control(0.0, f.tr.x, f.tr.x, u), ControlStatus::kFailed);
}


TEST(PlanController, RefusesAPlanThatItsSolverChangedAfterArm) {
  // The controller holds the solver, not a copy: a later solve() (here one failing halfway,
  // in the backward pass, at a negative terminal weight) or set_control changes x*, u*, K
  // under it. It must notice (the solver's revision()) and refuse the plan (kFailed, the safe
  // command) until it is armed again.
  Fixture f;
  constexpr int N = 100;
  auto s = spiral_plan_solver(f, N);
  ASSERT_TRUE(s);
  const TrackingWeights w;
  ASSERT_EQ(s->solve(f.tr.x), IlqrStatus::kConverged);
  PlanController<Solver> pc(f.tr.u);
  ASSERT_TRUE(pc.arm(*s, 0.0, kDt));
  VectorU u;
  EXPECT_TRUE(nominal(pc.control(0.01, s->state(10), f.tr.x, u)));
  // a second solve that fails in its backward pass: the plan's gains are half overwritten
  IlqrOptions o;
  o.mu_max = 1e-6;
  ASSERT_TRUE(s->set_options(o));
  ASSERT_TRUE(s->set_weights(state_weight_matrix(w), input_weight_matrix(w),
                             -1e6 * MatrixXX::Identity()));
  const IlqrStatus st = s->solve(f.tr.x);
  EXPECT_EQ(st, IlqrStatus::kBackwardPassFailed) << to_string(st);
  EXPECT_FALSE(pc.armed());
  EXPECT_EQ(pc.control(0.01, s->state(10), f.tr.x, u), ControlStatus::kFailed);
  EXPECT_EQ(u, f.tr.u);
  EXPECT_FALSE(pc.arm(*s, 0.0, kDt));  // and the failed solve cannot be armed
  // a good solve, armed again, then a set_control: refused again
  ASSERT_TRUE(s->set_weights(state_weight_matrix(w), input_weight_matrix(w), state_weight_matrix(w)));
  ASSERT_TRUE(s->set_options(IlqrOptions{}));
  ASSERT_EQ(s->solve(f.tr.x), IlqrStatus::kConverged);
  ASSERT_TRUE(pc.arm(*s, 0.0, kDt));
  EXPECT_TRUE(nominal(pc.control(0.01, s->state(10), f.tr.x, u)));
  ASSERT_TRUE(s->set_control(3, f.tr.u));
  EXPECT_EQ(pc.control(0.01, s->state(10), f.tr.x, u), ControlStatus::kFailed);
}

TEST(PlanController, TheFailedCommandIsFiniteAndInsideTheBounds) {
  // Not armed: u = u_safe clamped to the bounds given at construction (a non-finite entry of
  // u_safe becomes the point of the bounds nearest 0); armed once, the plan's bounds.
  Fixture f;
  VectorU u_safe = VectorU::Constant(2000.0);  // above the 1200 rad/s bound
  u_safe(3) = std::numeric_limits<double>::quiet_NaN();
  const VectorU lo = VectorU::Constant(100.0), hi = VectorU::Constant(1200.0);
  PlanController<Solver> pc(u_safe, lo, hi);
  VectorU u;
  EXPECT_EQ(pc.control(0.0, f.tr.x, f.tr.x, u), ControlStatus::kFailed);
  for (int i = 0; i < kNu; ++i) EXPECT_EQ(u(i), i == 3 ? 100.0 : 1200.0) << i;
  PlanController<Solver> unbounded(u_safe);  // no bounds known: finite at least
  EXPECT_EQ(unbounded.control(0.0, f.tr.x, f.tr.x, u), ControlStatus::kFailed);
  EXPECT_TRUE(u.allFinite());
}

TEST(ClampToBounds, ANonFiniteEntryBecomesTheBoundNearestZero) {
  // The interface's last line of defence (controller.hpp): NaN and +-inf never survive.
  VectorU u = VectorU::Constant(500.0);
  u(0) = std::numeric_limits<double>::quiet_NaN();
  u(1) = std::numeric_limits<double>::infinity();
  u(2) = -std::numeric_limits<double>::infinity();
  u(3) = 1e9;
  VectorU lo = VectorU::Constant(100.0), hi = VectorU::Constant(1200.0);
  lo(1) = -std::numeric_limits<double>::infinity();  // 0 is inside [-inf, 1200]
  EXPECT_TRUE(clamp_to_bounds(u, lo, hi));
  EXPECT_EQ(u(0), 100.0);
  EXPECT_EQ(u(1), 0.0);
  EXPECT_EQ(u(2), 100.0);
  EXPECT_EQ(u(3), 1200.0);
  for (int i = 4; i < kNu; ++i) EXPECT_EQ(u(i), 500.0);
  VectorU v = VectorU::Constant(500.0);
  EXPECT_FALSE(clamp_to_bounds(v, lo, hi));
}


TEST(WrapAngle, InRangeInConstantTimeForEveryInput) {
  // (-pi, pi], and a huge finite input costs what a small one does (a loop of 2 pi steps
  // would never end at 1e300, where 2 pi is below the spacing of doubles).
  for (double d : {0.0, 1e-20, kPi, -kPi, 3.0 * kPi, -3.0 * kPi, 7.5, -7.5, 1e6, 1e300, -1e300,
                   std::numeric_limits<double>::max(), -std::numeric_limits<double>::max()}) {
    const double w = wrap_angle(d);
    EXPECT_GT(w, -kPi) << d;
    EXPECT_LE(w, kPi) << d;
    if (std::abs(d) < 1e6) {  // the same angle: d - w is a whole number of turns
      const double turns = (d - w) / (2.0 * kPi);
      EXPECT_NEAR(turns, std::round(turns), 1e-9) << d;
    }
  }
  EXPECT_EQ(wrap_angle(-kPi), kPi);
  EXPECT_TRUE(std::isnan(wrap_angle(std::nan(""))));
  EXPECT_EQ(wrap_angle(std::numeric_limits<double>::infinity()),
            std::numeric_limits<double>::infinity());
  const float f = wrap_angle(1e30f);
  EXPECT_GT(f, -static_cast<float>(kPi));
  EXPECT_LE(f, static_cast<float>(kPi));
}

}  // namespace
