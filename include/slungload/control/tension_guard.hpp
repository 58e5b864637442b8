#pragma once
// The rope-tension guard: a safety filter on the command of every feedback call, at the
// control rate and on the current measurement, beside the plan's tension constraint (which
// holds at the knots of a plan planned from a measurement one latency old).
//
// At a state x the model's rope tensions are affine in the squared rotor speeds: the rotor
// force and torque of eq. (4) are linear in w_j = omega_j^2, the accelerations linear in them
// (M qddot = f), and T_k = rho_k . (F_k - m_k g E3 - m_k xi_Q_ddot) (model.hpp rope_tensions).
// A collective change d_k added to all four w_j of quadrotor k adds 4 kF d_k along its body
// z and nothing to its torque (roll and pitch cancel in pairs, yaw in the alternating sum) or
// to the paper's hub forces (differences of w). So, exactly,
//   T(d) = T(u) + G d,   G = [dT/dd_1, dT/dd_2]  (2 x 2, from two more evaluations),
// and the guard, when some T_k(u) < T_g (the guard's floor), flies
//   omega_j <- sqrt(omega_j^2 + d_k)   for the rotors j of quadrotor k,
// with d >= 0 the smallest collective additions that bring every rope to T_g:
//   - the ropes below T_g: d_k = (T_g - T_k) / G_kk on their own quadrotor (G_kk > 0: thrust
//     along the rope pulls it taut), and when the addition drags the other rope below T_g,
//     the 2 x 2 system G d = T_g - T for both;
//   - each d_k within its rotors' upper bound (d_k <= min_j hi_j^2 - omega_j^2, >= 0);
//   - a quadrotor whose thrust does not raise its rope's tension (G_kk <= 0: tilted past the
//     rope) is left alone, as is everything when the evaluation is not finite.
// The attitude command of the plan's law is kept: only the collective thrust changes.
// Cost: one evaluation of the model's accelerations and tensions per call (three when the
// guard acts); no allocation, no exception. The model is the nominal one with the parameter
// factors of set_factors() (the MPC passes its plan's estimate of the payload mass and the
// thrust coefficient), without the disturbance force estimate (that is the replanner's).
#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Core>

#include "slungload/model/model.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace slungload {

/// What the guard did at one call.
struct TensionGuardResult {
  bool acted = false;      ///< the command was changed
  double tension_min = 0;  ///< the lowest model tension at the command before the guard [N]
};

/// The guard on the slung-load model of scalar S (see the top). floor <= 0: off.
template <typename S>
class TensionGuard {
 public:
  using StateVec = VecX<S>;
  using InputVec = VecU<S>;

  TensionGuard() = default;
  TensionGuard(const Params& params, double floor)
      : nominal_(params), params_(params), floor_(floor) {}

  /// The model the guard evaluates: the nominal parameters with the factors of a parameter
  /// estimate (the plan's, mpc_plan.hpp). Cheap when they did not change.
  void set_factors(const ParameterFactors& f) noexcept {
    if (f.payload_mass == factors_.payload_mass && f.k_thrust == factors_.k_thrust) return;
    factors_ = f;
    params_ = scaled(nominal_, f);
  }

  bool enabled() const noexcept { return floor_ > 0.0; }
  double floor() const noexcept { return floor_; }

  /// The model's tensions at (x, u) (the nominal model with set_factors()' factors, no
  /// external forces).
  void tensions(const StateVec& x, const InputVec& u, Eigen::Matrix<S, 2, 1>& T) const noexcept {
    VecQ<S> q, qd, qdd;
    split_state<StateVec, S>(x, q, qd);
    accelerations_and_tensions<S>(params_, q, qd, u, qdd, T);
  }

  /// Filters u in place (within [lo, hi]); see the top.
  TensionGuardResult apply(const StateVec& x, InputVec& u, const InputVec& lo,
                           const InputVec& hi) const noexcept {
    TensionGuardResult r;
    if (!enabled()) return r;
    VecQ<S> q, qd, qdd;
    split_state<StateVec, S>(x, q, qd);
    Eigen::Matrix<S, 2, 1> T0;
    accelerations_and_tensions<S>(params_, q, qd, u, qdd, T0);
    if (!T0.allFinite()) return r;
    r.tension_min = static_cast<double>(T0.minCoeff());
    const S Tg = static_cast<S>(floor_);
    if (!(T0(0) < Tg || T0(1) < Tg)) return r;
    // G by two collective additions of `probe` rad^2/s^2 (exact: T is affine in d)
    const S probe = S(1e4);
    Eigen::Matrix<S, 2, 2> G;
    S room[kNumQuads];
    for (int k = 0; k < kNumQuads; ++k) {
      InputVec up = u;
      S top = std::numeric_limits<S>::infinity();
      for (int j = 0; j < kRotorsPerQuad; ++j) {
        const int i = u_rotor(k, j);
        up(i) = std::sqrt(u(i) * u(i) + probe);
        top = std::min(top, hi(i) * hi(i) - u(i) * u(i));
      }
      room[k] = std::max(S(0), top);
      Eigen::Matrix<S, 2, 1> Tk;
      accelerations_and_tensions<S>(params_, q, qd, up, qdd, Tk);
      G.col(k) = (Tk - T0) / probe;
    }
    if (!G.allFinite()) return r;
    const Eigen::Matrix<S, 2, 1> need = (Eigen::Matrix<S, 2, 1>::Constant(Tg) - T0);
    Eigen::Matrix<S, 2, 1> d = Eigen::Matrix<S, 2, 1>::Zero();
    for (int k = 0; k < kNumQuads; ++k)
      if (need(k) > S(0) && G(k, k) > S(0)) d(k) = need(k) / G(k, k);
    Eigen::Matrix<S, 2, 1> T1 = T0 + G * d;
    if ((T1(0) < Tg && G(0, 0) > S(0)) || (T1(1) < Tg && G(1, 1) > S(0))) {
      // both ropes: G d = T_g - T0, when it asks for additions only
      const S det = G(0, 0) * G(1, 1) - G(0, 1) * G(1, 0);
      if (std::abs(det) > S(0)) {
        Eigen::Matrix<S, 2, 1> d2;
        d2(0) = (G(1, 1) * need(0) - G(0, 1) * need(1)) / det;
        d2(1) = (G(0, 0) * need(1) - G(1, 0) * need(0)) / det;
        if (d2(0) >= S(0) && d2(1) >= S(0)) d = d2;
      }
    }
    bool changed = false;
    for (int k = 0; k < kNumQuads; ++k) {
      const S dk = std::min(d(k), room[k]);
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
  Params nominal_{};
  Params params_{};  ///< nominal_ with factors_
  ParameterFactors factors_{};
  double floor_ = 0.0;
};

}  // namespace slungload
