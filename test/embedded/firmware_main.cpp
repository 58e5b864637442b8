// The slungload firmware test: the MPC in the scalar SLUNGLOAD_FW_SCALAR (float by default,
// double for the comparison build) flies the spiral and the figure-eight in closed loop
// against the model (firmware_program.hpp) on a bare-metal Cortex-M7 under QEMU, and prints
// by semihosting. The float build runs the MPC as a flight stack would (issue 19): its
// feedback in the 1 kHz SysTick interrupt, its replans in the main loop (fly_cooperative);
// every flight models a 10 ms compute latency (kLatency). It prints:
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

// The float build flies cooperatively: the feedback in SysTick, the replans in main(). The
// double build (the comparison of scalars) replans inline with the same modelled latency: its
// replan (~5.9e6 instructions) and the interrupts beside it do not fit 10 ms at 600 MHz.
constexpr bool kCooperative = sizeof(Scalar) == sizeof(float);
Program g_program{kCooperative};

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

// ---- the cooperative flight: the feedback in the 1 kHz SysTick interrupt, the replans here --
TrajectorySink* g_sink = nullptr;
volatile bool g_flying = false;
volatile unsigned long long g_isr_instructions = 0;  ///< spent in feedback_tick, in all

void feedback_tick(void*) {
  if (!g_flying) return;
  const unsigned long long c0 = instructions();
  if (!g_program.tick(instructions, *g_sink)) g_flying = false;
  g_isr_instructions = g_isr_instructions + (instructions() - c0);
}

/// One flight: SysTick drives Program::tick (the MPC's control call and the simulated plant)
/// every 600 000 instructions (1 ms at 600 MHz); the main loop runs the replans as the
/// feedback requests them (replan_once: the iteration, then the publish held to the plan's
/// start). The replan's own instructions exclude the interrupts that ran inside it.
slungload::firmware::FlightResult fly_cooperative(slungload::firmware::Path path,
                                                  TrajectorySink& sink,
                                                  unsigned long long& replan_max,
                                                  unsigned long long& replan_total) {
  g_program.begin(path);
  g_sink = &sink;
  replan_max = 0;
  replan_total = 0;
  g_flying = true;
  platform_set_tick_handler(&feedback_tick, nullptr);
  auto& mpc = g_program.controller_mut();
  while (g_flying) {
    const std::int64_t before = mpc.stats().replans;
    const unsigned long long c0 = instructions();
    const unsigned long long isr0 = g_isr_instructions;
    if (!mpc.replan_once()) continue;
    const unsigned long long d = (instructions() - c0) - (g_isr_instructions - isr0);
    if (mpc.stats().replans != before) {
      replan_total += d;
      if (d > replan_max) replan_max = d;
    }
  }
  platform_set_tick_handler(nullptr, nullptr);
  return g_program.finish();
}

}  // namespace

int main() {
  platform_icount_init_1khz();  // SysTick every 1 ms of 600 MHz: the feedback's tick
  if (!g_program.ok()) {
    platform_write("firmware: MPC set-up failed\n");
    return 1;
  }
  platform_print_u64("mpc_horizon_knots", static_cast<unsigned long long>(slungload::firmware::kHorizon));
  platform_print_kv("mpc_knot_dt_s", slungload::firmware::kKnotDt);
  platform_print_u64("mpc_fine_knots", static_cast<unsigned long long>(slungload::firmware::kFineKnots));
  platform_print_kv("mpc_coarse_knot_dt_s", slungload::firmware::kCoarseKnotDt);
  platform_print_u64("mpc_workspace_bytes", g_program.controller().workspace_bytes());
  platform_print_u64("scalar_bytes", sizeof(Scalar));
  int rc = 0;
  unsigned long long max_replan = 0, total_replan = 0, feedback_max = 0;
  double latency_max = 0.0;
  std::int64_t late = 0;
  std::int64_t replans = 0;
  for (int p = 0; p < 2; ++p) {
    const auto path = static_cast<slungload::firmware::Path>(p);
    const char* name = slungload::firmware::to_string(path);
    char tag[16] = "traj ";
    for (int i = 0; name[i] != '\0' && i < 9; ++i) tag[5 + i] = name[i];
    TrajectorySink sink{tag};
    unsigned long long r_max = 0, r_total = 0;
    slungload::firmware::FlightResult r;
    if (kCooperative) {
      r = fly_cooperative(path, sink, r_max, r_total);
      r.replan_instructions_max = r_max;
      r.replan_instructions_total = r_total;
    } else {
      r = g_program.fly(path, instructions, sink);
    }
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
    platform_print_u64(key(name, "feedback_instructions_max"), r.feedback_instructions_max);
    platform_print_u64(key(name, "late_plans"), static_cast<unsigned long long>(r.late_plans));
    platform_print_kv(key(name, "replan_latency_ms_at_600mhz_max"), 1e3 * r.latency_max_s);
    platform_print_kv(key(name, "replan_latency_ms_at_600mhz_median"), 1e3 * r.latency_median_s);
    if (r.feedback_instructions_max > feedback_max) feedback_max = r.feedback_instructions_max;
    if (r.latency_max_s > latency_max) latency_max = r.latency_max_s;
    late += r.late_plans;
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
  platform_print_u64("feedback_instructions_max", feedback_max);
  platform_print_kv("replan_latency_ms_at_600mhz", 1e3 * latency_max);
  platform_print_u64("late_plans", static_cast<unsigned long long>(late));
  if (late > 0) rc = 1;  // a plan finished after its start: the cooperative budget is broken
  platform_print_u64("instructions_per_replan_max", max_replan);
  if (replans > 0)
    platform_print_u64("instructions_per_replan", total_replan / static_cast<unsigned long long>(replans));
  platform_print_u64("stack_bytes_max", platform_stack_high_water_bytes());
  return rc;
}
