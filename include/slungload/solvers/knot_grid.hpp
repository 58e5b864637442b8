#pragma once
// The time grid of a horizon: fine knots near the present, coarser ones further out.
//
// Knot i holds the control u_i over its period h_i, and the one linearisation contract is
// evaluated per knot at that period (discrete.hpp step_for / the *_for linearisations):
//   h_i = h_f  for i <  F        (the fine knots; h_f is the model's own period)
//   h_i = h_c  for i >= F        (the coarse knots)
//   t_i = sum_{j < i} h_j = i h_f                 for i <= F
//                         = F h_f + (i - F) h_c   for i >= F
// and the inverse, the knot position of a time tau >= 0 (whole on a knot, linear between):
//   s(tau) = tau / h_f                  for tau <= F h_f
//          = F + (tau - F h_f) / h_c    beyond.
// F = 0, or h_c == h_f, is the uniform grid of period h_f: period(), time() and position() then
// compute i h_f and tau / h_f exactly as a uniform horizon always has (bit for bit).
//
// A stage cost approximates the integral of the running cost over its knot's period: with
// weights tuned for the fine period, knot i's stage cost is scaled by w_i = h_i / h_f
// (stage_weight), so the same weights mean the same thing on any grid. The terminal cost is
// not scaled.
#include <cmath>

namespace slungload {

struct KnotGrid {
  double fine_dt = 0.0;    ///< [s] h_f, the period of knots 0 .. F-1 (the model's)
  int fine_knots = 0;      ///< F; 0: uniform
  double coarse_dt = 0.0;  ///< [s] h_c, the period of knots F .. (>= h_f when graded)

  /// A uniform grid of period h.
  static KnotGrid uniform(double h) noexcept { return KnotGrid{h, 0, h}; }

  /// Whether the periods differ (F > 0 and h_c != h_f).
  bool graded() const noexcept { return fine_knots > 0 && coarse_dt != fine_dt; }
  /// h_f finite and > 0; F >= 0; when graded, h_c finite and >= h_f.
  bool valid() const noexcept {
    if (!(std::isfinite(fine_dt) && fine_dt > 0.0 && fine_knots >= 0)) return false;
    return !graded() || (std::isfinite(coarse_dt) && coarse_dt >= fine_dt);
  }

  /// h_i.
  double period(int i) const noexcept {
    return graded() && i >= fine_knots ? coarse_dt : fine_dt;
  }
  /// w_i = h_i / h_f (1 on the fine knots, exactly).
  double stage_weight(int i) const noexcept {
    return graded() && i >= fine_knots ? coarse_dt / fine_dt : 1.0;
  }
  /// t_i, the start of knot i from knot 0's.
  double time(int i) const noexcept {
    if (!graded() || i <= fine_knots) return static_cast<double>(i) * fine_dt;
    return static_cast<double>(fine_knots) * fine_dt +
           static_cast<double>(i - fine_knots) * coarse_dt;
  }
  /// s(tau): the knot position of the time tau after knot 0 (tau >= 0).
  double position(double tau) const noexcept {
    if (!graded()) return tau / fine_dt;
    const double t_f = static_cast<double>(fine_knots) * fine_dt;
    if (tau <= t_f) return tau / fine_dt;
    return static_cast<double>(fine_knots) + (tau - t_f) / coarse_dt;
  }
};

}  // namespace slungload
