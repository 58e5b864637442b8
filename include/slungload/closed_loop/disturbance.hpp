#pragma once
// What a real flight adds to the paper's model, as library pieces a closed loop can be built
// from (the campaign app composes them; so can a flight stack's test bench):
//
//   ExternalForceField   forces on the payload and the quadrotors as a function of (t, x);
//                        a plant integrates them (sim::CvodePlant::set_external_forces,
//                        model.hpp ExternalForces).
//   WindDragField        quadratic drag in a wind field w(t) = steady + gusts:
//                          F_b = c_b |w - v_b| (w - v_b)       (b = payload, quadrotor k)
//                        c_b = 1/2 rho_air C_D A [N s^2/m^2]; gusts are a sum of sinusoids
//                          w_g(t) = sum_i a_i sin(omega_i t + phi_i)   (smooth: the
//                        integrator's error control sees no jumps; deterministic given the
//                        draw).
//   RotorLagPlant<P>     a first-order rotor-speed response (the paper takes rotor speeds as
//                        instantaneous): tau w_dot = w_cmd - w per rotor. Over a control
//                        period of length h with w_cmd held, w(s) = c + d e^(-s/tau)
//                        (c = w_cmd, d = w(0) - w_cmd); the plant is given the constant speed
//                        with the interval's mean square, since thrust and every rotor moment
//                        are proportional to w^2 (model.hpp rotor_wrench_body):
//                          mean(w^2) = c^2 + 2 c d (tau/h)(1 - e^(-h/tau))
//                                      + d^2 (tau/2h)(1 - e^(-2h/tau))
//                        so each rotor's impulse over the period is exact; only its
//                        distribution inside the period is not.
//   SensorNoiseDelay<C>  the controller C sees x + n (n Gaussian, a standard deviation per
//                        state group) and its command reaches the rotors `delay` control
//                        periods later (0 .. kMaxDelaySteps); until then the initial command.
//
// Nothing here allocates or throws after construction (std::mt19937_64 and
// std::normal_distribution keep their state inside the object).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <random>

#include "slungload/control/controller.hpp"
#include "slungload/model/kinematics.hpp"
#include "slungload/model/model.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace slungload {

/// Forces from the environment as a function of time and the true state. Plants hold a
/// non-owning pointer; the field must outlive the plant's use of it.
class ExternalForceField {
 public:
  virtual void forces(double t, const VectorX& x, ExternalForces<double>& f) const noexcept = 0;

 protected:
  ExternalForceField() = default;
  ExternalForceField(const ExternalForceField&) = default;
  ExternalForceField& operator=(const ExternalForceField&) = default;
  ~ExternalForceField() = default;
};

/// Velocity of quadrotor k's centre: xi_Q_dot = xi_P_dot + L (d rho/d alpha alpha_dot +
/// d rho/d beta beta_dot).
inline Eigen::Vector3d quad_velocity(const Params& p, const VectorX& x, int k) {
  RopeGeometry<double> g;
  const int a = qi::alpha(k);
  rope_geometry<double>(x(x_pos(a)), x(x_pos(a + 1)), g);
  const Eigen::Vector3d vp(x(x_vel(qi::kXP)), x(x_vel(qi::kYP)), x(x_vel(qi::kZP)));
  return vp + p.quad[k].rope_length * (g.d_a * x(x_vel(a)) + g.d_b * x(x_vel(a + 1)));
}

/// Quadratic drag coefficients c = 1/2 rho_air C_D A [N s^2/m^2]. Defaults: air 1.225 kg/m^3;
/// payload a 0.2 kg sphere of ~11 cm diameter (C_D 0.47, A 0.01 m^2) -> 0.0029; quadrotor a
/// 0.55 kg frame seen edge-on (C_D 1.0, A 0.03 m^2) -> 0.018.
struct DragCoefficients {
  double payload = 0.5 * 1.225 * 0.47 * 0.01;
  double quad = 0.5 * 1.225 * 1.0 * 0.03;
};

/// One sinusoidal gust component a sin(omega t + phi) (a per axis, inertial frame).
struct GustComponent {
  Eigen::Vector3d amplitude = Eigen::Vector3d::Zero();  ///< [m/s]
  double angular_rate = 0.0;                            ///< omega [rad/s]
  double phase = 0.0;                                   ///< phi [rad]
};

struct WindSpec {
  static constexpr int kMaxGusts = 4;
  Eigen::Vector3d steady = Eigen::Vector3d::Zero();  ///< [m/s]
  std::array<GustComponent, kMaxGusts> gusts{};
  int num_gusts = 0;                                 ///< 0 .. kMaxGusts
  DragCoefficients drag{};
};

/// Wind velocity of `w` at time t.
inline Eigen::Vector3d wind_velocity(const WindSpec& w, double t) {
  Eigen::Vector3d v = w.steady;
  for (int i = 0; i < std::min(w.num_gusts, WindSpec::kMaxGusts); ++i) {
    const GustComponent& g = w.gusts[static_cast<std::size_t>(i)];
    v += g.amplitude * std::sin(g.angular_rate * t + g.phase);
  }
  return v;
}

/// Quadratic drag on the payload and both quadrotors in the wind of `spec`.
class WindDragField final : public ExternalForceField {
 public:
  WindDragField(const Params& p, const WindSpec& spec) : p_(p), spec_(spec) {}

  void forces(double t, const VectorX& x, ExternalForces<double>& f) const noexcept override {
    const Eigen::Vector3d w = wind_velocity(spec_, t);
    const Eigen::Vector3d vp(x(x_vel(qi::kXP)), x(x_vel(qi::kYP)), x(x_vel(qi::kZP)));
    f.payload = drag(spec_.drag.payload, w - vp);
    for (int k = 0; k < kNumQuads; ++k) f.quad[k] = drag(spec_.drag.quad, w - quad_velocity(p_, x, k));
  }
  const WindSpec& spec() const noexcept { return spec_; }

 private:
  static Eigen::Vector3d drag(double c, const Eigen::Vector3d& v_rel) {
    return (c * v_rel.norm()) * v_rel;
  }
  Params p_;
  WindSpec spec_;
};

/// Mean square of w(s) = c + d e^(-s/tau) over [0, h] (see the top of this file).
inline double lagged_mean_square(double c, double d, double tau, double h) {
  if (!(tau > 0.0)) return c * c;  // no lag: the command at once
  const double r = tau / h;
  return c * c + 2.0 * c * d * r * (1.0 - std::exp(-h / tau)) +
         d * d * 0.5 * r * (1.0 - std::exp(-2.0 * h / tau));
}

/// A plant whose rotors follow the commands with a first-order lag of time constant tau
/// (tau = 0: no lag). Wraps any plant of the closed_loop.hpp concept; the rotor speeds start
/// at `set_rotor_speeds` (call it before reset; default: the first command, i.e. no
/// transient).
template <class Plant>
class RotorLagPlant {
 public:
  RotorLagPlant(Plant& inner, double tau) : inner_(inner), tau_(tau) {}

  void set_rotor_speeds(const VectorU& w) {
    w_ = w;
    have_w_ = true;
  }
  const VectorU& rotor_speeds() const noexcept { return w_; }

  auto reset(double t0, const VectorX& x0) { return inner_.reset(t0, x0); }

  auto advance(const VectorU& u_cmd, double dt) {
    if (!have_w_) {
      w_ = u_cmd;
      have_w_ = true;
    }
    VectorU applied;
    VectorU w_end;
    const double decay = tau_ > 0.0 ? std::exp(-dt / tau_) : 0.0;
    for (int i = 0; i < kNu; ++i) {
      const double c = u_cmd(i), d = w_(i) - u_cmd(i);
      applied(i) = std::sqrt(std::max(0.0, lagged_mean_square(c, d, tau_, dt)));
      w_end(i) = c + d * decay;
    }
    auto r = inner_.advance(applied, dt);
    if (r.ok()) w_ = w_end;
    return r;
  }
  const VectorX& state() const { return inner_.state(); }
  const Params& params() const { return inner_.params(); }
  double tau() const noexcept { return tau_; }

 private:
  Plant& inner_;
  double tau_;
  VectorU w_ = VectorU::Zero();
  bool have_w_ = false;
};

/// Standard deviations of the state-measurement noise per state group.
struct SensorNoise {
  double payload_position_m = 0.0;
  double payload_velocity_m_s = 0.0;
  double angle_rad = 0.0;       ///< rope angles and Euler angles
  double angle_rate_rad_s = 0.0;///< their rates
};

/// Standard deviation of the noise on state entry i of x.
inline double noise_sigma(const SensorNoise& n, int i) {
  const int q = i / 2;
  const bool rate = (i % 2) == 1;
  if (q <= qi::kZP) return rate ? n.payload_velocity_m_s : n.payload_position_m;
  return rate ? n.angle_rate_rad_s : n.angle_rad;
}

/// Wraps a controller: it measures x + noise and its commands are applied `delay` control
/// periods late. Same interface as the controller (controller.hpp). The status returned is
/// the status of the command returned (delayed with it); before the first command arrives,
/// u_initial with kOk.
template <class Controller>
class SensorNoiseDelay {
 public:
  static constexpr int kMaxDelaySteps = 4;

  /// delay is clamped to [0, kMaxDelaySteps].
  SensorNoiseDelay(Controller& inner, const VectorU& u_initial, const SensorNoise& noise,
                   int delay_steps, std::uint64_t seed)
      : inner_(inner), noise_(noise), delay_(std::clamp(delay_steps, 0, kMaxDelaySteps)),
        rng_(seed) {
    for (auto& c : queue_) c = u_initial;
    for (auto& s : status_) s = ControlStatus::kOk;
    for (int i = 0; i < kNx; ++i) sigma_(i) = noise_sigma(noise_, i);
  }

  ControlStatus control(double t, const VectorX& x, const VectorX& x_ref, VectorU& u) noexcept {
    VectorX xm = x;
    for (int i = 0; i < kNx; ++i)
      if (sigma_(i) > 0.0) xm(i) += sigma_(i) * normal_(rng_);
    VectorU un;
    const ControlStatus s = inner_.control(t, xm, x_ref, un);
    if (delay_ == 0) {
      u = un;
      return s;
    }
    // ring buffer of the last delay_ commands: slot head_ holds the command due now
    u = queue_[head_];
    const ControlStatus out = status_[head_];
    queue_[head_] = un;
    status_[head_] = s;
    head_ = (head_ + 1) % static_cast<std::size_t>(delay_);
    return out;
  }
  int delay_steps() const noexcept { return delay_; }

 private:
  Controller& inner_;
  SensorNoise noise_;
  int delay_;
  VectorX sigma_ = VectorX::Zero();
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  std::array<VectorU, kMaxDelaySteps> queue_{};
  std::array<ControlStatus, kMaxDelaySteps> status_{};
  std::size_t head_ = 0;
};

}  // namespace slungload
