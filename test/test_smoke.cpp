// Smoke test: the core instantiates for double, float and the autodiff scalar, and the
// hover-like state gives finite accelerations.
#include <gtest/gtest.h>

#include "slungload/slungload.hpp"
#include "support/fixtures.hpp"

namespace {
using namespace slungload;

VectorX nominal_state() { return fixtures::hover_configuration(); }

TEST(Smoke, InstantiatesForDoubleFloatAutodiff) {
  const Params p;
  const VectorX x = nominal_state();
  const VectorU u = VectorU::Constant(700.0);
  VectorX xd;
  dynamics<double>(p, x, u, xd);
  EXPECT_TRUE(xd.allFinite());
  VecX<float> xf = x.cast<float>(), xdf;
  VecU<float> uf = u.cast<float>();
  dynamics<float>(p, xf, uf, xdf);
  EXPECT_NEAR(xdf(x_vel(qi::kZP)), xd(x_vel(qi::kZP)), 1e-3);
  VectorX fx;
  MatrixXX A;
  MatrixXU B;
  continuous_jacobians(p, x, u, fx, A, B);
  EXPECT_TRUE((fx - xd).norm() < 1e-12);
  EXPECT_TRUE(A.allFinite() && B.allFinite());
}
}  // namespace
