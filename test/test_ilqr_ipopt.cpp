// Cross-check of the iLQR optimum against a direct transcription of the SAME discrete problem
// solved by Ipopt (interior point, MUMPS):
//
//   variables   z = [u_0, x_1, u_1, x_2, ..., u_{N-1}, x_N]       (34 N entries, x_0 fixed)
//   minimise    sum_{t<N} 1/2 e_t^T Q e_t + 1/2 du_t^T R du_t + 1/2 e_N^T Qf e_N
//   subject to  c_t = x_{t+1} - step(x_t, u_t) = 0,  t = 0..N-1     (26 N equalities)
//               u_min <= u_t <= u_max
//   Jacobian    dc_t/dx_{t+1} = I,  dc_t/dx_t = -A_t,  dc_t/du_t = -B_t  (A_t, B_t from linearize)
//
// Hessian: the exact Hessian of the cost (block diagonal R, Q, ..., Qf) and NOT the constraint
// curvature sum_t lambda_t^T d2 step: a Gauss-Newton Hessian. Reasons: (1) linearize() gives
// first derivatives only; (2) the GN Hessian is exactly the curvature model iLQR itself uses, is
// positive definite (Q, R > 0) so Ipopt never needs inertia correction, and is sparse; (3) the
// Hessian only shapes Ipopt's steps, not its KKT conditions, so the converged point is the
// exact first-order optimum of the transcription; (4) limited-memory BFGS would throw away the
// exact, sparse cost Hessian and converge far more slowly on 1,700 variables. The dynamics'
// curvature enters the Lagrangian with multipliers ~ value gradients times dt, so GN converges
// fast (linearly, with a small rate) here.
//
// The last test adds the rope-tension floor T_k(x_t, u_t) >= T_min as 2 N inequality rows
// (TranscriptionNlp, Problem::t_min) and compares the multipliers as well.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wconversion"
#pragma GCC diagnostic ignored "-Wsign-conversion"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wpedantic"
#endif
#include <IpIpoptApplication.hpp>
#include <IpIpoptData.hpp>
#include <IpTNLP.hpp>
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

#include "slungload/model/discrete.hpp"
#include "slungload/solvers/slung_load_constraints.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/control/weights.hpp"
#include "support/fixtures.hpp"

namespace {
using namespace slungload;
using Ipopt::Index;
using Ipopt::Number;

constexpr int kBlock = kNu + kNx;  // [u_t, x_{t+1}]

struct Problem {
  Params params;
  int N = 50;
  double dt = 1e-3;  ///< [s] of the discrete model
  /// [N] rope-tension floor T_k(x_t, u_t) >= t_min at t = 0..N-1 (slung_load_constraints.hpp
  /// tension_constraint); not finite: no such constraint (the transcription above).
  double t_min = -std::numeric_limits<double>::infinity();
  bool tension_on() const { return std::isfinite(t_min); }
  VectorX x0;
  VectorU u_trim;
  std::vector<VectorX> xref;  // 0..N
  MatrixXX Q, Qf;
  Eigen::Matrix<double, kNu, kNu> R;
  VectorU u_min, u_max;
};

using fixtures::Trim;
using fixtures::hover_trim;

Problem make_problem(double rotor_max_above_trim) {
  Problem pr;
  const Trim tr = hover_trim(pr.params);
  if (rotor_max_above_trim > 0.0) pr.params.rotor_speed_max = tr.u(0) + rotor_max_above_trim;
  pr.x0 = tr.x;
  pr.u_trim = tr.u;
  const TrackingWeights w;
  pr.Q = state_weight_matrix(w);
  pr.Qf = pr.Q;
  pr.R = input_weight_matrix(w);
  pr.u_min.setConstant(pr.params.rotor_speed_min);
  pr.u_max.setConstant(pr.params.rotor_speed_max);
  pr.xref.resize(static_cast<std::size_t>(pr.N + 1));
  for (int t = 0; t <= pr.N; ++t)
    spiral_reference(SpiralSpec{}, tr.x, 1e-3 * t, pr.xref[static_cast<std::size_t>(t)]);
  return pr;
}

// With pr.tension_on(), 2 N rows more, after the 26 N dynamics rows: row 26 N + 2 t + k is
//   c_{t,k} = T_min - T_k(x_t, u_t) <= 0      (g_l = -inf, g_u = 0),   t = 0..N-1, k = 0, 1
// with the values and the Jacobian [cx cu] of the iLQR's own constraint function
// (tension_constraint's evaluate(): model_jacobian.hpp tension_jacobian), on u_t and, for
// t > 0, on x_t (x_0 is fixed: row 2 t + k of knot 0 depends on u_0 only).
class TranscriptionNlp : public Ipopt::TNLP {
 public:
  TranscriptionNlp(const Problem& pr, const SlungLoadDiscrete& model)
      : pr_(pr), model_(model), tension_(tension_constraint<double>(pr.t_min)) {}

  std::vector<VectorU> u;  // solution
  std::vector<VectorX> x;  // 0..N
  std::vector<Eigen::Vector2d> lambda_tension;  // Ipopt's multipliers of the tension rows
  std::vector<Eigen::Vector2d> c_tension;       // and their values at the solution
  double objective = 0.0;
  int iterations = 0;
  Ipopt::SolverReturn status = Ipopt::UNASSIGNED;

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac_g, Index& nnz_h_lag,
                    IndexStyleEnum& index_style) override {
    n = kBlock * pr_.N;
    m = kNx * pr_.N + tension_rows();
    nnz_jac_g = pr_.N * (kNx + kNx * kNu) + (pr_.N - 1) * kNx * kNx;
    if (pr_.tension_on()) nnz_jac_g += pr_.N * kTRows * kNu + (pr_.N - 1) * kTRows * kNx;
    nnz_h_lag = pr_.N * (kNu * (kNu + 1) / 2 + kNx * (kNx + 1) / 2);
    index_style = TNLP::C_STYLE;
    return true;
  }

  bool get_bounds_info(Index n, Number* x_l, Number* x_u, Index m, Number* g_l,
                       Number* g_u) override {
    for (Index i = 0; i < n; ++i) {
      x_l[i] = -2e19;
      x_u[i] = 2e19;
    }
    for (int t = 0; t < pr_.N; ++t)
      for (int j = 0; j < kNu; ++j) {
        x_l[kBlock * t + j] = pr_.u_min(j);
        x_u[kBlock * t + j] = pr_.u_max(j);
      }
    for (Index i = 0; i < m; ++i) g_l[i] = g_u[i] = 0.0;
    for (Index i = kNx * pr_.N; i < m; ++i) g_l[i] = -2e19;  // tension rows: c <= 0
    return true;
  }

  bool get_starting_point(Index, bool init_x, Number* z, bool init_z, Number*, Number*, Index,
                          bool init_lambda, Number*) override {
    if (!init_x || init_z || init_lambda) return false;
    VectorX xt = pr_.x0, xn;
    for (int t = 0; t < pr_.N; ++t) {  // the trim rollout, as for the iLQR
      model_.step(xt, pr_.u_trim, xn);
      for (int j = 0; j < kNu; ++j) z[kBlock * t + j] = pr_.u_trim(j);
      for (int i = 0; i < kNx; ++i) z[kBlock * t + kNu + i] = xn(i);
      xt = xn;
    }
    return true;
  }

  bool eval_f(Index, const Number* z, bool, Number& obj) override {
    obj = 0.0;
    for (int t = 0; t < pr_.N; ++t) {
      const VectorX e = state(z, t) - pr_.xref[static_cast<std::size_t>(t)];
      const VectorU du = input(z, t) - pr_.u_trim;
      obj += 0.5 * e.dot(pr_.Q * e) + 0.5 * du.dot(pr_.R * du);
    }
    const VectorX eN = state(z, pr_.N) - pr_.xref[static_cast<std::size_t>(pr_.N)];
    obj += 0.5 * eN.dot(pr_.Qf * eN);
    return true;
  }

  bool eval_grad_f(Index, const Number* z, bool, Number* grad) override {
    for (int t = 0; t < pr_.N; ++t) {
      const VectorU gu = pr_.R * (input(z, t) - pr_.u_trim);
      const int t1 = t + 1;
      const VectorX ex = state(z, t1) - pr_.xref[static_cast<std::size_t>(t1)];
      const VectorX gx = (t1 == pr_.N ? pr_.Qf : pr_.Q) * ex;
      for (int j = 0; j < kNu; ++j) grad[kBlock * t + j] = gu(j);
      for (int i = 0; i < kNx; ++i) grad[kBlock * t + kNu + i] = gx(i);
    }
    return true;
  }

  bool eval_g(Index, const Number* z, bool, Index, Number* g) override {
    VectorX xn;
    for (int t = 0; t < pr_.N; ++t) {
      model_.step(state(z, t), input(z, t), xn);
      const VectorX c = state(z, t + 1) - xn;
      for (int i = 0; i < kNx; ++i) g[kNx * t + i] = c(i);
    }
    for (int t = 0; t < tension_knots(); ++t) {
      tension(z, t, false);
      for (int k = 0; k < kTRows; ++k) g[tension_row(t, k)] = rows_.c(k);
    }
    return true;
  }

  bool eval_jac_g(Index, const Number* z, bool, Index, Index nele, Index* iRow, Index* jCol,
                  Number* values) override {
    Index k = 0;
    if (values == nullptr) {
      for (int t = 0; t < pr_.N; ++t) {
        const Index row0 = kNx * t;
        for (int i = 0; i < kNx; ++i) {  // I on x_{t+1}
          iRow[k] = row0 + i;
          jCol[k] = kBlock * t + kNu + i;
          ++k;
        }
        for (int i = 0; i < kNx; ++i)  // -B_t on u_t
          for (int j = 0; j < kNu; ++j) {
            iRow[k] = row0 + i;
            jCol[k] = kBlock * t + j;
            ++k;
          }
        if (t > 0)
          for (int i = 0; i < kNx; ++i)  // -A_t on x_t
            for (int j = 0; j < kNx; ++j) {
              iRow[k] = row0 + i;
              jCol[k] = kBlock * (t - 1) + kNu + j;
              ++k;
            }
      }
      for (int t = 0; t < tension_knots(); ++t)
        for (int r = 0; r < kTRows; ++r) {
          for (int j = 0; j < kNu; ++j) {  // cu on u_t
            iRow[k] = tension_row(t, r);
            jCol[k] = kBlock * t + j;
            ++k;
          }
          if (t > 0)
            for (int i = 0; i < kNx; ++i) {  // cx on x_t
              iRow[k] = tension_row(t, r);
              jCol[k] = kBlock * (t - 1) + kNu + i;
              ++k;
            }
        }
      return k == nele;
    }
    VectorX xn;
    MatrixXX A;
    MatrixXU B;
    for (int t = 0; t < pr_.N; ++t) {
      model_.linearize(state(z, t), input(z, t), xn, A, B);
      for (int i = 0; i < kNx; ++i) values[k++] = 1.0;
      for (int i = 0; i < kNx; ++i)
        for (int j = 0; j < kNu; ++j) values[k++] = -B(i, j);
      if (t > 0)
        for (int i = 0; i < kNx; ++i)
          for (int j = 0; j < kNx; ++j) values[k++] = -A(i, j);
    }
    for (int t = 0; t < tension_knots(); ++t) {
      tension(z, t, true);
      for (int r = 0; r < kTRows; ++r) {
        for (int j = 0; j < kNu; ++j) values[k++] = rows_.cu(r, j);
        if (t > 0)
          for (int i = 0; i < kNx; ++i) values[k++] = rows_.cx(r, i);
      }
    }
    return k == nele;
  }

  bool eval_h(Index, const Number*, bool, Number obj_factor, Index, const Number*, bool,
              Index nele, Index* iRow, Index* jCol, Number* values) override {
    // Gauss-Newton: obj_factor * blockdiag(R, Q, R, Q, ..., R, Qf), lower triangles; the
    // constraint term sum lambda^T d2 c is left out on purpose (see the file comment).
    Index k = 0;
    for (int t = 0; t < pr_.N; ++t) {
      const int u0 = kBlock * t, x0 = kBlock * t + kNu;
      const MatrixXX& W = (t + 1 == pr_.N) ? pr_.Qf : pr_.Q;
      for (int i = 0; i < kNu; ++i)
        for (int j = 0; j <= i; ++j) {
          if (values == nullptr) {
            iRow[k] = u0 + i;
            jCol[k] = u0 + j;
          } else {
            values[k] = obj_factor * pr_.R(i, j);
          }
          ++k;
        }
      for (int i = 0; i < kNx; ++i)
        for (int j = 0; j <= i; ++j) {
          if (values == nullptr) {
            iRow[k] = x0 + i;
            jCol[k] = x0 + j;
          } else {
            values[k] = obj_factor * W(i, j);
          }
          ++k;
        }
    }
    return k == nele;
  }

  void finalize_solution(Ipopt::SolverReturn st, Index, const Number* z, const Number*,
                         const Number*, Index, const Number* g, const Number* lambda,
                         Number obj, const Ipopt::IpoptData* data,
                         Ipopt::IpoptCalculatedQuantities*) override {
    status = st;
    objective = obj;
    iterations = data != nullptr ? static_cast<int>(data->iter_count()) : -1;
    u.clear();
    x.clear();
    x.push_back(pr_.x0);
    for (int t = 0; t < pr_.N; ++t) {
      u.push_back(input(z, t));
      x.push_back(state(z, t + 1));
    }
    lambda_tension.clear();
    c_tension.clear();
    for (int t = 0; t < tension_knots(); ++t) {
      lambda_tension.emplace_back(lambda[tension_row(t, 0)], lambda[tension_row(t, 1)]);
      c_tension.emplace_back(g[tension_row(t, 0)], g[tension_row(t, 1)]);
    }
  }

 private:
  VectorX state(const Number* z, int t) const {
    if (t == 0) return pr_.x0;
    return Eigen::Map<const VectorX>(z + kBlock * (t - 1) + kNu);
  }
  VectorU input(const Number* z, int t) const {
    return Eigen::Map<const VectorU>(z + kBlock * t);
  }
  static constexpr int kTRows = kNumQuads;  // one tension row per rope
  int tension_knots() const { return pr_.tension_on() ? pr_.N : 0; }
  int tension_rows() const { return kTRows * tension_knots(); }
  Index tension_row(int t, int k) const { return kNx * pr_.N + kTRows * t + k; }
  // c and, when asked, [cx cu] of the tension rows of knot t into rows_ (rows 0, 1)
  void tension(const Number* z, int t, bool jacobian) {
    tension_.evaluate(tension_, model_, t, state(z, t), input(z, t), jacobian, 0, rows_);
  }

  const Problem& pr_;
  const SlungLoadDiscrete& model_;
  StageConstraint<SlungLoadDiscrete> tension_;
  StageConstraint<SlungLoadDiscrete>::Rows rows_;
};

// Tolerances. Both points are first-order optimal to their own tolerance: iLQR to a cost
// resolved at ~eps |J| (gradient ~1e-8 relative, see test_ilqr.cpp), Ipopt to tol = 1e-11 on
// its scaled KKT error. The reduced problem in u is strongly convex with modulus >= R = 1e-4
// (Gauss-Newton model), so a gradient difference of ~1e-9 maps to |du| ~ 1e-5 rad/s; we allow
// 1e-4 rad/s (1.4e-7 of the 735.7 rad/s trim speed). States move by ~dt B du per step, about
// 1e-3 of du: 1e-7. The cost is stationary, so its difference is second order in du, but the
// interior point stays O(mu) inside active bounds: 1e-10 relative.
constexpr double kTolU = 1e-4;
constexpr double kTolX = 1e-7;
constexpr double kTolJ = 1e-10;

// Ipopt on the transcription of pr (see the top). With the tension rows the NLP scaling is
// off (nlp_scaling_method none): the multipliers of finalize_solution are then those of the
// Lagrangian f + lambda^T g of the very cost the iLQR minimises, constraint rows as written.
Ipopt::SmartPtr<TranscriptionNlp> solve_transcription(const Problem& pr,
                                                      const SlungLoadDiscrete& model) {
  Ipopt::SmartPtr<TranscriptionNlp> nlp = new TranscriptionNlp(pr, model);
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
  app->Options()->SetIntegerValue("print_level", 0);
  app->Options()->SetStringValue("sb", "yes");
  app->Options()->SetStringValue("linear_solver", "mumps");
  app->Options()->SetStringValue("hessian_approximation", "exact");  // our GN Hessian
  app->Options()->SetStringValue("mu_strategy", "adaptive");
  app->Options()->SetNumericValue("tol", 1e-11);
  app->Options()->SetNumericValue("constr_viol_tol", 1e-12);
  app->Options()->SetNumericValue("bound_relax_factor", 0.0);  // u never leaves the box
  app->Options()->SetIntegerValue("max_iter", 1000);
  if (pr.tension_on()) app->Options()->SetStringValue("nlp_scaling_method", "none");
  EXPECT_EQ(app->Initialize(), Ipopt::Solve_Succeeded);
  const Ipopt::ApplicationReturnStatus ast = app->OptimizeTNLP(Ipopt::SmartPtr<Ipopt::TNLP>(nlp));
  EXPECT_EQ(ast, Ipopt::Solve_Succeeded) << "Ipopt status " << static_cast<int>(ast);
  return nlp;
}

struct Comparison {
  double du = 0.0;   ///< max |u_ilqr - u_ipopt| [rad/s]
  double dx = 0.0;   ///< max |x_ilqr - x_ipopt|
  double dJ = 0.0;   ///< |J_ilqr - J_ipopt| / J_ipopt
  double ipopt_defect = 0.0;  ///< max |x_{t+1} - step(x_t, u_t)| of Ipopt's point
  int ilqr_at_upper = 0;
  int ipopt_near_upper = 0;      ///< Ipopt within kTolU of u_max
  int ipopt_strictly_upper = 0;  ///< Ipopt within 1e-9 of u_max (interior point: never equal)
  bool ilqr_inside = true;
};

Comparison solve_both(const Problem& pr) {
  const SlungLoadDiscrete model(pr.params, pr.dt);
  // --- iLQR, from the trim
  IlqrOptions o;
  o.cost_tolerance = 1e-15;
  o.feedforward_tolerance = 1e-12;
  o.max_iterations = 100;
  Ilqr<SlungLoadDiscrete> s(model, pr.N, o);
  EXPECT_TRUE(s.set_weights(pr.Q, pr.R, pr.Qf));
  EXPECT_TRUE(s.set_input_bounds(pr.u_min, pr.u_max));
  for (int t = 0; t <= pr.N; ++t) s.set_reference(t, pr.xref[static_cast<std::size_t>(t)]);
  s.set_input_reference(pr.u_trim);
  s.set_controls(pr.u_trim);
  const IlqrStatus st = s.solve(pr.x0);
  EXPECT_EQ(st, IlqrStatus::kConverged) << to_string(st);
  // --- Ipopt
  const Ipopt::SmartPtr<TranscriptionNlp> nlp = solve_transcription(pr, model);
  Comparison c;
  if (nlp->u.size() != static_cast<std::size_t>(pr.N)) {
    ADD_FAILURE() << "Ipopt returned no point";
    return c;
  }
  VectorX xn;
  for (int t = 0; t < pr.N; ++t) {
    const std::size_t i = static_cast<std::size_t>(t);
    c.du = std::max(c.du, (s.control(t) - nlp->u[i]).lpNorm<Eigen::Infinity>());
    model.step(nlp->x[i], nlp->u[i], xn);
    c.ipopt_defect = std::max(c.ipopt_defect, (nlp->x[i + 1] - xn).lpNorm<Eigen::Infinity>());
    for (int j = 0; j < kNu; ++j) {
      c.ilqr_inside = c.ilqr_inside && s.control(t)(j) >= pr.u_min(j) &&
                      s.control(t)(j) <= pr.u_max(j);
      c.ilqr_at_upper += s.control(t)(j) == pr.u_max(j) ? 1 : 0;
      c.ipopt_near_upper += nlp->u[i](j) > pr.u_max(j) - kTolU ? 1 : 0;
      c.ipopt_strictly_upper += nlp->u[i](j) > pr.u_max(j) - 1e-9 ? 1 : 0;
    }
  }
  for (int t = 0; t <= pr.N; ++t)
    c.dx = std::max(c.dx, (s.state(t) - nlp->x[static_cast<std::size_t>(t)])
                              .lpNorm<Eigen::Infinity>());
  c.dJ = std::abs(s.cost() - nlp->objective) / nlp->objective;
  std::printf("[ info ] iLQR %d it (%s), J %.12e | Ipopt J %.12e | max|du| %.3e rad/s, "
              "max|dx| %.3e, rel dJ %.3e, defect %.3e, at upper: iLQR %d Ipopt %d\n",
              s.stats().iterations, to_string(s.stats().convergence), s.cost(), nlp->objective,
              c.du, c.dx, c.dJ, c.ipopt_defect, c.ilqr_at_upper, c.ipopt_near_upper);
  return c;
}


TEST(IlqrIpopt, AgreesWithDirectTranscriptionDefaultBounds) {
  const Problem pr = make_problem(0.0);  // bounds [0, 1200] rad/s, inactive here
  const Comparison c = solve_both(pr);
  EXPECT_LE(c.ipopt_defect, 1e-10);
  EXPECT_LE(c.du, kTolU);
  EXPECT_LE(c.dx, kTolX);
  EXPECT_LE(c.dJ, kTolJ);
  EXPECT_TRUE(c.ilqr_inside);
}

TEST(IlqrIpopt, AgreesWithDirectTranscriptionTightBounds) {
  const Problem pr = make_problem(5.0);  // rotor_speed_max = trim + 5 rad/s: the climb saturates
  const Comparison c = solve_both(pr);
  EXPECT_LE(c.ipopt_defect, 1e-10);
  EXPECT_TRUE(c.ilqr_inside);
  EXPECT_GT(c.ilqr_at_upper, 0) << "the bound should be active";
  // same active set up to weakly active entries (zero multiplier), where the interior point
  // stops a little inside the box: every entry iLQR puts on the bound is within kTolU of it
  // in Ipopt (also implied by du), and every entry Ipopt pins within 1e-9 is on it in iLQR
  EXPECT_LE(c.ilqr_at_upper, c.ipopt_near_upper);
  EXPECT_LE(c.ipopt_strictly_upper, c.ilqr_at_upper);
  EXPECT_LE(c.du, kTolU);
  EXPECT_LE(c.dx, kTolX);
  EXPECT_LE(c.dJ, kTolJ);
}

// ---- the rope-tension floor --------------------------------------------------------------

// T_1, T_2 [N] at (x, u), from model.hpp (not through the constraint function).
Eigen::Vector2d rope_tensions(const Params& p, const VectorX& x, const VectorU& u) {
  VectorQ q, qd, qdd;
  split_state<VectorX, double>(x, q, qd);
  Eigen::Vector2d T;
  accelerations_and_tensions<double>(p, q, qd, u, qdd, T);
  return T;
}

// The whole system asked to move 5 cm down and 5 cm sideways (+y) from hover in 0.3 s:
// the optimum lowers the rotor speeds at once, the payload accelerates downwards and the
// ropes unload most at the start (unconstrained: 1.28 N at t = 0, above 1.33 N from t = 5
// on and ~1.40 N later; hover 1.39 N). A floor of 1.33 N binds on the first knots only (the
// constrained optimum rides it on knots 0..5).
constexpr double kDrop = 0.05;   // [m]
constexpr double kShift = 0.05;  // [m]
constexpr double kTMin = 1.33;   // [N]

Problem make_tension_problem(double t_min) {
  Problem pr;
  pr.N = 30;
  pr.dt = 0.01;
  pr.t_min = t_min;
  const Trim tr = hover_trim(pr.params);
  pr.x0 = tr.x;
  pr.u_trim = tr.u;
  const TrackingWeights w;
  pr.Q = state_weight_matrix(w);
  pr.Qf = pr.Q;
  pr.R = input_weight_matrix(w);
  pr.u_min.setConstant(pr.params.rotor_speed_min);
  pr.u_max.setConstant(pr.params.rotor_speed_max);
  VectorX xr = tr.x;
  xr(x_pos(qi::kZP)) -= kDrop;
  xr(x_pos(qi::kYP)) += kShift;
  pr.xref.assign(static_cast<std::size_t>(pr.N + 1), xr);
  return pr;
}

void set_up_ilqr(Ilqr<SlungLoadDiscrete>& s, const Problem& pr) {
  EXPECT_TRUE(s.set_weights(pr.Q, pr.R, pr.Qf));
  EXPECT_TRUE(s.set_input_bounds(pr.u_min, pr.u_max));
  for (int t = 0; t <= pr.N; ++t) s.set_reference(t, pr.xref[static_cast<std::size_t>(t)]);
  s.set_input_reference(pr.u_trim);
  s.set_controls(pr.u_trim);
}

// Oracle: the KKT point of the same discrete problem with the rope-tension floor
//   T_k(x_t, u_t) >= T_min,  k = 1, 2,  t = 0..N-1     (c = T_min - T_k <= 0)
// found by Ipopt on the direct transcription above with the 2 N inequality rows (values and
// Jacobian from the iLQR's own constraint function, i.e. model_jacobian.hpp
// tension_jacobian), against the iLQR's augmented Lagrangian (ilqr.hpp solve()). Ipopt's
// Hessian is still Gauss-Newton: neither the dynamics' curvature nor the tension's
// (lambda^T d2 c) is in it. That changes Ipopt's steps only: its termination tests the KKT
// conditions (grad f + J_g^T lambda + bound terms = 0, feasibility, complementarity) with the
// exact first derivatives, so the point it returns is the KKT point of the true problem, and
// its lambda the true multipliers. (The iLQR's augmented Lagrangian leaves the same curvature
// out, ALTRO-style, with the same conclusion.)
// Multipliers: Ipopt's Lagrangian is f + lambda^T g; a row with g_l = -inf, g_u = 0 active at
// its upper bound has lambda >= 0, as the iLQR's lambda >= 0 on J + sum lambda c. With the NLP
// scaling off (solve_transcription) and obj_scaling_factor 1, f is J itself, the rows are c
// themselves, and the two lambdas are the same numbers [cost units / N]; Ipopt's inactive rows
// carry lambda ~ mu / slack ~ 1e-10 instead of 0.
// Checked: the floor binds (the unconstrained iLQR optimum goes below T_min on a proper subset
// of the knots); the constrained iLQR converges with max c <= 1e-8 N; controls, states and
// cost agree with Ipopt; the active rows agree (iLQR lambda > 0 <=> Ipopt c >= -1e-6 N <=>
// Ipopt lambda >= 1e-6 max lambda, with wide margins on both sides); the multipliers agree.
//
// Tolerances. Controls kTolU = 1e-4 rad/s and states kTolX = 1e-7 as the tests above: on the
// active rows' tangent space the reduced problem is still strongly convex with modulus >= R,
// and the floor itself is met to its tolerance 1e-8 N, which with |dT/du_t| ~ 1.9e-3 N s/rad
// moves u by ~5e-6 rad/s at most. Multipliers: on an active knot lambda is the rest of the
// u-gradient divided by |cu| ~ 1.9e-3 N s/rad, so a gradient resolved to ~1e-8 gives
// lambda to ~5e-6; allowed 1e-5 of max lambda (~2.3, so 2.3e-5 absolute). Cost: stationary,
// plus first order in the constraint values, sum lambda (|c| of either point) ~ 1e-9.
TEST(IlqrIpopt, TensionConstrainedOptimumAndMultipliersMatchIpopt) {
  using Clock = std::chrono::steady_clock;
  constexpr double kTolLambda = 1e-5;   // relative to max lambda
  constexpr double kActiveGap = 1e-6;   // [N] Ipopt's row counts as active when c >= -gap
  constexpr double kActiveLambda = 1e-6;  // or its lambda >= this times max lambda
  const Problem pr = make_tension_problem(kTMin);
  const SlungLoadDiscrete model(pr.params, pr.dt);
  IlqrOptions o;
  o.cost_tolerance = 1e-15;
  o.feedforward_tolerance = 1e-12;
  o.converged_feedforward_max = 1e-9;
  o.max_iterations = 100;
  o.constraints.tolerance = 1e-8;
  o.constraints.max_outer_updates = 30;

  // the floor binds: the unconstrained optimum goes below it on some knots, not all
  Ilqr<SlungLoadDiscrete> free_solver(model, pr.N, o);
  set_up_ilqr(free_solver, pr);
  ASSERT_EQ(free_solver.solve(pr.x0), IlqrStatus::kConverged);
  double free_min = 1e9;
  int free_below = 0;
  for (int t = 0; t < pr.N; ++t) {
    const Eigen::Vector2d T = rope_tensions(pr.params, free_solver.state(t),
                                            free_solver.control(t));
    free_min = std::min(free_min, T.minCoeff());
    free_below += T.minCoeff() < pr.t_min ? 1 : 0;
  }
  EXPECT_LT(free_min, pr.t_min);
  EXPECT_GT(free_below, 0);
  EXPECT_LT(free_below, pr.N);

  // (a) the iLQR with the floor
  const Clock::time_point t0 = Clock::now();
  Ilqr<SlungLoadDiscrete> s(model, pr.N, o);
  set_up_ilqr(s, pr);
  ASSERT_TRUE(add_slung_load_constraints(s, SlungLoadConstraintSpec{pr.t_min}));
  ASSERT_EQ(s.num_constraint_rows(), 2);
  const IlqrStatus st = s.solve(pr.x0);
  const Clock::time_point t1 = Clock::now();
  EXPECT_EQ(st, IlqrStatus::kConverged) << to_string(st);
  EXPECT_LE(s.stats().max_constraint_violation, o.constraints.tolerance);
  EXPECT_GE(s.stats().outer_updates, 2);

  // (b) Ipopt on the transcription with the tension rows
  const Ipopt::SmartPtr<TranscriptionNlp> nlp = solve_transcription(pr, model);
  const Clock::time_point t2 = Clock::now();
  ASSERT_EQ(nlp->u.size(), static_cast<std::size_t>(pr.N));
  ASSERT_EQ(nlp->lambda_tension.size(), static_cast<std::size_t>(pr.N));

  double lam_max = 0.0, lam_sum = 0.0;
  for (int t = 0; t < pr.N; ++t) {
    lam_max = std::max(lam_max, s.multiplier(t).head<2>().maxCoeff());
    lam_sum += s.multiplier(t).head<2>().sum();
  }
  ASSERT_GT(lam_max, 0.0);
  double du = 0.0, dx = 0.0, dlam = 0.0, defect = 0.0, J_ilqr = 0.0;
  double ilqr_floor_gap = 0.0;       // max |T - T_min| over the iLQR's active rows
  double ilqr_inactive_min = 1e9;    // min T - T_min over its inactive rows
  double ilqr_active_lam_min = 1e9;  // min lambda over its active rows
  double ipopt_active_gap = 0.0;     // max |c| over Ipopt's active rows
  double ipopt_inactive_c = -1e9;    // max c over Ipopt's inactive rows
  double ipopt_inactive_lam = 0.0;   // max lambda over Ipopt's inactive rows
  int active_ilqr = 0, active_ipopt = 0, mismatched = 0, active_knots = 0;
  VectorX xn;
  for (int t = 0; t < pr.N; ++t) {
    const std::size_t i = static_cast<std::size_t>(t);
    du = std::max(du, (s.control(t) - nlp->u[i]).lpNorm<Eigen::Infinity>());
    model.step(nlp->x[i], nlp->u[i], xn);
    defect = std::max(defect, (nlp->x[i + 1] - xn).lpNorm<Eigen::Infinity>());
    J_ilqr += s.stage_cost(t, s.state(t), s.control(t));
    const Eigen::Vector2d T = rope_tensions(pr.params, s.state(t), s.control(t));
    bool knot_active = false;
    for (int k = 0; k < 2; ++k) {
      const double lam = s.multiplier(t)(k), lam_ip = nlp->lambda_tension[i](k);
      const double c_ip = nlp->c_tension[i](k);
      dlam = std::max(dlam, std::abs(lam - lam_ip));
      const bool a = lam > 0.0;
      const bool a_c = c_ip >= -kActiveGap, a_lam = lam_ip >= kActiveLambda * lam_max;
      mismatched += (a != a_c || a != a_lam) ? 1 : 0;
      active_ilqr += a ? 1 : 0;
      active_ipopt += a_c ? 1 : 0;
      knot_active = knot_active || a;
      if (a) {
        ilqr_floor_gap = std::max(ilqr_floor_gap, std::abs(T(k) - pr.t_min));
        ilqr_active_lam_min = std::min(ilqr_active_lam_min, lam);
      } else {
        ilqr_inactive_min = std::min(ilqr_inactive_min, T(k) - pr.t_min);
      }
      if (a_c) {
        ipopt_active_gap = std::max(ipopt_active_gap, std::abs(c_ip));
      } else {
        ipopt_inactive_c = std::max(ipopt_inactive_c, c_ip);
        ipopt_inactive_lam = std::max(ipopt_inactive_lam, lam_ip);
      }
    }
    active_knots += knot_active ? 1 : 0;
  }
  J_ilqr += s.terminal_cost(s.state(pr.N));
  for (int t = 0; t <= pr.N; ++t)
    dx = std::max(dx, (s.state(t) - nlp->x[static_cast<std::size_t>(t)])
                          .lpNorm<Eigen::Infinity>());
  const double dJ = std::abs(J_ilqr - nlp->objective);
  const double tol_J =
      kTolJ * nlp->objective + lam_sum * (s.stats().max_constraint_violation + ipopt_active_gap);
  std::printf("[ info ] unconstrained: min T %.4f N, %d of %d knots below T_min %.2f N\n",
              free_min, free_below, pr.N, pr.t_min);
  std::printf("[ info ] iLQR %d updates, %d it, %.1f ms, max c %.2e N, J %.12e | Ipopt %d it, "
              "%.1f ms, J %.12e, defect %.1e\n",
              s.stats().outer_updates, s.stats().iterations,
              1e3 * std::chrono::duration<double>(t1 - t0).count(),
              s.stats().max_constraint_violation, J_ilqr, nlp->iterations, 1e3 * std::chrono::duration<double>(t2 - t1).count(),
              nlp->objective, defect);
  std::printf("[ info ] max|du| %.3e rad/s, max|dx| %.3e, |dJ| %.3e (allowed %.1e), "
              "max|dlambda| %.3e (%.2e of max lambda %.4f)\n",
              du, dx, dJ, tol_J, dlam, dlam / lam_max, lam_max);
  std::printf("[ info ] active rows: iLQR %d, Ipopt %d, mismatched %d; active knots %d of %d; "
              "iLQR: |T - T_min| <= %.1e on active rows, min lambda %.3f there, T - T_min >= "
              "%.2e on inactive ones | Ipopt: |c| <= %.1e on active, c <= %.2e and lambda <= "
              "%.1e on inactive\n",
              active_ilqr, active_ipopt, mismatched, active_knots, pr.N, ilqr_floor_gap,
              ilqr_active_lam_min, ilqr_inactive_min, ipopt_active_gap, ipopt_inactive_c,
              ipopt_inactive_lam);
  EXPECT_LE(defect, 1e-10);
  EXPECT_LE(du, kTolU);
  EXPECT_LE(dx, kTolX);
  EXPECT_LE(dJ, tol_J);
  EXPECT_LE(dlam, kTolLambda * lam_max);
  // a proper subset of the knots binds, the same in both
  EXPECT_EQ(mismatched, 0);
  EXPECT_GT(active_knots, 0);
  EXPECT_LT(active_knots, pr.N);
  EXPECT_LE(ilqr_floor_gap, o.constraints.tolerance);
  EXPECT_GE(ilqr_inactive_min, -o.constraints.tolerance);
}

}  // namespace
