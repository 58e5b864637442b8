#pragma once
// The symmetric hover trim in closed form (no Ipopt): for firmware, tests and benchmarks.
//
// Configuration: both ropes in the x-z plane, alpha_1 = alpha_2 = 90 deg, beta_1 = +45 deg,
// beta_2 = -45 deg (splayed +-45 deg from the vertical), yaw 0, roll 0, at rest, all rotor
// speeds of a quadrotor equal (the eq.-(4) hub forces then cancel). Statics:
//   payload:      T_1 d_1 + T_2 d_2 = m_P g E3 with the rope directions at +-45 deg:
//                 each rope carries a vertical and a horizontal component Ts = m_P g / 2
//   quadrotor k:  thrust vector F_k = m_k g E3 + (rope pull) = (-+Ts, 0, m_k g + Ts)
//                 |F_k| = hypot(Ts, m_k g + Ts) = 4 kF w_k^2,  pitch theta_k = -+atan2(Ts, m_k g + Ts)
// so w_k = sqrt(|F_k| / (4 kF)). test_trim checks it against the Ipopt trim.
#include <cmath>

#include "slungload/model/constants.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace slungload {

struct HoverTrim {
  VectorX x = VectorX::Zero();
  VectorU u = VectorU::Zero();
  Eigen::Vector2d tensions = Eigen::Vector2d::Zero();  ///< T_1, T_2 [N]
};

/// The closed-form symmetric hover trim with the payload at `payload_position`.
inline HoverTrim symmetric_hover_trim(const Params& p,
                                      const Vector3& payload_position = Vector3(0.0, 0.0, 1.0)) {
  HoverTrim tr;
  const double Ts = 0.5 * p.payload_mass * p.gravity;  // each component of each rope tension
  for (int i = 0; i < 3; ++i) tr.x(x_pos(qi::kXP + i)) = payload_position(i);
  tr.x(x_pos(qi::kAlpha1)) = kPi / 2.0;
  tr.x(x_pos(qi::kBeta1)) = kPi / 4.0;
  tr.x(x_pos(qi::kAlpha2)) = kPi / 2.0;
  tr.x(x_pos(qi::kBeta2)) = -kPi / 4.0;
  for (int k = 0; k < kNumQuads; ++k) {
    const double mg = p.quad[static_cast<std::size_t>(k)].mass * p.gravity;
    const double sign = (k == 0) ? -1.0 : 1.0;
    tr.x(x_pos(qi::eta(k) + 1)) = sign * std::atan2(Ts, mg + Ts);
    const double w = std::sqrt(std::hypot(Ts, mg + Ts) / (4.0 * p.k_thrust));
    for (int j = 0; j < kRotorsPerQuad; ++j) tr.u(u_rotor(k, j)) = w;
    tr.tensions(k) = Ts * std::sqrt(2.0);
  }
  return tr;
}

}  // namespace slungload
