// The firmware's program (firmware_program.hpp) on the host, in float, for the firmware
// horizon study (scripts/firmware_grid_study.sh compiles it once per horizon with
// SLUNGLOAD_FW_HORIZON, SLUNGLOAD_FW_KNOT_MS, SLUNGLOAD_FW_FINE_KNOTS, SLUNGLOAD_FW_COARSE_MS):
// the 5 s flights of the spiral and the figure-eight, one line each. The target flies the
// same program to within 1e-5 m of this host float run (test_embedded,
// FirmwareOnCortexM7.TrajectoryMatchesTheHostFloatRun), so its tracking is the firmware's.
#include <chrono>
#include <cstdio>
#include <memory>

#include "firmware_program.hpp"

namespace {
struct NoRows {
  void operator()(int, const double*, int) const {}
};
}  // namespace

int main() {
  using namespace slungload;
  using Program = firmware::Program<float, std::chrono::steady_clock>;
  auto prog = std::make_unique<Program>();
  if (!prog->ok()) {
    std::fprintf(stderr, "horizon_study: the program's set-up failed\n");
    return 1;
  }
  NoRows rows;
  const auto zero = [] { return 0ull; };
  int status = 0;
  for (int i = 0; i < 2; ++i) {
    const auto path = static_cast<firmware::Path>(i);
    const firmware::FlightResult r = prog->fly(path, zero, rows);
    std::printf("%s %d %d %d %d rms %.5f max %.5f min_tension %.3f failed %lld diverged %d\n",
                firmware::to_string(path), firmware::kHorizon, SLUNGLOAD_FW_KNOT_MS,
                firmware::kFineKnots, SLUNGLOAD_FW_COARSE_MS, r.rms_error_m, r.max_error_m,
                r.min_tension_n, static_cast<long long>(r.failed_replans),
                r.diverged ? 1 : 0);
    if (r.diverged) status = 1;
  }
  return status;
}
