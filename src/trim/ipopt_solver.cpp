// Ipopt TNLP for the trim: a square, equality-constrained feasibility problem.
//
//   find z (12)   s.t.   c(z) = 0 (12 accelerations, equations.hpp),   lower <= z <= upper
//   objective     f(z) = 0
//
// Why this formulation (and not min 1/2 |qddot|^2):
//  * The trim is a zero-residual root. As equality constraints, Ipopt's own termination test
//    is on the constraint violation, i.e. directly on the accelerations (constr_viol_tol, in
//    m/s^2 and rad/s^2), and the primal step is Newton's, converging quadratically. A
//    least-squares objective would stop on its gradient J^T c instead, which says little about
//    |c| when J is poorly conditioned (the yaw row is ~10x weaker than the others), and its
//    barrier terms would bias the minimiser by O(mu).
//  * All 13 accelerations as constraints would be "too few degrees of freedom" (13 > 12) and
//    rank deficient: the out-of-rope-plane payload row does not depend on the unknowns
//    (equations.hpp). It is checked once by solve_trim() and left out here.
//  * Jacobian: exact, forward-mode AutoDiffScalar through the core model (dense 12 x 12).
//  * Hessian of the Lagrangian: supplied as zero (Gauss-Newton). The objective is zero and,
//    with a square nonsingular Jacobian J, the primal step of Ipopt's KKT system is
//    J dz = -c whatever the Hessian block is, so the constraint curvature (weighted by
//    multipliers that tend to 0 here) would only change the multiplier estimates. In the
//    restoration phase (no trim within the bounds) the zero block makes Ipopt's model a
//    Gauss-Newton model of min |c|_1, which is what an infeasibility certificate needs.
//  * Bounds: rotor speeds within [rotor_speed_min, rotor_speed_max] (bound_relax_factor 0, so
//    the returned speeds are never outside), roll/pitch within +-85 deg (no inverted or
//    Euler-singular attitude can be returned).
//  * Scaling: none (nlp_scaling_method none). The rows are accelerations and the unknowns are
//    O(1) (rotor speeds divided by rotor_speed_max), so the tolerances keep their meaning.
#include "ipopt_solver.hpp"

#include <stdexcept>

// Ipopt's headers come in as SYSTEM includes through PkgConfig::IPOPT (no warnings from them).
// IpSolveStatistics.hpp is needed explicitly: IpIpoptApplication.hpp only declares the class.
#include <IpIpoptApplication.hpp>
#include <IpSolveStatistics.hpp>
#include <IpTNLP.hpp>

namespace slungload::trim::detail {

namespace {

static_assert(kIpoptSolveSucceeded == Ipopt::Solve_Succeeded, "Ipopt status mismatch");
static_assert(kIpoptInfeasibleProblemDetected == Ipopt::Infeasible_Problem_Detected,
              "Ipopt status mismatch");

using Ipopt::Index;
using Ipopt::Number;

class TrimTnlp : public Ipopt::TNLP {
 public:
  TrimTnlp(const TrimEquations& eq, const VectorZ& z0, const VectorZ& lower, const VectorZ& upper,
           IpoptOutcome& out)
      : eq_(eq), z0_(z0), lower_(lower), upper_(upper), out_(out) {}

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac_g, Index& nnz_h_lag,
                    IndexStyleEnum& index_style) override {
    n = kNz;
    m = kNz;
    nnz_jac_g = kNz * kNz;  // dense
    nnz_h_lag = 0;          // Gauss-Newton, see the file comment
    index_style = C_STYLE;
    return true;
  }

  bool get_bounds_info(Index n, Number* x_l, Number* x_u, Index m, Number* g_l,
                       Number* g_u) override {
    if (n != kNz || m != kNz) return false;
    for (Index i = 0; i < n; ++i) {
      x_l[i] = lower_(i);
      x_u[i] = upper_(i);
    }
    for (Index j = 0; j < m; ++j) g_l[j] = g_u[j] = 0.0;
    return true;
  }

  bool get_starting_point(Index n, bool init_x, Number* x, bool init_z, Number* /*z_L*/,
                          Number* /*z_U*/, Index /*m*/, bool init_lambda,
                          Number* /*lambda*/) override {
    if (n != kNz || !init_x || init_z || init_lambda) return false;
    for (Index i = 0; i < n; ++i) x[i] = z0_(i);
    return true;
  }

  bool eval_f(Index /*n*/, const Number* /*x*/, bool /*new_x*/, Number& obj_value) override {
    obj_value = 0.0;
    return true;
  }

  bool eval_grad_f(Index n, const Number* /*x*/, bool /*new_x*/, Number* grad_f) override {
    for (Index i = 0; i < n; ++i) grad_f[i] = 0.0;
    return true;
  }

  bool eval_g(Index n, const Number* x, bool /*new_x*/, Index m, Number* g) override {
    if (n != kNz || m != kNz) return false;
    VectorZ c;
    evaluate(eq_, Eigen::Map<const VectorZ>(x), c);
    if (!c.allFinite()) return false;  // Ipopt cuts the step back
    for (Index j = 0; j < m; ++j) g[j] = c(j);
    return true;
  }

  bool eval_jac_g(Index n, const Number* x, bool /*new_x*/, Index m, Index nele_jac, Index* iRow,
                  Index* jCol, Number* values) override {
    if (n != kNz || m != kNz || nele_jac != kNz * kNz) return false;
    if (values == nullptr) {  // structure: dense, row-major
      for (Index r = 0; r < kNz; ++r)
        for (Index col = 0; col < kNz; ++col) {
          iRow[r * kNz + col] = r;
          jCol[r * kNz + col] = col;
        }
      return true;
    }
    VectorZ c;
    MatrixZ J;
    evaluate_with_jacobian(eq_, Eigen::Map<const VectorZ>(x), c, J);
    if (!J.allFinite()) return false;
    for (Index r = 0; r < kNz; ++r)
      for (Index col = 0; col < kNz; ++col) values[r * kNz + col] = J(r, col);
    return true;
  }

  bool eval_h(Index /*n*/, const Number* /*x*/, bool /*new_x*/, Number /*obj_factor*/,
              Index /*m*/, const Number* /*lambda*/, bool /*new_lambda*/, Index nele_hess,
              Index* /*iRow*/, Index* /*jCol*/, Number* /*values*/) override {
    return nele_hess == 0;  // no entries: the Hessian block is zero
  }

  bool intermediate_callback(Ipopt::AlgorithmMode /*mode*/, Index iter, Number /*obj_value*/,
                             Number /*inf_pr*/, Number /*inf_du*/, Number /*mu*/,
                             Number /*d_norm*/, Number /*regularization_size*/,
                             Number /*alpha_du*/, Number /*alpha_pr*/, Index /*ls_trials*/,
                             const Ipopt::IpoptData* /*ip_data*/,
                             Ipopt::IpoptCalculatedQuantities* /*ip_cq*/) override {
    out_.iterations = iter;
    return true;
  }

  void finalize_solution(Ipopt::SolverReturn /*status*/, Index n, const Number* x,
                         const Number* /*z_L*/, const Number* /*z_U*/, Index /*m*/,
                         const Number* /*g*/, const Number* /*lambda*/, Number /*obj_value*/,
                         const Ipopt::IpoptData* /*ip_data*/,
                         Ipopt::IpoptCalculatedQuantities* /*ip_cq*/) override {
    if (n != kNz || x == nullptr) return;
    out_.z = Eigen::Map<const VectorZ>(x);
    out_.have_point = true;
  }

 private:
  const TrimEquations& eq_;
  VectorZ z0_, lower_, upper_;
  IpoptOutcome& out_;
};

void set_option(Ipopt::OptionsList& o, const char* name, const char* value) {
  if (!o.SetStringValue(name, value))
    throw std::logic_error(std::string("slungload::trim: Ipopt rejected option ") + name);
}
void set_option(Ipopt::OptionsList& o, const char* name, int value) {
  if (!o.SetIntegerValue(name, value))
    throw std::logic_error(std::string("slungload::trim: Ipopt rejected option ") + name);
}
void set_option(Ipopt::OptionsList& o, const char* name, double value) {
  if (!o.SetNumericValue(name, value))
    throw std::logic_error(std::string("slungload::trim: Ipopt rejected option ") + name);
}

}  // namespace

const char* ipopt_status_name(int status) {
  switch (status) {
    case Ipopt::Solve_Succeeded: return "Solve_Succeeded";
    case Ipopt::Solved_To_Acceptable_Level: return "Solved_To_Acceptable_Level";
    case Ipopt::Infeasible_Problem_Detected: return "Infeasible_Problem_Detected";
    case Ipopt::Search_Direction_Becomes_Too_Small: return "Search_Direction_Becomes_Too_Small";
    case Ipopt::Diverging_Iterates: return "Diverging_Iterates";
    case Ipopt::User_Requested_Stop: return "User_Requested_Stop";
    case Ipopt::Feasible_Point_Found: return "Feasible_Point_Found";
    case Ipopt::Maximum_Iterations_Exceeded: return "Maximum_Iterations_Exceeded";
    case Ipopt::Restoration_Failed: return "Restoration_Failed";
    case Ipopt::Error_In_Step_Computation: return "Error_In_Step_Computation";
    case Ipopt::Maximum_CpuTime_Exceeded: return "Maximum_CpuTime_Exceeded";
    case Ipopt::Not_Enough_Degrees_Of_Freedom: return "Not_Enough_Degrees_Of_Freedom";
    case Ipopt::Invalid_Problem_Definition: return "Invalid_Problem_Definition";
    case Ipopt::Invalid_Option: return "Invalid_Option";
    case Ipopt::Invalid_Number_Detected: return "Invalid_Number_Detected";
    case Ipopt::Unrecoverable_Exception: return "Unrecoverable_Exception";
    case Ipopt::NonIpopt_Exception_Thrown: return "NonIpopt_Exception_Thrown";
    case Ipopt::Insufficient_Memory: return "Insufficient_Memory";
    case Ipopt::Internal_Error: return "Internal_Error";
  }
  return "Unknown_Status";
}

IpoptOutcome solve_with_ipopt(const TrimEquations& eq, const VectorZ& z0, const VectorZ& lower,
                              const VectorZ& upper, const IpoptSettings& settings) {
  IpoptOutcome out;
  // IpoptApplicationFactory() is a global extern "C" function in Ipopt 3.11.
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
  Ipopt::OptionsList& o = *app->Options();
  set_option(o, "print_level", settings.print_level);
  set_option(o, "sb", "yes");  // no banner
  set_option(o, "tol", settings.tol);
  set_option(o, "constr_viol_tol", settings.constraint_tolerance);
  set_option(o, "max_iter", settings.max_iter);
  set_option(o, "nlp_scaling_method", "none");
  set_option(o, "bound_relax_factor", 0.0);
  set_option(o, "hessian_approximation", "exact");  // the zero (Gauss-Newton) block above

  // Initialize("") skips reading an ipopt.opt from the working directory.
  Ipopt::ApplicationReturnStatus st = app->Initialize("");
  if (st == Ipopt::Solve_Succeeded) {
    Ipopt::SmartPtr<Ipopt::TNLP> nlp = new TrimTnlp(eq, z0, lower, upper, out);
    st = app->OptimizeTNLP(nlp);
    Ipopt::SmartPtr<Ipopt::SolveStatistics> stats = app->Statistics();
    if (Ipopt::IsValid(stats)) out.iterations = stats->IterationCount();
  }
  out.status = static_cast<int>(st);
  out.status_name = ipopt_status_name(out.status);
  return out;
}

}  // namespace slungload::trim::detail
