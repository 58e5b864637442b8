#!/usr/bin/env bash
# The controller on a Cortex-M7: builds the bare-metal firmware test (test/embedded: the float
# MPC with static storage flying the spiral and the figure-eight against the float model, and
# the same program in double for comparison) with arm-none-eabi-gcc, runs both under QEMU
# (mps2-an500, -icount shift=0), checks the float firmware's link for heap, operator new/delete
# and exception symbols, and writes build/embedded/embedded_report.json.
# Exits non-zero when a forbidden symbol is referenced, a run fails or diverges.
# Usage: bash scripts/embedded.sh      (EMB_JOBS=N build jobs, default: all cores)
#        bash scripts/embedded.sh --build-only    configure and build the firmware, run nothing
#        (the host build's target embedded_firmware_build does this, so that the cross build
#        runs beside the host's compilation and the ctest only runs QEMU)
set -euo pipefail
build_only=0
if [ "${1:-}" = "--build-only" ]; then
  build_only=1
elif [ $# -gt 0 ]; then
  echo "embedded.sh: unknown option '$1' (only --build-only)" >&2
  exit 2
fi
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
EMB_JOBS="${EMB_JOBS:-$(nproc)}"
# shellcheck source=embedded_lib.sh
source "$here/scripts/embedded_lib.sh"
emb_require_tools
emb_configure
emb_build
[ "$build_only" -eq 1 ] && exit 0
report="$EMB_BUILD_DIR/embedded_report.json"
rm -f "$report"
status=0
emb_log "== float firmware"
emb_run "$EMB_BUILD_DIR/slungload_firmware.elf" "$EMB_BUILD_DIR/firmware_output.txt" || status=1
float_status=$EMB_RUN_STATUS
emb_log "== double firmware (comparison)"
emb_run "$EMB_BUILD_DIR/slungload_firmware_double.elf" "$EMB_BUILD_DIR/firmware_double_output.txt" || status=1
double_status=$EMB_RUN_STATUS
forbidden="$(emb_forbidden_symbols "$EMB_BUILD_DIR/slungload_firmware.elf" | awk '{print $NF}' | sort -u | tr '\n' ' ')"
if [ -n "$forbidden" ]; then
  emb_log "FORBIDDEN symbols in the firmware: $forbidden"
  status=1
fi
sizes="$(emb_sizes "$EMB_BUILD_DIR/slungload_firmware.elf" | tail -n 1)"
python3 - "$EMB_BUILD_DIR" "$sizes" "$forbidden" "$float_status" "$double_status" "$report" <<'PY'
import json, sys
build, sizes, forbidden, fst, dst, report = sys.argv[1:7]
size = dict(kv.split("=") for kv in sizes.split())
def results(path):
    out = {}
    with open(path) as f:
        for line in f:
            p = line.split()
            if len(p) == 3 and p[0] == "result":
                out[p[1]] = float(p[2])
    return out
f = results(f"{build}/firmware_output.txt")
d = results(f"{build}/firmware_double_output.txt")
def need(r, k, what):
    if k not in r:
        sys.exit(f"embedded.sh: {what} firmware printed no '{k}' (see {build})")
    return r[k]
stack = int(need(f, "stack_bytes_max", "float"))
rep = {
    "target": "arm-none-eabi, Cortex-M7 (-mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard), "
              "QEMU mps2-an500",
    "scalar": "float",
    "text_bytes": int(size["text"]),
    "data_bytes": int(size["data"]),
    "bss_bytes": int(size["bss"]),
    "stack_bytes_max": stack,
    "stack_reserved_bytes": int(size["stack"]),
    "ram_bytes": int(size["data"]) + int(size["bss"]) + stack,
    "mpc_horizon_knots": int(need(f, "mpc_horizon_knots", "float")),
    "mpc_knot_dt_s": need(f, "mpc_knot_dt_s", "float"),
    "mpc_fine_knots": int(need(f, "mpc_fine_knots", "float")),
    "mpc_coarse_knot_dt_s": need(f, "mpc_coarse_knot_dt_s", "float"),
    "mpc_workspace_bytes": int(need(f, "mpc_workspace_bytes", "float")),
    "forbidden_symbols": forbidden.split(),
    "instructions_per_replan": int(need(f, "instructions_per_replan", "float")),
    "instructions_per_replan_max": int(need(f, "instructions_per_replan_max", "float")),
    # the cooperative MPC (issue 19): the feedback in the 1 kHz SysTick interrupt, the
    # replans in the main loop; the worst control call, the replan's latency from the
    # feedback's request to the end of its solve at 600 MHz, the plans refused as late
    "feedback_instructions_max": int(need(f, "feedback_instructions_max", "float")),
    "replan_latency_ms_at_600mhz": need(f, "replan_latency_ms_at_600mhz", "float"),
    "late_plans": int(need(f, "late_plans", "float")),
    "double_late_plans": int(need(d, "late_plans", "double")),
    "closed_loop_rms_error_m": need(f, "spiral.rms_error_m", "float"),
    "float_vs_double_rms_ratio": need(f, "spiral.rms_error_m", "float") /
                                 need(d, "spiral.rms_error_m", "double"),
    "flights": {
        scalar: {path: {k.split(".", 1)[1]: v for k, v in r.items() if k.startswith(path + ".")}
                 for path in ("spiral", "figure8")}
        for scalar, r in (("float", f), ("double", d))
    },
    "double_instructions_per_replan": int(need(d, "instructions_per_replan", "double")),
    # the fallback LQR: the host's double design stored as float constants (fallback_gain.hpp)
    "fallback_lqr": {
        "hover_rms_error_m": need(f, "fallback_lqr_hover_rms_error_m", "float"),
        "hover_max_error_m": need(f, "fallback_lqr_hover_max_error_m", "float"),
        "hover_min_tension_n": need(f, "fallback_lqr_hover_min_tension_n", "float"),
        "instructions_per_call_max": int(need(f, "fallback_lqr_instructions_max", "float")),
        "gain_bytes": int(need(f, "fallback_lqr_gain_bytes", "float")),
    },
    "firmware_exit_status": {"float": int(fst), "double": int(dst)},
}
with open(report + ".tmp", "w") as out:
    json.dump(rep, out, indent=2)
    out.write("\n")
import os
os.replace(report + ".tmp", report)
print(json.dumps({k: v for k, v in rep.items() if k != "flights"}, indent=2))
PY
if [ "$status" -ne 0 ]; then
  emb_log "FAILED (report: $report)"
  exit 1
fi
emb_log "OK: $report"
