#pragma once
// The random LQ tracking problem of the iLQR suites (test_ilqr, test_ilqr_truth), apart from
// fixtures.hpp: its spectral radius needs Eigen's EigenSolver, whose instantiation cost every
// unit that included fixtures.hpp several seconds of compile time.
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Eigenvalues>

#include "support/fixtures.hpp"

namespace slungload {
namespace fixtures {

/// A random LQ tracking problem on LinearModel<4, 2> (seeded): A with spectral radius 1.02,
/// Q = W W^T + 0.5 I, Qf = 3 Q, R SPD, random state and input references and x0.
struct LqProblem {
  LinearModel<4, 2> model;
  Eigen::Matrix4d Q, Qf;
  Eigen::Matrix2d R;
  std::vector<Eigen::Vector4d> xr;
  std::vector<Eigen::Vector2d> ur;
  Eigen::Vector4d x0;
  int N = 0;
};

inline LqProblem make_lq(unsigned seed, int N) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  LqProblem p;
  p.N = N;
  Eigen::Matrix4d G;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) G(i, j) = n(rng);
  // "stable-ish": spectral radius near 1 (some modes slightly unstable)
  const double rho = G.eigenvalues().cwiseAbs().maxCoeff();
  p.model.A = G * (1.02 / rho);
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 2; ++j) p.model.B(i, j) = n(rng);
  for (int i = 0; i < 4; ++i) p.model.c(i) = 0.1 * n(rng);
  Eigen::Matrix4d W;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) W(i, j) = n(rng);
  p.Q = W * W.transpose() + 0.5 * Eigen::Matrix4d::Identity();
  p.Qf = 3.0 * p.Q;
  Eigen::Matrix2d V;
  V << 1.0 + std::abs(n(rng)), 0.3 * n(rng), 0.0, 1.0 + std::abs(n(rng));
  p.R = V * V.transpose() * 0.5;
  for (int t = 0; t <= N; ++t) p.xr.emplace_back(Eigen::Vector4d(n(rng), n(rng), n(rng), n(rng)));
  for (int t = 0; t < N; ++t) p.ur.emplace_back(Eigen::Vector2d(n(rng), n(rng)));
  p.x0 = Eigen::Vector4d(n(rng), n(rng), n(rng), n(rng));
  return p;
}

}  // namespace fixtures
}  // namespace slungload
