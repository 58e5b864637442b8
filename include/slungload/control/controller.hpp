#pragma once
// The one controller interface of slungload.
//
// Every controller (LQR, the time-varying feedback of an iLQR plan, the MPC) provides
//
//   ControlStatus control(double t, const StateVec& x_measured, const StateVec& x_ref,
//                         InputVec& u) noexcept;
//
// t is the time of the measurement [s], x_measured the state the controller is given (it may
// be noisy, delayed or non-finite), x_ref the reference state at t (reference.hpp), and u the
// command to hold over the next control period (rotor speeds, rad/s). The call never
// allocates, never throws and never writes a non-finite entry into u: whatever happens, u is a
// finite command inside the controller's input bounds, and the status says how it was made.
//
// Gain sign convention (the same for every controller and every gain the core returns):
//
//   u = u_ref + K (x - x_ref)                                     K: m x n
//
// so a stabilising K has the sign of -dV/dx (the DARE's textbook "u = -K_dare x" is
// K = -K_dare here; dare.hpp keeps the textbook sign in its own result).
//
// Faults (docs/faults.md has the same table with the tests that cover each row). Every
// controller first passes x_measured through its MeasurementCheck (below; one rule for all
// three, configurable with set_measurement_check):
//
//   fault                        Lqr               PlanController       Mpc
//   ---------------------------  ----------------  -------------------  ----------------------------
//   x_measured non-finite,       kFallback,        kFallback,           kFallback, no replan;
//   out of its box, or within    u = sat(u_trim)   u = sat(u*_i) (the   u = sat(u*_i) of the plan in
//   the singular margin of a                       plan's open loop)    force while it covers t,
//   listed angle (beta_k,                                               else sat(u_trim)
//   theta_k: +-90 deg)
//   x_ref non-finite             kFallback,        (x_ref unused)       (x_ref unused: the MPC
//                                u = sat(u_trim)                        samples its own reference)
//   the law's u non-finite       kFallback,        kFallback,           kFallback, u = sat(u*_i)
//   (overflow of a huge error)   u = sat(u_trim)   u = sat(u*_i)
//   replan failed (solver        -                 -                    kFallback: the last accepted
//   status not accepted, cost                                           plan while it covers t, then
//   non-finite or > max_cost;                                           the fallback LQR (or
//   kStepRejected always;                                               sat(u_trim)); the next
//   kIterationLimit only when                                           accepted replan (every
//   accept_iteration_limit                                              replan_period) recovers
//   is false)
//   the plan changed under the   -                 kFailed, u = sat(    -
//   controller (another solve                      u_safe), until
//   after arm(): revision())                       armed again
//   an angle of x_measured       the error is taken modulo 2 pi (MeasurementCheck::periodic):
//   reported wrapped (yaw in     the same state, the same command; the MPC moves the measurement
//   (-pi, pi] or [0, 2 pi))      onto its plan's branch before it replans from it
//   plan exhausted / t before    -                 kFallback, the law   kFallback, the fallback LQR
//   the plan                                       of the last / first  (or sat(u_trim))
//                                                  knot
//   not designed / not armed /   kFailed,          kFailed, u = u_safe  kFailed, u = sat(u_trim)
//   not valid                    u = sat(u_trim)
//   rope slack (T_k <= 0)        not a controller status: the plant reports it (CvodePlant:
//                                kRopeSlack with the time and the rope) and run_closed_loop
//                                stops with kPlantFailed; every StepRecord carries the model's
//                                tensions T(x_k, u_k) (see docs/faults.md for why)
//
// Recovery: the controllers keep no fault state except the MPC's plan. Lqr and PlanController
// return to the nominal law at the first good measurement; the MPC flies its plan's law at
// the first good measurement (kOk / kLimited if the plan in force is fresh) and replans at the
// next replan instant (a rejected measurement never replans, so the replan clock keeps
// running and the first good measurement past it replans at once).
#include <cmath>
#include <limits>
#include <type_traits>

#include <Eigen/Core>

#include "slungload/model/constants.hpp"
#include "slungload/model/model.hpp"  // kDefaultSingularMarginRad (the plant's and check_state's)
#include "slungload/model/state.hpp"

namespace slungload {

enum class ControlStatus {
  kOk = 0,    ///< the nominal law, no bound active
  kLimited,   ///< the nominal law, at least one input clamped to its bound (the MPC: or
              ///< raised by its rope-tension guard, MpcOptions::tension_guard)
  kFallback,  ///< the nominal law could not be used (bad measurement, failed replan, plan
              ///< exhausted): u comes from the controller's documented safe law
  kFailed,    ///< no law available (not designed / not solved): u is the safe default the
              ///< controller was given (its trim), the caller must act
};

inline const char* to_string(ControlStatus s) {
  switch (s) {
    case ControlStatus::kOk: return "ok";
    case ControlStatus::kLimited: return "limited";
    case ControlStatus::kFallback: return "fallback";
    case ControlStatus::kFailed: return "failed";
  }
  return "unknown";
}

/// True for the statuses whose command came from the controller's nominal law.
constexpr bool nominal(ControlStatus s) {
  return s == ControlStatus::kOk || s == ControlStatus::kLimited;
}

/// Clamps u to [lo, hi] entry-wise; true if any entry was changed. Entries of lo/hi may be
/// infinite (lo <= hi). A non-finite entry of u (NaN, +-inf) is replaced by the point of
/// [lo, hi] nearest 0 (counted as changed), so that the result is finite whenever the
/// bounds are: the controllers' own fallbacks come first, this is the last line of defence
/// of the interface's promise (a finite command inside the bounds).
template <typename DU, typename DL, typename DH>
inline bool clamp_to_bounds(DU& u, const DL& lo, const DH& hi) noexcept {
  using S = std::decay_t<decltype(u(0))>;
  bool limited = false;
  for (int i = 0; i < static_cast<int>(u.size()); ++i) {
    if (!std::isfinite(u(i))) {
      u(i) = S(0);
      limited = true;
    }
    if (u(i) < lo(i)) {
      u(i) = lo(i);
      limited = true;
    } else if (u(i) > hi(i)) {
      u(i) = hi(i);
      limited = true;
    }
  }
  return limited;
}

// ---- the measurement check (one rule for every controller) ---------------------------------

enum class MeasurementStatus {
  kOk = 0,
  kNonFinite,   ///< an entry is NaN or infinite
  kOutOfRange,  ///< an entry is outside the check's box [lower_i, upper_i]
  kSingular,    ///< a listed angle is within singular_margin_rad of +-90 deg
};

inline const char* to_string(MeasurementStatus s) {
  switch (s) {
    case MeasurementStatus::kOk: return "ok";
    case MeasurementStatus::kNonFinite: return "non-finite measurement";
    case MeasurementStatus::kOutOfRange: return "measurement out of range";
    case MeasurementStatus::kSingular: return "measurement near a coordinate singularity";
  }
  return "unknown";
}

/// What MeasurementCheck::check found: the status and the offending entry (index in x; -1
/// when ok).
struct MeasurementVerdict {
  MeasurementStatus status = MeasurementStatus::kOk;
  int index = -1;
  constexpr bool ok() const noexcept { return status == MeasurementStatus::kOk; }
};

/// The validity envelope of a measured state x (N entries), checked by every controller
/// before its law uses x. In this order, the first failing rule names the entry:
///   1. kNonFinite   x_i is NaN or +-inf                             (any i)
///   2. kOutOfRange  x_i < lower_i or x_i > upper_i                  (any i)
///   3. kSingular    |cos x_j| < sin(singular_margin_rad)            (j in singular_angle[])
///                   i.e. the angle x_j is within the margin of +-90 deg (mod 180 deg): the
///                   rule of model.hpp check_state, where the model divides by cos beta_k
///                   (rope blocks of M) and cos theta_k (the Euler-rate matrix W^-1).
/// A default-constructed check has an infinite box and no angles: it rejects only non-finite
/// entries. slung_load_measurement_check() is the slung-load envelope.
template <int N, typename S = double>
struct MeasurementCheck {
  using StateVec = Eigen::Matrix<S, N, 1>;
  static constexpr int kMaxSingularAngles = 4;

  StateVec lower;  ///< entry-wise lower bound (-inf: none)
  StateVec upper;  ///< entry-wise upper bound (+inf: none)
  int singular_angle[kMaxSingularAngles] = {-1, -1, -1, -1};  ///< indices in x
  int num_singular_angles = 0;
  double singular_margin_rad = 0.0;  ///< in [0, pi/2); 0 disables rule 3
  /// The periodic coordinates of x (angles, period 2 pi): a state estimator may report them
  /// wrapped (yaw in (-pi, pi], or [0, 2 pi)), so every controller takes the error of such an
  /// entry against its nominal state modulo 2 pi (wrap_error, unwrap_onto), never as a raw
  /// difference that may be off by 2 pi n.
  static constexpr int kMaxPeriodic = 16;
  int periodic[kMaxPeriodic] = {-1, -1, -1, -1, -1, -1, -1, -1,
                                -1, -1, -1, -1, -1, -1, -1, -1};
  int num_periodic = 0;

  MeasurementCheck() noexcept {
    lower.setConstant(-std::numeric_limits<S>::infinity());
    upper.setConstant(std::numeric_limits<S>::infinity());
  }

  /// True when the check itself is well formed: no NaN bound, lower <= upper, angle indices
  /// in [0, N), 0 <= num_singular_angles <= kMaxSingularAngles, margin in [0, pi/2).
  bool valid() const noexcept {
    for (int i = 0; i < N; ++i)
      if (std::isnan(lower(i)) || std::isnan(upper(i)) || lower(i) > upper(i)) return false;
    if (num_singular_angles < 0 || num_singular_angles > kMaxSingularAngles) return false;
    for (int j = 0; j < num_singular_angles; ++j)
      if (singular_angle[j] < 0 || singular_angle[j] >= N) return false;
    if (num_periodic < 0 || num_periodic > kMaxPeriodic) return false;
    for (int j = 0; j < num_periodic; ++j)
      if (periodic[j] < 0 || periodic[j] >= N) return false;
    return std::isfinite(singular_margin_rad) && singular_margin_rad >= 0.0 &&
           singular_margin_rad < 0.5 * kPi;
  }

  template <typename Derived>
  MeasurementVerdict check(const Eigen::MatrixBase<Derived>& x) const noexcept {
    using std::abs;
    using std::cos;
    using std::sin;
    for (int i = 0; i < N; ++i)
      if (!std::isfinite(x(i))) return MeasurementVerdict{MeasurementStatus::kNonFinite, i};
    for (int i = 0; i < N; ++i)
      if (x(i) < lower(i) || x(i) > upper(i))
        return MeasurementVerdict{MeasurementStatus::kOutOfRange, i};
    if (singular_margin_rad > 0.0) {
      const S lim = sin(static_cast<S>(singular_margin_rad));  // in S: sinf for float
      for (int j = 0; j < num_singular_angles; ++j) {
        const int i = singular_angle[j];
        if (abs(cos(static_cast<S>(x(i)))) < lim)
          return MeasurementVerdict{MeasurementStatus::kSingular, i};
      }
    }
    return MeasurementVerdict{};
  }

  /// e (an error x - x_nominal) with every periodic entry wrapped to (-pi, pi].
  template <typename Derived>
  void wrap_error(Eigen::MatrixBase<Derived>& e) const noexcept {
    for (int j = 0; j < num_periodic; ++j) e(periodic[j]) = wrap_angle(e(periodic[j]));
  }
  /// out = x with every periodic entry moved by 2 pi n onto the branch of `nominal`
  /// (|out_j - nominal_j| <= pi): the same physical state, in the chart the law uses. An entry
  /// already on that branch is left exactly as it is.
  template <typename DX, typename DN>
  void unwrap_onto(const Eigen::MatrixBase<DX>& x, const Eigen::MatrixBase<DN>& nominal,
                   StateVec& out) const noexcept {
    out = x;
    const S pi = static_cast<S>(kPi);
    for (int j = 0; j < num_periodic; ++j) {
      const int i = periodic[j];
      const S d = static_cast<S>(x(i) - nominal(i));
      // on the branch already: x itself, bit for bit (nominal + d would round)
      if (!(d > -pi && d <= pi)) out(i) = nominal(i) + wrap_angle(d);
    }
  }
};

/// The limits of slung_load_measurement_check(). The margin is the plant's (CvodePlant's
/// singular_margin_rad default) and check_state's; the magnitudes are far past anything the
/// vehicles can do (a measurement beyond them is a sensor or estimator fault, not a state):
struct SlungLoadMeasurementLimits {
  double singular_margin_rad = kDefaultSingularMarginRad;  ///< beta_k, theta_k vs +-90 deg
  double max_position_m = 1e4;         ///< |xP|, |yP|, |zP|
  double max_velocity_m_s = 100.0;     ///< |payload velocity| per axis
  double max_angle_rad = 1e3;          ///< |alpha_k|, |beta_k|, |phi_k|, |theta_k|, |psi_k|
                                       ///< (unwrapped angles: ~160 turns)
  double max_angular_rate_rad_s = 100.0;  ///< rope-angle and Euler-angle rates (gyros
                                          ///< saturate near 35 rad/s)
};

/// The slung-load envelope (state.hpp layout): the box of `lim` on every entry and the
/// singularity rule on beta_1, theta_1, beta_2, theta_2.
template <typename S = double>
inline MeasurementCheck<kNx, S> slung_load_measurement_check(
    const SlungLoadMeasurementLimits& lim = SlungLoadMeasurementLimits{}) noexcept {
  MeasurementCheck<kNx, S> c;
  for (int i = 0; i < kNq; ++i) {
    const bool payload = i <= qi::kZP;
    const double pos = payload ? lim.max_position_m : lim.max_angle_rad;
    const double vel = payload ? lim.max_velocity_m_s : lim.max_angular_rate_rad_s;
    c.lower(x_pos(i)) = static_cast<S>(-pos);
    c.upper(x_pos(i)) = static_cast<S>(pos);
    c.lower(x_vel(i)) = static_cast<S>(-vel);
    c.upper(x_vel(i)) = static_cast<S>(vel);
  }
  c.singular_angle[0] = x_pos(qi::beta(0));
  c.singular_angle[1] = x_pos(qi::eta(0) + 1);
  c.singular_angle[2] = x_pos(qi::beta(1));
  c.singular_angle[3] = x_pos(qi::eta(1) + 1);
  c.num_singular_angles = 4;
  c.singular_margin_rad = lim.singular_margin_rad;
  // every angle of q is periodic: the rope angles alpha_k, beta_k and the Euler angles
  for (int i = qi::kAlpha1; i < kNq; ++i) c.periodic[c.num_periodic++] = x_pos(i);
  return c;
}

template <typename S>
class BasicSlungLoadDiscrete;  // discrete.hpp

/// The check a controller starts with for its model: slung_load_measurement_check() for the
/// slung-load model (BasicSlungLoadDiscrete<T>), only finiteness for any other model (the
/// core does not know another model's coordinates). Model = void: no model known.
template <class Model, int N, typename S>
struct DefaultMeasurementCheck {
  static MeasurementCheck<N, S> make() noexcept { return MeasurementCheck<N, S>{}; }
};
template <typename T, typename S>
struct DefaultMeasurementCheck<BasicSlungLoadDiscrete<T>, kNx, S> {
  static MeasurementCheck<kNx, S> make() noexcept { return slung_load_measurement_check<S>(); }
};

}  // namespace slungload
