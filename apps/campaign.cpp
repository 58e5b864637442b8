// campaign: a seeded Monte Carlo robustness campaign of the LQR, the offline iLQR and the MPC
// on the CVODE plant with model error, wind, sensor noise, delay, rotor lag and initial
// offsets (src/campaign/campaign.hpp says what a run is and when it succeeds).
//
//   campaign [--controllers lqr,ilqr,mpc] [--reference spiral|figure8|FILE.csv] [--runs N]
//            [--seed S] [--jobs J] [--shard K/N] [--out DIR] ...
//   campaign merge SHARD_DIR... --out DIR
//   campaign replay --run-seed X [--controllers ...] [--reference ...] --out DIR
//
// Writes runs.csv, runs.json, campaign.json and (unsharded or merged) campaign_summary.json
// into --out, all or nothing; replay writes <controller>.csv trajectories and replay.json.
// Exit status: 0 ok; 2 invalid option, config value or input (message naming it, nothing
// written); 1 a failure while setting up or writing (the reason on stderr, nothing written).
// A flight that fails is a result (a row of runs.csv), not an error.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <new>
#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>

#include "campaign.hpp"
#include "csv.hpp"
#include "run_output.hpp"
#include "soak.hpp"

// ---- allocation probe of the soak run: every heap allocation of this program counts while the
// calling thread has armed it (only the soak arms it, around each control call). Without
// sanitizers malloc itself is interposed (glibc: the program's malloc/calloc/realloc forward to
// __libc_*), so Eigen's aligned allocations and operator new both count; under ASan, which owns
// malloc, operator new is replaced instead.
namespace {
thread_local bool g_alloc_armed = false;
std::atomic<long> g_allocations{0};
void arm_allocations(bool on) { g_alloc_armed = on; }
long allocations() { return g_allocations.load(); }
inline void count_allocation() {
  if (g_alloc_armed) g_allocations.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

#if defined(__SANITIZE_ADDRESS__)
#define SLUNGLOAD_CAMPAIGN_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define SLUNGLOAD_CAMPAIGN_ASAN 1
#endif
#endif

#if defined(SLUNGLOAD_CAMPAIGN_ASAN)
__attribute__((noinline)) void* operator new(std::size_t n) {
  count_allocation();
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
__attribute__((noinline)) void operator delete(void* p) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#else
extern "C" {
void* __libc_malloc(std::size_t) noexcept;
void* __libc_calloc(std::size_t, std::size_t) noexcept;
void* __libc_realloc(void*, std::size_t) noexcept;
void* malloc(std::size_t n) noexcept {
  count_allocation();
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t s) noexcept {
  count_allocation();
  return __libc_calloc(n, s);
}
void* realloc(void* p, std::size_t n) noexcept {
  count_allocation();
  return __libc_realloc(p, n);
}
}
#endif

using namespace slungload;
using namespace slungload::campaign;

namespace {

std::vector<ControllerKind> parse_controllers(const std::string& list) {
  std::vector<ControllerKind> out;
  std::stringstream ss(list);
  std::string item;
  while (std::getline(ss, item, ',')) {
    ControllerKind c{};
    if (!parse_controller(item, c))
      throw io::ConfigError("--controllers: unknown controller '" + item +
                            "' (use lqr, ilqr, mpc, comma-separated)");
    if (std::find(out.begin(), out.end(), c) != out.end())
      throw io::ConfigError("--controllers: '" + item + "' given twice");
    out.push_back(c);
  }
  if (out.empty()) throw io::ConfigError("--controllers: none given");
  return out;
}


/// --perturb: "all", "none" or a comma list of model,wind,noise,delay,lag,offset.
void parse_perturb(const std::string& spec, PerturbationRanges& r) {
  if (spec == "all") return;
  r.enable_model_error = r.enable_wind = r.enable_noise = r.enable_delay = r.enable_rotor_lag =
      r.enable_initial_offset = false;
  if (spec == "none") return;
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ',')) {
    if (item == "model") r.enable_model_error = true;
    else if (item == "wind") r.enable_wind = true;
    else if (item == "noise") r.enable_noise = true;
    else if (item == "delay") r.enable_delay = true;
    else if (item == "lag") r.enable_rotor_lag = true;
    else if (item == "offset") r.enable_initial_offset = true;
    else
      throw io::ConfigError("--perturb: unknown group '" + item +
                            "' (use all, none, or model,wind,noise,delay,lag,offset)");
  }
}

/// kOracleFields' names, comma-separated.
std::string oracle_names() {
  std::string names;
  for (const OracleField& f : kOracleFields) names += std::string(names.empty() ? "" : ",") + f.name;
  return names;
}

/// --oracle: "none", "all" or a comma list of kOracleFields' names; the MPC only.
ModelOracle parse_oracle(const std::string& spec, const std::vector<ControllerKind>& controllers) {
  ModelOracle o;
  if (spec == "none") return o;
  if (spec == "all") {
    o = ModelOracle::all();
  } else {
    std::stringstream ss(spec);
    std::string item;
    while (std::getline(ss, item, ',')) {
      bool found = false;
      for (const OracleField& f : kOracleFields)
        if (item == f.name) o.*f.flag = found = true;
      if (!found)
        throw io::ConfigError("--oracle: unknown parameter '" + item + "' (use none, all, or " +
                              oracle_names() + ")");
    }
  }
  for (ControllerKind c : controllers)
    if (c != ControllerKind::kMpc)
      throw io::ConfigError(std::string("--oracle: the MPC only (the ") + to_string(c) +
                            "'s model is set up once, before the runs): add --controllers mpc");
  return o;
}

struct Cli {
  std::string controllers = "lqr,ilqr,mpc", reference = "figure8", out = "results/campaign";
  std::string config, shard = "1/1", perturb = "all", oracle = "none";
  int runs = 200, jobs = 0;
  std::uint64_t seed = 1, run_seed = 0;
  double duration = -1.0, rms_bound = -1.0;
  bool quiet = false;
};

void add_campaign_options(CLI::App& a, Cli& c) {
  a.add_option("--controllers", c.controllers, "comma-separated: lqr, ilqr, mpc")
      ->capture_default_str();
  a.add_option("--reference", c.reference, "spiral, figure8 or a CSV file of t,x,y,z rows")
      ->capture_default_str();
  a.add_option("--config", c.config, "TOML configuration (configs/spiral.toml has every key)")
      ->check(CLI::ExistingFile);
  a.add_option("--seed", c.seed, "campaign seed (run i has seed splitmix64(S ^ splitmix64(i)))")
      ->capture_default_str();
  a.add_option("--duration", c.duration,
               "flown time [s] (default: spiral 40, figure8 15, a CSV path its last time)")
      ->check(CLI::PositiveNumber);
  a.add_option("--rms-bound", c.rms_bound, "success bound on the payload rms error [m] (0.15)")
      ->check(CLI::PositiveNumber);
  a.add_option("--perturb", c.perturb,
               "all, none, or a comma list of model,wind,noise,delay,lag,offset")
      ->capture_default_str();
  a.add_option("--oracle", c.oracle,
               "a diagnostic, not a controller: the MPC's model is told each run's drawn "
               "values of these parameters (none, all, or a comma list of " +
                   oracle_names() + "); the MPC only")
      ->capture_default_str();
  a.add_option("--out", c.out, "output directory")->capture_default_str();
  a.add_flag("--quiet", c.quiet, "no progress lines");
}

io::ExperimentConfig load(const Cli& c) {
  io::ExperimentConfig cfg;
  if (!c.config.empty()) cfg = io::load_config(c.config);
  io::select_reference(cfg, c.reference);
  return cfg;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// Builds the campaign (the reference decides the default duration and bound).
Campaign make_campaign(const Cli& c, int runs, int shard, int num_shards) {
  io::ExperimentConfig cfg = load(c);
  io::validate(cfg);
  {
    const io::ReferenceHandle r = io::make_reference(cfg);
    cfg.duration = c.duration > 0.0 ? c.duration : default_duration(c.reference, *r, cfg.duration);
  }
  cfg.duration = std::round(cfg.duration / cfg.dt) * cfg.dt;
  io::validate(cfg);
  CampaignOptions o;
  o.controllers = parse_controllers(c.controllers);
  o.runs = runs;
  o.seed = c.seed;
  o.reference = c.reference;
  o.rms_bound_m = c.rms_bound > 0.0 ? c.rms_bound : default_rms_bound(c.reference);
  parse_perturb(c.perturb, o.ranges);
  o.oracle = parse_oracle(c.oracle, o.controllers);
  o.shard = shard;
  o.num_shards = num_shards;
  std::function<void(const std::string&)> log;
  if (!c.quiet) log = [](const std::string& s) { std::fprintf(stderr, "campaign: %s\n", s.c_str()); };
  return Campaign(std::move(cfg), std::move(o), log);
}

int run_campaign(const Cli& c) {
  int k = 1, n = 1;
  if (!parse_shard(c.shard, k, n))
    throw io::ConfigError("--shard: '" + c.shard + "' is not K/N with 1 <= K <= N");
  if (c.runs < 1) throw io::ConfigError("--runs must be >= 1");
  const auto t0 = std::chrono::steady_clock::now();
  const Campaign camp = make_campaign(c, c.runs, k, n);
  const auto jobs = camp.shard_jobs();
  const int threads = c.jobs > 0 ? c.jobs : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (!c.quiet)
    std::fprintf(stderr, "campaign: %zu flights (shard %d/%d of %d runs x %zu controllers) on %d "
                 "thread(s), %.1f s of %s each\n", jobs.size(), k, n, c.runs,
                 camp.options().controllers.size(), threads, camp.config().duration,
                 c.reference.c_str());
  const auto progress = [&](std::size_t done, std::size_t total, const RunRecord& r) {
    if (c.quiet) return;
    const double el = seconds_since(t0);
    std::fprintf(stderr, "campaign: %zu/%zu  run %d %-4s %s%s%s  rms %.4f m  (%.0f s, ~%.0f s left)\n",
                 done, total, r.run, to_string(r.controller), r.success ? "ok" : "FAILED",
                 r.success ? "" : ": ", r.reason.c_str(), r.rms_error_m, el,
                 el / static_cast<double>(done) * static_cast<double>(total - done));
  };
  const std::vector<RunRecord> records = fly_all(camp, jobs, threads, progress);
  const nlohmann::json manifest = camp.manifest();
  write_outputs(c.out, manifest, records);
  if (n == 1) {
    const nlohmann::json s = summarize(manifest, records);
    std::printf("%-6s %8s %10s %12s %12s %12s %12s\n", "ctrl", "runs", "success", "rms p50 [m]",
                "rms p99 [m]", "max p99 [m]", "min T [N]");
    for (const auto& [name, j] : s["controllers"].items()) {
      const auto f = [](const nlohmann::json& v) { return v.is_null() ? -1.0 : v.get<double>(); };
      std::printf("%-6s %8d %9.1f%% %12.4f %12.4f %12.4f %12.4f\n", name.c_str(),
                  j["runs"].get<int>(), 100.0 * j["success_rate"].get<double>(),
                  f(j["rms_error_m"]["p50"]), f(j["rms_error_m"]["p99"]),
                  f(j["max_error_m"]["p99"]), f(j["min_tension_n"]));
    }
  }
  std::fprintf(stderr, "campaign: wrote %s (%.1f s)\n", c.out.c_str(), seconds_since(t0));
  return 0;
}

int run_replay(const Cli& c) {
  const Campaign camp = make_campaign(c, 1, 1, 1);
  io::OutputStage out(c.out);
  nlohmann::json all = nlohmann::json::object();
  for (ControllerKind k : camp.options().controllers) {
    io::TrajectoryRecorder tr;
    const RunRecord r = camp.fly_seed(0, c.run_seed, k, &tr);
    tr.write_csv(out.open(std::string(to_string(k)) + ".csv"), 10);
    nlohmann::json j = to_json(r);
    j.erase("run");
    all[to_string(k)] = j;
    std::fprintf(stderr, "campaign replay: %s %s%s%s rms %.4f m max %.4f m t_end %.3f s\n",
                 to_string(k), r.success ? "ok" : "FAILED", r.success ? "" : ": ", r.reason.c_str(),
                 r.rms_error_m, r.max_error_m, r.t_end_s);
  }
  nlohmann::json m = camp.manifest();
  m.erase("runs");
  m.erase("shard");
  m["run_seed"] = c.run_seed;
  out.write("replay.json", nlohmann::json{{"campaign", m}, {"flights", all}}.dump(2) + "\n");
  out.commit();
  std::fprintf(stderr, "campaign replay: wrote %s\n", c.out.c_str());
  return 0;
}

struct SoakCli {
  SoakOptions o;
  std::string config, out = "results/soak";
  bool quiet = false;
};

int run_soak_cmd(const SoakCli& c) {
  io::ExperimentConfig cfg;
  if (!c.config.empty()) cfg = io::load_config(c.config);
  SoakProbe probe{&arm_allocations, &allocations};
  std::fprintf(stderr, "campaign soak: %g s of MPC flight (hover %g s, then the figure-eight), "
               "wind %.1f m/s + gusts %.1f m/s, windows of %g s\n", c.o.duration_s, c.o.hover_s,
               c.o.wind_m_s, c.o.gust_m_s, c.o.window_s);
  const auto t0 = std::chrono::steady_clock::now();
  const SoakResult r = run_soak(cfg, c.o, probe, [&](const SoakWindow& w) {
    if (c.quiet) return;
    std::fprintf(stderr, "campaign soak: t = %7.0f s  rms %.4f m  max %.4f m  replan median %.0f "
                 "p99 %.0f max %.0f us  allocations %ld  rss %ld kB  (%.0f s)\n", w.t_end_s,
                 w.rms_error_m, w.max_error_m, w.replan_us_median, w.replan_us_p99, w.replan_us_max,
                 w.allocations, w.rss_kb, seconds_since(t0));
  });
  io::OutputStage out(c.out);
  out.write("soak.csv", soak_csv(r));
  out.write("soak_summary.json", soak_json(r, c.o).dump(2) + "\n");
  out.commit();
  std::printf("soak: %s; replan median %.0f us, p99 %.0f us, max %.0f us over %ld replans; "
              "allocations in control calls %ld; rss growth %ld kB; drift ratio %.3f\n",
              r.passed() ? "PASSED" : "FAILED", r.replan_us_median, r.replan_us_p99,
              r.replan_us_max, r.replans, r.allocations, r.rss_growth_kb, r.drift_ratio);
  for (const std::string& f : r.failures) std::fprintf(stderr, "campaign soak: check failed: %s\n", f.c_str());
  return r.passed() ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"campaign: seeded Monte Carlo robustness campaign of the slung-load controllers "
               "(model error, wind, noise, delay, rotor lag, initial offsets) on the CVODE plant"};
  Cli c;
  add_campaign_options(app, c);
  app.add_option("--runs", c.runs, "number of seeded runs (every controller flies each)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--jobs", c.jobs, "threads (default: every core)")->check(CLI::PositiveNumber);
  app.add_option("--shard", c.shard, "fly the K-th of N disjoint slices of the runs (runs i with "
                 "i mod N = K - 1); merge the slices with 'campaign merge'")
      ->capture_default_str();

  std::vector<std::string> shard_dirs;
  std::string merge_out;
  CLI::App* merge = app.add_subcommand("merge", "merge shard folders into the summary one process writes");
  merge->add_option("shards", shard_dirs, "shard output folders")->required()->check(CLI::ExistingDirectory);
  merge->add_option("--out", merge_out, "output directory")->required();

  Cli rc;
  CLI::App* replay = app.add_subcommand("replay", "fly one run again by its run seed (runs.csv "
                                        "run_seed) and write the trajectories");
  add_campaign_options(*replay, rc);
  replay->add_option("--run-seed", rc.run_seed, "the run's seed (runs.csv column run_seed)")->required();
  SoakCli sc;
  CLI::App* soak = app.add_subcommand("soak", "one long MPC flight (hover, then the repeating "
                                      "figure-eight) in wind: memory, allocations, drift, replan times");
  soak->add_option("--duration", sc.o.duration_s, "simulated time [s]")->capture_default_str()
      ->check(CLI::PositiveNumber);
  soak->add_option("--hover", sc.o.hover_s, "hover before the figure-eight [s]")->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  soak->add_option("--window", sc.o.window_s, "window length [s]")->capture_default_str()
      ->check(CLI::PositiveNumber);
  soak->add_option("--wind", sc.o.wind_m_s, "steady wind along x [m/s]")->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  soak->add_option("--gust", sc.o.gust_m_s, "sum of the gust amplitudes [m/s]")->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  soak->add_option("--max-drift", sc.o.max_drift_ratio, "largest last/first-quarter rms ratio")
      ->capture_default_str()->check(CLI::PositiveNumber);
  soak->add_option("--max-rss-growth-kb", sc.o.max_rss_growth_kb, "largest resident-memory growth [kB]")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  soak->add_option("--config", sc.config, "TOML configuration")->check(CLI::ExistingFile);
  soak->add_option("--out", sc.out, "output directory")->capture_default_str();
  soak->add_flag("--quiet", sc.quiet, "no per-window lines");
  app.require_subcommand(0, 1);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  try {
    if (*merge) {
      merge_shards(shard_dirs, merge_out);
      std::fprintf(stderr, "campaign merge: wrote %s\n", merge_out.c_str());
      return 0;
    }
    if (*replay) return run_replay(rc);
    if (*soak) return run_soak_cmd(sc);
    return run_campaign(c);
  } catch (const io::ConfigError& e) {
    std::cerr << "campaign: " << e.what() << "\n";
    return 2;
  } catch (const io::CsvError& e) {
    std::cerr << "campaign: reference file: " << e.what() << "\n";
    return 2;
  } catch (const trim::TrimError& e) {
    std::cerr << "campaign: no trim for the configured equilibrium: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "campaign: " << e.what() << " (nothing written)\n";
    return 1;
  } catch (...) {
    std::cerr << "campaign: unknown failure (nothing written)\n";
    return 1;
  }
}
