#pragma once
// slungload::campaign — a seeded Monte Carlo robustness campaign on the closed-loop runner.
//
// Run i of a campaign with seed S is defined by its run seed s_i = run_seed(S, i)
// (perturbation.hpp) alone: the draws (plant parameters, wind, noise, delay, rotor lag,
// initial offset) come from s_i, the controllers are designed once on the nominal model, so
// a run gives the same record whichever process, thread or shard flies it. Every controller
// of the campaign flies every run (same draws: a paired comparison).
//
// One flight: plant = RotorLagPlant(CvodePlant(perturbed params) with WindDragField), the
// controller wrapped in SensorNoiseDelay (noise seeded by s_i and the controller), x0 = trim
// + offset, the reference sampled from t = 0, control period dt, run_closed_loop with
// stop_on_controller_failure.
//
// Success: the flight completed (ClosedLoopStatus::kCompleted: no plant failure such as a
// slack rope or a singular configuration, no non-finite command), no control step returned
// ControlStatus::kFailed, and the payload rms position error is below the bound.
//
// Outputs (write_outputs): runs.csv, runs.json, campaign_summary.json, campaign.json; merge
// reads runs.json + campaign.json of shards and writes the same files one process writes.
#include <cstdint>
#include <functional>
#include <map>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "config.hpp"
#include "controllers.hpp"
#include "reference_factory.hpp"
#include "slungload/closed_loop/perturbation.hpp"

namespace slungload::campaign {

enum class ControllerKind { kLqr, kIlqr, kMpc };
const char* to_string(ControllerKind c);
/// "lqr", "ilqr", "mpc"; false for anything else.
bool parse_controller(const std::string& name, ControllerKind& c);

/// The names of ModelOracle's flags (--oracle, the manifest's "oracle"), in one place.
struct OracleField {
  const char* name;
  bool ModelOracle::*flag;
};
inline constexpr OracleField kOracleFields[] = {
    {"payload_mass", &ModelOracle::payload_mass}, {"rope_length", &ModelOracle::rope_length},
    {"quad_mass", &ModelOracle::quad_mass},       {"quad_inertia", &ModelOracle::quad_inertia},
    {"k_thrust", &ModelOracle::k_thrust},         {"k_moment", &ModelOracle::k_moment}};

struct CampaignOptions {
  std::vector<ControllerKind> controllers{ControllerKind::kLqr, ControllerKind::kIlqr,
                                          ControllerKind::kMpc};
  int runs = 200;
  std::uint64_t seed = 1;
  std::string reference = "figure8";  ///< as recorded in the manifest (spiral, figure8, FILE)
  double rms_bound_m = 0.0;           ///< success bound on the payload rms error [m], > 0
  PerturbationRanges ranges{};
  /// The MPC's model is told these drawn parameters of each run (--oracle; none by default):
  /// a diagnostic, what a perfect estimate of them would give. The MPC only: the LQR's gains
  /// and the iLQR's plan are computed once, before the runs.
  ModelOracle oracle{};
  int shard = 1;                      ///< K of --shard K/N (1-based)
  int num_shards = 1;                 ///< N
};

/// Default success bound per reference [m]: the spiral 0.15 (the LQR flies 0.107 without
/// perturbations), the figure-eight 0.15 (its peak speed is 5 m/s; the MPC flies 0.03), a CSV
/// path 0.15.
double default_rms_bound(const std::string& reference);
/// Default duration per reference [s]: spiral 40 (the paper), figure8 15 (the ramp of 2.95 s
/// and two laps of 5.9 s at the default peaks), a CSV path: its last time.
double default_duration(const std::string& reference, const PayloadReference& r,
                        double config_duration);

/// The outcome of one (run, controller) flight.
struct RunRecord {
  int run = 0;
  std::uint64_t run_seed = 0;
  ControllerKind controller = ControllerKind::kLqr;
  bool success = false;
  std::string status = "completed";  ///< ClosedLoopStatus of the flight, or "exception"
  std::string reason;                ///< empty on success, else why it failed
  double t_end_s = 0.0;
  double rms_error_m = 0.0;
  double max_error_m = 0.0;
  double final_rms_error_m = 0.0;    ///< last 2 s
  double min_tension_n = 0.0;        ///< the plant's (with the wind), at the interval ends
  double saturated_fraction = 0.0;
  int fallback_steps = 0;
  int failed_steps = 0;
  long failed_replans = 0;           ///< MPC only
  std::string replan_failure;        ///< MPC: the most frequent failed-replan status, "status xN"
  /// The plans' constraints ([constraints]; NaN when disabled or for the LQR): the largest
  /// violation of a plan flown (MPC: over its accepted replans; iLQR: the offline plan) and
  /// the lowest rope tension of a plan's knots
  double plan_max_constraint_violation = std::numeric_limits<double>::quiet_NaN();
  double plan_min_tension_n = std::numeric_limits<double>::quiet_NaN();
  /// MPC timing ([mpc] latency; NaN/empty for the LQR and the iLQR; deterministic: the
  /// modelled latency, not a wall time): the latency mode, the modelled replan latency
  /// (median and max), the oldest plan flown (t - its measurement's t), plans refused late,
  /// the largest command change of a control period
  std::string latency_mode;
  double replan_latency_ms_median = std::numeric_limits<double>::quiet_NaN();
  double replan_latency_ms_max = std::numeric_limits<double>::quiet_NaN();
  double plan_age_ms_max = std::numeric_limits<double>::quiet_NaN();
  long late_plans = 0;
  double max_command_step_rad_s = std::numeric_limits<double>::quiet_NaN();
  /// MPC: replans attempted, and those that ran extra iterations on a violated constraint
  /// (MpcOptions::constraint_extra_iterations); 0 for the LQR and the iLQR
  long replans = 0;
  long constraint_extra_replans = 0;
  /// MPC: feedback calls whose command the rope-tension guard raised (MpcOptions::tension_guard)
  long tension_guard_calls = 0;
  /// MPC with [mpc] estimate_parameters: the observer's payload-mass and thrust-coefficient
  /// factors at the end of the flight (the truth is payload_mass_factor, k_thrust_factor);
  /// NaN otherwise
  double payload_mass_estimate = std::numeric_limits<double>::quiet_NaN();
  double k_thrust_estimate = std::numeric_limits<double>::quiet_NaN();
};

nlohmann::json to_json(const RunRecord& r);
RunRecord record_from_json(const nlohmann::json& j);  ///< throws std::runtime_error

/// The nominal set-up (trim, reference, designed controllers) and one flight per call.
/// fly() is const and thread-safe: each call builds its own plant, wrappers and MPC.
class Campaign {
 public:
  /// cfg: the experiment configuration (validated, with the reference selected; its
  /// duration is the flight's). Solves the trim, designs the LQR, solves the iLQR plan when
  /// the iLQR is flown, checks the MPC set-up. Throws io::ConfigError, trim::TrimError,
  /// SetupError. `log` receives progress lines (may be empty).
  Campaign(io::ExperimentConfig cfg, CampaignOptions options,
           std::function<void(const std::string&)> log = {});
  ~Campaign();

  RunRecord fly(int run, ControllerKind c) const;
  /// The flight of run seed `seed` (a replay: the run index is only recorded); `extra`
  /// (may be null) observes it too, e.g. an io::TrajectoryRecorder.
  RunRecord fly_seed(int run, std::uint64_t seed, ControllerKind c,
                     ClosedLoopObserver* extra) const;
  const trim::TrimResult& trim() const { return trim_; }

  /// The (run, controller) flights of this shard, in output order: runs r with
  /// r % N == K - 1, every controller of the options for each.
  std::vector<std::pair<int, ControllerKind>> shard_jobs() const;

  const CampaignOptions& options() const { return opt_; }
  const io::ExperimentConfig& config() const { return cfg_; }
  /// The manifest written as campaign.json (everything that defines the runs).
  nlohmann::json manifest() const;

 private:
  io::ExperimentConfig cfg_;
  CampaignOptions opt_;
  trim::TrimResult trim_;
  io::ReferenceHandle reference_;
  std::unique_ptr<SlungLoadLqr> lqr_;
  std::unique_ptr<SlungLoadIlqr> plan_;
};

/// Flies jobs on `jobs` threads (>= 1); records in job order. `progress(done, total, rec)`
/// is called under a lock after each flight (may be empty).
std::vector<RunRecord> fly_all(
    const Campaign& c, const std::vector<std::pair<int, ControllerKind>>& jobs, int threads,
    const std::function<void(std::size_t, std::size_t, const RunRecord&)>& progress = {});

/// Summary per controller (see the README): success rate, percentiles, worst case, reasons.
nlohmann::json summarize(const nlohmann::json& manifest, const std::vector<RunRecord>& records);

/// runs.csv text: one row per record, the draws recomputed from the run seed and the
/// manifest's ranges.
std::string runs_csv(const nlohmann::json& manifest, const std::vector<RunRecord>& records);

/// "K/N" with 1 <= K <= N (whole numbers, nothing else in the string).
bool parse_shard(const std::string& s, int& k, int& n);

/// The ranges recorded in a manifest (throws std::runtime_error on a malformed one).
PerturbationRanges ranges_from_manifest(const nlohmann::json& manifest);
nlohmann::json ranges_to_json(const PerturbationRanges& r);

/// Writes runs.csv, runs.json, campaign_summary.json and campaign.json into dir, all or
/// nothing (io::OutputStage).
void write_outputs(const std::string& dir, const nlohmann::json& manifest,
                   const std::vector<RunRecord>& records);

/// Merges shard output folders into `out`: the manifests must agree on everything but the
/// shard, the shards must be 1..N of the same N, each present once, and their runs must
/// cover 0 .. runs-1 exactly. Writes what the unsharded campaign writes. Throws
/// std::runtime_error naming the folder and the problem.
void merge_shards(const std::vector<std::string>& shard_dirs, const std::string& out);

}  // namespace slungload::campaign
