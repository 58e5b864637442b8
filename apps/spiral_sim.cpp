// spiral_sim: the paper's section-4 experiment. The payload of the two-quadrotor system
// tracks the spiral x = 0.2 t sin(0.3 t), y = 0.2 t cos(0.3 t), z = 1 + t/10 on the CVODE
// plant at a 1 ms control period, with the LQR baseline, the iLQR, both, or open loop.
// Writes <controller>.csv and <controller>_summary.json (and comparison.json for "both")
// into --out; prints a table. Invalid options or config values: message naming them,
// exit 2, no output files. A plant failure (slack rope, singularity, integrator): exit 1,
// no output files.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "config.hpp"
#include "csv.hpp"
#include "slungload/ilqr.hpp"
#include "slungload/lqr.hpp"
#include "slungload/sim/cvode_plant.hpp"
#include "slungload/slungload.hpp"
#include "slungload/trim/trim.hpp"

namespace fs = std::filesystem;
using namespace slungload;
using Clock = std::chrono::steady_clock;

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

/// A failure while running (not a usage error): exit status 1.
struct RunError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

double peak_rss_mb() {
  rusage r{};
  getrusage(RUSAGE_SELF, &r);
  return static_cast<double>(r.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

// ---- CSV layout ------------------------------------------------------------------------
constexpr int kColT = 0;
constexpr int kColRef = 1;             // xP_ref, yP_ref, zP_ref
constexpr int kColX = 4;               // 26 states
constexpr int kColU = kColX + kNx;     // 8 rotor speeds
constexpr int kColTension = kColU + kNu;
constexpr int kNumCols = kColTension + 2;

std::vector<std::string> csv_header() {
  std::vector<std::string> h;
  h.push_back("t [s]");
  for (const char* n : {"xP_ref [m]", "yP_ref [m]", "zP_ref [m]"}) h.push_back(n);
  for (int i = 0; i < kNq; ++i) {
    const std::string n = coordinate_name(i);
    const bool ang = coordinate_is_angle(i);
    h.push_back(n + (ang ? " [rad]" : " [m]"));
    h.push_back(n + "_dot" + (ang ? " [rad/s]" : " [m/s]"));
  }
  for (int j = 0; j < kNu; ++j) h.push_back("w" + std::to_string(j + 1) + " [rad/s]");
  h.push_back("T1 [N]");
  h.push_back("T2 [N]");
  return h;
}

struct RunLog {
  std::vector<double> rows;  // row-major, kNumCols per row
  int saturated_steps = 0;
  int control_steps = 0;
  std::vector<double> step_us;
  double wall_time_s = 0.0;
  std::size_t num_rows() const { return rows.size() / kNumCols; }
  const double* row(std::size_t i) const { return rows.data() + i * kNumCols; }
};

struct Setup {
  io::ExperimentConfig cfg;
  trim::TrimResult trim;
  VectorX x0;  // initial state of the plant
  int steps = 0;
};

/// Flies one controller on the CVODE plant. policy(k, x, x_ref, u) -> saturated?
template <class Policy>
RunLog fly(const std::string& name, const Setup& s, Policy&& policy) {
  sim::PlantOptions po;
  po.rtol = s.cfg.plant.rtol;
  po.atol = s.cfg.plant.atol;
  sim::CvodePlant plant(s.cfg.params, po);
  sim::StepReport rep = plant.reset(0.0, s.x0);
  if (!rep.ok()) throw RunError(name + ": initial state: " + rep.message);
  RunLog log;
  log.rows.reserve(static_cast<std::size_t>(s.steps + 1) * kNumCols);
  log.step_us.reserve(static_cast<std::size_t>(s.steps));
  const double dt = s.cfg.dt;
  VectorX x_ref;
  VectorU u = s.trim.u;
  const auto t_start = Clock::now();
  double next_report = 5.0;
  for (int k = 0; k <= s.steps; ++k) {
    const double t = k * dt;
    spiral_reference(s.cfg.spiral, s.trim.x, t, x_ref);
    const VectorX& x = plant.state();
    if (k < s.steps) {
      const auto c0 = Clock::now();
      const bool sat = policy(k, x, x_ref, u);
      log.step_us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - c0).count());
      log.saturated_steps += sat ? 1 : 0;
      ++log.control_steps;
    }
    // Tensions at (x, u): u is the input held over the next period (the last one at the end).
    VectorQ q, qd, qdd;
    split_state<VectorX, double>(x, q, qd);
    Eigen::Vector2d T;
    accelerations_and_tensions<double>(s.cfg.params, q, qd, u, qdd, T);
    double row[kNumCols];
    row[kColT] = t;
    for (int i = 0; i < 3; ++i) row[kColRef + i] = x_ref(x_pos(qi::kXP + i));
    for (int i = 0; i < kNx; ++i) row[kColX + i] = x(i);
    for (int j = 0; j < kNu; ++j) row[kColU + j] = u(j);
    row[kColTension] = T(0);
    row[kColTension + 1] = T(1);
    log.rows.insert(log.rows.end(), row, row + kNumCols);
    if (k == s.steps) break;
    rep = plant.advance(u, dt);
    if (!rep.ok()) throw RunError(name + ": plant: " + rep.message);
    if (t + dt >= next_report - 1e-9) {
      std::fprintf(stderr, "%s: t = %5.1f / %.1f s\n", name.c_str(), t + dt, s.cfg.duration);
      next_report += 5.0;
    }
  }
  log.wall_time_s = seconds_since(t_start);
  return log;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

/// The summary metrics shared by every controller.
nlohmann::json summarize(const std::string& controller, const Setup& s, const RunLog& log) {
  double se = 0.0, se10 = 0.0, emax = 0.0, rope_dev = 0.0, yaw_dev = 0.0, tmin = 1e300;
  double rope_rate2 = 0.0;
  std::size_t n10 = 0;
  const std::size_t n = log.num_rows();
  const double t10 = s.cfg.duration - 10.0;
  const int rope[4] = {qi::kAlpha1, qi::kBeta1, qi::kAlpha2, qi::kBeta2};
  for (std::size_t i = 0; i < n; ++i) {
    const double* r = log.row(i);
    double e2 = 0.0;
    for (int j = 0; j < 3; ++j) {
      const double d = r[kColX + x_pos(qi::kXP + j)] - r[kColRef + j];
      e2 += d * d;
    }
    se += e2;
    emax = std::max(emax, std::sqrt(e2));
    if (r[kColT] >= t10 - 1e-12) {
      se10 += e2;
      ++n10;
    }
    for (int a : rope) {
      rope_dev = std::max(rope_dev, std::abs(r[kColX + x_pos(a)] - s.trim.x(x_pos(a))));
      rope_rate2 += r[kColX + x_vel(a)] * r[kColX + x_vel(a)];
    }
    for (int a : {qi::kPsi1, qi::kPsi2})
      yaw_dev = std::max(yaw_dev, std::abs(r[kColX + x_pos(a)] - s.trim.x(x_pos(a))));
    tmin = std::min({tmin, r[kColTension], r[kColTension + 1]});
  }
  nlohmann::json j;
  j["controller"] = controller;
  j["duration_s"] = s.cfg.duration;
  j["dt_s"] = s.cfg.dt;
  j["rms_error_m"] = std::sqrt(se / static_cast<double>(n));
  j["max_error_m"] = emax;
  j["final10s_rms_error_m"] = n10 ? std::sqrt(se10 / static_cast<double>(n10)) : 0.0;
  j["max_rope_angle_dev_rad"] = rope_dev;
  j["rms_rope_rate_rad_s"] = std::sqrt(rope_rate2 / (4.0 * static_cast<double>(n)));
  j["max_yaw_dev_rad"] = yaw_dev;
  j["min_tension_n"] = tmin;
  j["saturated_fraction"] =
      log.control_steps ? static_cast<double>(log.saturated_steps) / log.control_steps : 0.0;
  j["step_time_us_median"] = median(log.step_us);
  j["step_time_us_max"] =
      log.step_us.empty() ? 0.0 : *std::max_element(log.step_us.begin(), log.step_us.end());
  j["wall_time_s"] = log.wall_time_s;
  j["config"] = io::to_json(s.cfg);
  return j;
}

// ---- output: every file is written to a temporary name and renamed at the end -------------
struct PendingFile {
  fs::path tmp, final_path;
};

class Output {
 public:
  explicit Output(fs::path dir) : dir_(std::move(dir)) {}
  ~Output() {
    if (!committed_)
      for (const auto& f : files_) {
        std::error_code ec;
        fs::remove(f.tmp, ec);
      }
  }
  std::ofstream open(const std::string& name) {
    PendingFile f{dir_ / ("." + name + ".tmp"), dir_ / name};
    std::ofstream os(f.tmp);
    if (!os) throw RunError("cannot write " + f.tmp.string());
    files_.push_back(f);
    return os;
  }
  void commit() {
    for (const auto& f : files_) fs::rename(f.tmp, f.final_path);
    committed_ = true;
  }

 private:
  fs::path dir_;
  std::vector<PendingFile> files_;
  bool committed_ = false;
};

void write_run(Output& out, const std::string& name, const RunLog& log,
               const nlohmann::json& summary) {
  {
    std::ofstream os = out.open(name + ".csv");
    io::CsvWriter w(os, 10);
    w.header(csv_header());
    for (std::size_t i = 0; i < log.num_rows(); ++i) w.row(log.row(i), kNumCols);
    if (!os) throw RunError("write failed: " + name + ".csv");
  }
  std::ofstream js = out.open(name + "_summary.json");
  js << summary.dump(2) << "\n";
  if (!js) throw RunError("write failed: " + name + "_summary.json");
}

// ---- command-line values ------------------------------------------------------------------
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
  std::size_t pos = 0;
  double v = 0.0;
  try {
    v = std::stod(s, &pos);
  } catch (const std::exception&) {
    pos = 0;
  }
  if (pos != s.size() || !std::isfinite(v))
    throw io::ConfigError(what + ": '" + s + "' is not a finite number");
  return v;
}

/// "--initial-offset zP=-0.1,beta1=0.05,xP_dot=0.2" (SI: m, rad, m/s, rad/s)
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

/// "--initial-state v0,...,v25" in the x order of eq. (9).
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

trim::TrimResult solve_trim_for(const io::ExperimentConfig& c) {
  trim::TrimRequest r;
  r.payload_position = Eigen::Vector3d(c.trim.payload_position[0], c.trim.payload_position[1],
                                       c.trim.payload_position[2]);
  for (std::size_t k = 0; k < 2; ++k) {
    r.alpha[k] = c.trim.alpha_deg[k] * kDeg;
    r.beta[k] = c.trim.beta_deg[k] * kDeg;
    r.yaw[k] = c.trim.yaw_deg[k] * kDeg;
  }
  return trim::solve_trim(c.params, r);
}

void print_table(const std::vector<nlohmann::json>& sums) {
  const std::pair<const char*, const char*> rows[] = {
      {"rms_error_m", "rms error [m]"},
      {"max_error_m", "max error [m]"},
      {"final10s_rms_error_m", "final-10-s rms error [m]"},
      {"max_rope_angle_dev_rad", "max rope-angle dev [rad]"},
      {"rms_rope_rate_rad_s", "rms rope-angle rate [rad/s]"},
      {"max_yaw_dev_rad", "max yaw dev [rad]"},
      {"min_tension_n", "min tension [N]"},
      {"saturated_fraction", "saturated fraction"},
      {"step_time_us_median", "step time median [us]"},
      {"step_time_us_max", "step time max [us]"},
      {"solve_time_s", "iLQR solve time [s]"},
      {"iterations", "iLQR iterations"},
      {"final_cost", "iLQR final cost"},
      {"wall_time_s", "wall time [s]"},
  };
  std::printf("%-30s", "metric");
  for (const auto& s : sums) std::printf("%16s", s["controller"].get<std::string>().c_str());
  std::printf("\n");
  for (const auto& [key, label] : rows) {
    bool any = false;
    for (const auto& s : sums) any = any || s.contains(key);
    if (!any) continue;
    std::printf("%-30s", label);
    for (const auto& s : sums) {
      if (s.contains(key))
        std::printf("%16.6g", s[key].get<double>());
      else
        std::printf("%16s", "-");
    }
    std::printf("\n");
  }
}

// ---- controllers --------------------------------------------------------------------------
nlohmann::json run_open_loop(const Setup& s, Output& out) {
  const VectorU u_trim = s.trim.u;
  const RunLog log = fly("open-loop", s, [&](int, const VectorX&, const VectorX&, VectorU& u) {
    u = u_trim;
    return false;
  });
  nlohmann::json j = summarize("open-loop", s, log);
  write_run(out, "open_loop", log, j);
  return j;
}

nlohmann::json run_lqr(const Setup& s, Output& out) {
  const SlungLoadDiscrete model(s.cfg.params, s.cfg.dt, DiscreteMethod::kSemiImplicitEuler);
  auto solver = std::make_unique<SlungLoadDareSolver>();
  SlungLoadLqr lqr;
  const DareStatus st = lqr.design(model, s.trim.x, s.trim.u, state_weight_matrix(s.cfg.weights),
                                   input_weight_matrix(s.cfg.weights), *solver);
  if (st != DareStatus::kOk)
    throw RunError(std::string("lqr: DARE failed: ") + to_string(st));
  lqr.set_input_bounds(VectorU::Constant(s.cfg.params.rotor_speed_min),
                       VectorU::Constant(s.cfg.params.rotor_speed_max));
  std::fprintf(stderr, "lqr: DARE converged in %d doubling steps, relative residual %.2e\n",
               lqr.dare().iterations, lqr.dare().residual);
  const RunLog log = fly("lqr", s, [&](int, const VectorX& x, const VectorX& x_ref, VectorU& u) {
    return lqr.control(x, x_ref, u);
  });
  nlohmann::json j = summarize("lqr", s, log);
  j["dare_iterations"] = lqr.dare().iterations;
  j["dare_relative_residual"] = lqr.dare().residual;
  write_run(out, "lqr", log, j);
  return j;
}

bool print_progress(const IlqrIterationStats& it, void*) {
  std::fprintf(stderr,
               "ilqr: iter %3d  cost %.9e  decrease %.3e  alpha %.4f  mu %.2e  |k| %.2e  "
               "%s  %.2f s\n",
               it.iteration, it.cost, it.cost_decrease, it.alpha, it.mu, it.feedforward_norm,
               it.accepted ? "accepted" : "rejected", it.time_s);
  return true;
}

nlohmann::json run_ilqr(const Setup& s, Output& out) {
  const DiscreteMethod method = s.cfg.ilqr.discretisation == "rk4"
                                    ? DiscreteMethod::kRk4
                                    : DiscreteMethod::kSemiImplicitEuler;
  const SlungLoadDiscrete model(s.cfg.params, s.cfg.dt, method);
  IlqrOptions opt;
  opt.max_iterations = s.cfg.ilqr.max_iterations;
  opt.cost_tolerance = s.cfg.ilqr.cost_tolerance;
  auto solver = std::make_unique<Ilqr<SlungLoadDiscrete>>(model, s.steps, opt);
  const MatrixXX Q = state_weight_matrix(s.cfg.weights);
  if (!solver->set_weights(Q, input_weight_matrix(s.cfg.weights), Q))
    throw RunError("ilqr: invalid weights");
  const VectorU lo = VectorU::Constant(s.cfg.params.rotor_speed_min);
  const VectorU hi = VectorU::Constant(s.cfg.params.rotor_speed_max);
  solver->set_input_bounds(lo, hi);
  VectorX x_ref;
  for (int t = 0; t <= s.steps; ++t) {
    spiral_reference(s.cfg.spiral, s.trim.x, t * s.cfg.dt, x_ref);
    solver->set_reference(t, x_ref);
  }
  solver->set_input_reference(s.trim.u);
  solver->set_controls(s.trim.u);  // start from the trim (hover) controls
  solver->set_progress_callback(&print_progress);
  std::fprintf(stderr, "ilqr: optimising %d knots (dt = %g s, %s discretisation)\n", s.steps,
               s.cfg.dt, to_string(method));
  const IlqrStatus st = solver->solve(s.x0);
  const IlqrSolveStats& ss = solver->stats();
  std::fprintf(stderr, "ilqr: %s after %d iterations, cost %.9e, %.2f s\n", to_string(st),
               ss.iterations, ss.final_cost, ss.solve_time_s);
  if (st == IlqrStatus::kNonFinite || st == IlqrStatus::kNotReserved ||
      st == IlqrStatus::kNotSolved)
    throw RunError(std::string("ilqr: solve failed: ") + to_string(st));
  const double peak_mb = peak_rss_mb();
  const Ilqr<SlungLoadDiscrete>& sol = *solver;
  const RunLog log = fly("ilqr", s, [&](int k, const VectorX& x, const VectorX&, VectorU& u) {
    u = sol.control(k);
    u.noalias() += sol.gain(k) * (x - sol.state(k));
    bool sat = false;
    for (int i = 0; i < kNu; ++i) {
      if (u(i) < lo(i)) {
        u(i) = lo(i);
        sat = true;
      } else if (u(i) > hi(i)) {
        u(i) = hi(i);
        sat = true;
      }
    }
    return sat;
  });
  nlohmann::json j = summarize("ilqr", s, log);
  j["iterations"] = ss.iterations;
  j["solve_time_s"] = ss.solve_time_s;
  j["initial_cost"] = ss.initial_cost;
  j["final_cost"] = ss.final_cost;
  j["status"] = to_string(st);
  j["convergence"] = to_string(ss.convergence);
  j["peak_memory_mb"] = peak_mb;
  j["solver_memory_mb"] = static_cast<double>(sol.memory_bytes()) / (1024.0 * 1024.0);
  j["discretisation"] = to_string(method);
  nlohmann::json iters = nlohmann::json::array();
  for (int i = 0; i < sol.num_iteration_stats(); ++i) {
    const IlqrIterationStats& it = sol.iteration(i);
    iters.push_back({{"iteration", it.iteration}, {"cost", it.cost}, {"alpha", it.alpha},
                     {"mu", it.mu}, {"feedforward_norm", it.feedforward_norm},
                     {"accepted", it.accepted}, {"time_s", it.time_s}});
  }
  j["iteration_log"] = iters;
  write_run(out, "ilqr", log, j);
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"spiral_sim: two quadrotors carrying a slung load track the paper's spiral "
               "(LQR, iLQR, both, or open loop) on the CVODE plant"};
  std::string controller = "both", out_dir = "results", config_path, offset_spec, state_spec;
  double duration = -1.0, dt = -1.0;
  app.add_option("--controller", controller, "lqr, ilqr, both or open-loop")
      ->check(CLI::IsMember({"lqr", "ilqr", "both", "open-loop"}))
      ->capture_default_str();
  app.add_option("--out", out_dir, "output directory (created if missing)")->capture_default_str();
  app.add_option("--config", config_path, "TOML configuration (see configs/spiral.toml)")
      ->check(CLI::ExistingFile);
  app.add_option("--duration", duration, "simulated time [s] (overrides the config)")
      ->check(CLI::PositiveNumber);
  app.add_option("--dt", dt, "control period [s] (overrides the config)")
      ->check(CLI::Range(1e-6, 0.1));
  app.add_option("--initial-offset", offset_spec,
                 "offset added to the trim initial state, e.g. zP=-0.1,beta1=0.05 (SI units)");
  app.add_option("--initial-state", state_spec,
                 "full initial state: 26 comma-separated values in the x order of eq. (9)")
      ->excludes("--initial-offset");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : 2;
  }

  Setup s;
  try {
    if (!config_path.empty()) s.cfg = io::load_config(config_path);
    if (duration > 0.0) s.cfg.duration = duration;
    if (dt > 0.0) s.cfg.dt = dt;
    io::validate(s.cfg);
    s.steps = static_cast<int>(std::lround(s.cfg.duration / s.cfg.dt));
    const VectorX offset = parse_offset(offset_spec);
    VectorX x_given;
    if (!state_spec.empty()) x_given = parse_state(state_spec);
    s.trim = solve_trim_for(s.cfg);
    s.x0 = state_spec.empty() ? VectorX(s.trim.x + offset) : x_given;
    const StateCheck sc = check_state(s.x0);
    if (!sc.ok())
      throw io::ConfigError(std::string("initial state: ") + to_string(sc.status) + " at index " +
                            std::to_string(sc.index));
  } catch (const io::ConfigError& e) {
    std::cerr << "spiral_sim: " << e.what() << "\n";
    return 2;
  } catch (const std::invalid_argument& e) {
    std::cerr << "spiral_sim: invalid value: " << e.what() << "\n";
    return 2;
  } catch (const trim::TrimError& e) {
    std::cerr << "spiral_sim: no trim for the configured equilibrium: " << e.what() << "\n";
    return 2;
  }

  std::fprintf(stderr,
               "trim: theta1 = %.6f rad, theta2 = %.6f rad, rotors %.3f..%.3f rad/s, tensions "
               "%.4f / %.4f N, residual %.2e\n",
               s.trim.x(x_pos(qi::kTheta1)), s.trim.x(x_pos(qi::kTheta2)), s.trim.u.minCoeff(),
               s.trim.u.maxCoeff(), s.trim.tensions(0), s.trim.tensions(1), s.trim.residual);
  try {
    fs::create_directories(out_dir);
    Output out(out_dir);
    std::vector<nlohmann::json> sums;
    if (controller == "open-loop") sums.push_back(run_open_loop(s, out));
    if (controller == "lqr" || controller == "both") sums.push_back(run_lqr(s, out));
    if (controller == "ilqr" || controller == "both") sums.push_back(run_ilqr(s, out));
    if (controller == "both") {
      std::ofstream os = out.open("comparison.json");
      nlohmann::json c;
      c["lqr"] = sums[0];
      c["ilqr"] = sums[1];
      os << c.dump(2) << "\n";
    }
    out.commit();
    print_table(sums);
    std::fprintf(stderr, "wrote results to %s\n", out_dir.c_str());
  } catch (const std::exception& e) {
    std::cerr << "spiral_sim: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
