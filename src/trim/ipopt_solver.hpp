#pragma once
// Ipopt adapter for the trim equations (private). This header does not include Ipopt: the
// TNLP, the options and the status names live in ipopt_solver.cpp only.
#include <string>

#include "equations.hpp"

namespace slungload::trim::detail {

/// Ipopt ApplicationReturnStatus values used outside the adapter (checked against Ipopt's
/// enum by static_assert in ipopt_solver.cpp).
constexpr int kIpoptSolveSucceeded = 0;
constexpr int kIpoptInfeasibleProblemDetected = 2;

struct IpoptSettings {
  double constraint_tolerance = 1e-12;  ///< Ipopt constr_viol_tol: max-norm of c (unscaled)
  double tol = 1e-10;                   ///< Ipopt tol: overall (scaled) NLP error
  int max_iter = 200;
  int print_level = 0;
};

struct IpoptOutcome {
  int status = 0;           ///< Ipopt ApplicationReturnStatus
  std::string status_name;  ///< its enumerator name, e.g. "Solve_Succeeded"
  int iterations = 0;
  bool have_point = false;  ///< finalize_solution() delivered z
  VectorZ z = VectorZ::Zero();
};

/// Solves c(z) = 0 with lower <= z <= upper from z0 with Ipopt. Does not throw for solver
/// failures (they are in the outcome); throws std::logic_error if Ipopt rejects an option
/// (a programming error). Not thread-safe: the caller serialises calls.
IpoptOutcome solve_with_ipopt(const TrimEquations& eq, const VectorZ& z0, const VectorZ& lower,
                              const VectorZ& upper, const IpoptSettings& settings);

/// Name of an Ipopt ApplicationReturnStatus value ("Unknown_Status" if not one).
const char* ipopt_status_name(int status);

}  // namespace slungload::trim::detail
