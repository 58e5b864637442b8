#pragma once
// Seeded draws of everything that makes a flight differ from the controller's model: the
// plant's parameters, wind, sensor noise, a control delay, a rotor lag and the initial
// offset (disturbance.hpp has the pieces that apply them). One run is defined by its run
// seed alone (plus the ranges): draw_run(run_seed(campaign_seed, i), ranges) is the same on
// every machine, in every process and thread, so a campaign can be split into any shards
// and a run replayed by its seed.
//
// Random numbers: std::mt19937_64 (its sequence is fixed by the C++ standard) turned into
// uniforms by hand, u = (bits >> 11) 2^-53 in [0, 1) (std::uniform_real_distribution's
// algorithm is left to the library); run seeds are splitmix64 of seed + index.
//
// Draws (each uniform, independent; "rel" ranges multiply the nominal value by 1 + r,
// r in [-rel, +rel]):
//   payload mass, each rope length, each quadrotor's mass, each quadrotor's inertia (one
//   factor for its three axes), kF, kM                             (plant only)
//   steady wind: speed in [0, wind_max], direction uniform in the horizontal plane
//   gusts: kNumGustComponents sinusoids, each of horizontal amplitude in [0, gust_max / n]
//   along a uniform direction plus a vertical part of a third of it, angular rate in
//   [gust_rate_min, gust_rate_max], phase in [0, 2 pi)
//   sensor noise: one scale in [0, 1] multiplying every standard deviation of noise_max
//   delay: an integer in {0, ..., delay_max_steps} control periods
//   rotor time constant in [rotor_tau_min, rotor_tau_max]
//   initial offset: payload position offset of length in [0, offset_position_max] along a
//   uniform direction on the sphere; each of the 10 angles (rope and Euler) offset in
//   [-offset_angle_max, +offset_angle_max]
// A group switched off (the `enable_*` flags) draws its numbers all the same (the other
// groups' draws do not change) and sets that perturbation to none.
#include <cmath>
#include <cstdint>
#include <random>

#include "slungload/model/constants.hpp"
#include "slungload/closed_loop/disturbance.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace slungload {

struct PerturbationRanges {
  bool enable_model_error = true;
  bool enable_wind = true;
  bool enable_noise = true;
  bool enable_delay = true;
  bool enable_rotor_lag = true;
  bool enable_initial_offset = true;

  double payload_mass_rel = 0.30;
  double rope_length_rel = 0.05;
  double quad_mass_rel = 0.10;
  double quad_inertia_rel = 0.10;
  double k_thrust_rel = 0.10;
  double k_moment_rel = 0.10;

  double wind_max_m_s = 3.0;         ///< steady wind speed bound
  double gust_max_m_s = 1.5;         ///< bound on the sum of the gust amplitudes
  double gust_rate_min = 0.3;        ///< [rad/s]
  double gust_rate_max = 3.0;        ///< [rad/s]
  DragCoefficients drag{};

  /// Largest standard deviations (the draw scales all of them by one factor in [0, 1]):
  /// motion-capture-like payload position 2 mm, velocity 2 cm/s, angles 0.2 deg, rates
  /// 0.02 rad/s.
  SensorNoise noise_max{0.002, 0.02, 0.2 * kDegToRad, 0.02};
  int delay_max_steps = 2;
  double rotor_tau_min_s = 0.0;
  double rotor_tau_max_s = 0.04;     ///< small brushless motors: 20-50 ms

  double offset_position_max_m = 0.5;
  double offset_angle_max_rad = 10.0 * kDegToRad;
};

constexpr int kNumGustComponents = 3;
static_assert(kNumGustComponents <= WindSpec::kMaxGusts, "gust components");

/// Everything drawn for one run.
struct RunDraw {
  std::uint64_t seed = 0;
  double payload_mass_factor = 1.0;
  double rope_length_factor[kNumQuads] = {1.0, 1.0};
  double quad_mass_factor[kNumQuads] = {1.0, 1.0};
  double quad_inertia_factor[kNumQuads] = {1.0, 1.0};
  double k_thrust_factor = 1.0;
  double k_moment_factor = 1.0;
  double wind_speed_m_s = 0.0;        ///< |steady wind|
  double gust_amplitude_m_s = 0.0;    ///< sum of the horizontal gust amplitudes
  WindSpec wind{};
  double noise_scale = 0.0;
  SensorNoise noise{};
  int delay_steps = 0;
  double rotor_tau_s = 0.0;
  double offset_position_m = 0.0;     ///< |payload position offset|
  double offset_angle_max_abs_rad = 0.0;  ///< largest |angle offset| drawn
  VectorX x_offset = VectorX::Zero(); ///< added to the trim state: the plant's x0
};

/// splitmix64 (Steele, Lea, Flood 2014): decorrelated 64-bit seeds from consecutive inputs.
constexpr std::uint64_t splitmix64(std::uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

/// Seed of run `index` of the campaign seeded `campaign_seed`.
constexpr std::uint64_t run_seed(std::uint64_t campaign_seed, std::uint64_t index) {
  return splitmix64(campaign_seed ^ splitmix64(index));
}

namespace detail {
struct Uniform {
  std::mt19937_64 g;
  explicit Uniform(std::uint64_t s) : g(s) {}
  double u01() { return static_cast<double>(g() >> 11) * 0x1.0p-53; }
  double in(double lo, double hi) { return lo + (hi - lo) * u01(); }
  double sym(double r) { return in(-r, r); }
};
}  // namespace detail

/// The draws of one run (see the top of this file).
inline RunDraw draw_run(std::uint64_t seed, const PerturbationRanges& r) {
  detail::Uniform U(seed);
  RunDraw d;
  d.seed = seed;
  const auto rel = [&](bool on, double range) {
    const double v = 1.0 + U.sym(range);
    return on ? v : 1.0;
  };
  d.payload_mass_factor = rel(r.enable_model_error, r.payload_mass_rel);
  for (int k = 0; k < kNumQuads; ++k) {
    d.rope_length_factor[k] = rel(r.enable_model_error, r.rope_length_rel);
    d.quad_mass_factor[k] = rel(r.enable_model_error, r.quad_mass_rel);
    d.quad_inertia_factor[k] = rel(r.enable_model_error, r.quad_inertia_rel);
  }
  d.k_thrust_factor = rel(r.enable_model_error, r.k_thrust_rel);
  d.k_moment_factor = rel(r.enable_model_error, r.k_moment_rel);

  // wind
  const double speed = U.in(0.0, r.wind_max_m_s);
  const double dir = U.in(0.0, 2.0 * kPi);
  d.wind.drag = r.drag;
  d.wind.num_gusts = kNumGustComponents;
  double gust_sum = 0.0;
  for (int i = 0; i < kNumGustComponents; ++i) {
    const double a = U.in(0.0, r.gust_max_m_s / kNumGustComponents);
    const double gd = U.in(0.0, 2.0 * kPi);
    const double rate = U.in(r.gust_rate_min, r.gust_rate_max);
    const double phase = U.in(0.0, 2.0 * kPi);
    GustComponent& g = d.wind.gusts[static_cast<std::size_t>(i)];
    g.amplitude = Eigen::Vector3d(a * std::cos(gd), a * std::sin(gd), a / 3.0);
    g.angular_rate = rate;
    g.phase = phase;
    gust_sum += a;
  }
  if (r.enable_wind) {
    d.wind_speed_m_s = speed;
    d.gust_amplitude_m_s = gust_sum;
    d.wind.steady = Eigen::Vector3d(speed * std::cos(dir), speed * std::sin(dir), 0.0);
  } else {
    d.wind.steady.setZero();
    d.wind.num_gusts = 0;
  }

  const double ns = U.u01();
  d.noise_scale = r.enable_noise ? ns : 0.0;
  d.noise.payload_position_m = d.noise_scale * r.noise_max.payload_position_m;
  d.noise.payload_velocity_m_s = d.noise_scale * r.noise_max.payload_velocity_m_s;
  d.noise.angle_rad = d.noise_scale * r.noise_max.angle_rad;
  d.noise.angle_rate_rad_s = d.noise_scale * r.noise_max.angle_rate_rad_s;

  const int delay = static_cast<int>(U.u01() * static_cast<double>(r.delay_max_steps + 1));
  d.delay_steps = r.enable_delay ? std::min(delay, r.delay_max_steps) : 0;
  const double tau = U.in(r.rotor_tau_min_s, r.rotor_tau_max_s);
  d.rotor_tau_s = r.enable_rotor_lag ? tau : 0.0;

  // initial offset: a direction uniform on the sphere (z uniform in [-1, 1], azimuth
  // uniform), a length uniform in [0, max]
  const double len = U.in(0.0, r.offset_position_max_m);
  const double zc = U.in(-1.0, 1.0), az = U.in(0.0, 2.0 * kPi);
  const double rc = std::sqrt(std::max(0.0, 1.0 - zc * zc));
  const Eigen::Vector3d dp(len * rc * std::cos(az), len * rc * std::sin(az), len * zc);
  double ang[kNq - qi::kAlpha1];
  for (double& a : ang) a = U.sym(r.offset_angle_max_rad);
  if (r.enable_initial_offset) {
    d.offset_position_m = len;
    for (int j = 0; j < 3; ++j) d.x_offset(x_pos(qi::kXP + j)) = dp(j);
    int n = 0;
    for (int i = qi::kAlpha1; i < kNq; ++i) {
      d.x_offset(x_pos(i)) = ang[n];
      d.offset_angle_max_abs_rad = std::max(d.offset_angle_max_abs_rad, std::abs(ang[n]));
      ++n;
    }
  }
  return d;
}

/// Which of a run's drawn model errors a controller's model is told (ModelOracle: a
/// diagnostic of the campaign, the bound a perfect estimate of those parameters would give;
/// no controller can know them).
struct ModelOracle {
  bool payload_mass = false;
  bool rope_length = false;  ///< both ropes
  bool quad_mass = false;    ///< both quadrotors
  bool quad_inertia = false;
  bool k_thrust = false;
  bool k_moment = false;
  static ModelOracle all() { return {true, true, true, true, true, true}; }
};

/// The nominal parameters with the draws of the parameters `told` scaled in: the model a
/// controller told them has (the others stay nominal).
inline Params told_params(const Params& nominal, const RunDraw& d, const ModelOracle& told) {
  Params p = nominal;
  if (told.payload_mass) p.payload_mass *= d.payload_mass_factor;
  for (int k = 0; k < kNumQuads; ++k) {
    if (told.rope_length) p.quad[k].rope_length *= d.rope_length_factor[k];
    if (told.quad_mass) p.quad[k].mass *= d.quad_mass_factor[k];
    if (told.quad_inertia)
      for (double& i : p.quad[k].inertia) i *= d.quad_inertia_factor[k];
  }
  if (told.k_thrust) p.k_thrust *= d.k_thrust_factor;
  if (told.k_moment) p.k_moment *= d.k_moment_factor;
  return p;
}

/// The plant's parameters of a run: the nominal ones scaled by the draws.
inline Params perturbed_params(const Params& nominal, const RunDraw& d) {
  return told_params(nominal, d, ModelOracle::all());
}

}  // namespace slungload
