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
//
// Parameter estimate (estimate_parameters; off in the observer, on in the MPC). A payload
// mass or thrust coefficient error is not a constant force: it is m_P (a_P + g e3) and the
// thrust's share, which follow the payload's acceleration and the command, so a force held
// constant over a horizon predicts them wrong where they change (the ropes' tension when the
// payload accelerates). The observer then also estimates the factors
// theta = (m_P / m_P0, kF / kF0) of the nominal parameters theta0 = (1, 1); its own prediction
// (and the MPC's model, mpc_replanner.hpp) uses them, and the force estimate d_hat is the
// rest. The residual of the translational rows is linear in the two (they enter M and f
// linearly):
//   e(theta; a) = M(theta) a - f(theta, u),   e(theta; a) = e(theta0; a) + Y(a) (theta - theta0)
//   Y_m = [m_P0 (a_P + g e3); 0; 0; 0; 0]              (M's m_P I block, f's -m_P g e3)
//   Y_k = -[t_1 + t_2; L_1 d_a1.t_1; L_1 d_b1.t_1; L_2 d_a2.t_2; L_2 d_b2.t_2]
//         t_k = kF0 (sum_j w_j^2) R_k e3   (the thrust per unit factor; eq. 4's hub forces
//                                           are kM's)
// and e(theta_hat; a_meas) is the Q_raw above (before the map P), so the residual against
// the nominal parameters is e0 = Q_raw - Y(a_meas) (theta_hat - theta0). The truth obeys
// e0 = Q_true(t) - Y (theta - theta0): the regression of e0 on -Y, with the slow force
// Q_true removed by a band-pass applied to both sides alike (a first-order low-pass of
// parameter_filter_time_constant against the velocity noise, minus a slower one of
// parameter_highpass_time_constant, started once the first has settled), Yb and eb:
//   A <- lambda A + dt Yb^T W Yb,      b <- lambda b - dt Yb^T W eb
//   theta_reg - theta0 = (A + diag(rho_m, rho_k))^-1 b                      (each update)
// lambda = exp(-dt / parameter_window) forgets old data; W = diag(1, 1, 1, 1/L_1^2, 1/L_1^2,
// 1/L_2^2, 1/L_2^2) makes the rope rows forces. rho_j = parameter_noise_density / sigma_j^2
// is a Gaussian prior at the nominal value with sigma_j half the factor's bound: the two
// columns are nearly collinear (at hover both are a vertical force; only the rope rows tell
// them apart), and without it the first second's transient drives the estimate along that
// direction to the bounds. The regressor's m_P column uses the model's acceleration a_pred,
// not the measured one (an instrument: the measured acceleration's noise is also in e0, and
// their product biases m_P). Each factor is clamped to 1 +- its bound; after
// parameter_warmup seconds of updates the applied estimate theta_hat follows theta_reg
// through a first-order lag of parameter_apply_time_constant (the plans' model changes
// smoothly). It costs two rotations, two 7x2 regressors and a 2x2 solve an update.
#include <algorithm>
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
  /// The parameter estimate (see "Parameter estimate" at the top): the payload mass and the
  /// thrust coefficient as factors of the nominal ones.
  bool estimate_parameters = false;
  double parameter_filter_time_constant = 0.1;    ///< [s] the band-pass's low-pass, > 0
  double parameter_highpass_time_constant = 1.0;  ///< [s] its high-pass, > the low-pass's
  double parameter_window = 3.0;                  ///< [s] the regression forgets older data, > 0
  double parameter_noise_density = 0.01;          ///< [N^2 s] the prior's rho (see the top), > 0
  double parameter_warmup = 1.0;                  ///< [s] of updates before it is applied, >= 0
  double parameter_apply_time_constant = 1.0;     ///< [s] the applied estimate's lag, > 0
  /// The factors within 1 +- these, in [0, 1) (0: that parameter is not estimated). They are
  /// the stated uncertainty of the nominal values: they also set the prior (sigma = half the
  /// bound). The defaults are the campaign's model-error ranges (perturbation.hpp).
  double payload_mass_bound = 0.3;
  double k_thrust_bound = 0.1;
};

template <typename S>
class DisturbanceObserver {
 public:
  using StateVec = VecX<S>;
  using InputVec = VecU<S>;

  DisturbanceObserver(const Params& params, const DisturbanceObserverOptions& options)
      : nominal_(params), params_(params), options_(options) {
    const auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
    valid_ = positive(options.time_constant) && positive(options.max_force) &&
             positive(options.max_interval) && options.delay_steps >= 0 &&
             options.delay_steps <= kMaxObserverDelaySteps &&
             std::isfinite(options.rotor_time_constant) && options.rotor_time_constant >= 0.0;
    if (options.estimate_parameters)
      valid_ = valid_ && positive(options.parameter_filter_time_constant) &&
               positive(options.parameter_highpass_time_constant) &&
               options.parameter_highpass_time_constant > options.parameter_filter_time_constant &&
               positive(options.parameter_window) && positive(options.parameter_noise_density) &&
               std::isfinite(options.parameter_warmup) && options.parameter_warmup >= 0.0 &&
               positive(options.parameter_apply_time_constant) &&
               valid_factor_bound(options.payload_mass_bound) &&
               valid_factor_bound(options.k_thrust_bound);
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
    params_ = nominal_;
    factors_ = ParameterFactors{};
    theta_.setZero();
    A_.setZero();
    b_.setZero();
    have_band_ = false;
    regressed_s_ = 0.0;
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
  /// The parameter estimate in force ({1, 1} without estimate_parameters or before its
  /// warm-up), and the model it makes of the nominal parameters.
  const ParameterFactors& parameter_factors() const noexcept { return factors_; }
  const Params& params() const noexcept { return params_; }
  const Params& nominal_params() const noexcept { return nominal_; }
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
    Vec7 e;  // Q_raw = e(theta_hat; a_meas), the translational rows (parameter estimate)
    for (int k = 0; k < kNumQuads; ++k) {
      const int a = qi::alpha(k);
      rope_geometry<S>(q0(a), q0(a + 1), g[k]);
      const S L = cst<S>(params_.quad[k].rope_length);
      QP += s2_.quad[k];
      const S Qa = Q(a) + L * g[k].d_a.dot(s2_.quad[k]);
      const S Qb = Q(a + 1) + L * g[k].d_b.dot(s2_.quad[k]);
      e(3 + 2 * k) = Qa;
      e(4 + 2 * k) = Qb;
      const S cb2 = g[k].d_a.squaredNorm();  // cos^2 beta
      raw.quad[k] = g[k].d_a * (Qa / (L * cb2)) + g[k].d_b * (Qb / L);
    }
    raw.payload = QP - raw.quad[0] - raw.quad[1];
    if (!finite(raw)) return 0;
    if (options_.estimate_parameters) {
      e.template head<3>() = QP;
      const VecQ<S> a_meas = (qd1 - qd0) * inv_dt;
      regress(dt, q0, w, g, a_meas, a_pred, e);
    }
    const S gain = static_cast<S>(dt / (0.5 * options_.time_constant + dt));
    blend(s1_, raw, gain);
    blend(s2_, s1_, gain);
    ++updates_;
    return 1;
  }

 public:
  using Vec7 = Eigen::Matrix<S, 7, 1>;
  using Mat72 = Eigen::Matrix<S, 7, 2>;

  /// The regressor Y(a) of "Parameter estimate" (the top) at (q, w): the derivative of the
  /// translational rows of e(theta; a) = M a - f in the two factors (the m_P column from the
  /// payload rows of a). Public for the tests (an oracle checks it against M and f).
  void regressor(const VecQ<S>& q, const InputVec& w, const VecQ<S>& a, Mat72& Y) const noexcept {
    RopeGeometry<S> g[kNumQuads];
    for (int k = 0; k < kNumQuads; ++k) rope_geometry<S>(q(qi::alpha(k)), q(qi::alpha(k) + 1), g[k]);
    regressor(q, w, g, a, Y);
  }

 private:
  void regressor(const VecQ<S>& q, const InputVec& w, const RopeGeometry<S> (&g)[kNumQuads],
                 const VecQ<S>& a, Mat72& Y) const noexcept {
    Y.setZero();
    const S mP = cst<S>(nominal_.payload_mass);
    Y.template block<3, 1>(0, 0) = mP * a.template segment<3>(qi::kXP);
    Y(2, 0) += mP * cst<S>(nominal_.gravity);
    for (int k = 0; k < kNumQuads; ++k) {
      const int o = u_rotor(k, 0);
      const S sw = w(o) * w(o) + w(o + 1) * w(o + 1) + w(o + 2) * w(o + 2) + w(o + 3) * w(o + 3);
      const Vec3<S> t = quad_rotation<S>(q, k).col(2) * (cst<S>(nominal_.k_thrust) * sw);
      const S L = cst<S>(nominal_.quad[k].rope_length);
      Y.template block<3, 1>(0, 1) -= t;
      Y(3 + 2 * k, 1) = -L * g[k].d_a.dot(t);
      Y(4 + 2 * k, 1) = -L * g[k].d_b.dot(t);
    }
  }

  /// rho_j = the residual's noise density / sigma_j^2, sigma_j = half the factor's bound
  double prior_weight(double bound) const noexcept {
    const double sigma = std::max(0.5 * bound, 1e-6);
    return options_.parameter_noise_density / (sigma * sigma);
  }

  /// One update of the parameter estimate from Q_raw = e (see the top).
  void regress(double dt, const VecQ<S>& q, const InputVec& w,
               const RopeGeometry<S> (&g)[kNumQuads], const VecQ<S>& a_meas,
               const VecQ<S>& a_pred, const Vec7& e) noexcept {
    Mat72 Y;
    regressor(q, w, g, a_meas, Y);
    const Vec7 e0 = e - Y * theta_;  // the residual against the nominal parameters
    regressor(q, w, g, a_pred, Y);   // the instrument
    if (!e0.allFinite() || !Y.allFinite()) return;
    if (!have_band_) {
      e_fast_ = e0;
      Y_fast_ = Y;
      have_band_ = true;
      return;
    }
    const S gf = static_cast<S>(dt / (options_.parameter_filter_time_constant + dt));
    const S gs = static_cast<S>(dt / (options_.parameter_highpass_time_constant + dt));
    e_fast_ += gf * (e0 - e_fast_);
    Y_fast_ += gf * (Y - Y_fast_);
    regressed_s_ += dt;
    // the high-pass starts once the low-pass has forgotten its first (noisy) sample: three of
    // its time constants; from its start at the low-pass's value, nothing steady passes it
    if (regressed_s_ < 3.0 * options_.parameter_filter_time_constant) {
      e_slow_ = e_fast_;
      Y_slow_ = Y_fast_;
      return;
    }
    e_slow_ += gs * (e_fast_ - e_slow_);
    Y_slow_ += gs * (Y_fast_ - Y_slow_);
    const Vec7 eb = e_fast_ - e_slow_;
    const Mat72 Yb = Y_fast_ - Y_slow_;
    Mat72 WYb = Yb;
    for (int k = 0; k < kNumQuads; ++k) {
      const S L = cst<S>(nominal_.quad[k].rope_length);
      WYb.template middleRows<2>(3 + 2 * k) /= (L * L);
    }
    const S lambda = static_cast<S>(std::exp(-dt / options_.parameter_window));
    const S sdt = static_cast<S>(dt);
    A_ = lambda * A_ + sdt * (WYb.transpose() * Yb);
    b_ = lambda * b_ - sdt * (WYb.transpose() * eb);
    Eigen::Matrix<S, 2, 2> N = A_;
    Eigen::Matrix<S, 2, 1> rhs = b_;
    N(0, 0) += static_cast<S>(prior_weight(options_.payload_mass_bound));
    N(1, 1) += static_cast<S>(prior_weight(options_.k_thrust_bound));
    for (int j = 0; j < 2; ++j) {  // a factor bound at 0 is not estimated
      if ((j == 0 ? options_.payload_mass_bound : options_.k_thrust_bound) > 0.0) continue;
      N.row(j).setZero();
      N.col(j).setZero();
      N(j, j) = S(1);
      rhs(j) = S(0);
    }
    const S det = N(0, 0) * N(1, 1) - N(0, 1) * N(1, 0);  // N is SPD: det >= rho^2 > 0
    Eigen::Matrix<S, 2, 1> th;
    th(0) = (N(1, 1) * rhs(0) - N(0, 1) * rhs(1)) / det;
    th(1) = (N(0, 0) * rhs(1) - N(1, 0) * rhs(0)) / det;
    if (!th.allFinite()) return;
    const S bm = static_cast<S>(options_.payload_mass_bound);
    const S bk = static_cast<S>(options_.k_thrust_bound);
    th(0) = std::min(std::max(th(0), -bm), bm);
    th(1) = std::min(std::max(th(1), -bk), bk);
    if (regressed_s_ < options_.parameter_warmup) return;  // theta0 until then
    // the applied estimate follows the regression's through a first-order lag, so that a
    // plan's model changes smoothly (the regression's estimate jumps at the warm-up's end)
    theta_ += static_cast<S>(dt / (options_.parameter_apply_time_constant + dt)) * (th - theta_);
    factors_.payload_mass = 1.0 + static_cast<double>(theta_(0));
    factors_.k_thrust = 1.0 + static_cast<double>(theta_(1));
    params_ = scaled(nominal_, factors_);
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

  Params nominal_;  ///< the model's parameters as given
  Params params_;   ///< the prediction's: nominal_ with factors_ (estimate_parameters)
  DisturbanceObserverOptions options_;
  // the parameter estimate (see the top)
  ParameterFactors factors_{};
  Eigen::Matrix<S, 2, 1> theta_ = Eigen::Matrix<S, 2, 1>::Zero();  ///< factors_ - 1
  Eigen::Matrix<S, 2, 2> A_ = Eigen::Matrix<S, 2, 2>::Zero();
  Eigen::Matrix<S, 2, 1> b_ = Eigen::Matrix<S, 2, 1>::Zero();
  Vec7 e_fast_ = Vec7::Zero(), e_slow_ = Vec7::Zero();
  Mat72 Y_fast_ = Mat72::Zero(), Y_slow_ = Mat72::Zero();
  bool have_band_ = false;
  double regressed_s_ = 0.0;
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
