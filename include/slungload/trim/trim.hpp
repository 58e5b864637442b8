#pragma once
// Hover trim of the two-quadrotor slung-load system (target slungload::trim, solved with Ipopt).
//
// Given the payload position, the four rope angles (alpha_k, beta_k) and the two yaw angles,
// find the roll/pitch of both quadrotors and the 8 rotor speeds such that the system is at
// rest:  qddot(q, qdot = 0, u) = 0  (all 13 generalised accelerations of the core model).
//
// A rest configuration exists only if the payload statics can be met with taut ropes:
//   m_P g E3 = T1 rho1 + T2 rho2,   T1 > 0, T2 > 0,
// i.e. gravity lies in the plane of the two ropes and between them. solve_trim() checks this
// first and rejects the request with std::invalid_argument if it fails. It then solves the
// trim equations with Ipopt and only returns a point that Ipopt reports as solved AND whose
// residual |qddot| is within the requested tolerance; anything else is a TrimError.
//
// This header does not include Ipopt. The library serialises its Ipopt calls (Ipopt 3.11's
// MUMPS interface is not thread-safe), so solve_trim() may be called from several threads.
#include <array>
#include <stdexcept>
#include <string>

#include <Eigen/Core>

#include "slungload/model/constants.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace slungload::trim {

/// What to trim. Angles in radians (coordinates of q, see state.hpp), position in metres.
struct TrimRequest {
  Eigen::Vector3d payload_position{0.0, 0.0, 1.0};  ///< xi_P [m]
  std::array<double, 2> alpha{kPi / 2, kPi / 2};     ///< rope angles alpha_1, alpha_2 [rad]
  std::array<double, 2> beta{kPi / 4, -kPi / 4};     ///< rope angles beta_1, beta_2 [rad]
  std::array<double, 2> yaw{0.0, 0.0};               ///< quadrotor yaw psi_1, psi_2 [rad]
  /// Required residual |qddot|_2 at the trim [mixed m/s^2 and rad/s^2]; >= kMinTolerance.
  double tolerance = 1e-10;
  int print_level = 0;  ///< Ipopt print_level, 0 (silent) .. 12
};

/// Smallest accepted TrimRequest::tolerance: the rounding floor of |qddot| in double.
inline constexpr double kMinTolerance = 1e-12;

/// A verified trim.
struct TrimResult {
  VectorX x;  ///< state (26): requested q with the solved roll/pitch, qdot = 0
  VectorU u;  ///< rotor speeds (8) [rad/s], within [rotor_speed_min, rotor_speed_max]
  double residual = 0.0;        ///< |qddot(x, u)|_2 at the trim
  Eigen::Vector2d tensions;     ///< rope tensions T1, T2 [N] (accelerations_and_tensions)
  int ipopt_status = 0;         ///< Ipopt ApplicationReturnStatus (0 = Solve_Succeeded)
  std::string ipopt_status_name;
  int iterations = 0;           ///< Ipopt iterations
};

/// No trim was found: Ipopt did not succeed, or its point is not a trim within the tolerance.
/// what() names Ipopt's status (name and number) and the residual at Ipopt's last point.
class TrimError : public std::runtime_error {
 public:
  TrimError(const std::string& message, int ipopt_status, std::string ipopt_status_name,
            double residual, int iterations);
  /// Ipopt's ApplicationReturnStatus as an int (0 = Solve_Succeeded, 2 = Infeasible_Problem_
  /// Detected, -1 = Maximum_Iterations_Exceeded, ...).
  int ipopt_status() const noexcept { return ipopt_status_; }
  const std::string& ipopt_status_name() const noexcept { return ipopt_status_name_; }
  /// |qddot|_2 at Ipopt's last point (NaN if Ipopt returned no point).
  double residual() const noexcept { return residual_; }
  int iterations() const noexcept { return iterations_; }

 private:
  int ipopt_status_;
  std::string ipopt_status_name_;
  double residual_;
  int iterations_;
};

/// Solves the hover trim for request r.
/// Throws std::invalid_argument (message names the field) if p fails validate(), if r has a
/// non-finite or out-of-range field, or if the rope configuration admits no rest state;
/// throws TrimError if Ipopt finds no trim within the rotor-speed bounds and the tolerance.
TrimResult solve_trim(const Params& p, const TrimRequest& r = TrimRequest{});

}  // namespace slungload::trim
