// The slungload firmware test: the MPC in the scalar SLUNGLOAD_FW_SCALAR (float by default,
// double for the comparison build) flies the spiral and the figure-eight in closed loop
// against the model (firmware_program.hpp) on a bare-metal Cortex-M7 under QEMU, and prints
// by semihosting:
//   traj <path> t xP yP zP xP_ref yP_ref zP_ref      every 10 ms of each flight
//   result <key> <value>                              per flight and for the program
// Exit code 0; 1 when a flight diverged or set-up failed (scripts/embedded.sh reads both).
// The program object (with the MPC's whole workspace) is a global: .bss, no heap.
#include <chrono>
#include <ratio>

#include "firmware_program.hpp"
#include "platform.hpp"

#ifndef SLUNGLOAD_FW_SCALAR
#define SLUNGLOAD_FW_SCALAR float
#endif

namespace {

/// The MPC's clock on the target: QEMU's instruction count (-icount shift=0) at a nominal
/// 600 MHz, one instruction a cycle (a proxy: a Cortex-M7 is dual-issue).
struct InstructionClock {
  using rep = long long;
  using period = std::ratio<1, 600000000>;
  using duration = std::chrono::duration<rep, period>;
  using time_point = std::chrono::time_point<InstructionClock>;
  static constexpr bool is_steady = true;
  static time_point now() noexcept {
    return time_point(duration(static_cast<rep>(platform_instructions())));
  }
};

using Scalar = SLUNGLOAD_FW_SCALAR;
using Program = slungload::firmware::Program<Scalar, InstructionClock>;

Program g_program;

char g_key[64];

const char* key(const char* path, const char* what) {
  std::size_t n = 0;
  for (const char* p = path; *p != '\0' && n + 1 < sizeof g_key; ++p) g_key[n++] = *p;
  if (n + 1 < sizeof g_key) g_key[n++] = '.';
  for (const char* p = what; *p != '\0' && n + 1 < sizeof g_key; ++p) g_key[n++] = *p;
  g_key[n] = '\0';
  return g_key;
}

struct TrajectorySink {
  const char* tag;
  void operator()(int /*step*/, const double* row, int n) const { platform_print_row(tag, row, n); }
};

unsigned long long instructions() { return platform_instructions(); }

}  // namespace

int main() {
  platform_icount_init();
  if (!g_program.ok()) {
    platform_write("firmware: MPC set-up failed\n");
    return 1;
  }
  platform_print_u64("mpc_horizon_knots", static_cast<unsigned long long>(slungload::firmware::kHorizon));
  platform_print_kv("mpc_knot_dt_s", slungload::firmware::kKnotDt);
  platform_print_u64("mpc_workspace_bytes", g_program.controller().workspace_bytes());
  platform_print_u64("scalar_bytes", sizeof(Scalar));
  int rc = 0;
  unsigned long long max_replan = 0, total_replan = 0;
  std::int64_t replans = 0;
  for (int p = 0; p < 2; ++p) {
    const auto path = static_cast<slungload::firmware::Path>(p);
    const char* name = slungload::firmware::to_string(path);
    char tag[16] = "traj ";
    for (int i = 0; name[i] != '\0' && i < 9; ++i) tag[5 + i] = name[i];
    TrajectorySink sink{tag};
    const slungload::firmware::FlightResult r = g_program.fly(path, instructions, sink);
    platform_print_kv(key(name, "rms_error_m"), r.rms_error_m);
    platform_print_kv(key(name, "max_error_m"), r.max_error_m);
    platform_print_kv(key(name, "min_tension_n"), r.min_tension_n);
    platform_print_u64(key(name, "steps"), static_cast<unsigned long long>(r.steps));
    platform_print_u64(key(name, "replans"), static_cast<unsigned long long>(r.replans));
    platform_print_u64(key(name, "failed_replans"), static_cast<unsigned long long>(r.failed_replans));
    platform_print_u64(key(name, "fallback_steps"), static_cast<unsigned long long>(r.fallback_steps));
    platform_print_u64(key(name, "replan_instructions_max"), r.replan_instructions_max);
    platform_print_u64(key(name, "diverged"), r.diverged ? 1u : 0u);
    platform_print_kv(key(name, "max_constraint_violation"), r.max_constraint_violation);
    if (r.replans > 0)
      platform_print_u64(key(name, "replan_instructions_mean"),
                         r.replan_instructions_total / static_cast<unsigned long long>(r.replans));
    if (r.replan_instructions_max > max_replan) max_replan = r.replan_instructions_max;
    total_replan += r.replan_instructions_total;
    replans += r.replans;
    if (r.diverged) rc = 1;
  }
  // the fallback LQR (the host's double design stored as float constants) holding the hover
  unsigned long long lqr_call_max = 0;
  const slungload::firmware::FlightResult fb = g_program.fly_fallback(instructions, lqr_call_max);
  platform_print_kv("fallback_lqr_hover_rms_error_m", fb.rms_error_m);
  platform_print_kv("fallback_lqr_hover_max_error_m", fb.max_error_m);
  platform_print_kv("fallback_lqr_hover_min_tension_n", fb.min_tension_n);
  platform_print_u64("fallback_lqr_instructions_max", lqr_call_max);
  platform_print_u64("fallback_lqr_gain_bytes", sizeof(slungload::firmware::kFallbackGain));
  if (fb.diverged || fb.fallback_steps > 0) rc = 1;
  platform_print_u64("instructions_per_replan_max", max_replan);
  if (replans > 0)
    platform_print_u64("instructions_per_replan", total_replan / static_cast<unsigned long long>(replans));
  platform_print_u64("stack_bytes_max", platform_stack_high_water_bytes());
  return rc;
}
