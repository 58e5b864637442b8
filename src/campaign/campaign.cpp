#include "campaign.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <mutex>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "run_output.hpp"
#include "slungload/closed_loop/disturbance.hpp"
#include "slungload/sim/cvode_plant.hpp"

namespace slungload::campaign {

const char* to_string(ControllerKind c) {
  switch (c) {
    case ControllerKind::kLqr: return "lqr";
    case ControllerKind::kIlqr: return "ilqr";
    case ControllerKind::kMpc: return "mpc";
  }
  return "unknown";
}

bool parse_controller(const std::string& name, ControllerKind& c) {
  for (ControllerKind k : {ControllerKind::kLqr, ControllerKind::kIlqr, ControllerKind::kMpc})
    if (name == to_string(k)) {
      c = k;
      return true;
    }
  return false;
}

double default_rms_bound(const std::string& /*reference*/) { return 0.15; }

double default_duration(const std::string& reference, const PayloadReference& r,
                        double config_duration) {
  if (reference == "spiral") return 40.0;
  if (reference == "figure8") return 15.0;
  if (reference == "hover") return config_duration;
  const auto* s = dynamic_cast<const SplineReference*>(&r);
  if (s != nullptr && s->duration() > 0.0) return s->duration();
  return config_duration;
}

// ---- records --------------------------------------------------------------------------------

namespace {
nlohmann::json num(double v) {
  if (!std::isfinite(v)) return nullptr;  // JSON has no inf/nan: null, read back as NaN
  return v;
}
double num_of(const nlohmann::json& j) {
  return j.is_null() ? std::numeric_limits<double>::quiet_NaN() : j.get<double>();
}
}  // namespace

nlohmann::json to_json(const RunRecord& r) {
  return {{"run", r.run},
          {"run_seed", r.run_seed},
          {"controller", to_string(r.controller)},
          {"success", r.success},
          {"status", r.status},
          {"reason", r.reason},
          {"t_end_s", num(r.t_end_s)},
          {"rms_error_m", num(r.rms_error_m)},
          {"max_error_m", num(r.max_error_m)},
          {"final2s_rms_error_m", num(r.final_rms_error_m)},
          {"min_tension_n", num(r.min_tension_n)},
          {"saturated_fraction", num(r.saturated_fraction)},
          {"fallback_steps", r.fallback_steps},
          {"failed_steps", r.failed_steps},
          {"failed_replans", r.failed_replans},
          {"replan_failure", r.replan_failure},
          {"plan_max_constraint_violation", num(r.plan_max_constraint_violation)},
          {"plan_min_tension_n", num(r.plan_min_tension_n)},
          {"latency_mode", r.latency_mode},
          {"replan_latency_ms_median", num(r.replan_latency_ms_median)},
          {"replan_latency_ms_max", num(r.replan_latency_ms_max)},
          {"plan_age_ms_max", num(r.plan_age_ms_max)},
          {"late_plans", r.late_plans},
          {"max_command_step_rad_s", num(r.max_command_step_rad_s)},
          {"replans", r.replans},
          {"constraint_extra_replans", r.constraint_extra_replans},
          {"tension_guard_calls", r.tension_guard_calls},
          {"payload_mass_estimate", num(r.payload_mass_estimate)},
          {"k_thrust_estimate", num(r.k_thrust_estimate)}};
}

RunRecord record_from_json(const nlohmann::json& j) {
  try {
    RunRecord r;
    r.run = j.at("run").get<int>();
    r.run_seed = j.at("run_seed").get<std::uint64_t>();
    if (!parse_controller(j.at("controller").get<std::string>(), r.controller))
      throw std::runtime_error("unknown controller '" + j.at("controller").get<std::string>() + "'");
    r.success = j.at("success").get<bool>();
    r.status = j.at("status").get<std::string>();
    r.reason = j.at("reason").get<std::string>();
    r.t_end_s = num_of(j.at("t_end_s"));
    r.rms_error_m = num_of(j.at("rms_error_m"));
    r.max_error_m = num_of(j.at("max_error_m"));
    r.final_rms_error_m = num_of(j.at("final2s_rms_error_m"));
    r.min_tension_n = num_of(j.at("min_tension_n"));
    r.saturated_fraction = num_of(j.at("saturated_fraction"));
    r.fallback_steps = j.at("fallback_steps").get<int>();
    r.failed_steps = j.at("failed_steps").get<int>();
    r.failed_replans = j.at("failed_replans").get<long>();
    r.replan_failure = j.at("replan_failure").get<std::string>();
    // absent in the records of campaigns before the constraints: NaN
    if (j.contains("plan_max_constraint_violation"))
      r.plan_max_constraint_violation = num_of(j.at("plan_max_constraint_violation"));
    if (j.contains("plan_min_tension_n")) r.plan_min_tension_n = num_of(j.at("plan_min_tension_n"));
    // absent in the records of campaigns before the latency model: empty / NaN / 0
    if (j.contains("latency_mode")) r.latency_mode = j.at("latency_mode").get<std::string>();
    if (j.contains("replan_latency_ms_median"))
      r.replan_latency_ms_median = num_of(j.at("replan_latency_ms_median"));
    if (j.contains("replan_latency_ms_max"))
      r.replan_latency_ms_max = num_of(j.at("replan_latency_ms_max"));
    if (j.contains("plan_age_ms_max")) r.plan_age_ms_max = num_of(j.at("plan_age_ms_max"));
    if (j.contains("late_plans")) r.late_plans = j.at("late_plans").get<long>();
    if (j.contains("max_command_step_rad_s"))
      r.max_command_step_rad_s = num_of(j.at("max_command_step_rad_s"));
    // absent before the extra constraint rounds (2026-12-21): 0
    if (j.contains("replans")) r.replans = j.at("replans").get<long>();
    if (j.contains("constraint_extra_replans"))
      r.constraint_extra_replans = j.at("constraint_extra_replans").get<long>();
    // absent before the tension guard (2026-12-21): 0
    if (j.contains("tension_guard_calls"))
      r.tension_guard_calls = j.at("tension_guard_calls").get<long>();
    // absent before the parameter estimate (2026-12-22): NaN
    if (j.contains("payload_mass_estimate"))
      r.payload_mass_estimate = num_of(j.at("payload_mass_estimate"));
    if (j.contains("k_thrust_estimate")) r.k_thrust_estimate = num_of(j.at("k_thrust_estimate"));
    return r;
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(std::string("malformed run record: ") + e.what());
  }
}

// ---- one flight -----------------------------------------------------------------------------

namespace {

/// Forwards to the plant and keeps the smallest rope tension the CVODE plant reports after
/// each interval (with the wind and the held, lagged rotor speeds).
template <class P>
class TensionWatch {
 public:
  TensionWatch(P& p, const sim::CvodePlant& cv) : p_(p), cv_(cv) {}
  sim::StepReport reset(double t0, const VectorX& x0) { return p_.reset(t0, x0); }
  sim::StepReport advance(const VectorU& u, double dt) {
    sim::StepReport r = p_.advance(u, dt);
    if (r.ok()) min_t_ = std::min(min_t_, cv_.tensions().minCoeff());
    return r;
  }
  const VectorX& state() const { return p_.state(); }
  const Params& params() const { return p_.params(); }
  double min_tension() const { return min_t_; }

 private:
  P& p_;
  const sim::CvodePlant& cv_;
  double min_t_ = std::numeric_limits<double>::infinity();
};

/// The MPC with the solve status of every failed replan counted.
struct FailureCountingMpc {
  SlungLoadMpc* mpc;
  std::array<long, 16> counts;
  ControlStatus control(double t, const VectorX& x, const VectorX& r, VectorU& u) noexcept {
    const long before = mpc->stats().failed_replans;
    const ControlStatus s = mpc->control(t, x, r, u);
    if (mpc->stats().failed_replans != before) {
      const auto i = static_cast<std::size_t>(mpc->stats().last_solve);
      if (i < counts.size()) ++counts[i];
    }
    return s;
  }
  /// "status xN" of the most frequent failed-replan status, "" when none failed.
  std::string most_common() const {
    std::size_t best = 0;
    for (std::size_t i = 1; i < counts.size(); ++i)
      if (counts[i] > counts[best]) best = i;
    if (counts[best] == 0) return "";
    return std::string(to_string(static_cast<IlqrStatus>(best))) + " x" + std::to_string(counts[best]);
  }
};

std::string reason_of(const sim::StepReport& r) {
  switch (r.status) {
    case sim::PlantStatus::kRopeSlack: return "rope slack";
    case sim::PlantStatus::kSingularConfiguration: return "singular configuration";
    case sim::PlantStatus::kNonFiniteState: return "non-finite state";
    case sim::PlantStatus::kIntegratorFailure: return "integrator failure";
    default: return std::string("plant: ") + sim::to_string(r.status);
  }
}

bool ilqr_progress(const IlqrIterationStats& it, void*) {
  std::fprintf(stderr, "campaign: ilqr plan: iter %3d  cost %.9e  alpha %.3f  %s\n", it.iteration,
               it.cost, it.alpha, it.accepted ? "accepted" : "rejected");
  return true;
}

}  // namespace

Campaign::Campaign(io::ExperimentConfig cfg, CampaignOptions options,
                   std::function<void(const std::string&)> log)
    : cfg_(std::move(cfg)), opt_(std::move(options)) {
  if (opt_.runs < 1) throw io::ConfigError("--runs must be >= 1");
  if (opt_.num_shards < 1 || opt_.shard < 1 || opt_.shard > opt_.num_shards)
    throw io::ConfigError("--shard K/N needs 1 <= K <= N");
  if (!(opt_.rms_bound_m > 0.0) || !std::isfinite(opt_.rms_bound_m))
    throw io::ConfigError("--rms-bound must be a finite number > 0");
  if (opt_.controllers.empty()) throw io::ConfigError("--controllers: none given");
  trim_ = solve_configured_trim(cfg_);
  reference_ = io::make_reference(cfg_);
  io::check_reference_start(*reference_, cfg_);
  lqr_ = make_lqr(cfg_, trim_);
  if (cfg_.mpc.latency_mode == "measured")
    throw io::ConfigError(
        "mpc.latency: \"measured\" paces a flight against the clock (spiral_sim); a campaign's "
        "runs must be reproducible from their seeds: use \"zero\" or a number of seconds");
  (void)make_mpc(cfg_, trim_, *reference_);  // throws now, not in every flight
  if (std::find(opt_.controllers.begin(), opt_.controllers.end(), ControllerKind::kIlqr) !=
      opt_.controllers.end()) {
    if (log) log("solving the offline iLQR plan (nominal model, from the trim) over " +
                 std::to_string(cfg_.duration) + " s");
    plan_ = solve_ilqr_plan(cfg_, trim_, *reference_, trim_.x, log ? &ilqr_progress : nullptr);
    if (log) log("iLQR plan: " + std::string(to_string(plan_->status())) + " after " +
                 std::to_string(plan_->stats().iterations) + " iterations");
  }
}

Campaign::~Campaign() = default;

std::vector<std::pair<int, ControllerKind>> Campaign::shard_jobs() const {
  std::vector<std::pair<int, ControllerKind>> jobs;
  for (int r = 0; r < opt_.runs; ++r) {
    if (r % opt_.num_shards != opt_.shard - 1) continue;
    for (ControllerKind c : opt_.controllers) jobs.emplace_back(r, c);
  }
  return jobs;
}

RunRecord Campaign::fly(int run, ControllerKind kind) const {
  return fly_seed(run, run_seed(opt_.seed, static_cast<std::uint64_t>(run)), kind, nullptr);
}

RunRecord Campaign::fly_seed(int run, std::uint64_t seed, ControllerKind kind,
                             ClosedLoopObserver* extra) const {
  RunRecord rec;
  rec.run = run;
  rec.run_seed = seed;
  rec.controller = kind;
  try {
    const RunDraw d = draw_run(rec.run_seed, opt_.ranges);
    const Params pp = perturbed_params(cfg_.params, d);
    sim::PlantOptions po;
    po.rtol = cfg_.plant.rtol;
    po.atol = cfg_.plant.atol;
    sim::CvodePlant cvode(pp, po);
    const WindDragField wind(pp, d.wind);
    if (opt_.ranges.enable_wind) cvode.set_external_forces(&wind);
    RotorLagPlant<sim::CvodePlant> lag(cvode, d.rotor_tau_s);
    lag.set_rotor_speeds(trim_.u);  // the rotors spin at the nominal hover speeds at t = 0
    TensionWatch<RotorLagPlant<sim::CvodePlant>> plant(lag, cvode);
    const VectorX x0 = trim_.x + d.x_offset;
    ClosedLoopOptions o;
    o.duration = cfg_.duration;
    o.dt = cfg_.dt;
    o.stop_on_controller_failure = true;
    MetricsObserver metrics(2.0, false);
    // the same noise sequence for every controller of the run (a paired comparison)
    const std::uint64_t noise_seed = splitmix64(rec.run_seed + 1);
    ClosedLoopResult<sim::StepReport> res;
    const auto fly_with = [&](auto& controller) {
      if (extra != nullptr)
        return run_closed_loop(plant, controller, *reference_, trim_.x, x0, trim_.u, o,
                               {&metrics, extra});
      return run_closed_loop(plant, controller, *reference_, trim_.x, x0, trim_.u, o, {&metrics});
    };
    switch (kind) {
      case ControllerKind::kLqr: {
        SensorNoiseDelay<const SlungLoadLqr> c(*lqr_, trim_.u, d.noise, d.delay_steps, noise_seed);
        res = fly_with(c);
        break;
      }
      case ControllerKind::kIlqr: {
        if (!plan_) throw SetupError("ilqr: no plan (the campaign was set up without it)");
        PlanController<SlungLoadIlqr> pc(trim_.u);
        pc.arm(*plan_, 0.0, cfg_.dt, cfg_.ilqr.accept_iteration_limit);
        if (cfg_.constraints.enabled) {
          rec.plan_max_constraint_violation = plan_->stats().max_constraint_violation;
          rec.plan_min_tension_n =
              plan_min_tension(cfg_.constraints.min_tension, plan_->stats().constraint_max);
        }
        SensorNoiseDelay<const PlanController<SlungLoadIlqr>> c(pc, trim_.u, d.noise,
                                                                d.delay_steps, noise_seed);
        res = fly_with(c);
        break;
      }
      case ControllerKind::kMpc: {
        // --oracle: the MPC's model told the run's drawn parameters (the trim, and so the
        // reference's hover input, stays the nominal one)
        io::ExperimentConfig told = cfg_;
        told.params = told_params(cfg_.params, d, opt_.oracle);
        const auto owner = make_mpc(told, trim_, *reference_);
        SlungLoadMpc* const mpc = &owner->mpc();
        FailureCountingMpc counted{mpc, {}};
        SensorNoiseDelay<FailureCountingMpc> c(counted, trim_.u, d.noise, d.delay_steps, noise_seed);
        res = fly_with(c);
        rec.failed_replans = mpc->stats().failed_replans;
        rec.replan_failure = counted.most_common();
        if (cfg_.constraints.enabled && mpc->stats().replans > mpc->stats().failed_replans) {
          rec.plan_max_constraint_violation = mpc->stats().plan_max_constraint_violation;
          rec.plan_min_tension_n =
              plan_min_tension(cfg_.constraints.min_tension, mpc->stats().plan_constraint_max);
        }
        const MpcStats& ms = mpc->stats();
        rec.latency_mode = cfg_.mpc.latency_mode;
        rec.replan_latency_ms_median = 1e3 * ms.latency.quantile(0.5);
        rec.replan_latency_ms_max = 1e3 * ms.latency.max;
        rec.plan_age_ms_max = 1e3 * ms.plan_age_max_s;
        rec.late_plans = static_cast<long>(ms.late_plans);
        rec.max_command_step_rad_s = ms.max_command_step;
        rec.replans = static_cast<long>(ms.replans);
        rec.constraint_extra_replans = static_cast<long>(ms.constraint_extra_replans);
        rec.tension_guard_calls = static_cast<long>(ms.tension_guard_calls);
        if (cfg_.mpc.estimate_parameters) {
          const ParameterFactors& f = mpc->disturbance_observer().parameter_factors();
          rec.payload_mass_estimate = f.payload_mass;
          rec.k_thrust_estimate = f.k_thrust;
        }
        break;
      }
    }
    const ClosedLoopMetrics& m = metrics.metrics();
    rec.status = to_string(res.status);
    rec.t_end_s = res.t_end;
    rec.rms_error_m = m.rms_error_m;
    rec.max_error_m = m.max_error_m;
    rec.final_rms_error_m = m.final_rms_error_m;
    rec.min_tension_n = plant.min_tension();
    rec.saturated_fraction = m.saturated_fraction;
    rec.fallback_steps = m.fallback_steps;
    rec.failed_steps = m.failed_steps;
    switch (res.status) {
      case ClosedLoopStatus::kCompleted:
        if (m.failed_steps > 0)
          rec.reason = "controller failed";
        else if (!(m.rms_error_m < opt_.rms_bound_m))
          rec.reason = "rms above bound";
        break;
      case ClosedLoopStatus::kPlantFailed: rec.reason = reason_of(res.plant_report); break;
      case ClosedLoopStatus::kControllerFailed: rec.reason = "controller failed"; break;
      case ClosedLoopStatus::kNonFiniteCommand: rec.reason = "non-finite command"; break;
      default: rec.reason = to_string(res.status); break;
    }
    rec.success = rec.reason.empty();
  } catch (const std::exception& e) {
    rec.success = false;
    rec.status = "exception";
    rec.reason = std::string("exception: ") + e.what();
  }
  for (std::string* f : {&rec.reason, &rec.replan_failure})
    for (char& ch : *f)
      if (ch == ',' || ch == '\n' || ch == '"') ch = ';';
  return rec;
}

nlohmann::json ranges_to_json(const PerturbationRanges& r) {
  return {{"model_error", r.enable_model_error},
          {"wind", r.enable_wind},
          {"noise", r.enable_noise},
          {"delay", r.enable_delay},
          {"rotor_lag", r.enable_rotor_lag},
          {"initial_offset", r.enable_initial_offset},
          {"payload_mass_rel", r.payload_mass_rel},
          {"rope_length_rel", r.rope_length_rel},
          {"quad_mass_rel", r.quad_mass_rel},
          {"quad_inertia_rel", r.quad_inertia_rel},
          {"k_thrust_rel", r.k_thrust_rel},
          {"k_moment_rel", r.k_moment_rel},
          {"wind_max_m_s", r.wind_max_m_s},
          {"gust_max_m_s", r.gust_max_m_s},
          {"gust_rate_min_rad_s", r.gust_rate_min},
          {"gust_rate_max_rad_s", r.gust_rate_max},
          {"drag_payload_n_s2_m2", r.drag.payload},
          {"drag_quad_n_s2_m2", r.drag.quad},
          {"noise_payload_position_m", r.noise_max.payload_position_m},
          {"noise_payload_velocity_m_s", r.noise_max.payload_velocity_m_s},
          {"noise_angle_rad", r.noise_max.angle_rad},
          {"noise_angle_rate_rad_s", r.noise_max.angle_rate_rad_s},
          {"delay_max_steps", r.delay_max_steps},
          {"rotor_tau_min_s", r.rotor_tau_min_s},
          {"rotor_tau_max_s", r.rotor_tau_max_s},
          {"offset_position_max_m", r.offset_position_max_m},
          {"offset_angle_max_rad", r.offset_angle_max_rad}};
}

PerturbationRanges ranges_from_manifest(const nlohmann::json& manifest) {
  try {
    const nlohmann::json& j = manifest.at("ranges");
    PerturbationRanges r;
    r.enable_model_error = j.at("model_error").get<bool>();
    r.enable_wind = j.at("wind").get<bool>();
    r.enable_noise = j.at("noise").get<bool>();
    r.enable_delay = j.at("delay").get<bool>();
    r.enable_rotor_lag = j.at("rotor_lag").get<bool>();
    r.enable_initial_offset = j.at("initial_offset").get<bool>();
    r.payload_mass_rel = j.at("payload_mass_rel").get<double>();
    r.rope_length_rel = j.at("rope_length_rel").get<double>();
    r.quad_mass_rel = j.at("quad_mass_rel").get<double>();
    r.quad_inertia_rel = j.at("quad_inertia_rel").get<double>();
    r.k_thrust_rel = j.at("k_thrust_rel").get<double>();
    r.k_moment_rel = j.at("k_moment_rel").get<double>();
    r.wind_max_m_s = j.at("wind_max_m_s").get<double>();
    r.gust_max_m_s = j.at("gust_max_m_s").get<double>();
    r.gust_rate_min = j.at("gust_rate_min_rad_s").get<double>();
    r.gust_rate_max = j.at("gust_rate_max_rad_s").get<double>();
    r.drag.payload = j.at("drag_payload_n_s2_m2").get<double>();
    r.drag.quad = j.at("drag_quad_n_s2_m2").get<double>();
    r.noise_max.payload_position_m = j.at("noise_payload_position_m").get<double>();
    r.noise_max.payload_velocity_m_s = j.at("noise_payload_velocity_m_s").get<double>();
    r.noise_max.angle_rad = j.at("noise_angle_rad").get<double>();
    r.noise_max.angle_rate_rad_s = j.at("noise_angle_rate_rad_s").get<double>();
    r.delay_max_steps = j.at("delay_max_steps").get<int>();
    r.rotor_tau_min_s = j.at("rotor_tau_min_s").get<double>();
    r.rotor_tau_max_s = j.at("rotor_tau_max_s").get<double>();
    r.offset_position_max_m = j.at("offset_position_max_m").get<double>();
    r.offset_angle_max_rad = j.at("offset_angle_max_rad").get<double>();
    return r;
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(std::string("campaign.json: malformed ranges: ") + e.what());
  }
}

nlohmann::json Campaign::manifest() const {
  nlohmann::json ctrl = nlohmann::json::array();
  for (ControllerKind c : opt_.controllers) ctrl.push_back(to_string(c));
  nlohmann::json oracle = nlohmann::json::array();
  for (const OracleField& f : kOracleFields)
    if (opt_.oracle.*f.flag) oracle.push_back(f.name);
  return {{"format", "slungload-campaign-1"},
          {"seed", opt_.seed},
          {"runs", opt_.runs},
          {"controllers", ctrl},
          {"reference", opt_.reference},
          {"duration_s", cfg_.duration},
          {"dt_s", cfg_.dt},
          {"rms_bound_m", opt_.rms_bound_m},
          {"ranges", ranges_to_json(opt_.ranges)},
          // the parameters the MPC's model was told (--oracle): [] for every real campaign
          {"oracle", oracle},
          {"config", io::to_json(cfg_)},
          {"shard", std::to_string(opt_.shard) + "/" + std::to_string(opt_.num_shards)},
          // the offline iLQR plan that every ilqr run flies (ilqr_plan_accepted: converged,
          // or at its iteration limit when [ilqr] accept_iteration_limit)
          {"ilqr_plan_status", plan_ ? to_string(plan_->status()) : "none"},
          {"ilqr_plan_converged", plan_ && plan_->status() == IlqrStatus::kConverged}};
}

std::vector<RunRecord> fly_all(
    const Campaign& c, const std::vector<std::pair<int, ControllerKind>>& jobs, int threads,
    const std::function<void(std::size_t, std::size_t, const RunRecord&)>& progress) {
  std::vector<RunRecord> out(jobs.size());
  std::atomic<std::size_t> next{0};
  std::size_t done = 0;
  std::mutex mu;
  const auto worker = [&] {
    for (;;) {
      const std::size_t i = next.fetch_add(1);
      if (i >= jobs.size()) return;
      out[i] = c.fly(jobs[i].first, jobs[i].second);
      std::lock_guard<std::mutex> lock(mu);
      ++done;
      if (progress) progress(done, jobs.size(), out[i]);
    }
  };
  const int n = std::max(1, std::min<int>(threads, static_cast<int>(jobs.size())));
  std::vector<std::thread> pool;
  for (int t = 1; t < n; ++t) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();
  return out;
}

// ---- summary --------------------------------------------------------------------------------

namespace {
/// Nearest-rank percentile of sorted values (p in (0, 1]): the ceil(p n)-th smallest.
double percentile(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return std::numeric_limits<double>::quiet_NaN();
  const double rank = std::ceil(p * static_cast<double>(sorted.size()));
  std::size_t i = rank < 1.0 ? 0 : static_cast<std::size_t>(rank) - 1;
  if (i >= sorted.size()) i = sorted.size() - 1;
  return sorted[i];
}

nlohmann::json percentiles(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return {{"p50", num(percentile(v, 0.5))}, {"p90", num(percentile(v, 0.9))},
          {"p99", num(percentile(v, 0.99))}, {"n", v.size()}};
}

nlohmann::json without_shard(nlohmann::json m) {
  m.erase("shard");
  return m;
}
}  // namespace

nlohmann::json summarize(const nlohmann::json& manifest, const std::vector<RunRecord>& records) {
  nlohmann::json out;
  out["campaign"] = without_shard(manifest);
  nlohmann::json per = nlohmann::json::object();
  for (const auto& name : manifest.at("controllers")) {
    ControllerKind c{};
    parse_controller(name.get<std::string>(), c);
    int n = 0, ok = 0;
    std::vector<double> rms, mx;
    std::map<std::string, int> reasons;
    // the lowest rope tension of any flight, and of a successful one (issue 20's measure of
    // how close the ropes came to slack); NaN-free: a record without one is skipped
    double min_t = std::numeric_limits<double>::infinity(), min_t_ok = min_t;
    const RunRecord* worst = nullptr;
    // worst case: a failed flight ranks above every success; among equals the larger max
    // error; ties by run index (deterministic)
    const auto worse = [](const RunRecord& a, const RunRecord& b) {
      if (a.success != b.success) return !a.success;
      const double ea = std::isfinite(a.max_error_m) ? a.max_error_m : 1e300;
      const double eb = std::isfinite(b.max_error_m) ? b.max_error_m : 1e300;
      if (ea != eb) return ea > eb;
      return a.run < b.run;
    };
    for (const RunRecord& r : records) {
      if (r.controller != c) continue;
      ++n;
      if (r.success) ++ok;
      else ++reasons[r.reason];
      if (std::isfinite(r.min_tension_n)) {
        min_t = std::min(min_t, r.min_tension_n);
        if (r.success) min_t_ok = std::min(min_t_ok, r.min_tension_n);
      }
      if (r.status == "completed") {
        rms.push_back(r.rms_error_m);
        mx.push_back(r.max_error_m);
      }
      if (worst == nullptr || worse(r, *worst)) worst = &r;
    }
    nlohmann::json j;
    j["runs"] = n;
    j["successes"] = ok;
    j["success_rate"] = n > 0 ? static_cast<double>(ok) / static_cast<double>(n) : 0.0;
    j["completed_flights"] = rms.size();
    j["rms_error_m"] = percentiles(rms);
    j["max_error_m"] = percentiles(mx);
    j["failure_reasons"] = reasons;
    j["min_tension_n"] = std::isfinite(min_t) ? nlohmann::json(min_t) : nlohmann::json(nullptr);
    j["min_tension_success_n"] =
        std::isfinite(min_t_ok) ? nlohmann::json(min_t_ok) : nlohmann::json(nullptr);
    if (worst != nullptr) j["worst"] = to_json(*worst);
    per[name.get<std::string>()] = j;
  }
  out["controllers"] = per;
  return out;
}

std::string runs_csv(const nlohmann::json& manifest, const std::vector<RunRecord>& records) {
  const PerturbationRanges ranges = ranges_from_manifest(manifest);
  std::ostringstream os;
  os << "run,run_seed,controller,success,status,reason,t_end_s,rms_error_m,max_error_m,"
        "final2s_rms_error_m,min_tension_n,saturated_fraction,fallback_steps,failed_steps,"
        "failed_replans,replan_failure,payload_mass_factor,rope1_length_factor,rope2_length_factor,"
        "quad1_mass_factor,quad2_mass_factor,quad1_inertia_factor,quad2_inertia_factor,"
        "k_thrust_factor,k_moment_factor,wind_x_m_s,wind_y_m_s,wind_speed_m_s,"
        "gust_amplitude_m_s,noise_scale,delay_steps,rotor_tau_s,offset_position_m,"
        "offset_angle_max_deg,plan_max_constraint_violation,plan_min_tension_n,latency_mode,"
        "replan_latency_ms_median,replan_latency_ms_max,plan_age_ms_max,late_plans,"
        "max_command_step_rad_s,replans,constraint_extra_replans,tension_guard_calls,"
        "payload_mass_estimate,k_thrust_estimate\n";
  char buf[64];
  const auto g = [&](double v) {
    std::snprintf(buf, sizeof buf, "%.9g", v);
    return std::string(buf);
  };
  for (const RunRecord& r : records) {
    const RunDraw d = draw_run(r.run_seed, ranges);
    os << r.run << ',' << r.run_seed << ',' << to_string(r.controller) << ','
       << (r.success ? 1 : 0) << ',' << r.status << ',' << r.reason << ',' << g(r.t_end_s) << ','
       << g(r.rms_error_m) << ',' << g(r.max_error_m) << ',' << g(r.final_rms_error_m) << ','
       << g(r.min_tension_n) << ',' << g(r.saturated_fraction) << ',' << r.fallback_steps << ','
       << r.failed_steps << ',' << r.failed_replans << ',' << r.replan_failure << ','
       << g(d.payload_mass_factor) << ','
       << g(d.rope_length_factor[0]) << ',' << g(d.rope_length_factor[1]) << ','
       << g(d.quad_mass_factor[0]) << ',' << g(d.quad_mass_factor[1]) << ','
       << g(d.quad_inertia_factor[0]) << ',' << g(d.quad_inertia_factor[1]) << ','
       << g(d.k_thrust_factor) << ',' << g(d.k_moment_factor) << ',' << g(d.wind.steady(0))
       << ',' << g(d.wind.steady(1)) << ',' << g(d.wind_speed_m_s) << ','
       << g(d.gust_amplitude_m_s) << ',' << g(d.noise_scale) << ',' << d.delay_steps << ','
       << g(d.rotor_tau_s) << ',' << g(d.offset_position_m) << ','
       << g(d.offset_angle_max_abs_rad / kDegToRad) << ',' << g(r.plan_max_constraint_violation)
       << ',' << g(r.plan_min_tension_n) << ',' << r.latency_mode << ','
       << g(r.replan_latency_ms_median) << ',' << g(r.replan_latency_ms_max) << ','
       << g(r.plan_age_ms_max) << ',' << r.late_plans << ',' << g(r.max_command_step_rad_s)
       << ',' << r.replans << ',' << r.constraint_extra_replans << ',' << r.tension_guard_calls
       << ',' << g(r.payload_mass_estimate) << ',' << g(r.k_thrust_estimate) << '\n';
  }
  return os.str();
}

void write_outputs(const std::string& dir, const nlohmann::json& manifest,
                   const std::vector<RunRecord>& records) {
  io::OutputStage out(dir);
  nlohmann::json runs = nlohmann::json::array();
  for (const RunRecord& r : records) runs.push_back(to_json(r));
  out.write("runs.csv", runs_csv(manifest, records));
  out.write("runs.json", runs.dump(1) + "\n");
  if (manifest.at("shard").get<std::string>() == "1/1")
    out.write("campaign_summary.json", summarize(manifest, records).dump(2) + "\n");
  out.write("campaign.json", manifest.dump(2) + "\n");
  out.commit();
}

// ---- merge ----------------------------------------------------------------------------------

namespace {
nlohmann::json read_json_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot be opened");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path + ": not valid JSON: " + e.what());
  }
}

}  // namespace

bool parse_shard(const std::string& s, int& k, int& n) {
  const auto slash = s.find('/');
  if (slash == std::string::npos) return false;
  try {
    std::size_t a = 0, b = 0;
    k = std::stoi(s.substr(0, slash), &a);
    n = std::stoi(s.substr(slash + 1), &b);
    return a == slash && b == s.size() - slash - 1 && n >= 1 && k >= 1 && k <= n;
  } catch (const std::exception&) {
    return false;
  }
}

void merge_shards(const std::vector<std::string>& shard_dirs, const std::string& out) {
  if (shard_dirs.empty()) throw std::runtime_error("merge: no shard folders given");
  nlohmann::json base;
  int n_shards = 0;
  std::set<int> seen_shards;
  std::vector<RunRecord> records;
  for (const std::string& dir : shard_dirs) {
    const nlohmann::json m = read_json_file(dir + "/campaign.json");
    int k = 0, n = 0;
    if (!m.contains("shard") || !m["shard"].is_string() ||
        !parse_shard(m["shard"].get<std::string>(), k, n))
      throw std::runtime_error(dir + "/campaign.json: no valid \"shard\": \"K/N\"");
    if (base.is_null()) {
      base = without_shard(m);
      n_shards = n;
    } else if (without_shard(m) != base) {
      throw std::runtime_error(dir + ": a different campaign (campaign.json differs from " +
                               shard_dirs.front() + "/campaign.json in more than the shard)");
    }
    if (n != n_shards)
      throw std::runtime_error(dir + ": shard " + m["shard"].get<std::string>() + " of " +
                               std::to_string(n) + ", others are of " + std::to_string(n_shards));
    if (!seen_shards.insert(k).second)
      throw std::runtime_error(dir + ": shard " + std::to_string(k) + " given twice");
    const nlohmann::json runs = read_json_file(dir + "/runs.json");
    if (!runs.is_array()) throw std::runtime_error(dir + "/runs.json: not an array");
    for (const auto& j : runs) {
      RunRecord r = record_from_json(j);
      if (r.run % n != k - 1)
        throw std::runtime_error(dir + "/runs.json: run " + std::to_string(r.run) +
                                 " does not belong to shard " + std::to_string(k) + "/" +
                                 std::to_string(n));
      records.push_back(std::move(r));
    }
  }
  if (static_cast<int>(seen_shards.size()) != n_shards) {
    std::string missing;
    for (int k = 1; k <= n_shards; ++k)
      if (!seen_shards.count(k)) missing += (missing.empty() ? "" : ", ") + std::to_string(k);
    throw std::runtime_error("merge: shards missing: " + missing + " of " +
                             std::to_string(n_shards));
  }
  // order: run, then the manifest's controller order (what one process writes)
  std::vector<ControllerKind> order;
  for (const auto& name : base.at("controllers")) {
    ControllerKind c{};
    if (!parse_controller(name.get<std::string>(), c))
      throw std::runtime_error("campaign.json: unknown controller " + name.dump());
    order.push_back(c);
  }
  const auto rank = [&](ControllerKind c) {
    return std::find(order.begin(), order.end(), c) - order.begin();
  };
  std::sort(records.begin(), records.end(), [&](const RunRecord& a, const RunRecord& b) {
    return a.run != b.run ? a.run < b.run : rank(a.controller) < rank(b.controller);
  });
  const int runs = base.at("runs").get<int>();
  const std::size_t expected = static_cast<std::size_t>(runs) * order.size();
  for (std::size_t i = 1; i < records.size(); ++i)
    if (records[i].run == records[i - 1].run && records[i].controller == records[i - 1].controller)
      throw std::runtime_error("merge: run " + std::to_string(records[i].run) + " (" +
                               to_string(records[i].controller) + ") appears twice");
  if (records.size() != expected)
    throw std::runtime_error("merge: " + std::to_string(records.size()) + " flights, the campaign has " +
                             std::to_string(expected) + " (" + std::to_string(runs) + " runs x " +
                             std::to_string(order.size()) + " controllers)");
  nlohmann::json manifest = base;
  manifest["shard"] = "1/1";
  write_outputs(out, manifest, records);
}

}  // namespace slungload::campaign
