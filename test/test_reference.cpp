// References beyond the spiral (reference_paths.hpp): the figure-eight and the cubic spline.
// Oracles independent of the implementation: central finite differences of the position (and
// velocity), peaks measured over a dense sampling, exact reproduction of polynomials the end
// conditions admit, continuity at knots measured from both sides, and a heap-use counter
// around sample().

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <new>
#include <random>
#include <vector>

#include "slungload/reference/reference_paths.hpp"

#include "support/heap_guard.hpp"

namespace slungload {
namespace {

PayloadSample at(const PayloadReference& r, double t) {
  PayloadSample s;
  r.sample(t, s);
  return s;
}

// Central differences: error ~ h^2 |f'''| / 6 plus rounding ~ eps |f| / h. With h = 1e-4 s,
// |p| ~ 5 m and derivatives of order (A Omega^3 ~ 4 m/s^3): ~ 1e-8 + 1e-11: tolerance 1e-6.
constexpr double kFdStep = 1e-4;

void expect_derivatives_match(const PayloadReference& r, double t, double tol) {
  const PayloadSample m = at(r, t - kFdStep), c = at(r, t), p = at(r, t + kFdStep);
  const Vector3 v_fd = (p.position - m.position) / (2.0 * kFdStep);
  const Vector3 a_fd = (p.velocity - m.velocity) / (2.0 * kFdStep);
  const Vector3 a_fd2 = (p.position - 2.0 * c.position + m.position) / (kFdStep * kFdStep);
  EXPECT_LT((v_fd - c.velocity).norm(), tol) << "t = " << t;
  EXPECT_LT((a_fd - c.acceleration).norm(), tol) << "t = " << t;
  // second difference of p: rounding eps |p| / h^2 ~ 1e-7 m/s^2 at |p| ~ 5 m
  EXPECT_LT((a_fd2 - c.acceleration).norm(), 100.0 * tol) << "t = " << t;
}

// ---- figure-eight -------------------------------------------------------------------------

struct Peaks {
  double speed = 0.0, acceleration = 0.0;
};

Peaks measure(const PayloadReference& r, double t0, double t1, int n) {
  Peaks pk;
  for (int i = 0; i <= n; ++i) {
    const PayloadSample s = at(r, t0 + (t1 - t0) * i / n);
    pk.speed = std::max(pk.speed, s.velocity.norm());
    pk.acceleration = std::max(pk.acceleration, s.acceleration.norm());
  }
  return pk;
}

const FigureEightSpec kSpecs[] = {
    {5.0, 8.0, 0.0}, {5.0, 8.0, kPi / 2.0}, {2.0, 3.0, 0.7}, {1.0, 9.81, -1.2}, {8.0, 2.0, 2.5}};

TEST(FigureEight, SteadyStatePeaksEqualTheConfiguredOnes) {
  for (const FigureEightSpec& sp : kSpecs) {
    const FigureEightReference r(sp, Vector3(0.3, -0.2, 1.0));
    ASSERT_TRUE(r.valid());
    const double t0 = r.ramp_time();
    const Peaks pk = measure(r, t0, t0 + r.period(), 200000);
    EXPECT_NEAR(pk.speed / sp.peak_speed, 1.0, 1e-3) << sp.peak_speed;
    EXPECT_NEAR(pk.acceleration / sp.peak_acceleration, 1.0, 1e-3) << sp.peak_acceleration;
    // dense sampling finds the peaks from below: never above the configured value
    EXPECT_LE(pk.speed, sp.peak_speed * (1.0 + 1e-12));
    EXPECT_LE(pk.acceleration, sp.peak_acceleration * (1.0 + 1e-12));
  }
}

TEST(FigureEight, RampNeverExceedsThePeaks) {
  for (const FigureEightSpec& sp : kSpecs) {
    const FigureEightReference r(sp);
    ASSERT_GT(r.ramp_time(), 0.0);
    const Peaks pk = measure(r, 0.0, r.ramp_time(), 200000);
    EXPECT_LE(pk.speed, sp.peak_speed * (1.0 + 1e-9));
    EXPECT_LE(pk.acceleration, sp.peak_acceleration * (1.0 + 1e-9));
  }
}

TEST(FigureEight, StartsAtTheStartPointFromRest) {
  const Vector3 p0(1.0, 2.0, 1.5);
  const FigureEightReference r(FigureEightSpec{}, p0);
  const PayloadSample s = at(r, 0.0);
  EXPECT_EQ(s.position, p0);
  EXPECT_EQ(s.velocity, Vector3::Zero());
  EXPECT_EQ(s.acceleration, Vector3::Zero());
  // and smoothly so: a(t) = O(t^2) (th'' ~ 30 Omega t^2 / T_r^3), v = O(t^3)
  const PayloadSample e = at(r, 1e-3);
  EXPECT_LT(e.acceleration.norm(), 1e-4);
  EXPECT_LT(e.velocity.norm(), 1e-7);
  // before the start: held at rest
  const PayloadSample b = at(r, -1.0);
  EXPECT_EQ(b.position, p0);
  EXPECT_EQ(b.velocity, Vector3::Zero());
}

TEST(FigureEight, DerivativesMatchFiniteDifferences) {
  for (const FigureEightSpec& sp : kSpecs) {
    const FigureEightReference r(sp);
    const double T = r.ramp_time() + 2.0 * r.period();
    for (int i = 1; i < 300; ++i) expect_derivatives_match(r, T * i / 300.0, 1e-5);
  }
}

TEST(FigureEight, AccelerationIsContinuousAtTheRampEnd) {
  const FigureEightReference r;
  const double Tr = r.ramp_time();
  // a is C1 across the ramp end (th'' continuous, th''' bounded), so a jump over 2 d is O(d)
  for (double d : {1e-3, 1e-5, 1e-7}) {
    const Vector3 jump = at(r, Tr + d).acceleration - at(r, Tr - d).acceleration;
    EXPECT_LT(jump.norm(), 50.0 * d) << d;
  }
  // the phase rate reaches Omega with zero slope
  double th, thd, thdd;
  r.phase(Tr - 1e-9, th, thd, thdd);
  EXPECT_NEAR(thd, r.rate(), 1e-9);
  EXPECT_NEAR(thdd, 0.0, 1e-9);
}

TEST(FigureEight, IsPeriodicAfterTheRamp) {
  const FigureEightReference r(FigureEightSpec{4.0, 6.0, 0.3});
  for (int i = 0; i < 50; ++i) {
    const double t = r.ramp_time() + 0.37 * i;
    const PayloadSample a = at(r, t), b = at(r, t + r.period()), c = at(r, t + 3.0 * r.period());
    EXPECT_LT((a.position - b.position).norm(), 1e-9);
    EXPECT_LT((a.velocity - b.velocity).norm(), 1e-9);
    EXPECT_LT((a.acceleration - b.acceleration).norm(), 1e-9);
    EXPECT_LT((a.position - c.position).norm(), 1e-9);
  }
}

TEST(FigureEight, LiesInAHorizontalPlaneWithItsLongAxisAtTheHeading) {
  const Vector3 p0(0.0, 0.0, 1.0);
  for (double h : {0.0, 0.5, kPi / 2.0, -2.0}) {
    const FigureEightReference r(FigureEightSpec{5.0, 8.0, h}, p0);
    const Vector3 el(std::cos(h), std::sin(h), 0.0), es(-std::sin(h), std::cos(h), 0.0);
    double lo_l = 0, hi_l = 0, lo_s = 0, hi_s = 0;
    for (int i = 0; i <= 20000; ++i) {
      const PayloadSample s = at(r, r.ramp_time() + r.period() * i / 20000.0);
      EXPECT_EQ(s.position.z(), 1.0);
      EXPECT_EQ(s.velocity.z(), 0.0);
      const Vector3 d = s.position - p0;
      lo_l = std::min(lo_l, d.dot(el));
      hi_l = std::max(hi_l, d.dot(el));
      lo_s = std::min(lo_s, d.dot(es));
      hi_s = std::max(hi_s, d.dot(es));
    }
    // extent 2A along the long axis, A across it (Gerono: y = (A/2) sin 2th)
    EXPECT_NEAR(hi_l - lo_l, 2.0 * r.amplitude(), 1e-6);
    EXPECT_NEAR(hi_s - lo_s, r.amplitude(), 1e-6);
    EXPECT_NEAR(hi_l + lo_l, 0.0, 1e-6);  // centred on p0
  }
}

TEST(FigureEight, InvalidSpecHoldsTheStartPoint) {
  for (const FigureEightSpec& sp :
       {FigureEightSpec{0.0, 8.0, 0.0}, FigureEightSpec{5.0, -1.0, 0.0},
        FigureEightSpec{NAN, 8.0, 0.0}, FigureEightSpec{5.0, 8.0, INFINITY}}) {
    const FigureEightReference r(sp, Vector3(1.0, 2.0, 3.0));
    EXPECT_FALSE(r.valid());
    const PayloadSample s = at(r, 3.0);
    EXPECT_EQ(s.position, Vector3(1.0, 2.0, 3.0));
    EXPECT_EQ(s.velocity, Vector3::Zero());
    EXPECT_EQ(s.acceleration, Vector3::Zero());
  }
}

// ---- spline -------------------------------------------------------------------------------

// Knots at irregular spacing on [0, T].
std::vector<double> irregular_knots(double T, int n, unsigned seed) {
  std::mt19937 g(seed);
  std::uniform_real_distribution<double> u(0.2, 1.0);
  std::vector<double> t(static_cast<std::size_t>(n), 0.0);
  for (std::size_t i = 1; i < t.size(); ++i) t[i] = t[i - 1] + u(g);
  for (double& v : t) v *= T / t.back();
  t.back() = T;
  return t;
}

// The cubics with zero velocity at t = 0 and t = T: f' = c t (T - t), f = c (T t^2 / 2 - t^3 / 3) + d.
struct RestCubic {
  Vector3 c, d;
  double T;
  Vector3 p(double t) const { return c * (T * t * t / 2.0 - t * t * t / 3.0) + d; }
  Vector3 v(double t) const { return c * (t * (T - t)); }
  Vector3 a(double t) const { return c * (T - 2.0 * t); }
};

TEST(Spline, RestEndsReproduceACubicWithZeroEndVelocityExactly) {
  const RestCubic f{Vector3(0.6, -1.1, 0.25), Vector3(0.0, 0.0, 1.0), 4.0};
  const std::vector<double> t = irregular_knots(f.T, 9, 1u);
  std::vector<Vector3> p;
  for (double ti : t) p.push_back(f.p(ti));
  SplineReference s;
  ASSERT_TRUE(SplineReference::build(t.data(), p.data(), static_cast<int>(t.size()), s).ok());
  for (int i = 0; i <= 1000; ++i) {
    const double ti = f.T * i / 1000.0;
    const PayloadSample q = at(s, ti);
    EXPECT_LT((q.position - f.p(ti)).norm(), 1e-12) << ti;
    EXPECT_LT((q.velocity - f.v(ti)).norm(), 1e-11) << ti;
    if (i > 0 && i < 1000) {
      EXPECT_LT((q.acceleration - f.a(ti)).norm(), 1e-10) << ti;
    }
  }
}

TEST(Spline, NaturalEndsReproduceAStraightLineExactly) {
  const std::vector<double> t = irregular_knots(3.0, 7, 2u);
  const Vector3 p0(0.0, 0.0, 1.0), v(0.5, -0.25, 0.1);
  std::vector<Vector3> p;
  for (double ti : t) p.push_back(p0 + v * ti);
  SplineReference s;
  ASSERT_TRUE(SplineReference::build(t.data(), p.data(), 7, s, SplineEnd::kNatural).ok());
  for (int i = 1; i < 500; ++i) {
    const double ti = 3.0 * i / 500.0;
    const PayloadSample q = at(s, ti);
    EXPECT_LT((q.position - (p0 + v * ti)).norm(), 1e-12);
    EXPECT_LT((q.velocity - v).norm(), 1e-12);
    EXPECT_LT(q.acceleration.norm(), 1e-11);
  }
}

class SplineRandom : public ::testing::TestWithParam<SplineEnd> {
 protected:
  void SetUp() override {
    t_ = irregular_knots(6.0, 13, 3u);
    std::mt19937 g(4u);
    std::normal_distribution<double> n(0.0, 1.0);
    for (std::size_t i = 0; i < t_.size(); ++i) p_.emplace_back(n(g), n(g), 1.0 + 0.3 * n(g));
    p_[0] = Vector3(0.0, 0.0, 1.0);
    ASSERT_TRUE(SplineReference::build(t_.data(), p_.data(), 13, s_, GetParam()).ok());
  }
  std::vector<double> t_;
  std::vector<Vector3> p_;
  SplineReference s_;
};

TEST_P(SplineRandom, InterpolatesThePoints) {
  for (std::size_t i = 0; i < t_.size(); ++i)
    EXPECT_LT((at(s_, t_[i]).position - p_[i]).norm(), 1e-12) << i;
}

TEST_P(SplineRandom, IsC2AtTheKnots) {
  // p, v, a from both sides at t_i -+ d: a C2 function's one-sided values differ by O(d)
  const double d = 1e-9;
  for (std::size_t i = 1; i + 1 < t_.size(); ++i) {
    const PayloadSample l = at(s_, t_[i] - d), r = at(s_, t_[i] + d);
    EXPECT_LT((l.position - r.position).norm(), 1e-6) << i;
    EXPECT_LT((l.velocity - r.velocity).norm(), 1e-6) << i;
    EXPECT_LT((l.acceleration - r.acceleration).norm(), 1e-5) << i;
  }
}

TEST_P(SplineRandom, DerivativesMatchFiniteDifferences) {
  for (std::size_t i = 0; i + 1 < t_.size(); ++i)
    for (double f : {0.25, 0.5, 0.75}) {
      // inside an interval, away from the knots (the third derivative jumps there)
      const double t = t_[i] + f * (t_[i + 1] - t_[i]);
      expect_derivatives_match(s_, t, 1e-5);
    }
}

TEST_P(SplineRandom, EndConditionsHoldAndTheEndsAreHeldAtRest) {
  const double T = t_.back(), d = 1e-9;
  if (GetParam() == SplineEnd::kRest) {
    EXPECT_LT(at(s_, d).velocity.norm(), 1e-6);
    EXPECT_LT(at(s_, T - d).velocity.norm(), 1e-6);
  } else {
    EXPECT_LT(at(s_, d).acceleration.norm(), 1e-6);
    EXPECT_LT(at(s_, T - d).acceleration.norm(), 1e-6);
  }
  for (double t : {-1.0, 0.0}) {
    const PayloadSample q = at(s_, t);
    EXPECT_EQ(q.position, p_.front());
    EXPECT_EQ(q.velocity, Vector3::Zero());
    EXPECT_EQ(q.acceleration, Vector3::Zero());
  }
  for (double t : {T, T + 5.0}) {
    const PayloadSample q = at(s_, t);
    EXPECT_EQ(q.position, p_.back());
    EXPECT_EQ(q.velocity, Vector3::Zero());
    EXPECT_EQ(q.acceleration, Vector3::Zero());
  }
  EXPECT_EQ(s_.duration(), T);
}

TEST_P(SplineRandom, SampleDoesNotTouchTheHeap) {
  PayloadSample q;
  const PayloadReference& r = s_;
  test_support::HeapGuard guard;
  double sum = 0.0;
  for (int i = -10; i < 2000; ++i) {
    r.sample(0.004 * i, q);
    sum += q.position.sum();
  }
  guard.stop();
  EXPECT_EQ(guard.calls().total(), 0) << test_support::heap_guard_route();
  EXPECT_TRUE(std::isfinite(sum));
}

INSTANTIATE_TEST_SUITE_P(Ends, SplineRandom,
                         ::testing::Values(SplineEnd::kRest, SplineEnd::kNatural));

TEST(Spline, BuildNamesTheBadPoint) {
  std::vector<double> t{0.0, 0.5, 1.0, 1.5, 2.0, 2.5};
  std::vector<Vector3> p(6, Vector3(0.0, 0.0, 1.0));
  SplineReference s;
  ASSERT_TRUE(SplineReference::build(t.data(), p.data(), 6, s).ok());
  const double duration = s.duration();

  auto check = [&](const std::vector<double>& tt, const std::vector<Vector3>& pp, int n,
                   SplineStatus st, int index) {
    const SplineCheck c = SplineReference::build(tt.data(), pp.data(), n, s);
    EXPECT_EQ(c.status, st) << to_string(c.status);
    EXPECT_EQ(c.index, index);
    EXPECT_EQ(s.duration(), duration);  // unchanged on failure
  };
  check(t, p, 1, SplineStatus::kTooFewPoints, -1);
  EXPECT_EQ(SplineReference::build(nullptr, p.data(), 6, s).status, SplineStatus::kTooFewPoints);
  {
    auto tt = t;
    tt[3] = NAN;
    check(tt, p, 6, SplineStatus::kNonFinite, 3);
  }
  {
    auto pp = p;
    pp[4].y() = INFINITY;
    check(t, pp, 6, SplineStatus::kNonFinite, 4);
  }
  {
    auto tt = t;
    tt[0] = 0.1;
    check(tt, p, 6, SplineStatus::kFirstTimeNotZero, 0);
  }
  {
    auto tt = t;
    tt[2] = 0.5;  // equal to t_1
    check(tt, p, 6, SplineStatus::kNotIncreasing, 2);
  }
  {
    auto tt = t;
    tt[5] = 1.9;  // below t_4
    check(tt, p, 6, SplineStatus::kNotIncreasing, 5);
  }
}

TEST(Spline, AnUnbuiltSplineHoldsTheOrigin) {
  const SplineReference s;
  EXPECT_TRUE(s.empty());
  const PayloadSample q = at(s, 1.0);
  EXPECT_EQ(q.position, Vector3::Zero());
  EXPECT_EQ(q.velocity, Vector3::Zero());
}

}  // namespace
}  // namespace slungload
