#pragma once
// The reference states besides the payload's: the trim's (reference.hpp reference_state, the
// paper's choice), or the quasi-static configuration of the payload's acceleration.
//
// Quasi-static. Under a constant payload acceleration a, in the frame that moves with the
// payload (a translation, no rotation) every body feels the fictitious force -m a beside its
// weight -m g e3: one uniform field of "effective gravity" -g' n with
//   g' n = g e3 + a,        g' = |g e3 + a|,  n the unit vector.
// Every other force of the model is body-fixed and proportional to a rotor speed squared
// (thrust and hub forces, eqs. (3)-(4)) or a rope tension. So the hover trim rotated rigidly
// by the smallest rotation R_t taking e3 to n, with every rotor speed scaled by sqrt(g'/g)
// (forces by g'/g), is an exact relative equilibrium of that field:
//   rho_k' = R_t rho_k(alpha_k, beta_k),   R_k' = R_t R(phi_k, theta_k, psi_k),
//   omega' = omega_trim sqrt(g'/g),        R_t = I + [v]x + [v]x^2 / (1 + c),
//   v = e3 x n,  c = e3 . n                                            (Rodrigues)
// and the model's accelerations there are q_ddot = (a, 0, ..., 0) exactly (the test checks
// this against model.hpp). The coordinates come back from
//   rho = (-sin b, -cos a cos b, sin a cos b)  =>  b = asin(-rho_x), a = atan2(rho_z, -rho_y)
//   R = Rz(psi) Ry(theta) Rx(phi)  =>  theta = -asin(R_20), phi = atan2(R_21, R_22),
//                                       psi = atan2(R_10, R_00)
// For a time-varying a(t) the state is the relative equilibrium of the instantaneous a (the
// jerk is ignored); the angle rates are central differences of the angles over +-delta.
// The payload's position and velocity are the sample's, as in reference_state.
//
// Bounds: g' below kMinEffectiveGravityFraction g (a free fall or a downward acceleration
// past it has no such equilibrium) makes the function return false with x_ref, u_ref the trim
// reference; so does a rotated angle that leaves its chart (|beta'| or |theta'| within
// kChartMargin of 90 deg, or alpha' or phi' as far from the trim's: a rope tipped past the
// horizontal). Double; no allocation, no exception.
#include <algorithm>
#include <cmath>

#include <Eigen/Core>

#include "slungload/model/constants.hpp"
#include "slungload/model/kinematics.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/model/state.hpp"

namespace slungload {

/// How a horizon solver's reference states are built from a payload sample (tracking.hpp).
enum class ReferenceShape {
  kTrim,         ///< the trim's angles and rotor speeds (reference.hpp; the paper)
  kQuasiStatic,  ///< the relative equilibrium of the payload's acceleration (this file)
};

inline const char* to_string(ReferenceShape s) noexcept {
  return s == ReferenceShape::kQuasiStatic ? "quasi_static" : "trim";
}

constexpr double kMinEffectiveGravityFraction = 0.2;
constexpr double kChartMargin = 0.1;  ///< [rad]

namespace detail {
using slungload::wrap_angle;  // constants.hpp: constant time (no loop)

/// The 10 angles (alpha, beta, phi, theta, psi per quadrotor) of the trim rotated so that
/// e3 goes to n. False outside the charts.
inline bool rotated_angles(const VectorX& x_trim, const Eigen::Matrix3d& Rt,
                           Eigen::Matrix<double, 10, 1>& ang) noexcept {
  const double half_pi = 2.0 * std::atan(1.0);
  for (int k = 0; k < kNumQuads; ++k) {
    const int a = qi::alpha(k);
    const Eigen::Vector3d rho =
        Rt * rope_unit_vector<double>(x_trim(x_pos(a)), x_trim(x_pos(a + 1)));
    const Eigen::Matrix3d R =
        Rt * rotation<double>(x_trim(x_pos(a + 2)), x_trim(x_pos(a + 3)), x_trim(x_pos(a + 4)));
    const double b = std::asin(std::max(-1.0, std::min(1.0, -rho(0))));
    const double th = -std::asin(std::max(-1.0, std::min(1.0, R(2, 0))));
    if (std::abs(b) > half_pi - kChartMargin || std::abs(th) > half_pi - kChartMargin)
      return false;
    ang(5 * k + 0) = std::atan2(rho(2), -rho(1));
    ang(5 * k + 1) = b;
    ang(5 * k + 2) = std::atan2(R(2, 1), R(2, 2));
    // the chart's other edge: alpha and phi within a quarter turn of the trim's (a rope tipped
    // past the horizontal flips alpha by pi)
    if (std::abs(wrap_angle(ang(5 * k + 0) - x_trim(x_pos(a)))) > half_pi - kChartMargin ||
        std::abs(wrap_angle(ang(5 * k + 2) - x_trim(x_pos(a + 2)))) > half_pi - kChartMargin)
      return false;
    ang(5 * k + 3) = th;
    ang(5 * k + 4) = std::atan2(R(1, 0), R(0, 0));
  }
  return true;
}

/// R_t taking e3 to the direction of g e3 + a, and g' / g. False below the bound.
inline bool tilt_of(const Eigen::Vector3d& a, double gravity, Eigen::Matrix3d& Rt,
                    double& ratio) noexcept {
  const Eigen::Vector3d ge = Eigen::Vector3d(0.0, 0.0, gravity) + a;
  const double gp = ge.norm();
  if (!(gravity > 0.0) || !std::isfinite(gp) || gp < kMinEffectiveGravityFraction * gravity)
    return false;
  const Eigen::Vector3d n = ge / gp;
  const Eigen::Vector3d v(-n(1), n(0), 0.0);  // e3 x n
  const double c = n(2);                      // > 0 here unless a points far down
  if (c <= -0.5) return false;
  Eigen::Matrix3d V;
  V << 0.0, -v(2), v(1), v(2), 0.0, -v(0), -v(1), v(0), 0.0;
  Rt = Eigen::Matrix3d::Identity() + V + V * V / (1.0 + c);
  ratio = gp / gravity;
  return true;
}

}  // namespace detail

/// The quasi-static reference at t (see the top): x_ref and u_ref. delta > 0 [s] is the
/// half-width of the central difference for the angle rates. Returns false (x_ref, u_ref the
/// trim reference of reference_state and u_trim) where the equilibrium does not exist.
inline bool quasi_static_reference_state(const PayloadReference& r, double t, double delta,
                                         const VectorX& x_trim, const VectorU& u_trim,
                                         double gravity, VectorX& x_ref,
                                         VectorU& u_ref) noexcept {
  PayloadSample s, sm, sp;
  r.sample(t, s);
  reference_state(s, x_trim, x_ref);
  u_ref = u_trim;
  if (!(delta > 0.0)) return false;
  r.sample(t + delta, sp);
  r.sample(t - delta >= 0.0 ? t - delta : 0.0, sm);
  const double span = (t + delta) - (t - delta >= 0.0 ? t - delta : 0.0);
  Eigen::Matrix3d Rt, Rm, Rp;
  double ratio = 1.0, rm = 1.0, rp = 1.0;
  Eigen::Matrix<double, 10, 1> ang, am, ap;
  if (!detail::tilt_of(s.acceleration, gravity, Rt, ratio) ||
      !detail::tilt_of(sm.acceleration, gravity, Rm, rm) ||
      !detail::tilt_of(sp.acceleration, gravity, Rp, rp) ||
      !detail::rotated_angles(x_trim, Rt, ang) || !detail::rotated_angles(x_trim, Rm, am) ||
      !detail::rotated_angles(x_trim, Rp, ap))
    return false;
  for (int k = 0; k < kNumQuads; ++k) {
    for (int j = 0; j < 5; ++j) {
      const int i = qi::alpha(k) + j;
      const int m = 5 * k + j;
      x_ref(x_pos(i)) = ang(m);
      x_ref(x_vel(i)) = detail::wrap_angle(ap(m) - am(m)) / span;
    }
  }
  u_ref = u_trim * std::sqrt(ratio);
  return true;
}

}  // namespace slungload
