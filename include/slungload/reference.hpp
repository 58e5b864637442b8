#pragma once
// The spiral reference of section 4:
//   x_d = r t sin(w t),  y_d = r t cos(w t),  z_d = z0 + c t        (paper: r = 0.2, w = 0.3,
//                                                                     z0 = 1, c = 0.1)
// with the velocities from the analytic derivatives
//   xd_d = r sin(w t) + r w t cos(w t),  yd_d = r cos(w t) - r w t sin(w t),  zd_d = c.
// Every other reference state is the trim's (rope angles, attitudes; zero rates).
#include <cmath>

#include "slungload/state.hpp"

namespace slungload {

struct SpiralSpec {
  double radius_rate = 0.2;   ///< r [m/s]: the radius grows as r t
  double angular_rate = 0.3;  ///< w [rad/s]
  double z0 = 1.0;            ///< initial height [m]
  double climb_rate = 0.1;    ///< c [m/s]
};

/// Payload position and velocity of the spiral at time t.
inline void spiral_payload(const SpiralSpec& s, double t, Vector3& pos, Vector3& vel) {
  const double sw = std::sin(s.angular_rate * t), cw = std::cos(s.angular_rate * t);
  const double r = s.radius_rate;
  pos << r * t * sw, r * t * cw, s.z0 + s.climb_rate * t;
  vel << r * sw + r * s.angular_rate * t * cw, r * cw - r * s.angular_rate * t * sw,
      s.climb_rate;
}

/// Full reference state at time t: the trim state with the payload position and velocity
/// replaced by the spiral's. x_trim must be the trim at the spiral's start (t = 0).
inline void spiral_reference(const SpiralSpec& s, const VectorX& x_trim, double t,
                             VectorX& x_ref) {
  Vector3 pos, vel;
  spiral_payload(s, t, pos, vel);
  x_ref = x_trim;
  for (int i = 0; i < 3; ++i) {
    x_ref(x_pos(qi::kXP + i)) = pos(i);
    x_ref(x_vel(qi::kXP + i)) = vel(i);
  }
}

}  // namespace slungload
