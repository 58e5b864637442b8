#pragma once
// Experiment configuration for the apps: a human-editable TOML file (see
// configs/spiral.toml for every key with its default). Angles in the file are in degrees
// (documented per key); everything else SI. Unknown keys and wrong types are errors that
// name the key.
#include <array>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "slungload/params.hpp"
#include "slungload/reference.hpp"
#include "slungload/weights.hpp"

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
};

struct MpcSettings {
  int horizon = 100;            ///< knots
  double knot_dt = 0.01;        ///< [s], the MPC model's period
  double replan_period = 0.01;  ///< [s], a whole number of dt
  int iterations = 1;           ///< iLQR iterations per replan
  std::string discretisation = "semi_implicit_euler";  ///< or "rk4"
};

struct ReferenceSettings {
  std::string kind = "spiral";
  std::string file;
};

struct ExperimentConfig {
  ReferenceSettings reference;
  MpcSettings mpc;
  Params params;
  TrackingWeights weights;
  SpiralSpec spiral;
  TrimSpec trim;
  PlantSettings plant;
  IlqrSettings ilqr;
  double duration = 40.0;  ///< [s]
  double dt = 1e-3;        ///< control period [s]
};

/// Reads a TOML file over the defaults. Throws ConfigError naming the file, line and key.
ExperimentConfig load_config(const std::string& path);

/// Checks every value; throws ConfigError naming the first bad one.
void validate(const ExperimentConfig& c);

/// The configuration as JSON (for the summaries).
nlohmann::json to_json(const ExperimentConfig& c);

}  // namespace slungload::io
