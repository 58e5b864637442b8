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
#include <cmath>

namespace slungload {

enum class ControlStatus {
  kOk = 0,    ///< the nominal law, no bound active
  kLimited,   ///< the nominal law, at least one input clamped to its bound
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
/// infinite. u must be finite.
template <typename DU, typename DL, typename DH>
inline bool clamp_to_bounds(DU& u, const DL& lo, const DH& hi) noexcept {
  bool limited = false;
  for (int i = 0; i < static_cast<int>(u.size()); ++i) {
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

}  // namespace slungload
