#pragma once
// The rope-tension guard: a safety filter on the command of every feedback call, at the
// control rate and on the current measurement, beside the plan's tension constraint (which
// holds at the knots of a plan planned from a measurement one latency old).
//
// Tensions in closed form. With xi_Q,k = xi_P + L_k rho_k (|rho_k| = 1), quadrotor k's
// Newton equation m_k xi_Q,k'' = F_k - m_k g E3 - T_k rho_k, the payload's
// m_P xi_P'' = -m_P g E3 + sum_j T_j rho_j, and the rope's rho_k . rho_k'' = -|rho_k'|^2, the
// projection of xi_Q,k'' - xi_P'' = L_k rho_k'' on rho_k gives (gravity cancels)
//   T_k (1/m_k + 1/m_P) + (rho_k . rho_j / m_P) T_j = rho_k . F_k / m_k + L_k |rho_k'|^2,
// a 2 x 2 system A(m_P) T = b(kF, u): the model's tensions (model.hpp rope_tensions, the same
// mechanics through the 13 x 13 mass matrix; test_tension_guard checks the two agree) without
// the mass matrix or the attitude dynamics (the attitude enters through R alone). F_k = kF (sum_j w_j) z_k + the paper's hub forces (kM,
// eq. 4), w_j = omega_j^2, z_k the body z axis.
// A collective change d_k added to all four w_j of quadrotor k adds 4 kF d_k z_k to F_k and
// nothing to its torque (roll and pitch cancel in pairs, yaw in the alternating sum) or to
// the hub forces (differences of w). So, exactly,
//   T(d) = T(u) + G d,   G = A^-1 diag(4 kF rho_k . z_k / m_k).
// Robust (set_uncertainty): the floor is held at every corner of the box of the payload-mass
// and thrust factors (centre set_factors(), half-widths set_uncertainty(); a point by
// default). The four corners stand for the box wherever their tensions are positive: at a
// fixed m_P, T is affine in kF, so its extremes are at the thrust's ends; along s = 1/m_P,
// T_k = N_k(s) / D(s) with N_k linear (positive at both ends, so on the whole interval) and
// D = (1/m_1 + s)(1/m_2 + s) - c^2 s^2 > 0 convex (D'' = 2 (1 - c^2) >= 0), so at a
// stationary point T'' = -N D'' / D^2 <= 0: no interior minimum, the lowest at an end
// (test_tension_guard also checks it against a grid of the box).
// The guard, when some corner's T_k(u) < T_g (the guard's floor), flies
//   omega_j <- sqrt(omega_j^2 + d_k)   for the rotors j of quadrotor k,
// with d >= 0 collective additions that bring every rope to T_g at every corner, the rows
// G_c d >= T_g - T_c of the corners c:
//   - each rope below T_g gets its own quadrotor's addition, the largest its corners ask
//     (d_k = max_c (T_g - T_c,k) / G_c,kk: the smallest for that rope alone);
//   - when those drag a rope below T_g at a corner (the ropes' coupling, G_c,kj, is mostly
//     negative: one quadrotor's pull unloads the other rope), the least total addition
//     d_1 + d_2 that meets every row instead: a linear programme in two variables, solved
//     exactly at the vertices of its rows and the axes; with none (the additions fight
//     beyond d >= 0) the first d stays;
//   - a rope whose own quadrotor's thrust does not raise it at a corner (G_kk <= 0: tilted
//     past the rope) gives no row: that quadrotor cannot pull it taut, and the guard does not
//     protect it (the other's addition may unload it further);
//   - each d_k within its rotors' upper bound (d_k <= min_j hi_j^2 - omega_j^2, >= 0), clamped
//     after the choice of d (a clamped quadrotor's rope may stay below T_g);
//   - nothing changes when the evaluation is not finite.
// The attitude command of the plan's law is kept: only the collective thrust changes.
// Cost: the rope geometry and the body z axes (the trigonometry of five angles a quadrotor),
// then a few dozen flops a corner; no allocation, no exception. The model is the nominal one
// with the factors (the MPC: the box of its stated uncertainty about the nominal, or the
// plan's estimate as a point, MpcOptions::robust_tension_guard), without the disturbance
// force estimate (that is the replanner's).
#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Core>

#include "slungload/model/kinematics.hpp"
#include "slungload/model/model.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace slungload {

/// What the guard did at one call.
struct TensionGuardResult {
  bool acted = false;      ///< the command was changed
  double tension_min = 0;  ///< the lowest tension at the command before the guard, over the box [N]
};

namespace detail {
/// a . d >= b for every row i < n, to the tolerance tol (relative to 1 + |b_i|).
template <typename S>
bool meets_rows(const S (*a)[2], const S* b, int n, S tol, S x, S y) noexcept {
  for (int i = 0; i < n; ++i)
    if (a[i][0] * x + a[i][1] * y < b[i] - tol * (S(1) + std::abs(b[i]))) return false;
  return true;
}

/// min d_1 + d_2 over d >= 0 with a_i . d >= b_i (i < n), exactly at the vertices of the rows
/// and the axes (two variables: the optimum of a feasible programme is at one of them, and
/// the objective is bounded below by 0). False when no vertex is feasible.
template <typename S>
bool least_collective(const S (*a)[2], const S* b, int n, S tol, S& d0, S& d1) noexcept {
  S best = std::numeric_limits<S>::infinity();
  auto consider = [&](S x, S y) {
    if (std::isfinite(x) && std::isfinite(y) && x >= S(0) && y >= S(0) && x + y < best &&
        meets_rows(a, b, n, tol, x, y)) {
      best = x + y;
      d0 = x;
      d1 = y;
    }
  };
  consider(S(0), S(0));
  for (int i = 0; i < n; ++i) {
    if (a[i][0] > S(0)) consider(b[i] / a[i][0], S(0));  // row i with d_1 = 0
    if (a[i][1] > S(0)) consider(S(0), b[i] / a[i][1]);  // row i with d_0 = 0
    for (int j = i + 1; j < n; ++j) {
      const S det = a[i][0] * a[j][1] - a[i][1] * a[j][0];
      if (!(std::abs(det) > S(0))) continue;
      consider((b[i] * a[j][1] - a[i][1] * b[j]) / det, (a[i][0] * b[j] - b[i] * a[j][0]) / det);
    }
  }
  return best < std::numeric_limits<S>::infinity();
}
}  // namespace detail

/// The guard on the slung-load model of scalar S (see the top). floor <= 0: off.
template <typename S>
class TensionGuard {
 public:
  using StateVec = VecX<S>;
  using InputVec = VecU<S>;
  using Vec2 = Eigen::Matrix<S, 2, 1>;
  static constexpr int kMaxCorners = 4;

  TensionGuard() = default;
  TensionGuard(const Params& params, double floor) : nominal_(params), floor_(floor) {
    update_corners();
  }

  /// The centre of the guard's model: the nominal parameters with the factors of a parameter
  /// estimate (the plan's, mpc_plan.hpp). Cheap when they did not change.
  /// Factors that are not finite and positive are ignored (the centre stays).
  void set_factors(const ParameterFactors& f) noexcept {
    if (!(std::isfinite(f.payload_mass) && f.payload_mass > 0.0 && std::isfinite(f.k_thrust) &&
          f.k_thrust > 0.0))
      return;
    if (f.payload_mass == factors_.payload_mass && f.k_thrust == factors_.k_thrust) return;
    factors_ = f;
    update_corners();
  }

  /// Half-widths of the box of factors about the centre over which the floor is held (each
  /// >= 0; {0, 0}, the default: the centre alone). Corners below a factor of 0.01 are moved
  /// there (a mass or a thrust is positive).
  void set_uncertainty(const ParameterFactors& half_width) noexcept {
    width_.payload_mass = std::isfinite(half_width.payload_mass) ? std::max(0.0, half_width.payload_mass) : 0.0;
    width_.k_thrust = std::isfinite(half_width.k_thrust) ? std::max(0.0, half_width.k_thrust) : 0.0;
    update_corners();
  }

  bool enabled() const noexcept { return floor_ > 0.0; }
  double floor() const noexcept { return floor_; }
  int corners() const noexcept { return n_corners_; }

  /// The closed-form tensions at (x, u) of the model with the centre's factors (no external
  /// forces; see the top).
  void tensions(const StateVec& x, const InputVec& u, Vec2& T) const noexcept {
    Terms t;
    terms(x, u, t);
    Corner c;
    corner_at(t, factors_.payload_mass, factors_.k_thrust, c);
    T = c.T;
  }

  /// The lowest closed-form tension of each rope over the box's corners at (x, u).
  void tensions_min(const StateVec& x, const InputVec& u, Vec2& T) const noexcept {
    Terms t;
    terms(x, u, t);
    T.setConstant(std::numeric_limits<S>::infinity());
    for (int c = 0; c < n_corners_; ++c) {
      Corner k;
      corner_at(t, pm_[c], kt_[c], k);
      T = T.cwiseMin(k.T);
    }
  }

  /// Filters u in place (within [lo, hi]); see the top.
  TensionGuardResult apply(const StateVec& x, InputVec& u, const InputVec& lo,
                           const InputVec& hi) const noexcept {
    TensionGuardResult r;
    if (!enabled()) return r;
    Terms t;
    terms(x, u, t);
    Corner cs[kMaxCorners];
    S tmin = std::numeric_limits<S>::infinity();
    for (int c = 0; c < n_corners_; ++c) {
      corner_at(t, pm_[c], kt_[c], cs[c]);
      if (!(cs[c].T.allFinite() && cs[c].G.allFinite())) return r;
      tmin = std::min(tmin, cs[c].T.minCoeff());
    }
    r.tension_min = static_cast<double>(tmin);
    const S Tg = static_cast<S>(floor_);
    if (!(tmin < Tg)) return r;
    // the rows of every corner's ropes that their own quadrotor can raise
    S a[2 * kMaxCorners][2], b[2 * kMaxCorners];
    int n = 0;
    for (int c = 0; c < n_corners_; ++c)
      for (int k = 0; k < kNumQuads; ++k) {
        if (!(cs[c].G(k, k) > S(0))) continue;
        a[n][0] = cs[c].G(k, 0);
        a[n][1] = cs[c].G(k, 1);
        b[n] = Tg - cs[c].T(k);
        ++n;
      }
    // each rope below the floor by its own quadrotor, the largest addition over the corners
    S d[kNumQuads] = {S(0), S(0)};
    for (int c = 0; c < n_corners_; ++c)
      for (int k = 0; k < kNumQuads; ++k)
        if (cs[c].G(k, k) > S(0) && cs[c].T(k) < Tg)
          d[k] = std::max(d[k], (Tg - cs[c].T(k)) / cs[c].G(k, k));
    // when that drags a rope below the floor at a corner, the least total addition that
    // meets every row (kept as it is when there is none)
    const S tol = S(64) * std::numeric_limits<S>::epsilon();
    S e0 = S(0), e1 = S(0);
    if (!detail::meets_rows<S>(a, b, n, tol, d[0], d[1]) &&
        detail::least_collective<S>(a, b, n, tol, e0, e1)) {
      d[0] = e0;
      d[1] = e1;
    }
    bool changed = false;
    for (int k = 0; k < kNumQuads; ++k) {
      S top = std::numeric_limits<S>::infinity();
      for (int j = 0; j < kRotorsPerQuad; ++j) {
        const int i = u_rotor(k, j);
        top = std::min(top, hi(i) * hi(i) - u(i) * u(i));
      }
      const S dk = std::min(d[k], std::max(S(0), top));
      if (!(dk > S(0))) continue;
      for (int j = 0; j < kRotorsPerQuad; ++j) {
        const int i = u_rotor(k, j);
        u(i) = std::min(hi(i), std::max(lo(i), std::sqrt(u(i) * u(i) + dk)));
      }
      changed = true;
    }
    r.acted = changed;
    return r;
  }

 private:
  /// What the corners share at (x, u): per quadrotor rho, m, L |rho'|^2, rho . z, the thrust
  /// sum of w and rho . (hub forces).
  struct Terms {
    Vec3<S> rho[kNumQuads];
    S inv_m[kNumQuads];
    S centripetal[kNumQuads];  ///< L |rho'|^2
    S rho_z[kNumQuads];        ///< rho . z (body z axis)
    S wsum[kNumQuads];         ///< sum_j omega_j^2
    S rho_hub[kNumQuads];      ///< rho . hub force [N]
  };
  struct Corner {
    Vec2 T;
    Eigen::Matrix<S, 2, 2> G;
  };

  void terms(const StateVec& x, const InputVec& u, Terms& t) const noexcept {
    for (int k = 0; k < kNumQuads; ++k) {
      const int a = qi::alpha(k), e = qi::eta(k);
      RopeGeometry<S> g;
      rope_geometry<S>(x(x_pos(a)), x(x_pos(a + 1)), g);
      const Vec3<S> rd = g.d_a * x(x_vel(a)) + g.d_b * x(x_vel(a + 1));
      t.rho[k] = g.rho;
      t.inv_m[k] = S(1) / cst<S>(nominal_.quad[k].mass);
      t.centripetal[k] = cst<S>(nominal_.quad[k].rope_length) * rd.squaredNorm();
      const Mat3<S> R = rotation<S>(x(x_pos(e)), x(x_pos(e + 1)), x(x_pos(e + 2)));
      // the body force of eq. 4 (its hub forces x, y; zero for kPureYawTorque) and sum w_j
      Vec3<S> fb, torque;
      rotor_wrench_body<S>(nominal_, k, u, fb, torque);
      const int o = u_rotor(k, 0);
      t.wsum[k] = u(o) * u(o) + u(o + 1) * u(o + 1) + u(o + 2) * u(o + 2) + u(o + 3) * u(o + 3);
      t.rho_z[k] = g.rho.dot(R.col(2));
      t.rho_hub[k] = g.rho.dot(R.col(0) * fb(0) + R.col(1) * fb(1));
    }
  }

  void corner_at(const Terms& t, double payload_factor, double thrust_factor,
                 Corner& c) const noexcept {
    const S inv_mp = S(1) / cst<S>(nominal_.payload_mass * payload_factor);
    const S kf = cst<S>(nominal_.k_thrust * thrust_factor);
    const S cc = t.rho[0].dot(t.rho[1]) * inv_mp;
    const S a00 = t.inv_m[0] + inv_mp, a11 = t.inv_m[1] + inv_mp;
    const S det = a00 * a11 - cc * cc;
    Vec2 bb;
    S g[kNumQuads];
    for (int k = 0; k < kNumQuads; ++k) {
      bb(k) = (kf * t.wsum[k] * t.rho_z[k] + t.rho_hub[k]) * t.inv_m[k] + t.centripetal[k];
      g[k] = S(4) * kf * t.rho_z[k] * t.inv_m[k];
    }
    // A^-1 = [a11, -cc; -cc, a00] / det (A is positive definite: |rho_0 . rho_1| <= 1)
    c.T(0) = (a11 * bb(0) - cc * bb(1)) / det;
    c.T(1) = (a00 * bb(1) - cc * bb(0)) / det;
    c.G(0, 0) = a11 * g[0] / det;
    c.G(0, 1) = -cc * g[1] / det;
    c.G(1, 0) = -cc * g[0] / det;
    c.G(1, 1) = a00 * g[1] / det;
  }

  void update_corners() noexcept {
    const double p0 = factors_.payload_mass, k0 = factors_.k_thrust;
    const double wp = width_.payload_mass, wk = width_.k_thrust;
    const int np = wp > 0.0 ? 2 : 1, nk = wk > 0.0 ? 2 : 1;
    n_corners_ = 0;
    for (int i = 0; i < np; ++i)
      for (int j = 0; j < nk; ++j) {
        const double pm = np == 1 ? p0 : (i == 0 ? p0 - wp : p0 + wp);
        const double kt = nk == 1 ? k0 : (j == 0 ? k0 - wk : k0 + wk);
        pm_[n_corners_] = std::max(0.01, pm);
        kt_[n_corners_] = std::max(0.01, kt);
        ++n_corners_;
      }
  }

  Params nominal_{};
  ParameterFactors factors_{};
  ParameterFactors width_{0.0, 0.0};
  double pm_[kMaxCorners] = {1.0, 1.0, 1.0, 1.0};
  double kt_[kMaxCorners] = {1.0, 1.0, 1.0, 1.0};
  int n_corners_ = 1;
  double floor_ = 0.0;
};

}  // namespace slungload
