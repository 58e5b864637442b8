#pragma once
// Payload references beyond the spiral: a figure-eight (lemniscate of Gerono) with a given
// peak speed and acceleration that starts from rest, and a path through given points
// (t_i, p_i) interpolated by a C2 cubic spline. Both implement PayloadReference
// (reference.hpp): sample() is noexcept, const and allocation-free. The spline allocates its
// storage once, in build(); the figure-eight allocates nothing.
#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "slungload/model/constants.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/model/state.hpp"

namespace slungload {

// ---- figure-eight ---------------------------------------------------------------------------
// Path (lemniscate of Gerono) in the horizontal plane through p0, its long axis along
// e_l = (cos h, sin h, 0), the short axis along e_s = (-sin h, cos h, 0), at constant height:
//   p(th)   = p0 + A sin(th) e_l + (A/2) sin(2 th) e_s
//   p'(th)  = A cos(th) e_l + A cos(2 th) e_s                    (' = d/d th)
//   p''(th) = -A sin(th) e_l - 2 A sin(2 th) e_s
// so p(0) = p0 and the path is 2 pi periodic in th (one lobe for th in [0, pi]).
//
// Steady state th = Omega t:
//   |v|^2 = A^2 Omega^2 (cos^2 th + cos^2 2th)          max 2 at th = 0 (mod pi)
//   |a|^2 = A^2 Omega^4 (sin^2 th + 4 sin^2 2th)        with s = sin^2 th: 17 s - 16 s^2,
//                                                      max 289/64 at s = 17/32
//   peak speed V = sqrt(2) A Omega,   peak acceleration G = (17/8) A Omega^2
// hence, in closed form,
//   Omega = 8 sqrt(2) G / (17 V),   A = 17 V^2 / (16 G),   period = 2 pi / Omega.
// (V = 5 m/s, G = 8 m/s^2: A = 3.32 m, Omega = 1.065 rad/s, period 5.90 s.)
// The peak acceleration points mostly along the short axis: its components peak at
// |a . e_l| = A Omega^2 = (8/17) G and |a . e_s| = 2 A Omega^2 = (16/17) G.
//
// Start from rest: the phase rate ramps up with a smootherstep over the ramp time T_r,
//   x = t / T_r,  s(x) = 10 x^3 - 15 x^4 + 6 x^5      (s(0) = 0, s(1) = 1, s' = s'' = 0 at 0, 1)
//   th'(t) = Omega s(x),  th''(t) = (Omega / T_r) s'(x),  s'(x) = 30 x^2 (1 - x)^2
//   th(t)  = Omega T_r S(x),  S(x) = x^4 (5/2 - 3 x + x^2)     (S(1) = 1/2)
//   t >= T_r:  th = Omega (t - T_r / 2),  th' = Omega,  th'' = 0
// so th'(0) = 0 (v(0) = 0, a(0) = 0) and th'' is continuous (a is continuous). By the chain
// rule
//   v = p'(th) th',   a = p''(th) th'^2 + p'(th) th''.
// During the ramp th' <= Omega, so |v| <= V. |a| is not bounded by G automatically (the
// tangential term p' th'' adds to the normal one), so the ramp time is chosen at
// construction by a documented 1-D search: T_r = j * period / 2 for the smallest j = 1, 2,
// ..., 16 for which |a| sampled at 4000 j points over the ramp stays <= G (1 - 1e-6).
// Ending the ramp at th = j pi / 2, where |p''| is A (j odd) or 0 (j even), far from its
// maximum 17 A / 8, keeps |a| below G near the ramp's end, where th'' -> 0. For the default
// spec j = 1 passes (T_r = period / 2 = 2.95 s), for every V, G in fact, because the
// search is in the dimensionless phase only (|a| / G depends on x and j alone).

struct FigureEightSpec {
  double peak_speed = 5.0;          ///< V [m/s], steady-state peak payload speed
  double peak_acceleration = 8.0;   ///< G [m/s^2], steady-state peak payload acceleration norm
  /// h [rad], long axis direction in the x-y plane (from x). Default pi/2, across the rope
  /// plane (the apps' [figure8] heading_deg 90): the heading with the rope-tension margin
  /// (docs/references.md: the lowest tension of the quasi-static flight is 0.268 T_hover at
  /// 90 deg and falls towards 0 deg); 0 flies the long axis in the rope plane.
  double heading = 0.5 * kPi;
};

/// Size and rate of the figure-eight with the given peaks (closed form above). False (and
/// A = Omega = 0) if the peaks are not finite and > 0.
inline bool figure_eight_size(const FigureEightSpec& spec, double& amplitude,
                              double& rate) noexcept {
  const double V = spec.peak_speed, G = spec.peak_acceleration;
  amplitude = 0.0;
  rate = 0.0;
  if (!(std::isfinite(V) && std::isfinite(G) && V > 0.0 && G > 0.0)) return false;
  rate = 8.0 * std::sqrt(2.0) * G / (17.0 * V);
  amplitude = 17.0 * V * V / (16.0 * G);
  return true;
}

class FigureEightReference final : public PayloadReference {
 public:
  /// The figure-eight through p0 (the trim's payload position). With an invalid spec
  /// (non-finite or non-positive peaks, non-finite heading) valid() is false and the
  /// reference holds p0 at rest.
  explicit FigureEightReference(const FigureEightSpec& spec = FigureEightSpec{},
                                const Vector3& p0 = Vector3(0.0, 0.0, 1.0)) noexcept
      : spec_(spec), p0_(p0) {
    valid_ = figure_eight_size(spec_, amplitude_, rate_) && std::isfinite(spec_.heading) &&
             p0_.allFinite();
    if (!valid_) {
      amplitude_ = rate_ = 0.0;
      p0_ = p0.allFinite() ? p0 : Vector3::Zero();
      return;
    }
    e_long_ << std::cos(spec_.heading), std::sin(spec_.heading), 0.0;
    e_short_ << -std::sin(spec_.heading), std::cos(spec_.heading), 0.0;
    choose_ramp();
  }

  void sample(double t, PayloadSample& s) const noexcept override {
    double th = 0.0, thd = 0.0, thdd = 0.0;
    phase(t, th, thd, thdd);
    const double A = amplitude_;
    const double s1 = std::sin(th), c1 = std::cos(th), s2 = std::sin(2.0 * th),
                 c2 = std::cos(2.0 * th);
    // p(th), p'(th), p''(th) in the (e_long, e_short) axes
    const double pl = A * s1, ps = 0.5 * A * s2;
    const double dl = A * c1, ds = A * c2;
    const double ddl = -A * s1, dds = -2.0 * A * s2;
    s.position = p0_ + pl * e_long_ + ps * e_short_;
    s.velocity = (dl * thd) * e_long_ + (ds * thd) * e_short_;
    s.acceleration = (ddl * thd * thd + dl * thdd) * e_long_ + (dds * thd * thd + ds * thdd) * e_short_;
  }
  const char* name() const noexcept override { return "figure8"; }

  /// The phase th(t) and its first two derivatives (see the top of this section).
  void phase(double t, double& th, double& thd, double& thdd) const noexcept {
    const double W = rate_, T = ramp_time_;
    if (!(t > 0.0) || W == 0.0) {
      th = thd = thdd = 0.0;
      return;
    }
    if (t >= T) {
      th = W * (t - 0.5 * T);
      thd = W;
      thdd = 0.0;
      return;
    }
    const double x = t / T, x2 = x * x, x3 = x2 * x;
    th = W * T * x2 * x2 * (2.5 - 3.0 * x + x2);
    thd = W * x3 * (10.0 - 15.0 * x + 6.0 * x2);
    thdd = (W / T) * 30.0 * x2 * (1.0 - x) * (1.0 - x);
  }

  bool valid() const noexcept { return valid_; }
  const FigureEightSpec& spec() const noexcept { return spec_; }
  const Vector3& start() const noexcept { return p0_; }
  /// A [m]: half the long axis (the path spans 2A along e_long and A along e_short).
  double amplitude() const noexcept { return amplitude_; }
  /// Omega [rad/s], the steady phase rate.
  double rate() const noexcept { return rate_; }
  /// 2 pi / Omega [s] (0 when invalid).
  double period() const noexcept { return rate_ > 0.0 ? 2.0 * kPi / rate_ : 0.0; }
  /// T_r [s]; for t >= T_r the motion is periodic with period().
  double ramp_time() const noexcept { return ramp_time_; }
  /// j of T_r = j period / 2 (search above).
  int ramp_half_periods() const noexcept { return ramp_half_periods_; }

 private:
  // T_r = j period / 2, smallest j whose sampled ramp acceleration stays <= G (1 - 1e-6).
  void choose_ramp() noexcept {
    const double G = spec_.peak_acceleration;
    for (int j = 1; j <= kMaxRampHalfPeriods; ++j) {
      ramp_half_periods_ = j;
      ramp_time_ = 0.5 * static_cast<double>(j) * period();
      const int n = 4000 * j;
      double a_max = 0.0;
      PayloadSample s;
      for (int i = 1; i <= n; ++i) {
        sample(ramp_time_ * static_cast<double>(i) / static_cast<double>(n), s);
        a_max = std::max(a_max, s.acceleration.norm());
      }
      if (a_max <= G * (1.0 - 1e-6)) return;
    }
  }

  static constexpr int kMaxRampHalfPeriods = 16;
  FigureEightSpec spec_;
  Vector3 p0_;
  Vector3 e_long_ = Vector3::UnitX();
  Vector3 e_short_ = Vector3::UnitY();
  double amplitude_ = 0.0;
  double rate_ = 0.0;
  double ramp_time_ = 0.0;
  int ramp_half_periods_ = 0;
  bool valid_ = false;
};

// ---- cubic spline through points --------------------------------------------------------------
// Given knots 0 = t_0 < t_1 < ... < t_{n-1} (any spacing, n >= 2) and points p_i, each
// coordinate is the C2 cubic spline S with S(t_i) = p_i. With h_i = t_{i+1} - t_i and the
// second derivatives M_i = S''(t_i), on [t_i, t_{i+1}] (a = t_{i+1} - t, b = t - t_i):
//   S   = M_i a^3 / (6 h) + M_{i+1} b^3 / (6 h) + (p_i / h - M_i h / 6) a + (p_{i+1} / h - M_{i+1} h / 6) b
//   S'  = -M_i a^2 / (2 h) + M_{i+1} b^2 / (2 h) + (p_{i+1} - p_i) / h - (M_{i+1} - M_i) h / 6
//   S'' = (M_i a + M_{i+1} b) / h
// and continuity of S' at the interior knots gives, for i = 1 .. n-2,
//   h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1} = 6 [(p_{i+1} - p_i)/h_i - (p_i - p_{i-1})/h_{i-1}].
// End conditions (SplineEnd):
//   kRest (default), clamped with zero end velocity, S'(t_0) = S'(t_{n-1}) = 0:
//     2 h_0 M_0 + h_0 M_1 = 6 (p_1 - p_0) / h_0,
//     h_{n-2} M_{n-2} + 2 h_{n-2} M_{n-1} = -6 (p_{n-1} - p_{n-2}) / h_{n-2};
//     the path starts and ends at rest, so position and velocity are continuous when it is
//     held before t_0 and after t_{n-1}; the acceleration S''(t_0) generally is not zero and
//     jumps to 0 there. Reproduces exactly any cubic with zero velocity at both ends.
//   kNatural, S''(t_0) = S''(t_{n-1}) = 0: the acceleration is continuous at the ends but the
//     velocity generally jumps to 0 there. Reproduces exactly any straight line.
// The tridiagonal system is strictly diagonally dominant and is solved by the Thomas
// algorithm (no pivoting needed).
// Outside [t_0, t_{n-1}]: the end point is held at rest (position p_0 before t_0, p_{n-1}
// after t_{n-1}, velocity and acceleration zero).

enum class SplineEnd { kRest, kNatural };

enum class SplineStatus {
  kOk = 0,
  kTooFewPoints,       ///< n < 2 (or a null pointer)
  kNonFinite,          ///< t_i or a coordinate of p_i is NaN or infinite
  kFirstTimeNotZero,   ///< t_0 != 0
  kNotIncreasing,      ///< t_i <= t_{i-1}
};

inline const char* to_string(SplineStatus s) noexcept {
  switch (s) {
    case SplineStatus::kOk: return "ok";
    case SplineStatus::kTooFewPoints: return "fewer than 2 points";
    case SplineStatus::kNonFinite: return "non-finite value";
    case SplineStatus::kFirstTimeNotZero: return "the first time must be 0";
    case SplineStatus::kNotIncreasing: return "times must be strictly increasing";
  }
  return "unknown";
}

/// Outcome of SplineReference::build: the status and the 0-based index of the bad point
/// (-1 when the status concerns no single point).
struct SplineCheck {
  SplineStatus status = SplineStatus::kOk;
  int index = -1;
  bool ok() const noexcept { return status == SplineStatus::kOk; }
};

class SplineReference final : public PayloadReference {
 public:
  /// Not built: holds the origin at rest (empty() is true).
  SplineReference() = default;

  /// Checks the points (first bad one reported), then allocates and solves for the spline.
  /// On failure `out` is left unchanged. Set-up only: allocates.
  static SplineCheck build(const double* t, const Vector3* p, int n, SplineReference& out,
                           SplineEnd end = SplineEnd::kRest) {
    if (t == nullptr || p == nullptr || n < 2) return {SplineStatus::kTooFewPoints, -1};
    for (int i = 0; i < n; ++i) {
      const std::size_t k = static_cast<std::size_t>(i);
      if (!std::isfinite(t[k]) || !p[k].allFinite()) return {SplineStatus::kNonFinite, i};
      if (i == 0 && t[0] != 0.0) return {SplineStatus::kFirstTimeNotZero, 0};
      if (i > 0 && !(t[k] > t[k - 1])) return {SplineStatus::kNotIncreasing, i};
    }
    SplineReference r;
    r.end_ = end;
    r.t_ = Eigen::Map<const Eigen::VectorXd>(t, n);
    r.p_.resize(3, n);
    for (int i = 0; i < n; ++i) r.p_.col(i) = p[static_cast<std::size_t>(i)];
    r.m_.setZero(3, n);
    r.solve_second_derivatives();
    out = std::move(r);
    return {};
  }

  void sample(double t, PayloadSample& s) const noexcept override {
    const Eigen::Index n = t_.size();
    if (n == 0) {
      s.position.setZero();
      s.velocity.setZero();
      s.acceleration.setZero();
      return;
    }
    if (!(t > 0.0) || t >= t_(n - 1)) {  // hold the end point at rest (also for NaN t)
      s.position = (t >= t_(n - 1)) ? p_.col(n - 1) : p_.col(0);
      s.velocity.setZero();
      s.acceleration.setZero();
      return;
    }
    // interval i with t_i <= t < t_{i+1}
    const double* first = t_.data();
    const Eigen::Index i = static_cast<Eigen::Index>(std::upper_bound(first, first + n, t) - first) - 1;
    const double h = t_(i + 1) - t_(i), a = t_(i + 1) - t, b = t - t_(i);
    const auto Mi = m_.col(i), Mj = m_.col(i + 1), Pi = p_.col(i), Pj = p_.col(i + 1);
    s.position = Mi * (a * a * a / (6.0 * h)) + Mj * (b * b * b / (6.0 * h)) +
                 (Pi / h - Mi * (h / 6.0)) * a + (Pj / h - Mj * (h / 6.0)) * b;
    s.velocity = -Mi * (a * a / (2.0 * h)) + Mj * (b * b / (2.0 * h)) + (Pj - Pi) / h -
                 (Mj - Mi) * (h / 6.0);
    s.acceleration = (Mi * a + Mj * b) / h;
  }
  const char* name() const noexcept override { return "path"; }

  bool empty() const noexcept { return t_.size() == 0; }
  int size() const noexcept { return static_cast<int>(t_.size()); }
  /// t_{n-1} [s] (0 when empty): after it the path holds its end point.
  double duration() const noexcept { return t_.size() > 0 ? t_(t_.size() - 1) : 0.0; }
  SplineEnd end_condition() const noexcept { return end_; }
  double knot_time(int i) const noexcept { return t_(i); }
  Vector3 knot_point(int i) const noexcept { return p_.col(i); }
  /// S''(t_i) (3-vector) of the spline.
  Vector3 knot_acceleration(int i) const noexcept { return m_.col(i); }

 private:
  // The tridiagonal system above for all three coordinates at once (Thomas algorithm).
  void solve_second_derivatives() {
    const Eigen::Index n = t_.size();
    std::vector<double> diag(static_cast<std::size_t>(n)), upper(static_cast<std::size_t>(n));
    Eigen::Matrix3Xd rhs = Eigen::Matrix3Xd::Zero(3, n);
    std::vector<double> lower(static_cast<std::size_t>(n));
    auto h = [&](Eigen::Index i) { return t_(i + 1) - t_(i); };
    auto slope = [&](Eigen::Index i) -> Vector3 { return (p_.col(i + 1) - p_.col(i)) / h(i); };
    const auto k = [](Eigen::Index i) { return static_cast<std::size_t>(i); };
    for (Eigen::Index i = 0; i < n; ++i) {
      if (i == 0) {
        if (end_ == SplineEnd::kRest) {
          diag[0] = 2.0 * h(0);
          upper[0] = h(0);
          rhs.col(0) = 6.0 * slope(0);
        } else {
          diag[0] = 1.0;
          upper[0] = 0.0;
        }
        lower[0] = 0.0;
      } else if (i == n - 1) {
        if (end_ == SplineEnd::kRest) {
          lower[k(i)] = h(i - 1);
          diag[k(i)] = 2.0 * h(i - 1);
          rhs.col(i) = -6.0 * slope(i - 1);
        } else {
          lower[k(i)] = 0.0;
          diag[k(i)] = 1.0;
        }
        upper[k(i)] = 0.0;
      } else {
        lower[k(i)] = h(i - 1);
        diag[k(i)] = 2.0 * (h(i - 1) + h(i));
        upper[k(i)] = h(i);
        rhs.col(i) = 6.0 * (slope(i) - slope(i - 1));
      }
    }
    // forward elimination
    for (Eigen::Index i = 1; i < n; ++i) {
      const double w = lower[k(i)] / diag[k(i - 1)];
      diag[k(i)] -= w * upper[k(i - 1)];
      rhs.col(i) -= w * rhs.col(i - 1);
    }
    // back substitution
    m_.col(n - 1) = rhs.col(n - 1) / diag[k(n - 1)];
    for (Eigen::Index i = n - 2; i >= 0; --i)
      m_.col(i) = (rhs.col(i) - upper[k(i)] * m_.col(i + 1)) / diag[k(i)];
  }

  SplineEnd end_ = SplineEnd::kRest;
  Eigen::VectorXd t_;   ///< knot times (n)
  Eigen::Matrix3Xd p_;  ///< knot points (3 x n)
  Eigen::Matrix3Xd m_;  ///< second derivatives at the knots (3 x n)
};

/// Holds the start of another reference for `hold` seconds, then follows it:
///   p(t) = inner(0), v = a = 0            for t < hold
///   p(t) = inner(t - hold) (v, a too)     for t >= hold
/// Continuous in p, v and a when the inner reference starts at rest with zero acceleration
/// (the figure-eight does). Holds a reference to `inner`, which must outlive it.
class HoldThenReference final : public PayloadReference {
 public:
  HoldThenReference(const PayloadReference& inner, double hold) noexcept
      : inner_(inner), hold_(hold > 0.0 ? hold : 0.0) {}
  void sample(double t, PayloadSample& s) const noexcept override {
    if (t < hold_) {
      inner_.sample(0.0, s);
      s.velocity.setZero();
      s.acceleration.setZero();
    } else {
      inner_.sample(t - hold_, s);
    }
  }
  const char* name() const noexcept override { return "hold-then"; }
  double hold() const noexcept { return hold_; }

 private:
  const PayloadReference& inner_;
  double hold_;
};

}  // namespace slungload
