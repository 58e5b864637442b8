#pragma once
// Physical parameters of the two-quadrotor slung-load system.
// Defaults: table 2 of the paper, plus the rotor coefficients kF, kM the paper omits.
#include <array>
#include <cmath>

#include "slungload/model/state.hpp"

namespace slungload {

/// How the horizontal rotor force of eq. (4) is modelled.
enum class RotorDragModel {
  /// The paper's eq. (4): a horizontal force +-kM w^2 e1/e2 at each hub. Besides the yaw
  /// torque L_Q kM (w1^2 - w2^2 + w3^2 - w4^2) it produces a small net lateral force
  /// kM [(w2^2 - w4^2), (w1^2 - w3^2), 0] in the body frame. Default.
  kPaperHubForces,
  /// The same yaw torque as a pure body torque, with no net force.
  kPureYawTorque,
};

struct QuadParams {
  double mass = 0.55;                              ///< m_Q [kg]
  std::array<double, 3> inertia{4.4e-3, 4.4e-3, 8.8e-3};  ///< I_Qx, I_Qy, I_Qz [kg m^2]
  double arm_length = 0.17;                        ///< L_Q [m]
  double rope_length = 1.0;                        ///< L_r [m]
};

struct Params {
  double payload_mass = 0.2;                 ///< m_P [kg]
  QuadParams quad[kNumQuads]{};  ///< per-quadrotor parameters (a C array: indexed by int k)
  double gravity = 9.81;                     ///< g [m/s^2], gravity is -g E3 (E3 up)
  double k_thrust = 2.98e-6;                 ///< kF [N/(rad/s)^2]
  double k_moment = 6.7e-7;                  ///< kM [N/(rad/s)^2]
  /// Rotor inertia I_r [kg m^2]. Kept for completeness: it does not enter the paper's
  /// energies (eq. 2) and no gyroscopic term uses it.
  double rotor_inertia = 4.4e-5;
  RotorDragModel drag_model = RotorDragModel::kPaperHubForces;
  double rotor_speed_min = 0.0;     ///< lower rotor-speed bound [rad/s] (controllers, trim)
  double rotor_speed_max = 1200.0;  ///< upper rotor-speed bound [rad/s] (controllers, trim)
};

/// Result of validation: ok, or the name of the first offending field and why.
struct ParamCheck {
  bool ok = true;
  const char* field = "";
  const char* reason = "";
};

namespace detail {
inline bool check_positive(ParamCheck& r, double v, const char* field) {
  if (!r.ok) return false;
  if (!std::isfinite(v)) {
    r = ParamCheck{false, field, "must be finite"};
    return false;
  }
  if (!(v > 0.0)) {
    r = ParamCheck{false, field, "must be > 0"};
    return false;
  }
  return true;
}
}  // namespace detail

/// Every value finite; masses, inertias, lengths and coefficients > 0.
inline ParamCheck validate(const Params& p) {
  static const char* const kMass[2] = {"quad[0].mass", "quad[1].mass"};
  static const char* const kInertia[2][3] = {
      {"quad[0].inertia[0]", "quad[0].inertia[1]", "quad[0].inertia[2]"},
      {"quad[1].inertia[0]", "quad[1].inertia[1]", "quad[1].inertia[2]"}};
  static const char* const kArm[2] = {"quad[0].arm_length", "quad[1].arm_length"};
  static const char* const kRope[2] = {"quad[0].rope_length", "quad[1].rope_length"};
  ParamCheck r;
  detail::check_positive(r, p.payload_mass, "payload_mass");
  for (int k = 0; k < kNumQuads; ++k) {
    detail::check_positive(r, p.quad[k].mass, kMass[k]);
    for (std::size_t i = 0; i < 3; ++i)
      detail::check_positive(r, p.quad[k].inertia[i], kInertia[k][i]);
    detail::check_positive(r, p.quad[k].arm_length, kArm[k]);
    detail::check_positive(r, p.quad[k].rope_length, kRope[k]);
  }
  detail::check_positive(r, p.gravity, "gravity");
  detail::check_positive(r, p.k_thrust, "k_thrust");
  detail::check_positive(r, p.k_moment, "k_moment");
  detail::check_positive(r, p.rotor_inertia, "rotor_inertia");
  if (r.ok && !(std::isfinite(p.rotor_speed_min) && p.rotor_speed_min >= 0.0))
    r = ParamCheck{false, "rotor_speed_min", "must be finite and >= 0"};
  if (r.ok && !(std::isfinite(p.rotor_speed_max) && p.rotor_speed_max > p.rotor_speed_min))
    r = ParamCheck{false, "rotor_speed_max", "must be finite and > rotor_speed_min"};
  return r;
}

/// Factors on two parameters of a nominal model, as an online estimate states them
/// (disturbance_observer.hpp, the parameter estimate): the payload mass m_P and the thrust
/// coefficient kF of the model are factor x nominal. {1, 1}: the nominal model.
struct ParameterFactors {
  double payload_mass = 1.0;
  double k_thrust = 1.0;
};

/// A stated uncertainty of a factor (the factor within 1 +- b): finite, in [0, 1).
inline bool valid_factor_bound(double b) { return std::isfinite(b) && b >= 0.0 && b < 1.0; }

/// The nominal parameters with the factors applied.
inline Params scaled(const Params& nominal, const ParameterFactors& f) {
  Params p = nominal;
  p.payload_mass *= f.payload_mass;
  p.k_thrust *= f.k_thrust;
  return p;
}

}  // namespace slungload
