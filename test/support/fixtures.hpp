#pragma once
// Shared fixtures of the tests and benchmarks (one copy each, as Crocoddyl's unittest/factory):
//  - the hover trim: the closed form of hover.hpp (symmetric_hover_trim), payload at (0, 0, 1);
//  - a hover-like configuration (trim angles, zero rates) for model-level tests;
//  - the spiral tracking problem of the paper for an iLQR-like solver, set up through
//    tracking.hpp's set_tracking_reference (the same path spiral_sim uses);
//  - a linear model of the linearisation contract (the random LQ problem on it: lq_problem.hpp).
// Include as "support/fixtures.hpp" (test/ and, for the benchmarks, test/ are on the include
// path). Header-only, no gtest dependency, so the benchmarks can use it.
#include <cmath>
#include <vector>

#include "slungload/model/constants.hpp"
#include "slungload/model/hover.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/model/state.hpp"
#include "slungload/control/tracking.hpp"
#include "slungload/control/weights.hpp"

namespace slungload {
namespace fixtures {

/// Hover trim state and rotor speeds.
struct Trim {
  VectorX x;
  VectorU u;
};

/// The closed-form symmetric hover trim (hover.hpp) with the payload at (0, 0, 1).
inline Trim hover_trim(const Params& p) {
  const HoverTrim h = symmetric_hover_trim(p);
  return Trim{h.x, h.u};
}
inline void hover_trim(const Params& p, VectorX& x, VectorU& u) {
  const HoverTrim h = symmetric_hover_trim(p);
  x = h.x;
  u = h.u;
}

/// The hover configuration's rope angles (alpha = pi/2, beta = +-pi/4), payload at (0, 0, 1),
/// every attitude angle and every rate zero: a regular (non-singular) state, not an
/// equilibrium.
inline VectorX hover_configuration() {
  VectorX x = VectorX::Zero();
  x(x_pos(qi::kZP)) = 1.0;
  x(x_pos(qi::kAlpha1)) = kPi / 2.0;
  x(x_pos(qi::kBeta1)) = kPi / 4.0;
  x(x_pos(qi::kAlpha2)) = kPi / 2.0;
  x(x_pos(qi::kBeta2)) = -kPi / 4.0;
  return x;
}

/// x+ = A x + B u + c: a linear model of the linearisation contract (discrete.hpp), for
/// tests whose oracle is an LQ problem.
template <int N, int M>
struct LinearModel {
  static constexpr int kStates = N;
  static constexpr int kInputs = M;
  using StateVec = Eigen::Matrix<double, N, 1>;
  using InputVec = Eigen::Matrix<double, M, 1>;
  using StateMat = Eigen::Matrix<double, N, N>;
  using InputMat = Eigen::Matrix<double, N, M>;
  StateMat A;
  InputMat B;
  StateVec c;
  void step(const StateVec& x, const InputVec& u, StateVec& x_next) const {
    x_next = A * x + B * u + c;
  }
  void linearize(const StateVec& x, const InputVec& u, StateVec& x_next, StateMat& Ao,
                 InputMat& Bo) const {
    step(x, u, x_next);
    Ao = A;
    Bo = B;
  }
};

/// What setup_spiral did; ok is false if a call on the solver refused its argument.
struct SpiralSetup {
  bool ok = false;
  MatrixXX Q;
  MatrixXX Qf;
  Eigen::Matrix<double, kNu, kNu> R;
};

/// The paper's spiral (section 4) on a horizon solver (ilqr.hpp): weights from
/// TrackingWeights (Qf = Q unless given), rotor bounds of p (unless bounded = false),
/// references sampled at t0 + t dt by set_tracking_reference, input reference and warm start
/// the trim controls.
template <class Solver>
inline SpiralSetup setup_spiral(Solver& s, const Trim& tr, const Params& p, double t0, double dt,
                                bool bounded = true, const MatrixXX* Qf = nullptr) {
  SpiralSetup r;
  const TrackingWeights w;
  r.Q = state_weight_matrix(w);
  r.R = input_weight_matrix(w);
  r.Qf = Qf != nullptr ? *Qf : r.Q;
  r.ok = s.set_weights(r.Q, r.R, r.Qf);
  if (bounded)
    r.ok = r.ok && s.set_input_bounds(VectorU::Constant(p.rotor_speed_min),
                                      VectorU::Constant(p.rotor_speed_max));
  const SpiralReference spiral;
  r.ok = r.ok && set_tracking_reference(s, spiral, tr.x, tr.u, t0, dt);
  s.set_controls(tr.u);
  return r;
}

}  // namespace fixtures
}  // namespace slungload
