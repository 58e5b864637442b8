#include "soak.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "controllers.hpp"
#include "reference_factory.hpp"
#include "slungload/closed_loop/disturbance.hpp"
#include "slungload/sim/cvode_plant.hpp"

namespace slungload::campaign {

namespace {

long resident_kb() {
  std::ifstream in("/proc/self/statm");
  long size = 0, resident = 0;
  if (!(in >> size >> resident)) return -1;
  return resident * (sysconf(_SC_PAGESIZE) / 1024);
}

/// The MPC with its replan times recorded (buffer reserved before the flight) and the
/// allocations of each call counted by the probe.
struct ProbedMpc {
  SlungLoadMpc* mpc = nullptr;
  SoakProbe probe;
  std::vector<float>* replan_us = nullptr;
  ControlStatus control(double t, const VectorX& x, const VectorX& r, VectorU& u) noexcept {
    const long before = mpc->stats().replans;
    if (probe.arm != nullptr) probe.arm(true);
    const ControlStatus s = mpc->control(t, x, r, u);
    if (probe.arm != nullptr) probe.arm(false);
    if (mpc->stats().replans != before && replan_us->size() < replan_us->capacity())
      replan_us->push_back(static_cast<float>(1e6 * mpc->stats().replan_time_last_s));
    return s;
  }
};

double quantile(std::vector<float>& v, std::size_t begin, std::size_t end, double q) {
  if (end <= begin) return 0.0;
  const std::size_t n = end - begin;
  std::size_t i = begin + static_cast<std::size_t>(q * static_cast<double>(n));
  if (i >= end) i = end - 1;
  std::nth_element(v.begin() + static_cast<std::ptrdiff_t>(begin),
                   v.begin() + static_cast<std::ptrdiff_t>(i),
                   v.begin() + static_cast<std::ptrdiff_t>(end));
  return static_cast<double>(v[i]);
}

/// Cuts the run into windows (every window_steps records).
class WindowObserver final : public ClosedLoopObserver {
 public:
  WindowObserver(int window_steps, std::vector<float>& replan_us, SoakProbe probe,
                 std::vector<SoakWindow>& out, const std::function<void(const SoakWindow&)>& cb)
      : steps_(window_steps), replan_us_(replan_us), probe_(probe), out_(out), cb_(cb) {}

  bool on_step(const StepRecord& r) override {
    double e2 = 0.0;
    for (int j = 0; j < 3; ++j) {
      const double d = (*r.x)(x_pos(qi::kXP + j)) - r.ref->position(j);
      e2 += d * d;
    }
    se_ += e2;
    mx_ = std::max(mx_, std::sqrt(e2));
    ++n_;
    if (!r.final && r.status == ControlStatus::kFallback) ++fallbacks_;
    if ((r.k > 0 && r.k % steps_ == 0) || (r.final && n_ > 1)) close(r.t);
    return true;
  }

 private:
  void close(double t) {
    SoakWindow w;
    w.t_end_s = t;
    w.rms_error_m = std::sqrt(se_ / static_cast<double>(n_));
    w.max_error_m = mx_;
    const std::size_t end = replan_us_.size();
    w.replans = static_cast<int>(end - first_replan_);
    // the quantiles reorder the window's slice only; the max first
    for (std::size_t i = first_replan_; i < end; ++i)
      w.replan_us_max = std::max(w.replan_us_max, static_cast<double>(replan_us_[i]));
    w.replan_us_p99 = quantile(replan_us_, first_replan_, end, 0.99);
    w.replan_us_median = quantile(replan_us_, first_replan_, end, 0.5);
    w.fallback_steps = fallbacks_;
    const long a = probe_.count != nullptr ? probe_.count() : -1;
    w.allocations = a < 0 ? -1 : a - allocs_before_;
    allocs_before_ = a;
    w.rss_kb = resident_kb();
    if (out_.size() < out_.capacity()) out_.push_back(w);
    if (cb_) cb_(w);
    se_ = mx_ = 0.0;
    n_ = 0;
    fallbacks_ = 0;
    first_replan_ = end;
  }

  int steps_;
  std::vector<float>& replan_us_;
  SoakProbe probe_;
  std::vector<SoakWindow>& out_;
  const std::function<void(const SoakWindow&)>& cb_;
  double se_ = 0.0, mx_ = 0.0;
  long n_ = 0;
  int fallbacks_ = 0;
  std::size_t first_replan_ = 0;
  long allocs_before_ = 0;
};

}  // namespace

SoakResult run_soak(const io::ExperimentConfig& cfg_in, const SoakOptions& o, SoakProbe probe,
                    const std::function<void(const SoakWindow&)>& on_window) {
  if (!(o.duration_s > 0.0) || !(o.window_s > 0.0) || !(o.hover_s >= 0.0))
    throw io::ConfigError("soak: --duration and --window must be > 0, --hover >= 0");
  io::ExperimentConfig cfg = cfg_in;
  io::select_reference(cfg, "figure8");
  cfg.duration = std::round(o.duration_s / cfg.dt) * cfg.dt;
  io::validate(cfg);
  const trim::TrimResult trim = solve_configured_trim(cfg);
  const io::ReferenceHandle fig8 = io::make_reference(cfg);
  io::check_reference_start(*fig8, cfg);
  const HoldThenReference reference(*fig8, o.hover_s);
  const auto* f8 = dynamic_cast<const FigureEightReference*>(fig8.get());
  const double ramp = f8 != nullptr ? f8->ramp_time() : 3.0;

  const auto owner = make_mpc(cfg, trim, reference);
  SlungLoadMpc* const mpc = &owner->mpc();
  sim::PlantOptions po;
  po.rtol = cfg.plant.rtol;
  po.atol = cfg.plant.atol;
  sim::CvodePlant plant(cfg.params, po);
  WindSpec wind;
  wind.steady = Eigen::Vector3d(o.wind_m_s, 0.0, 0.0);
  wind.num_gusts = 3;
  const double rates[3] = {0.4, 1.1, 2.3};
  for (int i = 0; i < 3; ++i) {
    GustComponent& g = wind.gusts[static_cast<std::size_t>(i)];
    const double a = o.gust_m_s / 3.0;
    g.amplitude = Eigen::Vector3d(a * std::cos(1.3 * i), a * std::sin(1.3 * i), a / 3.0);
    g.angular_rate = rates[i];
    g.phase = 0.7 * i;
  }
  const WindDragField field(cfg.params, wind);
  plant.set_external_forces(&field);

  const int steps = static_cast<int>(std::lround(cfg.duration / cfg.dt));
  const int window_steps = std::max(1, static_cast<int>(std::lround(o.window_s / cfg.dt)));
  const int replans_max =
      static_cast<int>(std::ceil(cfg.duration / cfg.mpc.replan_period)) + 2;
  std::vector<float> replan_us;
  // resize, then clear: the buffers' pages are written (resident) before the flight, so the
  // resident-memory check does not see them being touched as they fill
  replan_us.resize(static_cast<std::size_t>(replans_max));
  replan_us.clear();
  SoakResult res;
  res.windows.resize(static_cast<std::size_t>(steps / window_steps + 2));
  res.windows.clear();
  ProbedMpc ctrl{mpc, probe, &replan_us};
  WindowObserver windows(window_steps, replan_us, probe, res.windows, on_window);
  ClosedLoopOptions co;
  co.duration = cfg.duration;
  co.dt = cfg.dt;
  co.stop_on_controller_failure = true;
  const auto t0 = std::chrono::steady_clock::now();
  const auto cl = run_closed_loop(plant, ctrl, reference, trim.x, trim.x, trim.u, co, {&windows});
  res.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  res.status = to_string(cl.status);
  if (cl.status == ClosedLoopStatus::kPlantFailed) res.status += ": " + cl.plant_report.message;
  res.completed = cl.ok();

  res.replans = static_cast<long>(replan_us.size());
  if (!replan_us.empty()) {
    res.replan_us_max = static_cast<double>(*std::max_element(replan_us.begin(), replan_us.end()));
    res.replan_us_p99 = quantile(replan_us, 0, replan_us.size(), 0.99);
    res.replan_us_median = quantile(replan_us, 0, replan_us.size(), 0.5);
  }
  res.allocations = probe.count != nullptr ? 0 : -1;
  for (const SoakWindow& w : res.windows)
    if (w.allocations > 0) res.allocations += w.allocations;
  if (res.windows.size() >= 2 && res.windows.front().rss_kb >= 0 && res.windows.back().rss_kb >= 0)
    res.rss_growth_kb = res.windows.back().rss_kb - res.windows.front().rss_kb;
  // drift over the figure-eight windows
  std::vector<double> fig;
  for (const SoakWindow& w : res.windows)
    if (w.t_end_s - o.window_s >= o.hover_s + ramp - 1e-9) fig.push_back(w.rms_error_m);
  if (fig.size() >= 2) {
    const std::size_t q = std::max<std::size_t>(1, fig.size() / 4);
    double first = 0.0, last = 0.0;
    for (std::size_t i = 0; i < q; ++i) {
      first += fig[i];
      last += fig[fig.size() - 1 - i];
    }
    res.drift_ratio = last / first;
  }
  if (!res.completed) res.failures.push_back("the flight did not complete: " + res.status);
  if (res.allocations > 0)
    res.failures.push_back(std::to_string(res.allocations) + " allocations inside control calls");
  if (static_cast<double>(res.rss_growth_kb) > o.max_rss_growth_kb)
    res.failures.push_back("resident memory grew by " + std::to_string(res.rss_growth_kb) + " kB");
  if (fig.size() < 2)
    res.failures.push_back("fewer than 2 figure-eight windows: no drift check (lengthen --duration)");
  else if (res.drift_ratio > o.max_drift_ratio)
    res.failures.push_back("payload error drifts: last/first quarter rms ratio " +
                           std::to_string(res.drift_ratio));
  return res;
}

std::string soak_csv(const SoakResult& r) {
  std::ostringstream os;
  os << "t_end_s,rms_error_m,max_error_m,replans,replan_us_median,replan_us_p99,replan_us_max,"
        "fallback_steps,allocations,rss_kb\n";
  char buf[256];
  for (const SoakWindow& w : r.windows) {
    std::snprintf(buf, sizeof buf, "%.6g,%.9g,%.9g,%d,%.6g,%.6g,%.6g,%d,%ld,%ld\n", w.t_end_s,
                  w.rms_error_m, w.max_error_m, w.replans, w.replan_us_median, w.replan_us_p99,
                  w.replan_us_max, w.fallback_steps, w.allocations, w.rss_kb);
    os << buf;
  }
  return os.str();
}

nlohmann::json soak_json(const SoakResult& r, const SoakOptions& o) {
  return {{"duration_s", o.duration_s},
          {"hover_s", o.hover_s},
          {"window_s", o.window_s},
          {"wind_m_s", o.wind_m_s},
          {"gust_m_s", o.gust_m_s},
          {"status", r.status},
          {"completed", r.completed},
          {"windows", r.windows.size()},
          {"replans", r.replans},
          {"replan_time_us_median", r.replan_us_median},
          {"replan_time_us_p99", r.replan_us_p99},
          {"replan_time_us_max", r.replan_us_max},
          {"allocations_in_control_calls", r.allocations},
          {"rss_growth_kb", r.rss_growth_kb},
          {"max_rss_growth_kb", o.max_rss_growth_kb},
          {"drift_ratio", r.drift_ratio},
          {"max_drift_ratio", o.max_drift_ratio},
          {"wall_time_s", r.wall_time_s},
          {"passed", r.passed()},
          {"failures", r.failures}};
}

}  // namespace slungload::campaign
