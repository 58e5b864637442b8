#pragma once
// A constant-force disturbance observer for the slung-load model: the offset-free part of
// the MPC (mpc.hpp MpcOptions::estimate_disturbance). It estimates the Cartesian forces
// d = (F_P, F_1, F_2) of model.hpp ExternalForces (on the payload, at each quadrotor's
// centre) that the nominal model lacks (wind drag, a mass error's weight, a thrust error),
// from consecutive measurements and the commands applied between them.
//
// Residual. Between measurements (q0, qd0) at t0 and (q1, qd1) at t1 = t0 + dt, with the
// command u0 held, the measured and predicted accelerations are
//   a_meas = (qd1 - qd0) / dt,     a_pred = qdd(q0, qd0, u0; d_hat)   (model.hpp, with ext)
// and since M(q) qdd = f(q, qd, u) + Q_ext(q; d) with Q_ext linear in d (virtual work,
// model.hpp ExternalForces):
//   Q_P = F_P + F_1 + F_2,    Q_a_k = L_k J_k^T F_k   (J_k = [d rho/d alpha, d rho/d beta]),
// the generalised external force the measurement implies is
//   Q_raw = Q_ext(q0; d_hat) + M(q0) (a_meas - a_pred)       (translational rows only; the
//                                                             attitude rows carry no force)
// Parametrisation. Q has 7 translational rows, d has 9 entries: a force along rope k at
// quadrotor k acts exactly as the same force at the payload (rho_k^T J_k = 0), so d is not
// identifiable. The well-posed choice: quadrotor forces perpendicular to their ropes,
// F_k = J_k c_k, and the rest at the payload, the exact inverse of Q_ext on that subspace:
//   c_k = (L_k J_k^T J_k)^-1 Q_a_k = (Q_alpha_k / (L_k cos^2 beta_k), Q_beta_k / L_k)
//   F_k = d_a c_k,0 + d_b c_k,1,     F_P = Q_P - F_1 - F_2          =: d_raw = P(q0) Q_raw
// (in the model the two are indistinguishable, so the MPC's prediction does not care).
// Filter. d_raw is the force measurement of one control period: its noise is the sensor's
// velocity noise over dt (sigma_v m / dt, tens of newtons at 1 kHz), but consecutive
// residuals telescope (qd1 - qd0), so two cascaded first-order low-passes of time constant
// tau/2 each (gain g = dt / (tau/2 + dt) per update) average it to about m sigma_v / tau:
//   s1 <- s1 + g (d_raw - s1),    s2 <- s2 + g (s1 - s2),    d_hat = s2
// (a steady force is followed without bias; a ramp with a lag of about tau). Each of the
// three forces of s1 and s2 is clamped to |F| <= max_force (a stated bound, so a bad stretch
// of measurements cannot command the MPC to fight a phantom force harder than that).
// Actuator. The residual is taken with the rotor speeds the rotors actually had, as far as
// the observer can know them: the command of delay_steps updates earlier, through a
// first-order lag of time constant tau_m held exactly over the interval,
//   w1 = u_d + (w0 - u_d) e^(-dt/tau_m),   w_avg = u_d + (w0 - u_d) tau_m/dt (1 - e^(-dt/tau_m))
// and a_pred uses w_avg (delay_steps = 0, tau_m = 0: the command itself). A delay and a lag
// the prediction does not know look like a force that turns with every command change; the
// defaults assume none (the caller states its actuator).
// Safety: a non-finite d_raw (a non-finite measurement or command, a singular rope angle) is
// rejected (counted; the estimate is kept and the residual restarts at the next
// measurement); so is an interval dt outside (0, max_interval]. The caller restarts the
// residual after a measurement it rejected (restart()). Nothing allocates; float and double.
#include <cmath>

#include <Eigen/Core>

#include "slungload/model/kinematics.hpp"
#include "slungload/model/model.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace slungload {

/// Longest command delay the observer's prediction can model (control periods).
constexpr int kMaxObserverDelaySteps = 4;

struct DisturbanceObserverOptions {
  double time_constant = 0.04;  ///< tau [s]: two cascaded low-passes of tau/2 each, > 0
  double max_force = 3.0;      ///< [N] bound on |F_P|, |F_1|, |F_2| of the estimate, > 0
  double max_interval = 0.05;  ///< [s] a longer gap between measurements restarts the residual
  /// The actuator the prediction assumes (see "Actuator" at the top): the command reaches the
  /// rotors `delay_steps` updates late (0 .. kMaxObserverDelaySteps) and the rotor speeds
  /// follow it with a first-order lag of `rotor_time_constant` [s] (>= 0; 0: instantly).
  int delay_steps = 0;
  double rotor_time_constant = 0.0;
};

template <typename S>
class DisturbanceObserver {
 public:
  using StateVec = VecX<S>;
  using InputVec = VecU<S>;

  DisturbanceObserver(const Params& params, const DisturbanceObserverOptions& options)
      : params_(params), options_(options) {
    valid_ = std::isfinite(options.time_constant) && options.time_constant > 0.0 &&
             std::isfinite(options.max_force) && options.max_force > 0.0 &&
             std::isfinite(options.max_interval) && options.max_interval > 0.0 &&
             options.delay_steps >= 0 && options.delay_steps <= kMaxObserverDelaySteps &&
             std::isfinite(options.rotor_time_constant) && options.rotor_time_constant >= 0.0;
    reset();
  }

  bool valid() const noexcept { return valid_; }
  const DisturbanceObserverOptions& options() const noexcept { return options_; }

  /// The estimate to zero and the residual restarted.
  void reset() noexcept {
    s1_ = ExternalForces<S>{};
    s2_ = ExternalForces<S>{};
    updates_ = 0;
    rejected_ = 0;
    restart();
  }
  /// Forget the previous measurement (the next update only stores its measurement).
  void restart() noexcept {
    have_prev_ = false;
    have_command_ = false;
    commands_ = 0;
    have_rotor_ = false;
  }

  /// A measurement x at t: the residual against the previous measurement and command, and
  /// one filter update. Returns true when the estimate was updated.
  bool update(double t, const StateVec& x) noexcept {
    bool updated = false;
    if (have_prev_ && have_command_ && valid_) {
      const double dt = t - t_prev_;
      if (std::isfinite(dt) && dt > 0.0 && dt <= options_.max_interval) {
        const int r = filter(dt, x);
        updated = r > 0;
        if (r == 0) ++rejected_;
      }
    }
    if (x.allFinite() && std::isfinite(t)) {
      x_prev_ = x;
      t_prev_ = t;
      have_prev_ = true;
    } else {
      have_prev_ = false;
    }
    have_command_ = false;
    return updated;
  }

  /// The command applied from the last measurement on (until the next update()).
  void set_command(const InputVec& u) noexcept {
    have_command_ = have_prev_ && u.allFinite();
    if (!u.allFinite()) {
      commands_ = 0;  // the history restarts
      have_rotor_ = false;
      return;
    }
    for (int i = kMaxObserverDelaySteps; i > 0; --i) history_[i] = history_[i - 1];
    history_[0] = u;
    if (commands_ <= kMaxObserverDelaySteps) ++commands_;
  }

  /// The estimate d_hat (the second filter stage).
  const ExternalForces<S>& estimate() const noexcept { return s2_; }
  long updates() const noexcept { return updates_; }
  long rejected_updates() const noexcept { return rejected_; }

 private:
  /// The rotor speeds over the last interval (see "Actuator"); false until the history
  /// holds the delayed command.
  bool applied_speeds(double dt, InputVec& w_avg) noexcept {
    const int d = options_.delay_steps;
    if (commands_ <= d) return false;
    const InputVec& ud = history_[d];
    const double tau = options_.rotor_time_constant;
    if (!(tau > 0.0)) {
      w_avg = ud;
      return true;
    }
    if (!have_rotor_) {  // start the lag at the command (unknown before)
      rotor_ = ud;
      have_rotor_ = true;
    }
    const double e = std::exp(-dt / tau);
    const S mean_gain = static_cast<S>(tau / dt * (1.0 - e));
    w_avg = ud + mean_gain * (rotor_ - ud);
    rotor_ = ud + static_cast<S>(e) * (rotor_ - ud);
    return true;
  }

  /// 1: updated, 0: rejected (non-finite), -1: no update yet (the delayed command unknown).
  int filter(double dt, const StateVec& x1) noexcept {
    VecQ<S> q0, qd0, q1, qd1, a_pred;
    InputVec w;
    if (!applied_speeds(dt, w)) return -1;
    split_state<StateVec, S>(x_prev_, q0, qd0);
    split_state<StateVec, S>(x1, q1, qd1);
    accelerations<S>(params_, q0, qd0, w, s2_, a_pred);
    const S inv_dt = static_cast<S>(1.0 / dt);
    const VecQ<S> r = (qd1 - qd0) * inv_dt - a_pred;
    MatQ<S> M;
    mass_matrix<S>(params_, q0, M);
    VecQ<S> Q;
    Q.noalias() = M * r;  // rows xi_P, alpha_k, beta_k used below
    // Q_raw = Q_ext(q0; d_hat) + M r, then d_raw = P(q0) Q_raw (see the top)
    RopeGeometry<S> g[kNumQuads];
    Vec3<S> QP = Q.template segment<3>(qi::kXP) + s2_.payload;
    ExternalForces<S> raw;
    for (int k = 0; k < kNumQuads; ++k) {
      const int a = qi::alpha(k);
      rope_geometry<S>(q0(a), q0(a + 1), g[k]);
      const S L = cst<S>(params_.quad[k].rope_length);
      QP += s2_.quad[k];
      const S Qa = Q(a) + L * g[k].d_a.dot(s2_.quad[k]);
      const S Qb = Q(a + 1) + L * g[k].d_b.dot(s2_.quad[k]);
      const S cb2 = g[k].d_a.squaredNorm();  // cos^2 beta
      raw.quad[k] = g[k].d_a * (Qa / (L * cb2)) + g[k].d_b * (Qb / L);
    }
    raw.payload = QP - raw.quad[0] - raw.quad[1];
    if (!finite(raw)) return 0;
    const S gain = static_cast<S>(dt / (0.5 * options_.time_constant + dt));
    blend(s1_, raw, gain);
    blend(s2_, s1_, gain);
    ++updates_;
    return 1;
  }

  static bool finite(const ExternalForces<S>& f) noexcept {
    return f.payload.allFinite() && f.quad[0].allFinite() && f.quad[1].allFinite();
  }
  void blend(ExternalForces<S>& s, const ExternalForces<S>& target, S gain) const noexcept {
    s.payload += gain * (target.payload - s.payload);
    clamp_norm(s.payload);
    for (int k = 0; k < kNumQuads; ++k) {
      s.quad[k] += gain * (target.quad[k] - s.quad[k]);
      clamp_norm(s.quad[k]);
    }
  }
  void clamp_norm(Vec3<S>& v) const noexcept {
    const S bound = static_cast<S>(options_.max_force);
    const S n = v.norm();
    if (n > bound) v *= bound / n;
  }

  Params params_;
  DisturbanceObserverOptions options_;
  bool valid_ = false;
  ExternalForces<S> s1_{}, s2_{};
  StateVec x_prev_ = StateVec::Zero();
  InputVec history_[kMaxObserverDelaySteps + 1] = {};  ///< history_[i]: the command i calls ago
  int commands_ = 0;                                   ///< valid entries of history_
  InputVec rotor_ = InputVec::Zero();                  ///< the lagged rotor speeds
  bool have_rotor_ = false;
  double t_prev_ = 0.0;
  bool have_prev_ = false;
  bool have_command_ = false;
  long updates_ = 0;
  long rejected_ = 0;
};

}  // namespace slungload
