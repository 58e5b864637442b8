// Stage constraints in the iLQR (solvers/constraints.hpp, the augmented Lagrangian of
// ilqr.hpp) against independent oracles:
//  * one knot of a linear model with one linear constraint on the input: the constrained
//    optimum and its multiplier in closed form (the KKT conditions of an equality-constrained
//    QP when the constraint is active);
//  * a constraint that never binds leaves the solve bit for bit what it was without it;
//  * the slung load at hover with a tension floor above the hover tension (1.39 N per rope):
//    the unconstrained optimum violates it, the constrained plan satisfies it at every knot
//    (tensions recomputed here from model.hpp, not from the solver's values);
//  * an infeasible start (controls at half the hover speed: the ropes nearly slack along the
//    whole initial rollout) is reported and pulled back into the feasible set;
//  * the iteration budget extended on a violated plan (extra_iterations) gives bit for bit
//    the solve of the larger budget, and below its threshold the solve of the smaller one.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <cstdio>
#include <memory>

#include "slungload/model/discrete.hpp"
#include "slungload/solvers/slung_load_constraints.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "support/fixtures.hpp"

namespace {
using namespace slungload;
using fixtures::LinearModel;

using Lin = LinearModel<3, 2>;

// c(x, u) = h^T u - b (param[0] = b, param[1..2] = h): h^T u <= b.
void linear_input_rows(const StageConstraint<Lin>& self, const Lin& /*model*/, int /*knot*/,
                       const Lin::StateVec& /*x*/, const Lin::InputVec& u, bool jacobian,
                       int row0, StageConstraint<Lin>::Rows& out) {
  out.c(row0) = self.param[1] * u(0) + self.param[2] * u(1) - self.param[0];
  if (jacobian) {
    out.cx.row(row0).setZero();
    out.cu(row0, 0) = self.param[1];
    out.cu(row0, 1) = self.param[2];
  }
}

StageConstraint<Lin> linear_input_constraint(double b, double h0, double h1) {
  StageConstraint<Lin> c;
  c.evaluate = &linear_input_rows;
  c.rows = 1;
  c.param[0] = b;
  c.param[1] = h0;
  c.param[2] = h1;
  c.name = "h^T u <= b";
  return c;
}

struct OneKnot {
  Lin model;
  Eigen::Matrix3d Q, Qf;
  Eigen::Matrix2d R;
  Eigen::Vector3d x0, xr1;
  Eigen::Vector2d ur;
};

OneKnot one_knot() {
  OneKnot k;
  k.model.A << 1.0, 0.1, 0.0, -0.2, 0.9, 0.3, 0.05, 0.0, 1.1;
  k.model.B << 0.5, -0.2, 0.1, 1.0, -0.3, 0.4;
  k.model.c << 0.01, -0.02, 0.03;
  k.Q = Eigen::Matrix3d::Identity();
  k.Qf << 3.0, 0.2, 0.0, 0.2, 2.0, 0.1, 0.0, 0.1, 1.5;
  k.R << 0.8, 0.1, 0.1, 0.5;
  k.x0 << 0.3, -0.4, 0.2;
  k.xr1 << 1.0, 0.5, -0.5;
  k.ur << 0.1, -0.1;
  return k;
}

void set_up(Ilqr<Lin>& s, const OneKnot& k) {
  ASSERT_TRUE(s.set_weights(k.Q, k.R, k.Qf));
  ASSERT_TRUE(s.set_reference(0, Eigen::Vector3d::Zero()));
  ASSERT_TRUE(s.set_reference(1, k.xr1));
  ASSERT_TRUE(s.set_input_reference(0, k.ur));
  s.set_controls(Eigen::Vector2d::Zero());
}

// min 1/2 du^T R du + 1/2 e^T Qf e, e = A x0 + B u + c - xr1 (x0 fixed: the stage state
// term is a constant). With H = R + B^T Qf B, the free optimum solves H u_f = R ur - B^T Qf
// (A x0 + c - xr1); with h^T u_f > b the constraint is active and the KKT conditions give
//   u* = u_f - H^-1 h mu,  mu = (h^T u_f - b) / (h^T H^-1 h) >= 0.
TEST(IlqrConstraints, OneKnotLinearConstraintMatchesTheKktSolution) {
  const OneKnot k = one_knot();
  const Eigen::Matrix2d H = k.R + k.model.B.transpose() * k.Qf * k.model.B;
  const Eigen::Vector2d g =
      k.R * k.ur - k.model.B.transpose() * k.Qf * (k.model.A * k.x0 + k.model.c - k.xr1);
  const Eigen::Vector2d u_free = H.ldlt().solve(g);
  const Eigen::Vector2d h(1.0, 2.0);
  const double b = h.dot(u_free) - 0.5;  // active by 0.5
  const Eigen::Vector2d Hh = H.ldlt().solve(h);
  const double mu = (h.dot(u_free) - b) / h.dot(Hh);
  const Eigen::Vector2d u_star = u_free - Hh * mu;
  ASSERT_GT(mu, 0.0);

  IlqrOptions o;
  o.constraints.tolerance = 1e-9;
  o.constraints.max_outer_updates = 30;
  o.cost_tolerance = 1e-15;  // each inner solve to round-off: the kink of max(0, .) is sharp
  o.feedforward_tolerance = 1e-13;
  o.converged_feedforward_max = 1e-10;
  Ilqr<Lin> s(k.model, 1, o);
  set_up(s, k);
  ASSERT_TRUE(s.add_constraint(linear_input_constraint(b, h(0), h(1))));
  const IlqrStatus st = s.solve(k.x0);
  ASSERT_EQ(st, IlqrStatus::kConverged) << to_string(st);
  EXPECT_LE((s.control(0) - u_star).cwiseAbs().maxCoeff(), 1e-7)
      << s.control(0).transpose() << " vs " << u_star.transpose();
  EXPECT_NEAR(s.multiplier(0)(0), mu, 1e-6 * (1.0 + mu));
  EXPECT_LE(s.stats().max_constraint_violation, 1e-9);
  EXPECT_NEAR(s.stats().initial_constraint_violation, std::max(0.0, -b), 1e-12);  // u = 0
  EXPECT_GE(s.stats().outer_updates, 2);
  EXPECT_EQ(s.stats().active_constraints, 1);
  std::printf("[ info ] %d multiplier updates, lambda %.9f (KKT %.9f)\n",
              s.stats().outer_updates, s.multiplier(0)(0), mu);
}

TEST(IlqrConstraints, AConstraintThatNeverBindsChangesNothing) {
  const OneKnot k = one_knot();
  constexpr int N = 20;
  Ilqr<Lin> free_solver(k.model, N), constrained(k.model, N);
  for (Ilqr<Lin>* s : {&free_solver, &constrained}) {
    ASSERT_TRUE(s->set_weights(k.Q, k.R, k.Qf));
    for (int t = 0; t <= N; ++t) s->set_reference(t, k.xr1 * (0.05 * t));
    s->set_input_reference(k.ur);
    s->set_controls(Eigen::Vector2d::Zero());
  }
  ASSERT_TRUE(constrained.add_constraint(linear_input_constraint(1e6, 1.0, 1.0)));
  ASSERT_EQ(free_solver.solve(k.x0), IlqrStatus::kConverged);
  ASSERT_EQ(constrained.solve(k.x0), IlqrStatus::kConverged);
  EXPECT_EQ(constrained.stats().outer_updates, 1);
  for (int t = 0; t < N; ++t)
    EXPECT_TRUE((free_solver.control(t).array() == constrained.control(t).array()).all()) << t;
  EXPECT_EQ(free_solver.cost(), constrained.cost());
}

TEST(IlqrConstraints, AddConstraintRefusesWhatItCannotHold) {
  const OneKnot k = one_knot();
  Ilqr<Lin> s(k.model, 2);
  StageConstraint<Lin> none;
  EXPECT_FALSE(s.add_constraint(none));  // no function
  StageConstraint<Lin> wide = linear_input_constraint(0.0, 1.0, 1.0);
  wide.rows = kMaxConstraintRows + 1;
  EXPECT_FALSE(s.add_constraint(wide));
  for (int j = 0; j < kMaxStageConstraints; ++j)
    EXPECT_TRUE(s.add_constraint(linear_input_constraint(1.0, 1.0, 0.0)));
  EXPECT_FALSE(s.add_constraint(linear_input_constraint(1.0, 1.0, 0.0)));
  EXPECT_EQ(s.num_constraint_rows(), kMaxStageConstraints);
  s.clear_constraints();
  EXPECT_EQ(s.num_constraints(), 0);
}

// Lowest tension over the plan's knots, recomputed from model.hpp.
double plan_min_tension(const Ilqr<SlungLoadDiscrete>& s, const Params& p) {
  double lo = 1e9;
  for (int t = 0; t < s.horizon(); ++t) {
    VectorQ q, qd, qdd;
    split_state<VectorX, double>(s.state(t), q, qd);
    Eigen::Vector2d T;
    accelerations_and_tensions<double>(p, q, qd, s.control(t), qdd, T);
    lo = std::min(lo, T.minCoeff());
  }
  return lo;
}

void hover_problem(Ilqr<SlungLoadDiscrete>& s, const fixtures::Trim& tr, const Params& p) {
  const TrackingWeights w;
  ASSERT_TRUE(s.set_weights(state_weight_matrix(w), input_weight_matrix(w),
                            state_weight_matrix(w)));
  for (int t = 0; t <= s.horizon(); ++t) s.set_reference(t, tr.x);
  s.set_input_reference(tr.u);
  ASSERT_TRUE(s.set_input_bounds(VectorU::Constant(p.rotor_speed_min),
                                 VectorU::Constant(p.rotor_speed_max)));
}

// Hover with both ropes held at >= 1.6 N (hover: 1.39 N): the quadrotors must pull apart.
TEST(IlqrConstraints, SlungLoadHoverHoldsATensionFloorAboveTheHoverTension) {
  const Params p;
  const fixtures::Trim tr = fixtures::hover_trim(p);
  const SlungLoadDiscrete model(p, 0.01);
  constexpr int N = 100;
  IlqrOptions o;
  o.max_iterations = 30;
  Ilqr<SlungLoadDiscrete> s(model, N, o);
  hover_problem(s, tr, p);
  s.set_controls(tr.u);
  const double t_min = 1.6;
  ASSERT_TRUE(add_slung_load_constraints(s, SlungLoadConstraintSpec{t_min}));
  ASSERT_EQ(s.num_constraint_rows(), 2);
  const IlqrStatus st = s.solve(tr.x);
  EXPECT_TRUE(st == IlqrStatus::kConverged) << to_string(st);
  EXPECT_NEAR(s.stats().initial_constraint_violation, t_min - 1.39, 0.01);
  const double lo = plan_min_tension(s, p);
  std::printf("[ info ] %d updates, lowest tension %.4f N, max violation %.2e, max rho %.0f\n",
              s.stats().outer_updates, lo, s.stats().max_constraint_violation,
              s.stats().max_penalty);
  EXPECT_GE(lo, t_min - 1e-3);
  EXPECT_NEAR(s.stats().constraint_max[0], t_min - lo, 1e-9);
  // the library's reading of the statistics (what the summaries write) against the tensions
  // evaluated on the plan; no tension floor: NaN
  EXPECT_NEAR(slungload::plan_min_tension(t_min, s.stats().constraint_max), lo, 1e-9);
  EXPECT_TRUE(std::isnan(slungload::plan_min_tension(
      std::numeric_limits<double>::infinity(), s.stats().constraint_max)));
}

// Warm start at 30 % of the hover rotor speed (9 % of the thrust): the initial rollout falls
// with the ropes at ~9 % of the hover tension (in a uniform fall the payload's share of the
// thrust, m_P F / M, holds it). The solve reports the start's violation and returns a plan
// whose every knot is taut.
TEST(IlqrConstraints, AnInfeasibleStartIsReportedAndPulledBack) {
  const Params p;
  const fixtures::Trim tr = fixtures::hover_trim(p);
  const SlungLoadDiscrete model(p, 0.01);
  constexpr int N = 60;
  IlqrOptions o;
  o.max_iterations = 40;
  Ilqr<SlungLoadDiscrete> s(model, N, o);
  hover_problem(s, tr, p);
  s.set_controls(0.3 * tr.u);
  const double t_min = 0.4;
  ASSERT_TRUE(add_slung_load_constraints(s, SlungLoadConstraintSpec{t_min}));
  const IlqrStatus st = s.solve(tr.x);
  EXPECT_TRUE(st == IlqrStatus::kConverged) << to_string(st);
  EXPECT_GT(s.stats().initial_constraint_violation, 0.2);
  const double lo = plan_min_tension(s, p);
  std::printf("[ info ] start violation %.3f N, %d updates, lowest tension %.4f N\n",
              s.stats().initial_constraint_violation, s.stats().outer_updates, lo);
  EXPECT_GE(lo, t_min - 1e-3);
}

// The extended budget (IlqrConstraintOptions::extra_iterations; the MPC's
// constraint_extra_iterations) against the solver that had the larger budget from the start:
// a real-time-iteration solve (one iteration, one update, no gain refresh) of the hover with
// the 1.6 N floor ends its first iteration still violated, so one extra iteration must give
// bit for bit the solve of a two-iteration budget (the same multipliers through both
// iterations, one update after them); a threshold above the violation must give the
// one-iteration solve, bit for bit.
TEST(IlqrConstraints, AViolatedPlanExtendsTheBudgetAsALargerBudgetWould) {
  const Params p;
  const fixtures::Trim tr = fixtures::hover_trim(p);
  const SlungLoadDiscrete model(p, 0.01);
  constexpr int N = 40;
  const double t_min = 1.6;
  const auto solve = [&](int iterations, int extra, double threshold) {
    IlqrOptions o;
    o.max_iterations = iterations;
    o.refresh_gains = false;
    o.constraints.max_outer_updates = 1;
    o.constraints.extra_iterations = extra;
    o.constraints.extra_iteration_violation = threshold;
    auto s = std::make_unique<Ilqr<SlungLoadDiscrete>>(model, N, o);
    hover_problem(*s, tr, p);
    s->set_controls(tr.u);
    EXPECT_TRUE(add_slung_load_constraints(*s, SlungLoadConstraintSpec{t_min}));
    const IlqrStatus st = s->solve(tr.x);
    EXPECT_TRUE(ilqr_plan_accepted(st, true)) << to_string(st);
    return s;
  };
  const auto same = [&](const Ilqr<SlungLoadDiscrete>& a, const Ilqr<SlungLoadDiscrete>& b) {
    bool eq = a.cost() == b.cost();
    for (int t = 0; t < N; ++t)
      eq = eq && (a.control(t).array() == b.control(t).array()).all() &&
           (a.gain(t).array() == b.gain(t).array()).all() &&
           (a.multiplier(t).array() == b.multiplier(t).array()).all();
    return eq;
  };
  const auto one = solve(1, 0, 0.0), two = solve(2, 0, 0.0);
  // the premise: one iteration leaves the floor violated (and the larger budget differs)
  const double v1 = plan_min_tension(*one, p);
  ASSERT_LT(v1, t_min - 0.01);
  ASSERT_FALSE(same(*one, *two));
  EXPECT_EQ(one->stats().extra_iterations, 0);

  const auto extended = solve(1, 1, 0.5 * (t_min - v1));
  EXPECT_EQ(extended->stats().extra_iterations, 1);
  EXPECT_EQ(extended->stats().iterations, 2);
  EXPECT_EQ(extended->stats().outer_updates, 1);
  EXPECT_TRUE(same(*extended, *two));

  const auto not_extended = solve(1, 1, 2.0 * (t_min - v1));  // above the violation
  EXPECT_EQ(not_extended->stats().extra_iterations, 0);
  EXPECT_EQ(not_extended->stats().iterations, 1);
  EXPECT_TRUE(same(*not_extended, *one));
  std::printf("[ info ] lowest tension after one iteration %.4f N, after two %.4f N\n", v1,
              plan_min_tension(*two, p));
}

}  // namespace
