// The graded knot grid (solvers/knot_grid.hpp): fine knots near the present, coarse ones
// further out, in the model (the *_for forms), the iLQR (set_knot_grid) and the MPC
// (MpcOptions::fine_knots, coarse_knot_dt). The oracles are independent of the grid code:
//  - the *_for forms at a period h against a second model whose own period is h;
//  - the graded iLQR's cost against a rollout of models of each knot's period and the stage
//    cost weighted by h_i / h_f written out here, and its optimum against the central
//    finite-difference gradient of that cost (zero at a converged unbounded solve);
//  - the structured backward pass against the dense one (state regularisation) on the grid;
//  - the plan law's knot lookup against the grid's closed form written out here.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <vector>

#include "slungload/closed_loop/closed_loop.hpp"
#include "slungload/closed_loop/discrete_plant.hpp"
#include "slungload/control/mpc.hpp"
#include "slungload/model/discrete.hpp"
#include "slungload/reference/reference_paths.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/solvers/knot_grid.hpp"

#include "support/fixtures.hpp"
#include "support/mpc_fixture.hpp"

namespace {
using namespace slungload;
using fixtures::Trim;
using SlSolver = Ilqr<SlungLoadDiscrete>;

TEST(KnotGrid, TimesPeriodsAndPositionsOfTheClosedForm) {
  const KnotGrid g{0.015, 10, 0.045};
  ASSERT_TRUE(g.valid());
  ASSERT_TRUE(g.graded());
  for (int i = 0; i <= 30; ++i) {
    const double t = i <= 10 ? 0.015 * i : 0.15 + 0.045 * (i - 10);
    EXPECT_NEAR(g.time(i), t, 1e-15) << i;
    EXPECT_NEAR(g.position(t), i, 1e-12) << i;
    EXPECT_EQ(g.period(i), i < 10 ? 0.015 : 0.045) << i;
    EXPECT_EQ(g.stage_weight(i), i < 10 ? 1.0 : 0.045 / 0.015) << i;
    // between knots the position is linear in the knot's own period
    const double tm = t + 0.25 * g.period(i);
    EXPECT_NEAR(g.position(tm), i + 0.25, 1e-12) << i;
  }
  // uniform: i h and tau / h exactly (the expressions of a uniform horizon)
  const KnotGrid u = KnotGrid::uniform(0.015);
  EXPECT_FALSE(u.graded());
  EXPECT_FALSE((KnotGrid{0.015, 10, 0.015}).graded());
  for (int i = 0; i < 50; ++i) {
    EXPECT_EQ(u.time(i), static_cast<double>(i) * 0.015);
    EXPECT_EQ(u.position(0.0123 * i), 0.0123 * i / 0.015);
  }
  EXPECT_FALSE((KnotGrid{0.015, 10, 0.01}).valid());  // coarse below fine
  EXPECT_FALSE((KnotGrid{0.0, 0, 0.0}).valid());
  EXPECT_FALSE((KnotGrid{0.015, -1, 0.03}).valid());
}

TEST(KnotGrid, PeriodFormsEqualAModelOfThatPeriod) {
  const Params p;
  const VectorX x = fixtures::hover_configuration() + 0.05 * VectorX::Ones();
  const VectorU u = VectorU::Constant(620.0);
  for (DiscreteMethod m : {DiscreteMethod::kSemiImplicitEuler, DiscreteMethod::kRk4}) {
    const SlungLoadDiscrete base(p, 0.01, m), other(p, 0.037, m);
    VectorX xa, xb;
    MatrixXX Aa, Ab;
    MatrixXU Ba, Bb;
    base.step_for(x, u, 0.037, xa);
    other.step(x, u, xb);
    EXPECT_EQ(xa, xb);
    base.linearize_for(x, u, 0.037, xa, Aa, Ba);
    other.linearize(x, u, xb, Ab, Bb);
    EXPECT_EQ(xa, xb);
    EXPECT_EQ(Aa, Ab);
    EXPECT_EQ(Ba, Bb);
  }
  const SlungLoadDiscrete base(p, 0.01), other(p, 0.037);
  SlungLoadDiscrete::LinearizationCache ca, cb;
  VectorX xa, xb;
  base.linearize_to_cache_for(x, u, 0.037, xa, ca);
  other.linearize_to_cache(x, u, xb, cb);
  EXPECT_EQ(xa, xb);
  EXPECT_EQ(ca.J, cb.J);
  MatrixXX P = MatrixXX::Random();
  P = (P * P.transpose()).eval();
  const VectorX pv = VectorX::Random();
  SlungLoadDiscrete::LqHessian Ha, Hb;
  SlungLoadDiscrete::LqGradient ga, gb;
  base.lq_products_for(ca, 0.037, P, pv, Ha, ga);
  other.lq_products(cb, P, pv, Hb, gb);
  EXPECT_EQ(Ha, Hb);
  EXPECT_EQ(ga, gb);
  MatrixXX A, Ab;
  MatrixXU B, Bb;
  base.linearization_from_cache_for(ca, 0.037, A, B);
  other.linearize(x, u, xb, Ab, Bb);
  EXPECT_EQ(A, Ab);
  EXPECT_EQ(B, Bb);
}

// The spiral's first 1.2 s on 20 knots of 15 ms then 20 of 45 ms, from an offset, without the
// rotor bounds (so that the optimum's gradient is zero, not projected).
struct GradedProblem {
  Params p;
  Trim tr = fixtures::hover_trim(p);
  KnotGrid grid{0.015, 20, 0.045};
  static constexpr int kN = 40;
  SlungLoadDiscrete model{p, 0.015};
  VectorX x0;
  GradedProblem() {
    x0 = tr.x;
    x0(x_pos(qi::kXP)) += 0.1;
    x0(x_pos(qi::kZP)) -= 0.05;
  }
  void setup(SlSolver& s) const {
    ASSERT_TRUE(s.set_knot_grid(grid));
    const TrackingWeights w;
    ASSERT_TRUE(s.set_weights(state_weight_matrix(w), input_weight_matrix(w),
                              state_weight_matrix(w)));
    const SpiralReference spiral;
    ASSERT_TRUE(set_tracking_reference(s, spiral, tr.x, tr.u, 0.0, grid));
    s.set_controls(tr.u);
  }
  /// The cost written out: models of each knot's own period, stage cost times h_i / h_f.
  double cost(const SlSolver& s, const std::vector<VectorU>& u) const {
    const SlungLoadDiscrete fine(p, 0.015), coarse(p, 0.045);
    const TrackingWeights w;
    const MatrixXX Q = state_weight_matrix(w);
    const Eigen::Matrix<double, kNu, kNu> R = input_weight_matrix(w);
    VectorX x = x0, xn;
    double J = 0.0;
    for (int t = 0; t < kN; ++t) {
      const double wt = t < 20 ? 1.0 : 3.0;
      const VectorX e = x - s.reference(t);
      const VectorU du = u[static_cast<std::size_t>(t)] - tr.u;
      J += wt * (0.5 * e.dot(Q * e) + 0.5 * du.dot(R * du));
      (t < 20 ? fine : coarse).step(x, u[static_cast<std::size_t>(t)], xn);
      x = xn;
    }
    const VectorX e = x - s.reference(kN);
    return J + 0.5 * e.dot(Q * e);
  }
  /// Central differences of cost() in every control.
  double max_abs_gradient(const SlSolver& s, std::vector<VectorU> u) const {
    double g = 0.0;
    for (int t = 0; t < kN; ++t)
      for (int j = 0; j < kNu; ++j) {
        const std::size_t k = static_cast<std::size_t>(t);
        const double u0 = u[k](j), d = 1e-2;
        u[k](j) = u0 + d;
        const double jp = cost(s, u);
        u[k](j) = u0 - d;
        const double jm = cost(s, u);
        u[k](j) = u0;
        g = std::max(g, std::abs((jp - jm) / (2.0 * d)));
      }
    return g;
  }
};

std::vector<VectorU> controls(const SlSolver& s) {
  std::vector<VectorU> u;
  for (int t = 0; t < s.horizon(); ++t) u.push_back(s.control(t));
  return u;
}

TEST(KnotGrid, GradedIlqrCostIsTheWeightedRolloutAndItsOptimumHasZeroGradient) {
  const GradedProblem pr;
  IlqrOptions o;
  o.max_iterations = 60;
  o.cost_tolerance = 1e-14;
  o.feedforward_tolerance = 1e-10;
  SlSolver s(pr.model, GradedProblem::kN, o);
  pr.setup(s);
  // the references at the grid's times: knot 30 is at 20 x 15 ms + 10 x 45 ms = 0.75 s
  {
    PayloadSample smp;
    SpiralReference().sample(0.75, smp);
    VectorX xr;
    reference_state(smp, pr.tr.x, xr);
    EXPECT_LE((s.reference(30) - xr).cwiseAbs().maxCoeff(), 1e-15);
  }
  const std::vector<VectorU> u_trim(GradedProblem::kN, pr.tr.u);
  const double g0 = pr.max_abs_gradient(s, u_trim);
  const IlqrStatus st = s.solve(pr.x0);
  ASSERT_EQ(st, IlqrStatus::kConverged) << to_string(st);
  const std::vector<VectorU> u = controls(s);
  const double J = pr.cost(s, u);
  EXPECT_NEAR(s.cost(), J, 1e-11 * J);
  EXPECT_NEAR(s.stats().initial_cost, pr.cost(s, u_trim), 1e-11 * J);
  // the states are the rollout of the models of each knot's period
  {
    const SlungLoadDiscrete fine(pr.p, 0.015), coarse(pr.p, 0.045);
    VectorX x = pr.x0, xn;
    for (int t = 0; t < GradedProblem::kN; ++t) {
      (t < 20 ? fine : coarse).step(x, u[static_cast<std::size_t>(t)], xn);
      x = xn;
      EXPECT_LE((s.state(t + 1) - x).cwiseAbs().maxCoeff(), 1e-12) << t;
    }
  }
  const double g = pr.max_abs_gradient(s, u);
  std::printf("[ info ] %d iterations, max |dJ/du| %.3e at the optimum, %.3e at the trim\n",
              s.stats().iterations, g, g0);
  EXPECT_GT(g0, 0.0);
  EXPECT_LE(g, 1e-6 * g0);
  // the dense backward pass (state regularisation: A, B by linearize_for) reaches the same
  // optimum as the structured one (lq_products_for)
  IlqrOptions od = o;
  od.regularization = IlqrRegularization::kState;
  SlSolver sd(pr.model, GradedProblem::kN, od);
  pr.setup(sd);
  ASSERT_EQ(sd.solve(pr.x0), IlqrStatus::kConverged);
  double du = 0.0;
  for (int t = 0; t < GradedProblem::kN; ++t)
    du = std::max(du, (sd.control(t) - s.control(t)).cwiseAbs().maxCoeff());
  EXPECT_LE(du, 1e-6) << "rad/s";
}

TEST(KnotGrid, AUniformGridIsTheSolverWithoutAGridBitForBit) {
  const GradedProblem pr;
  SlSolver a(pr.model, GradedProblem::kN), b(pr.model, GradedProblem::kN);
  pr.setup(a);
  ASSERT_TRUE(b.set_knot_grid(KnotGrid{0.015, 20, 0.045}));
  ASSERT_TRUE(b.set_knot_grid(KnotGrid::uniform(0.015)));  // back to uniform
  EXPECT_FALSE(b.graded());
  ASSERT_TRUE(a.set_knot_grid(KnotGrid::uniform(0.015)));
  const TrackingWeights w;
  for (SlSolver* s : {&a, &b}) {
    ASSERT_TRUE(s->set_weights(state_weight_matrix(w), input_weight_matrix(w),
                               state_weight_matrix(w)));
    ASSERT_TRUE(set_tracking_reference(*s, SpiralReference(), pr.tr.x, pr.tr.u, 0.0, 0.015));
    s->set_controls(pr.tr.u);
  }
  SlSolver c(pr.model, GradedProblem::kN);  // never given a grid
  ASSERT_TRUE(c.set_weights(state_weight_matrix(w), input_weight_matrix(w),
                            state_weight_matrix(w)));
  ASSERT_TRUE(set_tracking_reference(c, SpiralReference(), pr.tr.x, pr.tr.u, 0.0, 0.015));
  c.set_controls(pr.tr.u);
  a.solve(pr.x0);
  b.solve(pr.x0);
  c.solve(pr.x0);
  EXPECT_EQ(a.cost(), c.cost());
  EXPECT_EQ(b.cost(), c.cost());
  for (int t = 0; t < GradedProblem::kN; ++t) {
    EXPECT_EQ(a.control(t), c.control(t));
    EXPECT_EQ(b.gain(t), c.gain(t));
  }
}

TEST(KnotGrid, TheSolverRefusesAGridItCannotFly) {
  const GradedProblem pr;
  SlSolver s(pr.model, GradedProblem::kN);
  EXPECT_FALSE(s.set_knot_grid(KnotGrid{0.02, 20, 0.045}));   // fine period not the model's
  EXPECT_FALSE(s.set_knot_grid(KnotGrid{0.015, 20, 0.01}));   // coarse below fine
  EXPECT_FALSE(s.graded());
  // a model without the period forms (the linear model of the fixtures)
  using Lin = fixtures::LinearModel<2, 1>;
  Lin m;
  m.A.setIdentity();
  m.B.setOnes();
  m.c.setZero();
  Ilqr<Lin> l(m, 10);
  EXPECT_FALSE(l.set_knot_grid(KnotGrid{0.01, 5, 0.02}));
  EXPECT_TRUE(l.set_knot_grid(KnotGrid::uniform(0.01)));
}

TEST(KnotGrid, ThePlanLawLooksUpTheGradedKnots) {
  using Plan = MpcPlan<VectorX, VectorU, Eigen::Matrix<double, kNu, kNx>, 0>;
  Plan plan;
  plan.assign(30);
  for (int i = 0; i <= 30; ++i) plan.x[static_cast<std::size_t>(i)].setConstant(i);
  plan.t_start = 2.0;
  MpcPlanLaw<Plan> law;
  law.h = 0.015;
  law.grid = KnotGrid{0.015, 10, 0.045};
  law.horizon = 30;
  VectorX xs;
  for (double tau : {0.0, 0.01, 0.15, 0.16, 0.5, 1.0}) {
    const double s = tau <= 0.15 ? tau / 0.015 : 10.0 + (tau - 0.15) / 0.045;
    EXPECT_EQ(law.knot_of(plan, 2.0 + tau), static_cast<int>(s + 1e-6)) << tau;
    law.state_at(plan, 2.0 + tau, xs);  // x*_i = i: the state is the position itself
    EXPECT_NEAR(xs(0), s, 1e-9) << tau;
  }
  EXPECT_FALSE(law.covers(plan, 2.0 + 0.15 + 20 * 0.045 + 1e-3));
  EXPECT_TRUE(law.covers(plan, 2.0 + 0.15 + 20 * 0.045 - 1e-3));
}

// The MPC on a graded grid flies: 1.5 s ahead on 50 knots (25 of 15 ms, 25 of 45 ms) against
// 100 uniform knots of 15 ms, 4 s of the figure-eight from the trim on the discrete plant. The
// look-ahead is the same, so the graded MPC must track within 1.25x of the uniform one, with
// no failed replan, while the uniform MPC of the same 50 knots (0.75 s ahead) is the one the
// look-ahead costs.
TEST(KnotGrid, TheGradedMpcTracksAsTheUniformOneOfTheSameLookAhead) {
  slungload::test::MpcFixture f;
  const FigureEightReference fig8(FigureEightSpec{}, Vector3(0.0, 0.0, 1.0));
  SlungLoadDiscrete knot(f.p, 0.015);
  double rms[3] = {0, 0, 0};
  long failed[3] = {0, 0, 0};
  for (int c = 0; c < 3; ++c) {
    MpcOptions o;
    o.horizon = c == 0 ? 100 : 50;
    if (c == 1) {
      o.fine_knots = 25;
      o.coarse_knot_dt = 0.045;
    }
    Mpc<SlungLoadDiscrete> mpc(knot, o);
    ASSERT_TRUE(mpc.valid()) << c;
    const TrackingWeights w;
    ASSERT_TRUE(mpc.set_weights(state_weight_matrix(w), input_weight_matrix(w), f.Qf));
    ASSERT_TRUE(mpc.set_input_bounds(VectorU::Constant(f.p.rotor_speed_min),
                                     VectorU::Constant(f.p.rotor_speed_max)));
    ASSERT_TRUE(mpc.set_reference(fig8, f.tr.x, f.tr.u));
    mpc.set_fallback(&f.lqr);
    DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
    ClosedLoopOptions co;
    co.duration = 4.0;
    MetricsObserver m(1.0);
    const auto res = run_closed_loop(plant, mpc, fig8, f.tr.x, f.tr.x, f.tr.u, co, {&m});
    ASSERT_TRUE(res.ok()) << c << " " << to_string(res.status);
    rms[c] = m.metrics().rms_error_m;
    failed[c] = mpc.stats().failed_replans;
    EXPECT_GT(m.metrics().min_tension_n, 0.0) << c;
  }
  std::printf("[ info ] 4 s figure-eight rms: 100 x 15 ms %.4f m, 25 x 15 + 25 x 45 ms %.4f m, "
              "50 x 15 ms %.4f m\n", rms[0], rms[1], rms[2]);
  EXPECT_EQ(failed[1], 0);
  EXPECT_LE(rms[1], 1.25 * rms[0]);
  EXPECT_LT(rms[1], rms[2]);
}

// The graded MPC's own path (the law, the shift, the warm start on the grid) in a short flight
// that the sanitizer stage runs (the comparison above is left to scripts/test.sh there): 0.5 s
// of the figure-eight on 20 knots (10 of 10 ms, 10 of 30 ms), every replan accepted, no
// fallback, the command inside the rotor box at every call.
TEST(KnotGrid, TheGradedMpcFliesAndReplansEveryPeriod) {
  slungload::test::MpcFixture f;
  const FigureEightReference fig8(FigureEightSpec{}, Vector3(0.0, 0.0, 1.0));
  MpcOptions o;
  o.horizon = 20;
  o.fine_knots = 10;
  o.coarse_knot_dt = 0.03;
  auto mpc = f.make_mpc(fig8, o);
  DiscretePlant<SlungLoadDiscrete> plant(f.plant_model);
  ASSERT_TRUE(plant.reset(0.0, f.tr.x).ok());
  VectorU u;
  for (int k = 0; k < 500; ++k) {
    const double t = k * 1e-3;
    mpc->control(t, plant.state(), f.tr.x, u);
    ASSERT_TRUE((u.array() >= f.p.rotor_speed_min).all() &&
                (u.array() <= f.p.rotor_speed_max).all()) << t;
    ASSERT_TRUE(plant.advance(u, 1e-3).ok()) << t;
  }
  EXPECT_EQ(mpc->stats().replans, 50);
  EXPECT_EQ(mpc->stats().failed_replans, 0);
  EXPECT_EQ(mpc->stats().fallback_steps, 0);
}

TEST(KnotGrid, TheMpcRefusesAnInvalidGrid) {
  slungload::test::MpcFixture f;
  MpcOptions o;
  o.horizon = 20;
  o.fine_knots = 10;
  o.coarse_knot_dt = 0.005;  // below the knot model's 10 ms
  EXPECT_FALSE((Mpc<SlungLoadDiscrete>(f.knot_model, o).valid()));
  o.coarse_knot_dt = 0.0;    // fine_knots without a coarse period
  EXPECT_FALSE((Mpc<SlungLoadDiscrete>(f.knot_model, o).valid()));
  o.fine_knots = -1;
  o.coarse_knot_dt = 0.03;
  EXPECT_FALSE((Mpc<SlungLoadDiscrete>(f.knot_model, o).valid()));
  o.fine_knots = 10;
  EXPECT_TRUE((Mpc<SlungLoadDiscrete>(f.knot_model, o).valid()));
}

}  // namespace
