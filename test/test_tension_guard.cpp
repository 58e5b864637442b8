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
//  * its closed-form tensions (the 2 x 2 system of the ropes) equal the model's through the
//    13 x 13 mass matrix at random states, for both drag models and scaled parameters;
//  * the box's corners bound it: at random states the lowest tension over a 21 x 21 grid of
//    the payload-mass and thrust factors is a corner's, and a robust guard's command has
//    every grid point's tensions (the model's) at or above the floor;
//  * its least-collective linear programme against a brute-force search of random ones;
//  * in the MPC (MpcOptions::tension_guard) every command of a short hover flight with a
//    floor above the hover tension has its ropes at the floor, without a heap call, and the
//    calls are counted; with the guard off nothing is; on a plant at the corner of the
//    stated uncertainty (light payload, weak rotors) the robust guard holds the plant's
//    ropes at the floor, the point guard does not.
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
    EXPECT_LT((Tg - T0).norm(), 1e-10) << trial;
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

TEST(TensionGuard, ClosedFormTensionsAreTheModels) {
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> fac(0.6, 1.4);
  for (RotorDragModel drag : {RotorDragModel::kPaperHubForces, RotorDragModel::kPureYawTorque}) {
    Params p;
    p.drag_model = drag;
    p.quad[1].mass = 0.6;  // unequal quadrotors and ropes: every term of the 2 x 2 system
    p.quad[1].rope_length = 0.8;
    for (int trial = 0; trial < 100; ++trial) {
      VectorX x;
      VectorU u;
      random_point(rng, x, u);
      const ParameterFactors f{fac(rng), fac(rng)};
      TensionGuard<double> g(p, 0.3);
      g.set_factors(f);
      Vec2 T;
      g.tensions(x, u, T);
      const Vec2 T_model = tensions_at(scaled(p, f), x, u);
      EXPECT_LT((T - T_model).norm(), 1e-10 * (1.0 + T_model.norm())) << trial;
      // factors that are not finite and positive are ignored: the centre stays
      g.set_factors({std::nan(""), 1.0});
      g.set_factors({1.0, -1.0});
      Vec2 T_kept;
      g.tensions(x, u, T_kept);
      EXPECT_EQ(T_kept, T) << trial;
      TensionGuard<float> gf(p, 0.3);
      gf.set_factors(f);
      Eigen::Vector2f Tf;
      gf.tensions(x.cast<float>(), u.cast<float>(), Tf);
      EXPECT_LT((Tf.cast<double>() - T_model).norm(), 1e-3 * (1.0 + T_model.norm())) << trial;
    }
  }
}

TEST(TensionGuard, TheBoxCornersBoundTheTensionsAndTheRobustGuardHoldsOverTheBox) {
  const Params p;
  const ParameterFactors width{0.3, 0.1};
  const VectorU lo = VectorU::Constant(p.rotor_speed_min), hi = VectorU::Constant(p.rotor_speed_max);
  std::mt19937 rng(13);
  int checked = 0, guarded = 0;
  for (int trial = 0; trial < 150; ++trial) {
    VectorX x;
    VectorU u;
    random_point(rng, x, u);
    TensionGuard<double> g(p, 0.0);
    g.set_uncertainty({0.3, 0.0});  // a width of 0: that factor's centre alone
    EXPECT_EQ(g.corners(), 2);
    g.set_uncertainty({0.0, 0.0});
    EXPECT_EQ(g.corners(), 1);
    g.set_uncertainty(width);
    ASSERT_EQ(g.corners(), 4);
    Vec2 Tc;
    g.tensions_min(x, u, Tc);
    // the grid's lowest tension of each rope, by the model
    Vec2 Tgrid = Vec2::Constant(std::numeric_limits<double>::infinity());
    for (int i = 0; i <= 20; ++i)
      for (int j = 0; j <= 20; ++j) {
        const ParameterFactors f{0.7 + 0.6 * i / 20.0, 0.9 + 0.2 * j / 20.0};
        Tgrid = Tgrid.cwiseMin(tensions_at(scaled(p, f), x, u));
      }
    EXPECT_LT((Tc - Tgrid).cwiseAbs().maxCoeff(), 1e-9 * (1.0 + Tgrid.norm())) << trial;
    ++checked;
    // the robust guard at a floor above this state's lowest corner tension
    const double floor = Tc.minCoeff() + 0.3;
    TensionGuard<double> gr(p, floor);
    gr.set_uncertainty(width);
    VectorU v = u;
    if (!gr.apply(x, v, lo, hi).acted) continue;
    if (((hi - v).array() <= 1e-9 * hi.array()).any()) continue;  // the bound wins (above)
    // only states where both quadrotors can pull their ropes at every corner
    bool pulls = true;
    for (int i = 0; i <= 1; ++i)
      for (int j = 0; j <= 1; ++j) {
        const Params pc = scaled(p, {0.7 + 0.6 * i, 0.9 + 0.2 * j});
        const Vec2 T0 = tensions_at(pc, x, u);
        for (int k = 0; k < kNumQuads; ++k)
          pulls = pulls && tensions_at(pc, x, with_collective(u, k, 1e4))(k) > T0(k);
      }
    if (!pulls) continue;
    ++guarded;
    double lowest = std::numeric_limits<double>::infinity();
    for (int i = 0; i <= 10; ++i)
      for (int j = 0; j <= 10; ++j)
        lowest = std::min(lowest,
                          tensions_at(scaled(p, {0.7 + 0.06 * i, 0.9 + 0.02 * j}), x, v).minCoeff());
    EXPECT_GE(lowest, floor - 1e-8) << trial;
    // the float instance raises the same rotors by the same amount, to float's rounding
    TensionGuard<float> gf(p, floor);
    gf.set_uncertainty(width);
    VecU<float> vf = u.cast<float>();
    EXPECT_TRUE(gf.apply(x.cast<float>(), vf, lo.cast<float>(), hi.cast<float>()).acted) << trial;
    EXPECT_LT((vf.cast<double>() - v).cwiseAbs().maxCoeff(), 0.5) << trial;  // rad/s
    // one quadrotor raised: no more than its rope needs at its worst corner
    if ((v.segment<4>(0) != u.segment<4>(0)) != (v.segment<4>(4) != u.segment<4>(4)))
      EXPECT_LT(lowest, floor + 1e-6) << trial;
  }
  std::printf("checked %d states, the robust guard acted on %d\n", checked, guarded);
  EXPECT_GT(guarded, 50);
}

TEST(TensionGuard, TheLeastCollectiveProgrammeIsTheBruteForceOptimum) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> diag(0.2, 2.0), off(-1.0, 0.3), need(-0.5, 1.0);
  int feasible = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 2 + trial % 7;
    double a[8][2], b[8];
    for (int i = 0; i < n; ++i) {
      const int k = i % 2;  // alternate ropes: its own quadrotor's entry positive
      a[i][k] = diag(rng);
      a[i][1 - k] = off(rng);
      b[i] = need(rng);
    }
    double d0 = -1, d1 = -1;
    const bool ok = detail::least_collective<double>(a, b, n, 1e-12, d0, d1);
    // brute force on a grid over [0, 6]^2 (every vertex of these rows with a sum below 6)
    double best = std::numeric_limits<double>::infinity();
    const int N = 600;
    for (int i = 0; i <= N; ++i)
      for (int j = 0; j <= N; ++j) {
        const double x = 6.0 * i / N, y = 6.0 * j / N;
        bool f = true;
        for (int r = 0; r < n && f; ++r) f = a[r][0] * x + a[r][1] * y >= b[r];
        if (f) best = std::min(best, x + y);
      }
    if (!ok) {
      EXPECT_FALSE(std::isfinite(best)) << trial << ": the grid found a feasible point";
      continue;
    }
    ++feasible;
    EXPECT_GE(d0, 0.0);
    EXPECT_GE(d1, 0.0);
    for (int r = 0; r < n; ++r) EXPECT_GE(a[r][0] * d0 + a[r][1] * d1, b[r] - 1e-9) << trial;
    // feasible (above) and no grid point does better: optimal to the grid's resolution
    if (std::isfinite(best)) EXPECT_LE(d0 + d1, best + 1e-12) << trial;
  }
  EXPECT_GT(feasible, 150);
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

TEST(TensionGuard, TheRobustGuardHoldsAPlantAtTheCornerOfTheStatedUncertainty) {
  const test::MpcFixture f;
  const HoverReference ref(Vector3(0.0, 0.0, 1.0));
  // the plant: a light payload and weak rotors, the corner of MpcOptions' bounds
  const Params pc = scaled(f.p, {0.7, 0.9});
  const SlungLoadDiscrete plant(pc, 1e-3);
  const double floor = 1.2;  // above this plant's hover tension (0.97 N), below the model's
  double lowest[2] = {0.0, 0.0};
  for (bool robust : {true, false}) {
    MpcOptions o;
    o.horizon = 20;
    o.tension_guard = floor;
    o.robust_tension_guard = robust;
    o.estimate_parameters = false;
    auto mpc = f.make_mpc(ref, o);
    VectorX x = f.tr.x;
    VectorU u;
    double tmin = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 30; ++k) {
      mpc->control(1e-3 * k, x, f.tr.x, u);
      tmin = std::min(tmin, tensions_at(pc, x, u).minCoeff());
      VectorX xn;
      plant.step(x, u, xn);
      x = xn;
    }
    lowest[robust ? 0 : 1] = tmin;
  }
  EXPECT_GE(lowest[0], floor - 1e-8);  // robust: the plant's ropes at or above the floor
  EXPECT_LT(lowest[1], floor - 0.1);   // the point guard holds the nominal model's only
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

TEST(TensionGuard, TheRobustMpcRefusesABoundThatIsNotAFraction) {
  const test::MpcFixture f;
  for (int which = 0; which < 2; ++which)
    for (double bad : {-0.1, 1.0, std::nan("")}) {
      MpcOptions o;
      o.horizon = 10;
      o.estimate_parameters = false;  // the guard checks the bounds without the estimate
      (which == 0 ? o.payload_mass_bound : o.k_thrust_bound) = bad;
      EXPECT_FALSE(Mpc<SlungLoadDiscrete>(f.knot_model, o).valid()) << which << " " << bad;
      o.robust_tension_guard = false;  // the point guard does not read them
      EXPECT_TRUE(Mpc<SlungLoadDiscrete>(f.knot_model, o).valid()) << which << " " << bad;
    }
}

}  // namespace
