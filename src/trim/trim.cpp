// slungload::trim::solve_trim: validation, the rope statics check, Ipopt, verification.
#include "slungload/trim/trim.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <sstream>
#include <utility>

#include "equations.hpp"
#include "ipopt_solver.hpp"
#include "slungload/model/kinematics.hpp"
#include "slungload/model/model.hpp"

namespace slungload::trim {

TrimError::TrimError(const std::string& message, int ipopt_status, std::string ipopt_status_name,
                     double residual, int iterations)
    : std::runtime_error(message),
      ipopt_status_(ipopt_status),
      ipopt_status_name_(std::move(ipopt_status_name)),
      residual_(residual),
      iterations_(iterations) {}

namespace {

using detail::kNz;
using detail::VectorZ;

/// Rope-angle and attitude distance from +-90 deg (the model's coordinate singularities).
constexpr double kSingularMargin = kDefaultSingularMarginRad;
/// Ropes closer to parallel than this (sine of the angle between them) are rejected: the
/// split of the payload weight between them is then undetermined.
constexpr double kMinRopeSine = 1e-6;
/// Each rope must carry more than this fraction of the payload weight (taut, not slack).
constexpr double kMinTensionFraction = 1e-6;

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(6);
  s << v;
  return s.str();
}

[[noreturn]] void invalid(const std::string& what) {
  throw std::invalid_argument("slungload::trim: " + what);
}

void check_params(const Params& p) {
  const ParamCheck c = validate(p);
  if (!c.ok) invalid(std::string("invalid Params.") + c.field + ": " + c.reason);
}

void check_request(const TrimRequest& r) {
  if (!r.payload_position.allFinite()) invalid("TrimRequest.payload_position must be finite");
  for (int k = 0; k < kNumQuads; ++k) {
    const std::string idx = "[" + std::to_string(k) + "]";
    const auto uk = static_cast<std::size_t>(k);
    if (!std::isfinite(r.alpha[uk])) invalid("TrimRequest.alpha" + idx + " must be finite");
    if (!std::isfinite(r.beta[uk])) invalid("TrimRequest.beta" + idx + " must be finite");
    if (!std::isfinite(r.yaw[uk])) invalid("TrimRequest.yaw" + idx + " must be finite");
    if (std::abs(std::cos(r.beta[uk])) < std::sin(kSingularMargin))
      invalid("TrimRequest.beta" + idx + " = " + fmt(r.beta[uk] * kRadToDeg) +
              " deg is within " + fmt(kSingularMargin * kRadToDeg) +
              " deg of +-90 deg (rope-angle coordinate singularity)");
  }
  if (!(std::isfinite(r.tolerance) && r.tolerance >= kMinTolerance))
    invalid("TrimRequest.tolerance = " + fmt(r.tolerance) + " must be finite and >= " +
            fmt(kMinTolerance) + " (rounding floor of |qddot|)");
  if (r.print_level < 0 || r.print_level > 12)
    invalid("TrimRequest.print_level = " + std::to_string(r.print_level) +
            " must be in [0, 12] (Ipopt print_level)");
}

/// Payload statics  m_P g E3 = T1 rho1 + T2 rho2.
struct RopeStatics {
  Vector3 rho[kNumQuads];
  Vector3 normal;            ///< unit normal of the rope plane, rho1 x rho2 / |rho1 x rho2|
  Eigen::Vector2d tension;   ///< T1, T2 [N]
};

/// Checks that the configuration admits a rest state and returns the rope statics.
///   n = rho1 x rho2;  E3 in span(rho1, rho2)  <=>  n . E3 = 0;
///   E3 = a rho1 + b rho2  with  a = (E3 x rho2) . n / |n|^2,  b = (rho1 x E3) . n / |n|^2;
///   T1 = m_P g a,  T2 = m_P g b, both must be > 0.
RopeStatics rope_statics(const Params& p, const TrimRequest& r) {
  RopeStatics s;
  for (int k = 0; k < kNumQuads; ++k) {
    const auto uk = static_cast<std::size_t>(k);
    s.rho[k] = rope_unit_vector<double>(r.alpha[uk], r.beta[uk]);
  }
  const Vector3 n = s.rho[0].cross(s.rho[1]);
  const double sine = n.norm();
  if (sine < kMinRopeSine)
    invalid("TrimRequest.alpha/beta: the two ropes are parallel (angle " +
            fmt(std::asin(std::min(1.0, sine)) * kRadToDeg) +
            " deg between them); the payload has no determined rest state");
  s.normal = n / sine;
  const Vector3 e3 = Vector3::UnitZ();
  // Out-of-plane payload acceleration -g n.E3 (equations.hpp): no choice of attitude or rotor
  // speeds changes it, so it must already be within the tolerance.
  const double out_of_plane = p.gravity * std::abs(s.normal.dot(e3));
  if (out_of_plane > r.tolerance)
    invalid("TrimRequest.alpha/beta: gravity is not in the plane of the two ropes (it makes " +
            fmt(std::asin(std::min(1.0, std::abs(s.normal.dot(e3)))) * kRadToDeg) +
            " deg with it; out-of-plane payload acceleration " + fmt(out_of_plane) +
            " m/s^2 > tolerance " + fmt(r.tolerance) +
            "), so the payload cannot hang at rest");
  const double w = p.payload_mass * p.gravity;
  s.tension(0) = w * e3.cross(s.rho[1]).dot(n) / (sine * sine);
  s.tension(1) = w * s.rho[0].cross(e3).dot(n) / (sine * sine);
  for (int k = 0; k < kNumQuads; ++k) {
    if (!(s.tension(k) > kMinTensionFraction * w)) {
      const int other = 1 - k;
      invalid("TrimRequest.alpha/beta: rope " + std::to_string(k + 1) + " would need tension " +
              fmt(s.tension(k)) + " N (rope " + std::to_string(other + 1) + ": " +
              fmt(s.tension(other)) +
              " N); a rope can only pull, so gravity must lie between the two ropes "
              "(e.g. the quadrotors on opposite sides of the payload)");
    }
  }
  return s;
}

/// Ipopt 3.11's MUMPS interface keeps global state: one solve at a time in this process.
std::mutex& ipopt_mutex() {
  static std::mutex m;
  return m;
}

std::string describe_failure(const detail::IpoptOutcome& out, double residual, double tol,
                             const std::string& why) {
  std::ostringstream s;
  s << "slungload::trim: no trim found: " << why << " (Ipopt status " << out.status_name << " ("
    << out.status << ") after " << out.iterations << " iterations; |qddot| = ";
  if (std::isnan(residual))
    s << "n/a";
  else
    s << fmt(residual);
  s << " at Ipopt's last point, tolerance " << fmt(tol) << ")";
  return s.str();
}

}  // namespace

TrimResult solve_trim(const Params& p, const TrimRequest& r) {
  check_params(p);
  check_request(r);
  const RopeStatics statics = rope_statics(p, r);

  detail::TrimEquations eq;
  eq.params = p;
  eq.q_fixed.setZero();
  eq.q_fixed.segment<3>(qi::kXP) = r.payload_position;
  for (int k = 0; k < kNumQuads; ++k) {
    const auto uk = static_cast<std::size_t>(k);
    eq.q_fixed(qi::alpha(k)) = r.alpha[uk];
    eq.q_fixed(qi::beta(k)) = r.beta[uk];
    eq.q_fixed(qi::eta(k) + 2) = r.yaw[uk];
  }
  // Orthonormal basis of the rope plane: rho1 +- rho2 are orthogonal (unit rho) and non-zero.
  eq.plane_a = (statics.rho[0] + statics.rho[1]).normalized();
  eq.plane_b = (statics.rho[0] - statics.rho[1]).normalized();
  eq.speed_scale = p.rotor_speed_max;

  // Bounds and a deliberately plain starting point: level attitude at the requested yaw, each
  // quadrotor's rotors at the speed that would carry its own weight plus half the payload.
  // The statics closed form of today's rotor model is not used as the guess: the solver
  // relies on accelerations() alone (so it stays right if the model changes), and the closed
  // form remains the tests' independent oracle.
  VectorZ lower, upper, z0;
  const double att_max = kPi / 2 - kSingularMargin;
  const double v_min = p.rotor_speed_min / p.rotor_speed_max;
  for (int k = 0; k < kNumQuads; ++k) {
    lower(detail::z_roll(k)) = lower(detail::z_pitch(k)) = -att_max;
    upper(detail::z_roll(k)) = upper(detail::z_pitch(k)) = att_max;
    z0(detail::z_roll(k)) = z0(detail::z_pitch(k)) = 0.0;
    const double share =
        (p.quad[static_cast<std::size_t>(k)].mass + 0.5 * p.payload_mass) * p.gravity;
    const double v0 = std::sqrt(share / (kRotorsPerQuad * p.k_thrust)) / p.rotor_speed_max;
    for (int j = 0; j < kRotorsPerQuad; ++j) {
      const int i = detail::z_rotor(k, j);
      lower(i) = v_min;
      upper(i) = 1.0;
      z0(i) = std::clamp(v0, v_min, 1.0);
    }
  }

  // Ipopt stops on the max-norm of the 12 solved rows; the 13th (out of plane) is below the
  // tolerance by the statics check. A tenth of the budget for the solved rows leaves room
  // for rounding in the final, independent |qddot| evaluation.
  detail::IpoptSettings settings;
  settings.constraint_tolerance = 0.1 * r.tolerance / std::sqrt(static_cast<double>(kNz));
  settings.tol = settings.constraint_tolerance;
  settings.print_level = r.print_level;

  detail::IpoptOutcome out;
  {
    const std::lock_guard<std::mutex> lock(ipopt_mutex());
    out = detail::solve_with_ipopt(eq, z0, lower, upper, settings);
  }

  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (!out.have_point)
    throw TrimError(describe_failure(out, nan, r.tolerance, "Ipopt returned no point"),
                    out.status, out.status_name, nan, out.iterations);

  // Verify independently of Ipopt's own measures: the full 13 accelerations of the model.
  VectorQ q;
  VectorU u;
  eq.unpack<double>(out.z, q, u);
  // bound_relax_factor 0 keeps z in its bounds; the clamp only absorbs w = scale * v rounding.
  for (int i = 0; i < kNu; ++i) u(i) = std::clamp(u(i), p.rotor_speed_min, p.rotor_speed_max);
  const VectorQ qd = VectorQ::Zero();
  VectorQ qdd;
  Eigen::Vector2d tensions;
  accelerations_and_tensions<double>(p, q, qd, u, qdd, tensions);
  const double residual = qdd.allFinite() ? qdd.norm() : nan;

  if (out.status != detail::kIpoptSolveSucceeded) {
    const std::string why =
        out.status == detail::kIpoptInfeasibleProblemDetected
            ? "no rest state within the bounds (rotor speeds in [" + fmt(p.rotor_speed_min) +
                  ", " + fmt(p.rotor_speed_max) + "] rad/s, roll and pitch within +-" +
                  fmt(att_max * kRadToDeg) + " deg): Ipopt converged to a point of local infeasibility"
            : "Ipopt did not converge";
    throw TrimError(describe_failure(out, residual, r.tolerance, why), out.status,
                    out.status_name, residual, out.iterations);
  }
  if (!(residual <= r.tolerance))
    throw TrimError(describe_failure(out, residual, r.tolerance,
                                     "Ipopt's point is not a trim to the requested tolerance"),
                    out.status, out.status_name, residual, out.iterations);
  if (!((tensions.array() > 0.0).all()))
    throw TrimError(describe_failure(out, residual, r.tolerance,
                                     "a rope is slack at Ipopt's point (T = " +
                                         fmt(tensions(0)) + ", " + fmt(tensions(1)) + " N)"),
                    out.status, out.status_name, residual, out.iterations);

  TrimResult res;
  join_state<double>(q, qd, res.x);
  res.u = u;
  res.residual = residual;
  res.tensions = tensions;
  res.ipopt_status = out.status;
  res.ipopt_status_name = out.status_name;
  res.iterations = out.iterations;
  return res;
}

}  // namespace slungload::trim
