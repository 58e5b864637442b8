#pragma once
// Mathematical constants of the core, in one place (radians in code; degrees only at the
// user-facing edges that say so).

namespace slungload {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;
constexpr double kRadToDeg = 180.0 / kPi;

}  // namespace slungload
