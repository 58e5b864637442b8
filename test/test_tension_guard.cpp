// The rope-tension guard (control/tension_guard.hpp) against oracles of its own:
//  * its premise, checked on the model: at random states the tensions are affine in a
//    collective addition d to one quadrotor's squared rotor speeds (T(2d) - T(0) = 2 (T(d) -
//    T(0)) to round-off), and the addition leaves that quadrotor's rotor torque and hub
//    forces unchanged (rotor_wrench_body);
//  * a guarded command's tensions, recomputed here from model.hpp at the measured state, are
//    at the floor where the guard acted on one rope (the smallest addition) and at or above
//    it where it acted on both; the rotors stay within their bounds, and a full upper bound
//    is respected at the price of the floor;
//  * a command whose tensions are above the floor, or a guard that is off, is left bit for
//    bit as it was;
//  * in the MPC (MpcOptions::tension_guard) every command of a short hover flight with a
//    floor above the hover tension has its ropes at the floor, without a heap call, and the
//    calls are counted; with the guard off nothing is.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include "slungload/control/tension_guard.hpp"
#include "slungload/model/hover.hpp"
#include "slungload/model/model.hpp"
#include "support/fixtures.hpp"
#include "support/heap_guard.hpp"
#include "support/mpc_fixture.hpp"

namespace {
using namespace slungload;
using Vec2 = Eigen::Matrix<double, 2, 1>;

Vec2 tensions_at(const Params& p, const VectorX& x, const VectorU& u) {
  VectorQ q, qd, qdd;
  split_state<VectorX, double>(x, q, qd);
  Vec2 T;
  accelerations_and_tensions<double>(p, q, qd, u, qdd, T);
  return T;
}

// A random state near hover: angles within +-0.4 rad, rates within +-1.5 (m or rad)/s,
// rotor speeds 300..900 rad/s.
void random_point(std::mt19937& rng, VectorX& x, VectorU& u) {
  std::uniform_real_distribution<double> ang(-0.4, 0.4), rate(-1.5, 1.5), w(300.0, 900.0);
  const VectorX xh = fixtures::hover_configuration();
  for (int i = 0; i < kNq; ++i) {
    x(x_pos(i)) = xh(x_pos(i)) + ang(rng);
    x(x_vel(i)) = rate(rng);
  }
  for (int j = 0; j < kNu; ++j) u(j) = w(rng);
}

VectorU with_collective(const VectorU& u, int k, double d) {
  VectorU v = u;
  for (int j = 0; j < kRotorsPerQuad; ++j) {
    const int i = u_rotor(k, j);
    v(i) = std::sqrt(u(i) * u(i) + d);
  }
  return v;
}

TEST(TensionGuard, TensionIsAffineInACollectiveAdditionThatKeepsTheTorque) {
  std::mt19937 rng(21);
  for (RotorDragModel drag : {RotorDragModel::kPaperHubForces, RotorDragModel::kPureYawTorque}) {
    Params p;
    p.drag_model = drag;
    for (int trial = 0; trial < 50; ++trial) {
      VectorX x;
      VectorU u;
      random_point(rng, x, u);
      const Vec2 T0 = tensions_at(p, x, u);
      for (int k = 0; k < kNumQuads; ++k) {
        const double d = 2e4;
        const Vec2 d1 = tensions_at(p, x, with_collective(u, k, d)) - T0;
        const Vec2 d2 = tensions_at(p, x, with_collective(u, k, 2.0 * d)) - T0;
        EXPECT_LT((d2 - 2.0 * d1).norm(), 1e-9 * (1.0 + d2.norm())) << trial << " " << k;
        Vec3<double> f0, t0, f1, t1;
        rotor_wrench_body<double>(p, k, u, f0, t0);
        rotor_wrench_body<double>(p, k, with_collective(u, k, d), f1, t1);
        EXPECT_LT((t1 - t0).norm(), 1e-12 * (1.0 + t0.norm()));
        EXPECT_LT(std::abs(f1(0) - f0(0)) + std::abs(f1(1) - f0(1)), 1e-12 * (1.0 + f0.norm()));
        EXPECT_NEAR(f1(2) - f0(2), 4.0 * p.k_thrust * d, 1e-9);
      }
    }
  }
}

TEST(TensionGuard, AGuardedCommandHasItsRopesAtTheFloorWithinTheBounds) {
  const Params p;
  std::mt19937 rng(5);
  const VectorU lo = VectorU::Constant(p.rotor_speed_min), hi = VectorU::Constant(p.rotor_speed_max);
  int acted = 0, one_rope = 0, both = 0, bounded = 0;
  for (int trial = 0; trial < 400; ++trial) {
    VectorX x;
    VectorU u;
    random_point(rng, x, u);
    const Vec2 T0 = tensions_at(p, x, u);
    const double floor = T0.minCoeff() + 0.3;  // at least one rope below it
    const TensionGuard<double> g(p, floor);
    Vec2 Tg;
    g.tensions(x, u, Tg);  // what the guard sees is the model's tension
    EXPECT_EQ(Tg, T0);
    VectorU v = u;
    const TensionGuardResult r = g.apply(x, v, lo, hi);
    EXPECT_NEAR(r.tension_min, T0.minCoeff(), 1e-12);
    EXPECT_TRUE((v.array() >= lo.array()).all() && (v.array() <= hi.array()).all());
    // the two columns of dT/dd, here by the oracle above (affine: one difference each)
    Eigen::Matrix<double, 2, 2> G;
    for (int k = 0; k < kNumQuads; ++k)
      G.col(k) = (tensions_at(p, x, with_collective(u, k, 1e4)) - T0) / 1e4;
    const bool pulls = G(0, 0) > 0.0 && G(1, 1) > 0.0;
    if (!r.acted) {
      EXPECT_EQ(v, u);
      continue;
    }
    ++acted;
    // only collective additions: every rotor of a quadrotor gained the same w = omega^2
    for (int k = 0; k < kNumQuads; ++k) {
      const double d0 = v(u_rotor(k, 0)) * v(u_rotor(k, 0)) - u(u_rotor(k, 0)) * u(u_rotor(k, 0));
      EXPECT_GE(d0, -1e-9);
      for (int j = 1; j < kRotorsPerQuad; ++j) {
        const int i = u_rotor(k, j);
        EXPECT_NEAR(v(i) * v(i) - u(i) * u(i), d0, 1e-6 * (1.0 + d0));
      }
    }
    if (!pulls) continue;
    const Vec2 T1 = tensions_at(p, x, v);
    // a quadrotor whose addition stopped at a rotor's upper bound: the bound wins (below)
    const bool at_top = ((hi - v).array() <= 1e-9 * hi.array()).any();
    if (at_top) {
      ++bounded;
      Eigen::Index lowest = 0;
      T0.minCoeff(&lowest);
      EXPECT_GT(T1(lowest), T0(lowest)) << trial;  // the slacker rope gained all the same
      continue;
    }
    EXPECT_GE(T1.minCoeff(), floor - 1e-8) << trial;
    const bool changed0 = v.segment<4>(0) != u.segment<4>(0);
    const bool changed1 = v.segment<4>(4) != u.segment<4>(4);
    if (changed0 != changed1) {  // one quadrotor raised: its rope exactly at the floor
      ++one_rope;
      EXPECT_NEAR(T1(changed0 ? 0 : 1), floor, 1e-8) << trial;
    } else {
      ++both;
    }
  }
  std::printf("acted %d: one quadrotor %d, both %d, at a rotor's bound %d\n", acted, one_rope,
              both, bounded);
  EXPECT_GT(acted, 100);
  EXPECT_GT(one_rope, 20);
  EXPECT_GT(both, 5);
}

TEST(TensionGuard, TheUpperBoundWinsOverTheFloor) {
  const Params p;
  const HoverTrim tr = symmetric_hover_trim(p);
  const VectorU lo = VectorU::Constant(p.rotor_speed_min);
  const VectorU hi = tr.u.array() + 5.0;  // 5 rad/s of room above hover
  const TensionGuard<double> g(p, 3.0);   // far above the hover tension (1.39 N)
  VectorU v = tr.u;
  EXPECT_TRUE(g.apply(tr.x, v, lo, hi).acted);
  EXPECT_TRUE((v.array() <= hi.array()).all());
  EXPECT_LT(tensions_at(p, tr.x, v).maxCoeff(), 3.0);
  EXPECT_GT(tensions_at(p, tr.x, v).minCoeff(), tensions_at(p, tr.x, tr.u).minCoeff());
}

TEST(TensionGuard, ACommandAboveTheFloorOrAGuardOffIsUntouched) {
  const Params p;
  const HoverTrim tr = symmetric_hover_trim(p);
  const VectorU lo = VectorU::Constant(p.rotor_speed_min), hi = VectorU::Constant(p.rotor_speed_max);
  for (double floor : {0.0, 0.4, 1.3}) {  // hover tension 1.39 N
    const TensionGuard<double> g(p, floor);
    VectorU v = tr.u;
    EXPECT_FALSE(g.apply(tr.x, v, lo, hi).acted) << floor;
    EXPECT_EQ(v, tr.u) << floor;
  }
  const TensionGuard<float> gf(p, 0.4);  // the float instance
  VecU<float> vf = tr.u.cast<float>();
  EXPECT_FALSE(gf.apply(tr.x.cast<float>(), vf, lo.cast<float>(), hi.cast<float>()).acted);
}

TEST(TensionGuard, TheMpcGuardsEveryCommandAndCountsTheCalls) {
  const test::MpcFixture f;
  const HoverReference ref(Vector3(0.0, 0.0, 1.0));
  for (double floor : {0.0, 1.6}) {  // 1.6 N: above the hover tension, so it always acts
    MpcOptions o;
    o.horizon = 20;
    o.tension_guard = floor;
    auto mpc = f.make_mpc(ref, o);
    VectorX x = f.tr.x;
    VectorU u;
    int below = 0;
    for (int k = 0; k < 40; ++k) {
      const double t = 1e-3 * k;
      {
        // the guarded call allocates nothing (the first call's cold start included)
        test_support::HeapGuard heap;
        mpc->control(t, x, f.tr.x, u);
        EXPECT_EQ(heap.calls().total(), 0) << test_support::heap_guard_route();
      }
      const Vec2 T = tensions_at(f.p, x, u);
      if (floor > 0.0) EXPECT_GE(T.minCoeff(), floor - 1e-8) << k;
      if (T.minCoeff() < 1.6) ++below;
      VectorX xn;
      f.plant_model.step(x, u, xn);
      x = xn;
    }
    if (floor > 0.0) {
      EXPECT_EQ(mpc->stats().tension_guard_calls, 40);
    } else {
      EXPECT_EQ(mpc->stats().tension_guard_calls, 0);
      EXPECT_GT(below, 30);  // the premise: unguarded, the hover commands are below 1.6 N
    }
  }
}

/// The slung-load model's step and linearisation without its params(): a model of the
/// contract that has no ropes the guard could read.
struct ModelWithoutParams {
  static constexpr int kStates = SlungLoadDiscrete::kStates;
  static constexpr int kInputs = SlungLoadDiscrete::kInputs;
  using StateVec = SlungLoadDiscrete::StateVec;
  using InputVec = SlungLoadDiscrete::InputVec;
  using StateMat = SlungLoadDiscrete::StateMat;
  using InputMat = SlungLoadDiscrete::InputMat;
  SlungLoadDiscrete m;
  double dt() const { return m.dt(); }
  void step(const StateVec& x, const InputVec& u, StateVec& xn) const { m.step(x, u, xn); }
  void linearize(const StateVec& x, const InputVec& u, StateVec& xn, StateMat& A,
                 InputMat& B) const {
    m.linearize(x, u, xn, A, B);
  }
};

TEST(TensionGuard, TheDefaultOptionsStayValidForAModelWithoutRopes) {
  static_assert(!detail::HasParams<ModelWithoutParams>::value, "the premise");
  const test::MpcFixture f;
  MpcOptions o;
  o.horizon = 10;
  ASSERT_GT(o.tension_guard, 0.0);  // the default guards the ropes of a model that has them
  const Mpc<ModelWithoutParams> mpc(ModelWithoutParams{f.knot_model}, o);
  EXPECT_TRUE(mpc.valid());
  o.tension_guard = -0.1;  // a floor that is not a force is still refused
  EXPECT_FALSE(Mpc<ModelWithoutParams>(ModelWithoutParams{f.knot_model}, o).valid());
}

TEST(TensionGuard, TheMpcRefusesAFloorThatIsNotAForce) {
  const test::MpcFixture f;
  for (double bad : {-0.1, std::nan(""), std::numeric_limits<double>::infinity()}) {
    MpcOptions o;
    o.horizon = 10;
    o.tension_guard = bad;
    const Mpc<SlungLoadDiscrete> mpc(f.knot_model, o);
    EXPECT_FALSE(mpc.valid()) << bad;
  }
}

}  // namespace
