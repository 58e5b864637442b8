#pragma once
// Experiment configuration for the apps: a human-editable TOML file (see
// configs/spiral.toml for every key with its default). Angles in the file are in degrees
// (documented per key); everything else SI. Unknown keys, wrong types, integers that do not
// fit in int and unknown values of the string keys are errors that name the key.
#include <array>
#include <limits>
#include <stdexcept>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "slungload/model/params.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/control/weights.hpp"

namespace slungload::io {

/// A bad configuration value or option; what() names it.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct TrimSpec {
  std::array<double, 3> payload_position{0.0, 0.0, 1.0};  ///< [m]
  std::array<double, 2> alpha_deg{90.0, 90.0};
  std::array<double, 2> beta_deg{45.0, -45.0};
  std::array<double, 2> yaw_deg{0.0, 0.0};
};

struct PlantSettings {
  double rtol = 1e-8;
  double atol = 1e-10;
};

struct IlqrSettings {
  int max_iterations = 50;
  double cost_tolerance = 1e-6;  ///< relative cost decrease that counts as converged
  std::string discretisation = "semi_implicit_euler";  ///< or "rk4"
  /// Terminal weight Q_f: "dare" (the DARE solution P_inf at the final reference) or
  /// "stage" (Q_f = Q).
  std::string terminal_weight = "dare";
  /// Initial plan: "lqr" (the LQR closed-loop rollout) or "trim" (the trim controls).
  std::string initialization = "lqr";
  /// Fly a plan whose solve stopped at max_iterations (reported in the summary); false: an
  /// error.
  bool accept_iteration_limit = true;
};

struct MpcSettings {
  int horizon = 100;            ///< knots
  double knot_dt = 0.015;       ///< [s], the MPC model's period (1.5 s ahead at 100 knots)
  double replan_period = 0.01;  ///< [s], a whole number of dt
  int iterations = 1;           ///< iLQR iterations per replan
  std::string discretisation = "semi_implicit_euler";  ///< or "rk4"
  /// "trim" | "quasi_static": the horizon's reference angles and rotor speeds
  /// (mpc.hpp MpcOptions::reference_shape)
  std::string reference_shape = "trim";
  /// Q on the payload position in the MPC's cost (and its DARE terminal weight); the other
  /// state weights and R are [weights]. [weights] payload_position stays the LQR's and the
  /// offline iLQR's (the paper's comparison). README, "Robustness": why the MPC's is higher.
  double payload_position_weight = 3000.0;
  bool estimate_disturbance = true;        ///< the offset-free MPC (disturbance_observer.hpp)
  double disturbance_time_constant = 0.04; ///< [s] the observer's tau, > 0
  double disturbance_max_force = 3.0;      ///< [N] bound on each estimated force, > 0
  int disturbance_delay_steps = 0;         ///< the observer's assumed command delay [dt]
  double disturbance_rotor_time_constant = 0.02;  ///< [s] its assumed rotor lag (MpcOptions')
  bool estimate_parameters = true;   ///< the payload mass and thrust estimate (MpcOptions';
                                     ///< a part of the observer: ignored without it)
  double parameter_window = 3.0;     ///< [s] its regression's memory, in (0, 100]
  /// [mpc] latency: "zero" (the plan flown from its own measurement's instant), a number of
  /// seconds ("fixed": each plan published that long after its measurement, deterministic),
  /// or "measured" (the replanner on its own thread beside the feedback, the flight paced
  /// against the clock: spiral_sim only). mpc.hpp MpcOptions::latency.
  std::string latency_mode = "zero";
  double latency = 0.0;  ///< [s] latency_mode "fixed"
  /// interpolate the plan's controls inside a knot (MpcOptions::interpolate_controls)
  bool interpolate_controls = false;
  /// [s] >= 0: a new plan starts from the command flown, the difference fading out over this
  /// time (MpcOptions::replan_blend); 0: off
  double replan_blend = 0.0;
  /// retry a replan that went non-finite from the warm start (MpcOptions::retry_warm_start)
  bool retry_warm_start = true;
  /// a graded knot grid (knot_grid.hpp): the first fine_knots knots of knot_dt, the rest of
  /// coarse_knot_dt [s] (>= knot_dt); fine_knots = 0: every knot of knot_dt (the default)
  int fine_knots = 0;
  double coarse_knot_dt = 0.0;
  /// iterations past `iterations` on a plan still violating a stage constraint by more than
  /// constraint_extra_violation (MpcOptions::constraint_extra_iterations)
  int constraint_extra_iterations = 1;
  double constraint_extra_violation = 0.05;
  /// [s] the look-ahead: horizon knot_dt, or on a graded grid fine_knots knot_dt +
  /// (horizon - fine_knots) coarse_knot_dt
  double look_ahead() const {
    if (fine_knots <= 0 || fine_knots >= horizon) return horizon * knot_dt;
    return fine_knots * knot_dt + (horizon - fine_knots) * coarse_knot_dt;
  }
};

/// Sets m.latency_mode and m.latency from "zero", "measured" or a number of seconds in
/// [0, 1] (0: "zero"); throws ConfigError naming `key` otherwise.
void set_latency(MpcSettings& m, const std::string& spec, const std::string& key);
/// The same for a number of seconds (the TOML number form).
void set_fixed_latency(MpcSettings& m, double seconds, const std::string& key);

/// [constraints]: the stage constraints of the planning controllers (the MPC and the offline
/// iLQR; slung_load_constraints.hpp). The LQR has none. On by default since 2026-12-21: with
/// the retried warm start the MPC with the tension floor succeeded more often than without on
/// the tuning seed 1 (196/200 against 193/200) and on the held-out seed 3 (396/400 against
/// 392/400; docs/constraints.md). configs/unconstrained.toml switches them off.
struct ConstraintSettings {
  bool enabled = true;
  /// [N] lowest rope tension of every knot (README "Taut ropes": why 0.4 N), >= 0
  double min_tension = 0.4;
  /// [deg] largest quadrotor tilt, in (0, 90); 0: off
  double max_tilt_deg = 0.0;
  /// [m] lowest payload altitude; -inf: off
  double min_payload_altitude = -std::numeric_limits<double>::infinity();
  /// [deg] largest |beta| of either rope, in (0, 90); 0: off
  double max_rope_beta_deg = 0.0;
  /// [N] the MPC's rope-tension guard at every feedback call (tension_guard.hpp,
  /// MpcOptions::tension_guard), in [0, 100]; 0: off. MpcOptions' default: on since
  /// 2026-12-21, at 0.2 N first, 0.3 N since (docs/constraints.md, "The tension guard",
  /// "The observer told the rotor lag" and "The guard at 0.3 N").
  double guard_tension = 0.3;
  /// the guard holds its floor over the stated uncertainty's box of the payload mass and the
  /// thrust coefficient (MpcOptions::robust_tension_guard, on since 2026-12-25); false: at
  /// the plan's parameter estimate alone (the guard of 2026-12-22)
  bool guard_robust = true;
};

/// Which payload reference the experiment tracks.
struct ReferenceSettings {
  std::string kind = "spiral";  ///< "spiral" | "hover" | "figure8" | "csv"
  /// CSV path (kind = "csv", required then; empty otherwise). load_config() resolves a
  /// relative path against the config file's directory.
  std::string file;
};

/// The figure-eight (lemniscate) reference: peak payload speed and acceleration.
struct Figure8Settings {
  double peak_speed = 5.0;         ///< [m/s], > 0
  double peak_acceleration = 8.0;  ///< [m/s^2], > 0
  double heading_deg = 90.0;       ///< direction of the long axis in the x-y plane [deg]
                                   ///< (90: across the rope plane, docs/references.md)
};

/// The allowed values of the string keys, for messages and the apps.
inline constexpr const char* kReferenceKinds[] = {"spiral", "hover", "figure8", "csv"};
inline constexpr const char* kTerminalWeights[] = {"dare", "stage"};
inline constexpr const char* kIlqrInitializations[] = {"lqr", "trim"};

/// Tolerance of the spiral-start check in validate() [m].
constexpr double kStartTolerance = 1e-9;

struct ExperimentConfig {
  Params params;
  TrackingWeights weights;
  ReferenceSettings reference;
  SpiralSpec spiral;  ///< the [trajectory] table
  Figure8Settings figure8;
  TrimSpec trim;
  PlantSettings plant;
  IlqrSettings ilqr;
  MpcSettings mpc;
  ConstraintSettings constraints;
  double duration = 40.0;  ///< [s]
  double dt = 1e-3;        ///< control period [s]
};

/// Reads a TOML file over the defaults. Throws ConfigError naming the file, line and key.
ExperimentConfig load_config(const std::string& path);

/// The same from TOML text in memory (the fuzz target and tests): a relative reference.file is
/// resolved against base_dir (load_config passes the file's directory); parse errors name
/// source_name instead of a path. Throws ConfigError.
ExperimentConfig parse_config(std::string_view text, const std::string& base_dir = "",
                              const std::string& source_name = "<string>");

/// Checks every value; throws ConfigError naming the first bad one. Includes: the weights
/// (Q diagonal >= 0 and finite, i.e. positive semidefinite; R = rotor I with rotor > 0, i.e.
/// positive definite), the string keys against their allowed values, reference.file
/// (required for kind "csv", unused otherwise), and for kind "spiral" that the spiral's start
/// (0, 0, trajectory.z0) equals trim.payload_position within kStartTolerance.
void validate(const ExperimentConfig& c);

/// The configuration as JSON (for the summaries).
nlohmann::json to_json(const ExperimentConfig& c);

}  // namespace slungload::io
