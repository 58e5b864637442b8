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
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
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
#include <IpTNLP.hpp>
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

#include "slungload/model/discrete.hpp"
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

class TranscriptionNlp : public Ipopt::TNLP {
 public:
  TranscriptionNlp(const Problem& pr, const SlungLoadDiscrete& model) : pr_(pr), model_(model) {}

  std::vector<VectorU> u;  // solution
  std::vector<VectorX> x;  // 0..N
  double objective = 0.0;
  Ipopt::SolverReturn status = Ipopt::UNASSIGNED;

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac_g, Index& nnz_h_lag,
                    IndexStyleEnum& index_style) override {
    n = kBlock * pr_.N;
    m = kNx * pr_.N;
    nnz_jac_g = pr_.N * (kNx + kNx * kNu) + (pr_.N - 1) * kNx * kNx;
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
                         const Number*, Index, const Number*, const Number*, Number obj,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    status = st;
    objective = obj;
    u.clear();
    x.clear();
    x.push_back(pr_.x0);
    for (int t = 0; t < pr_.N; ++t) {
      u.push_back(input(z, t));
      x.push_back(state(z, t + 1));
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

  const Problem& pr_;
  const SlungLoadDiscrete& model_;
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
  const SlungLoadDiscrete model(pr.params, 1e-3);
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
  EXPECT_EQ(app->Initialize(), Ipopt::Solve_Succeeded);
  const Ipopt::ApplicationReturnStatus ast = app->OptimizeTNLP(Ipopt::SmartPtr<Ipopt::TNLP>(nlp));
  EXPECT_EQ(ast, Ipopt::Solve_Succeeded) << "Ipopt status " << static_cast<int>(ast);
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

}  // namespace
