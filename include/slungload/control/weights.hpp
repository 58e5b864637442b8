#pragma once
// Tracking weights shared by the LQR and the iLQR:
//   stage cost 1/2 e^T Q e + 1/2 du^T R du,  e = x - x_ref,  du = u - u_trim.
// The paper's printed Q puts zero weight on every angle, which makes (A, Q^1/2) undetectable
// at the hover trim (rotating a quadrotor about its tilted thrust axis is an unobserved
// marginal mode; test_lqr shows it), and its R is cut off in the source. Defaults instead:
// 1000 on payload positions, 100 on
// payload velocities, 100 on rope angles, 10 on their rates, 100 on roll/pitch, 10 on their
// rates, 100 on yaw, 10 on yaw rates; R = 1e-4 I.
#include <cmath>

#include "slungload/model/state.hpp"

namespace slungload {

struct TrackingWeights {
  double payload_position = 1000.0;
  double payload_velocity = 100.0;
  double rope_angle = 100.0;
  double rope_rate = 10.0;
  double attitude = 100.0;       ///< roll and pitch
  double attitude_rate = 10.0;
  double yaw = 100.0;
  double yaw_rate = 10.0;
  double rotor = 1e-4;           ///< R = rotor * I
};

/// Diagonal Q (26x26) in the x layout of eq. (9).
inline MatrixXX state_weight_matrix(const TrackingWeights& w) {
  VectorX d;
  for (int i = 0; i < kNq; ++i) {
    double wp = 0.0, wv = 0.0;
    if (i <= qi::kZP) {
      wp = w.payload_position;
      wv = w.payload_velocity;
    } else {
      const int k = (i >= qi::kAlpha2) ? 1 : 0;
      const int local = i - qi::alpha(k);  // 0 alpha, 1 beta, 2 phi, 3 theta, 4 psi
      if (local <= 1) {
        wp = w.rope_angle;
        wv = w.rope_rate;
      } else if (local <= 3) {
        wp = w.attitude;
        wv = w.attitude_rate;
      } else {
        wp = w.yaw;
        wv = w.yaw_rate;
      }
    }
    d(x_pos(i)) = wp;
    d(x_vel(i)) = wv;
  }
  return d.asDiagonal();
}

/// R = rotor * I (8x8).
inline Eigen::Matrix<double, kNu, kNu> input_weight_matrix(const TrackingWeights& w) {
  return Eigen::Matrix<double, kNu, kNu>::Identity() * w.rotor;
}

/// Name of a weight field and whether it is usable (finite, >= 0; rotor > 0), or nullptr.
inline const char* invalid_weight(const TrackingWeights& w) {
  const auto bad = [](double v) { return !std::isfinite(v) || v < 0.0; };
  if (bad(w.payload_position)) return "payload_position";
  if (bad(w.payload_velocity)) return "payload_velocity";
  if (bad(w.rope_angle)) return "rope_angle";
  if (bad(w.rope_rate)) return "rope_rate";
  if (bad(w.attitude)) return "attitude";
  if (bad(w.attitude_rate)) return "attitude_rate";
  if (bad(w.yaw)) return "yaw";
  if (bad(w.yaw_rate)) return "yaw_rate";
  if (bad(w.rotor) || !(w.rotor > 0.0)) return "rotor";
  return nullptr;
}

}  // namespace slungload
