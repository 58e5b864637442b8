#include "spiral_sim_cli.hpp"

#include <ostream>
#include <sstream>

#include <CLI/CLI.hpp>

#include "config.hpp"
#include "csv.hpp"

namespace slungload::apps {
namespace {

int coordinate_index(const std::string& name, bool& rate) {
  std::string base = name;
  rate = false;
  if (base.size() > 4 && base.compare(base.size() - 4, 4, "_dot") == 0) {
    rate = true;
    base = base.substr(0, base.size() - 4);
  }
  for (int i = 0; i < kNq; ++i)
    if (base == coordinate_name(i)) return i;
  return -1;
}

double parse_number(const std::string& s, const std::string& what) {
  double v = 0.0;
  const char* reason = nullptr;
  if (!io::parse_finite_double(s, v, reason))
    throw io::ConfigError(what + ": '" + s + "' is not a finite number (" + reason + ")");
  return v;
}

}  // namespace

VectorX parse_offset(const std::string& spec) {
  VectorX dx = VectorX::Zero();
  if (spec.empty()) return dx;
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const auto eq = item.find('=');
    if (eq == std::string::npos)
      throw io::ConfigError("--initial-offset: '" + item + "' is not NAME=VALUE");
    const std::string key = item.substr(0, eq);
    bool rate = false;
    const int i = coordinate_index(key, rate);
    if (i < 0)
      throw io::ConfigError("--initial-offset: unknown coordinate '" + key +
                            "' (use xP, yP, zP, alpha1, beta1, phi1, theta1, psi1, alpha2, "
                            "beta2, phi2, theta2, psi2, optionally with _dot)");
    dx(rate ? x_vel(i) : x_pos(i)) = parse_number(item.substr(eq + 1), "--initial-offset " + key);
  }
  return dx;
}

VectorX parse_state(const std::string& spec) {
  VectorX x;
  std::stringstream ss(spec);
  std::string item;
  int n = 0;
  while (std::getline(ss, item, ',')) {
    if (n >= kNx) throw io::ConfigError("--initial-state: more than 26 values");
    x(n) = parse_number(item, "--initial-state value " + std::to_string(n + 1));
    ++n;
  }
  if (n != kNx)
    throw io::ConfigError("--initial-state: expected 26 values, got " + std::to_string(n));
  return x;
}

int parse_spiral_sim_cli(int argc, const char* const* argv, SpiralSimOptions& o,
                         std::ostream& out, std::ostream& err) {
  CLI::App app{"spiral_sim: two quadrotors carrying a slung load track a payload reference "
               "(the paper's spiral by default) with the LQR, the iLQR, both, or open loop, on "
               "the CVODE plant"};
  app.add_option("--controller", o.controller,
                 "lqr, ilqr, mpc, both (lqr and ilqr), all (lqr, ilqr and mpc) or open-loop")
      ->check(CLI::IsMember({"lqr", "ilqr", "mpc", "both", "all", "open-loop"}))
      ->capture_default_str();
  app.add_option("--reference", o.reference,
                 "spiral, hover, figure8 or a CSV file of t,x,y,z rows (overrides the config's "
                 "reference.kind; default: spiral)");
  app.add_option("--out", o.out_dir, "output directory (created if missing)")
      ->capture_default_str();
  app.add_option("--config", o.config_path, "TOML configuration (see configs/spiral.toml)")
      ->check(CLI::ExistingFile);
  app.add_option("--duration", o.duration, "simulated time [s] (overrides the config)")
      ->check(CLI::PositiveNumber);
  app.add_option("--dt", o.dt, "control period [s] (overrides the config)")
      ->check(CLI::Range(1e-6, 0.1));
  app.add_flag("--keep-going", o.keep_going,
               "report a flight that fails (slack rope, singularity) in its summary, with the "
               "metrics up to the failure, and go on with the other controllers (exit 0)");
  app.add_flag("--no-timing", o.no_timing,
               "leave every wall-clock-dependent value (wall and solve times, step and replan "
               "times, peak memory, the iteration log's times) out of the written files, so "
               "that two runs write identical files");
  app.add_flag("--no-constraints", o.no_constraints,
               "plan without the [constraints] (rope tension, tilt, altitude): only the "
               "rotor-speed box, as before the constraints existed");
  app.add_option("--mpc-latency", o.mpc_latency,
                 "the MPC's compute latency (overrides [mpc] latency): zero, measured (the "
                 "replanner on its own thread, the flight paced against the clock) or a number "
                 "of seconds (each plan published that long after its measurement)");
  app.add_option("--initial-offset", o.offset_spec,
                 "offset added to the trim initial state, e.g. zP=-0.1,beta1=0.05 (SI units)");
  app.add_option("--initial-state", o.state_spec,
                 "full initial state: 26 comma-separated values in the x order of eq. (9)")
      ->excludes("--initial-offset");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e, out, err);
    return rc == 0 ? 0 : 2;
  }
  return -1;
}

}  // namespace slungload::apps
