#pragma once
// Mathematical constants of the core, in one place (radians in code; degrees only at the
// user-facing edges that say so), and the wrap of a periodic coordinate.
#include <cmath>

namespace slungload {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;
constexpr double kRadToDeg = 180.0 / kPi;

/// d wrapped to (-pi, pi]: d - 2 pi n for the integer n that lands there. Constant time for
/// every input (std::remainder is exact; no loop, so a huge finite d costs the same as a small
/// one); a non-finite d is returned unchanged. S: float or double.
template <typename S>
inline S wrap_angle(S d) noexcept {
  const S pi = static_cast<S>(kPi);
  if (!(d > -pi && d <= pi)) {  // also false for NaN: returned below unchanged
    if (!std::isfinite(d)) return d;
    d = std::remainder(d, static_cast<S>(2.0 * kPi));  // in [-pi, pi]
    if (d <= -pi) d += static_cast<S>(2.0 * kPi);
  }
  return d;
}

}  // namespace slungload
