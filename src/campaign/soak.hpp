#pragma once
// The soak run: a long closed-loop MPC flight (hover, then the figure-eight repeating) in a
// steady wind with gusts on the CVODE plant, cut into windows; per window the payload error,
// the replan times, the allocations made inside control calls and the resident memory.
//
// Checks (SoakResult::passed):
//   the flight completes (no slack rope, no controller failure, no non-finite command);
//   no allocation inside a control call (counted by the caller's probe, see SoakProbe);
//   resident memory after the last window - after the first <= max_rss_growth_kb;
//   no drift: mean window rms of the last quarter of the figure-eight windows
//     <= max_drift_ratio x the mean of the first quarter (windows that start after the hover
//     and the figure-eight's ramp).
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "config.hpp"

namespace slungload::campaign {

struct SoakOptions {
  double duration_s = 3600.0;
  double hover_s = 10.0;        ///< hold the start before the figure-eight begins
  double window_s = 60.0;
  double wind_m_s = 2.0;        ///< steady wind along +x
  double gust_m_s = 1.0;        ///< sum of the gust amplitudes (3 sinusoids, 0.4 / 1.1 / 2.3 rad/s)
  double max_rss_growth_kb = 256.0;
  double max_drift_ratio = 1.25;
};

/// Allocation counting supplied by the program (it replaces operator new): arm(true) before
/// a control call, arm(false) after; count() is the number of allocations while armed. Both
/// null: allocations are not counted (reported as -1).
struct SoakProbe {
  void (*arm)(bool) = nullptr;
  long (*count)() = nullptr;
};

struct SoakWindow {
  double t_end_s = 0.0;
  double rms_error_m = 0.0;
  double max_error_m = 0.0;
  int replans = 0;
  double replan_us_median = 0.0;
  double replan_us_p99 = 0.0;
  double replan_us_max = 0.0;
  int fallback_steps = 0;
  long allocations = 0;     ///< inside control calls during the window (-1: not counted)
  long rss_kb = 0;          ///< resident set at the window's end (/proc/self/statm; -1 if unknown)
};

struct SoakResult {
  std::vector<SoakWindow> windows;
  std::string status;              ///< the closed loop's
  bool completed = false;
  double replan_us_median = 0.0, replan_us_p99 = 0.0, replan_us_max = 0.0;
  long replans = 0;
  long allocations = 0;
  long rss_growth_kb = 0;
  double drift_ratio = 0.0;
  double wall_time_s = 0.0;
  std::vector<std::string> failures;  ///< the checks that failed (empty: passed)
  bool passed() const { return failures.empty(); }
};

/// Flies the soak (cfg: the experiment configuration; its figure-eight and [mpc] are used).
/// on_window (may be empty) is called after each window. Throws what the set-up throws.
SoakResult run_soak(const io::ExperimentConfig& cfg, const SoakOptions& options, SoakProbe probe,
                    const std::function<void(const SoakWindow&)>& on_window = {});

std::string soak_csv(const SoakResult& r);
nlohmann::json soak_json(const SoakResult& r, const SoakOptions& o);

}  // namespace slungload::campaign
