// Evaluation of the trim equations in double and with forward-mode autodiff (one
// translation unit holds the AutoDiff instantiation of the model).
#include "equations.hpp"

#include <unsupported/Eigen/AutoDiff>

namespace slungload::trim::detail {

namespace {
using AutoDiffZ = Eigen::AutoDiffScalar<VectorZ>;
}  // namespace

void evaluate(const TrimEquations& eq, const VectorZ& z, VectorZ& c) {
  eq.residual<double>(z, c);
}

void evaluate_with_jacobian(const TrimEquations& eq, const VectorZ& z, VectorZ& c, MatrixZ& J) {
  VecZ<AutoDiffZ> za, ca;
  for (int i = 0; i < kNz; ++i) {
    za(i).value() = z(i);
    za(i).derivatives() = VectorZ::Unit(i);
  }
  eq.residual<AutoDiffZ>(za, ca);
  for (int i = 0; i < kNz; ++i) {
    c(i) = ca(i).value();
    J.row(i) = ca(i).derivatives().transpose();
  }
}

}  // namespace slungload::trim::detail
