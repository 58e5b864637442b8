// spiral_sim: the paper's section-4 experiment and its extensions. The payload of the
// two-quadrotor system tracks a reference (the paper's spiral by default; hover, a
// figure-eight, or a path from a CSV file) on the CVODE plant at a 1 ms control period, with
// the LQR baseline, the offline iLQR, the receding-horizon MPC, or open loop.
//
// This program is only the command line, the configuration, the output and the progress:
// the closed loop is the library's (closed_loop.hpp run_closed_loop with MetricsObserver),
// the controllers are the library's (lqr.hpp, ilqr.hpp + plan_controller.hpp).
//
// Writes <controller>.csv and <controller>_summary.json (and comparison.json for "both" and "all") into
// --out, all or nothing (io::OutputStage). Exit status: 0 ok; 2 invalid option, config value
// or input file (message naming it, no output); 1 a failure while running (slack rope,
// singular configuration, integrator error, iLQR not converged: the reason on stderr, no
// output). --no-timing leaves the wall-clock values out of the files (see strip_timing).
// The command line itself is in spiral_sim_cli.cpp (shared with the fuzz target).
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "config.hpp"
#include "controllers.hpp"
#include "csv.hpp"
#include "reference_factory.hpp"
#include "run_output.hpp"
#include "spiral_sim_cli.hpp"
#include "slungload/sim/cvode_plant.hpp"
#include "slungload/slungload.hpp"
#include "slungload/closed_loop/real_time.hpp"
#include "slungload/control/mpc_thread.hpp"
#include "slungload/trim/trim.hpp"

using namespace slungload;
using Clock = std::chrono::steady_clock;

namespace {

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

struct Setup {
  io::ExperimentConfig cfg;
  trim::TrimResult trim;
  io::ReferenceHandle reference;
  VectorX x0;  // initial state of the plant
  int steps = 0;
};

/// One closed-loop run of `controller` on the CVODE plant: metrics, trajectory, summary.
struct Flight {
  ClosedLoopMetrics metrics;
  io::TrajectoryRecorder trajectory;
  double wall_time_s = 0.0;
  bool completed = false;
  std::string status = "completed";  ///< or why the flight stopped (with --keep-going)
  double t_end = 0.0;
};

/// --keep-going: a flight that fails (slack rope, singular configuration, ...) is reported in
/// its summary with the metrics up to the failure, instead of ending the program.
bool g_keep_going = false;

/// --no-timing: the summaries leave out every value that depends on the wall clock (or the
/// process's memory high-water mark), so that two runs with the same options write identical
/// files. The list is the documented one (README, "Fuzzing and sanitizers").
bool g_no_timing = false;

void strip_timing(nlohmann::json& j) {
  if (!g_no_timing) return;
  for (const char* k : {"wall_time_s", "solve_time_s", "step_time_us_median", "step_time_us_p99",
                        "step_time_us_max", "replan_time_us_median", "replan_time_us_p99",
                        "replan_time_us_max", "deadline_misses", "peak_memory_mb",
                        "feedback_time_us_median", "feedback_time_us_p99", "feedback_time_us_max",
                        "real_time_overruns"})
    j.erase(k);
  if (j.contains("iteration_log"))
    for (auto& it : j["iteration_log"]) it.erase("time_s");
  if (j.value("latency_mode", "") == "measured")
    for (const char* k : {"replan_latency_ms_median", "replan_latency_ms_max", "plan_age_ms_max",
                          "late_plans", "latency_estimate_ms", "plans_received"})
      j.erase(k);
}

template <class Controller>
Flight fly(const std::string& name, const Setup& s, Controller& controller,
           ClosedLoopObserver* extra = nullptr) {
  sim::PlantOptions po;
  po.rtol = s.cfg.plant.rtol;
  po.atol = s.cfg.plant.atol;
  sim::CvodePlant plant(s.cfg.params, po);
  ClosedLoopOptions o;
  o.duration = s.cfg.duration;
  o.dt = s.cfg.dt;
  MetricsObserver metrics(10.0);
  Flight f;
  io::ProgressObserver progress(name, s.cfg.duration);
  const auto t0 = Clock::now();
  const auto res =
      extra != nullptr
          ? run_closed_loop(plant, controller, *s.reference, s.trim.x, s.x0, s.trim.u, o,
                            {&metrics, &f.trajectory, &progress, extra})
          : run_closed_loop(plant, controller, *s.reference, s.trim.x, s.x0, s.trim.u, o,
                            {&metrics, &f.trajectory, &progress});
  f.wall_time_s = seconds_since(t0);
  f.metrics = metrics.metrics();
  f.t_end = res.t_end;
  f.completed = res.ok();
  if (!res.ok()) {
    std::ostringstream m;
    m << to_string(res.status) << " at t = " << res.t_end << " s";
    if (res.status == ClosedLoopStatus::kPlantFailed) m << ": " << res.plant_report.message;
    if (!g_keep_going) throw RunError(name + ": " + m.str());
    f.status = m.str();
    std::fprintf(stderr, "%s: flight stopped (--keep-going): %s\n", name.c_str(), f.status.c_str());
  }
  return f;
}

/// RMS payload position error over the records with t >= t_end - window (from the rows).
double final_window_rms(const io::TrajectoryRecorder& tr, double t_end, double window) {
  double se = 0.0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < tr.num_rows(); ++i) {
    const double* r = tr.row(i);
    if (r[io::TrajectoryRecorder::kColT] < t_end - window - 1e-12) continue;
    double e2 = 0.0;
    for (int j = 0; j < 3; ++j) {
      const double d = r[io::TrajectoryRecorder::kColX + x_pos(qi::kXP + j)] -
                       r[io::TrajectoryRecorder::kColRef + j];
      e2 += d * d;
    }
    se += e2;
    ++n;
  }
  return n ? std::sqrt(se / static_cast<double>(n)) : 0.0;
}

nlohmann::json summarize(const std::string& controller, const Setup& s, const Flight& f) {
  nlohmann::json j = io::summary_json(f.metrics);
  j["final2s_rms_error_m"] = final_window_rms(f.trajectory, s.cfg.duration, 2.0);
  j["controller"] = controller;
  j["reference"] = s.reference->name();
  j["duration_s"] = s.cfg.duration;
  j["dt_s"] = s.cfg.dt;
  j["wall_time_s"] = f.wall_time_s;
  j["flight_completed"] = f.completed;
  j["flight_status"] = f.status;
  j["flight_end_s"] = f.t_end;
  j["config"] = io::to_json(s.cfg);
  return j;
}

void write_run(io::OutputStage& out, const std::string& file, const Flight& f,
               const nlohmann::json& summary) {
  f.trajectory.write_csv(out.open(file + ".csv"), 10);
  nlohmann::json j = summary;
  strip_timing(j);
  out.write(file + "_summary.json", j.dump(2) + "\n");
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
      {"fallback_steps", "fallback steps"},
      {"flight_end_s", "flight end [s]"},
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

/// Open loop: the trim input, always.
struct TrimHold {
  VectorU u_trim;
  ControlStatus control(double, const VectorX&, const VectorX&, VectorU& u) const noexcept {
    u = u_trim;
    return ControlStatus::kOk;
  }
};

nlohmann::json run_open_loop(const Setup& s, io::OutputStage& out) {
  TrimHold c{s.trim.u};
  const Flight f = fly("open-loop", s, c);
  nlohmann::json j = summarize("open-loop", s, f);
  write_run(out, "open_loop", f, j);
  return j;
}

nlohmann::json run_lqr(const Setup& s, io::OutputStage& out) {
  const std::unique_ptr<SlungLoadLqr> lqr = campaign::make_lqr(s.cfg, s.trim);
  std::fprintf(stderr, "lqr: DARE converged in %d doubling steps, relative residual %.2e\n",
               lqr->dare().iterations, lqr->dare().residual);
  const Flight f = fly("lqr", s, *lqr);
  nlohmann::json j = summarize("lqr", s, f);
  j["dare_iterations"] = lqr->dare().iterations;
  j["dare_relative_residual"] = lqr->dare().residual;
  write_run(out, "lqr", f, j);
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

using campaign::SlungLoadIlqr;

/// The offline plan of controllers.cpp (the campaign's), flown by its PlanController.
nlohmann::json run_ilqr(const Setup& s, io::OutputStage& out) {
  const DiscreteMethod method = s.cfg.ilqr.discretisation == "rk4"
                                    ? DiscreteMethod::kRk4
                                    : DiscreteMethod::kSemiImplicitEuler;
  std::fprintf(stderr, "ilqr: optimising %d knots (dt = %g s, %s discretisation, %s start)\n",
               s.steps, s.cfg.dt, to_string(method), s.cfg.ilqr.initialization.c_str());
  WarmStartResult ws;
  const std::unique_ptr<SlungLoadIlqr> solver =
      campaign::solve_ilqr_plan(s.cfg, s.trim, *s.reference, s.x0, &print_progress, &ws);
  if (s.cfg.ilqr.initialization == "lqr")
    std::fprintf(stderr, ws.ok ? "ilqr: LQR warm start: max |x - x_ref| %.3g, %d limited knots\n"
                               : "ilqr: the LQR warm start diverged (max |x - x_ref| %.3g, %d "
                                 "limited knots): started from the trim controls\n",
                 ws.max_error_inf, ws.limited_steps);
  const IlqrStatus st = solver->status();
  const IlqrSolveStats& ss = solver->stats();
  std::fprintf(stderr, "ilqr: %s after %d iterations, cost %.9e, %.2f s\n", to_string(st),
               ss.iterations, ss.final_cost, ss.solve_time_s);
  const double peak_mb = peak_rss_mb();
  PlanController<SlungLoadIlqr> plan(s.trim.u);
  if (!plan.arm(*solver, 0.0, s.cfg.dt, s.cfg.ilqr.accept_iteration_limit))  // checked there
    throw RunError(std::string("ilqr: the solve ended with '") + to_string(st) +
                   "': no plan to fly");
  const Flight f = fly("ilqr", s, plan);
  nlohmann::json j = summarize("ilqr", s, f);
  j["iterations"] = ss.iterations;
  j["solve_time_s"] = ss.solve_time_s;
  j["initial_cost"] = ss.initial_cost;
  j["final_cost"] = ss.final_cost;
  j["status"] = to_string(st);
  // the flown plan: converged, or (accept_iteration_limit) stopped at the iteration limit
  j["plan_converged"] = st == IlqrStatus::kConverged;
  j["convergence"] = to_string(ss.convergence);
  j["peak_memory_mb"] = peak_mb;
  j["solver_memory_mb"] = static_cast<double>(solver->memory_bytes()) / (1024.0 * 1024.0);
  j["discretisation"] = to_string(method);
  j["terminal_weight"] = s.cfg.ilqr.terminal_weight;
  j["initialization"] = s.cfg.ilqr.initialization;
  j["constraints_enabled"] = s.cfg.constraints.enabled;
  j["outer_updates"] = ss.outer_updates;
  j["max_constraint_violation"] = s.cfg.constraints.enabled
                                      ? nlohmann::json(ss.max_constraint_violation)
                                      : nlohmann::json(nullptr);
  j["plan_min_tension_n"] =
      s.cfg.constraints.enabled
          ? nlohmann::json(plan_min_tension(s.cfg.constraints.min_tension, ss.constraint_max))
          : nlohmann::json(nullptr);
  j["final_feedforward_norm"] =
      solver->num_iteration_stats() > 0
          ? solver->iteration(solver->num_iteration_stats() - 1).feedforward_norm
          : 0.0;
  nlohmann::json iters = nlohmann::json::array();
  for (int i = 0; i < solver->num_iteration_stats(); ++i) {
    const IlqrIterationStats& it = solver->iteration(i);
    iters.push_back({{"iteration", it.iteration}, {"cost", it.cost}, {"alpha", it.alpha},
                     {"mu", it.mu}, {"feedforward_norm", it.feedforward_norm},
                     {"accepted", it.accepted}, {"time_s", it.time_s}});
  }
  j["iteration_log"] = iters;
  write_run(out, "ilqr", f, j);
  return j;
}


// ---- MPC ------------------------------------------------------------------------------------
using campaign::SlungLoadMpc;

/// The MPC as flown by the app: records the compute time of every call that replanned (the
/// buffer is reserved before the flight; nothing allocates in the loop).
struct TimedMpc {
  SlungLoadMpc* mpc;
  std::vector<double> replan_us;
  ControlStatus control(double t, const VectorX& x, const VectorX& r, VectorU& u) noexcept {
    const long before = mpc->stats().replans;
    const ControlStatus s = mpc->control(t, x, r, u);
    if (mpc->stats().replans != before && replan_us.size() < replan_us.capacity())
      replan_us.push_back(1e6 * mpc->stats().replan_time_last_s);
    return s;
  }
};

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::size_t i = static_cast<std::size_t>(q * static_cast<double>(v.size()));
  if (i >= v.size()) i = v.size() - 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(i), v.end());
  return v[i];
}

/// The MPC of controllers.cpp (the campaign's), with its fallback LQR at the control period.
nlohmann::json run_mpc(const Setup& s, io::OutputStage& out) {
  const io::MpcSettings& ms = s.cfg.mpc;
  const DiscreteMethod method = ms.discretisation == "rk4" ? DiscreteMethod::kRk4
                                                           : DiscreteMethod::kSemiImplicitEuler;
  const auto owner = campaign::make_mpc(s.cfg, s.trim, *s.reference);
  SlungLoadMpc* const mpc = &owner->mpc();
  char grid[96] = "";
  if (ms.fine_knots > 0 && ms.fine_knots < ms.horizon)
    std::snprintf(grid, sizeof grid, " (the first %d; the rest of %g s)", ms.fine_knots,
                  ms.coarse_knot_dt);
  std::fprintf(stderr, "mpc: %d knots of %g s%s (%g s ahead, %s), replanning every %g s with %d "
               "iteration(s), %s reference, workspace %.1f kB\n", ms.horizon, ms.knot_dt, grid,
               ms.look_ahead(), to_string(method), ms.replan_period, ms.iterations,
               ms.reference_shape.c_str(), static_cast<double>(mpc->workspace_bytes()) / 1024.0);
  const bool threaded = ms.latency_mode == "measured";
  Flight f;
  RealTimePacer pacer;
  TimedMpc c{mpc, {}};
  if (threaded) {
    // the replanner on its own thread, the flight paced against the clock: the feedback's
    // call times are the flight stack's, the plans arrive after their real compute time
    std::fprintf(stderr, "mpc: measured latency: the replanner on its own thread, the %g s "
                 "flight paced against the clock\n", s.cfg.duration);
    MpcReplanThread<SlungLoadMpc> replanner(*mpc);
    if (!replanner.start()) throw RunError("mpc: the replanner thread did not start");
    f = fly("mpc", s, *mpc, &pacer);
    replanner.stop();
  } else {
    c.replan_us.reserve(static_cast<std::size_t>(s.steps) + 1);
    f = fly("mpc", s, c);
  }
  const MpcStats& st = mpc->stats();
  nlohmann::json j = summarize("mpc", s, f);
  if (threaded) {  // the compute times to a 0.1 ms bin (the histogram of MpcStats)
    j["replan_time_us_median"] = 1e6 * st.replan_time.quantile(0.5);
    j["replan_time_us_p99"] = 1e6 * st.replan_time.quantile(0.99);
    j["replan_time_us_max"] = 1e6 * st.replan_time.max;
  } else {
    j["replan_time_us_median"] = quantile(c.replan_us, 0.5);
    j["replan_time_us_p99"] = quantile(c.replan_us, 0.99);
    j["replan_time_us_max"] =
        c.replan_us.empty() ? 0.0 : *std::max_element(c.replan_us.begin(), c.replan_us.end());
  }
  // timing (issue 19): the latency model, the plans' age and the feedback's own cost (the
  // control call: inline it includes the replans, threaded it is the feedback alone)
  j["latency_mode"] = ms.latency_mode;
  j["latency_s"] = ms.latency;
  j["execution"] = to_string(mpc->options().execution);
  j["replan_latency_ms_median"] = 1e3 * st.latency.quantile(0.5);
  j["replan_latency_ms_max"] = 1e3 * st.latency.max;
  j["latency_estimate_ms"] = 1e3 * st.latency_estimate_s;
  j["plan_age_ms_max"] = 1e3 * st.plan_age_max_s;
  j["late_plans"] = st.late_plans;
  j["plans_received"] = st.plans_received;
  j["busy_skips"] = st.busy_skips;
  j["stale_requests"] = st.stale_requests;
  j["warm_start_retries"] = st.warm_start_retries;
  j["constraint_extra_iterations"] = st.constraint_extra_iterations;
  j["constraint_extra_replans"] = st.constraint_extra_replans;
  j["tension_guard_calls"] = st.tension_guard_calls;
  j["observer_gaps"] = st.observer_gaps;
  j["feedback_time_us_median"] = f.metrics.step_time_us_median;
  j["feedback_time_us_p99"] = f.metrics.step_time_us_p99;
  j["feedback_time_us_max"] = f.metrics.step_time_us_max;
  j["max_command_step_rad_s"] = st.max_command_step;
  j["interpolate_controls"] = ms.interpolate_controls;
  j["replan_blend_s"] = ms.replan_blend;
  j["real_time_overruns"] = threaded ? pacer.overruns() : 0L;
  j["replans"] = st.replans;
  j["failed_replans"] = st.failed_replans;
  j["converged_replans"] = st.converged_replans;  // the rest of the accepted: iteration limit
  j["rejected_measurements"] = st.rejected_measurements;
  j["iterations_per_replan"] =
      st.replans > 0 ? static_cast<double>(st.iterations_total) / static_cast<double>(st.replans) : 0.0;
  j["fallbacks"] = st.fallback_steps;
  j["deadline_misses"] = st.deadline_misses;
  j["horizon_knots"] = ms.horizon;
  j["knot_dt_s"] = ms.knot_dt;
  j["fine_knots"] = ms.fine_knots;
  j["coarse_knot_dt_s"] = ms.coarse_knot_dt;
  j["look_ahead_s"] = ms.look_ahead();
  j["replan_period_s"] = ms.replan_period;
  j["discretisation"] = to_string(method);
  j["reference_shape"] = ms.reference_shape;
  j["workspace_bytes"] = mpc->workspace_bytes();
  // [constraints]: the plans' largest violation and lowest rope tension (null when off; the
  // flight's lowest tension is min_tension_n)
  const bool constrained = s.cfg.constraints.enabled && st.replans > st.failed_replans;
  j["constraints_enabled"] = s.cfg.constraints.enabled;
  j["max_constraint_violation"] =
      constrained ? nlohmann::json(st.plan_max_constraint_violation) : nlohmann::json(nullptr);
  j["plan_min_tension_n"] =
      constrained
          ? nlohmann::json(plan_min_tension(s.cfg.constraints.min_tension, st.plan_constraint_max))
          : nlohmann::json(nullptr);
  write_run(out, "mpc", f, j);
  return j;
}

/// Parses and checks everything; throws io::ConfigError / trim::TrimError / io::CsvError.
Setup make_setup(const std::string& config_path, double duration, double dt,
                 const std::string& reference, const std::string& offset_spec,
                 const std::string& state_spec) {
  Setup s;
  if (!config_path.empty()) s.cfg = io::load_config(config_path);
  if (duration > 0.0) s.cfg.duration = duration;
  if (dt > 0.0) s.cfg.dt = dt;
  if (!reference.empty()) io::select_reference(s.cfg, reference);
  io::validate(s.cfg);
  s.steps = static_cast<int>(std::lround(s.cfg.duration / s.cfg.dt));
  const VectorX offset = apps::parse_offset(offset_spec);
  VectorX x_given;
  if (!state_spec.empty()) x_given = apps::parse_state(state_spec);
  s.trim = campaign::solve_configured_trim(s.cfg);
  s.reference = io::make_reference(s.cfg);
  io::check_reference_start(*s.reference, s.cfg);
  s.x0 = state_spec.empty() ? VectorX(s.trim.x + offset) : x_given;
  const StateCheck sc = check_state(s.x0);
  if (!sc.ok())
    throw io::ConfigError(std::string("initial state: ") + to_string(sc.status) + " at index " +
                          std::to_string(sc.index));
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  apps::SpiralSimOptions o;
  if (const int rc = apps::parse_spiral_sim_cli(argc, argv, o, std::cout, std::cerr); rc >= 0)
    return rc;
  g_keep_going = o.keep_going;
  g_no_timing = o.no_timing;
  const std::string& controller = o.controller;
  const std::string& out_dir = o.out_dir;

  Setup s;
  try {
    s = make_setup(o.config_path, o.duration, o.dt, o.reference, o.offset_spec, o.state_spec);
    if (o.no_constraints) s.cfg.constraints.enabled = false;
    if (!o.mpc_latency.empty()) io::set_latency(s.cfg.mpc, o.mpc_latency, "--mpc-latency");
  } catch (const io::ConfigError& e) {
    std::cerr << "spiral_sim: " << e.what() << "\n";
    return 2;
  } catch (const io::CsvError& e) {
    std::cerr << "spiral_sim: reference file: " << e.what() << "\n";
    return 2;
  } catch (const trim::TrimError& e) {
    std::cerr << "spiral_sim: no trim for the configured equilibrium: " << e.what() << "\n";
    return 2;
  } catch (const std::invalid_argument& e) {
    std::cerr << "spiral_sim: invalid value: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {  // Ipopt's std::logic_error, bad_alloc, ...
    std::cerr << "spiral_sim: set-up failed: " << e.what() << "\n";
    return 1;
  } catch (...) {
    std::cerr << "spiral_sim: set-up failed (unknown exception)\n";
    return 1;
  }

  std::fprintf(stderr,
               "trim: theta1 = %.6f rad, theta2 = %.6f rad, rotors %.3f..%.3f rad/s, tensions "
               "%.4f / %.4f N, residual %.2e; reference: %s\n",
               s.trim.x(x_pos(qi::kTheta1)), s.trim.x(x_pos(qi::kTheta2)), s.trim.u.minCoeff(),
               s.trim.u.maxCoeff(), s.trim.tensions(0), s.trim.tensions(1), s.trim.residual,
               s.reference->name());
  try {
    io::OutputStage out(out_dir);
    std::vector<nlohmann::json> sums;
    if (controller == "open-loop") sums.push_back(run_open_loop(s, out));
    const bool all = controller == "all";
    if (controller == "lqr" || controller == "both" || all) sums.push_back(run_lqr(s, out));
    if (controller == "ilqr" || controller == "both" || all) sums.push_back(run_ilqr(s, out));
    if (controller == "mpc" || all) sums.push_back(run_mpc(s, out));
    if (controller == "both" || all) {
      nlohmann::json c;
      for (const auto& j : sums) {
        nlohmann::json k = j;
        strip_timing(k);
        c[j["controller"].get<std::string>()] = k;
      }
      out.write("comparison.json", c.dump(2) + "\n");
    }
    out.commit();
    print_table(sums);
    std::fprintf(stderr, "wrote results to %s\n", out_dir.c_str());
  } catch (const std::exception& e) {
    std::cerr << "spiral_sim: " << e.what() << " (no output written)\n";
    return 1;
  } catch (...) {
    std::cerr << "spiral_sim: unknown failure (no output written)\n";
    return 1;
  }
  return 0;
}
