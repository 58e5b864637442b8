#!/usr/bin/env bash
# Tracking per unit of compute, uniform and graded knot grids (issue 21 section 2; docs/mpc.md,
# "Fewer knots for the same look-ahead"): for each (horizon, knot_dt, fine_knots,
# coarse_knot_dt) flies the 40 s spiral and 12 s of the figure-eight with spiral_sim
# --controller mpc on the CVODE plant, then writes <out>/grid_study.csv, prints the Markdown
# table (pasted into docs/mpc.md) and, with the plotting venv (bash scripts/setup.sh --plots),
# draws <out>/grid_study.png (each reference's rms against the replan median).
# The replan times are this machine's, from runs one after another on one core (taskset when
# present): compare them within one run of the script.
# Usage: bash scripts/grid_study.sh [build-dir (default build/dev)] [out-dir (default results/grid_study)]
#        GRID_CASES="H:dt:F:dtc ..." to fly other cases (F = 0: uniform)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-$here/build/dev}"
out="${2:-$here/results/grid_study}"
exe="$build/apps/spiral_sim"
[ -x "$exe" ] || { echo "grid_study.sh: $exe not found (build the apps first)" >&2; exit 1; }
mkdir -p "$out"
# host-sized horizons (1.5 s ahead), then the firmware's (25 knots) and 37 uniform knots of 40 ms
cases="${GRID_CASES:-100:0.015:0:0 50:0.03:0:0 50:0.015:25:0.045 70:0.015:40:0.03 30:0.015:15:0.085 25:0.04:0:0 25:0.04:15:0.08 37:0.04:0:0}"
pin=()
command -v taskset > /dev/null && pin=(taskset -c 1)
n=0
for c in $cases; do n=$((n + 1)); done
i=0
for c in $cases; do
  i=$((i + 1))
  IFS=: read -r H dt F dtc <<< "$c"
  name="h${H}_dt${dt}_f${F}_c${dtc}"
  printf '[mpc]\nhorizon = %s\nknot_dt = %s\nfine_knots = %s\ncoarse_knot_dt = %s\n' \
    "$H" "$dt" "$F" "$dtc" > "$out/$name.toml"
  for ref in spiral figure8; do
    echo "grid_study: [$i/$n] $name $ref" >&2
    extra=()
    [ "$ref" = figure8 ] && extra=(--reference figure8 --duration 12)
    rm -rf "$out/$name-$ref"
    "${pin[@]}" "$exe" --controller mpc --keep-going --config "$out/$name.toml" "${extra[@]}" \
      --out "$out/$name-$ref" > "$out/$name-$ref.log" 2>&1
  done
done
python3 - "$out" $cases <<'PY'
import csv, json, sys
out, cases = sys.argv[1], sys.argv[2:]
rows = []
for c in cases:
    H, dt, F, dtc = c.split(":")
    name = f"h{H}_dt{dt}_f{F}_c{dtc}"
    s = json.load(open(f"{out}/{name}-spiral/mpc_summary.json"))
    f = json.load(open(f"{out}/{name}-figure8/mpc_summary.json"))
    H, F, dt, dtc = int(H), int(F), float(dt), float(dtc)
    graded = 0 < F < H and dtc != dt
    grid = (f"{F} × {dt*1e3:g} + {H-F} × {dtc*1e3:g} ms" if graded else f"{H} × {dt*1e3:g} ms")
    rows.append(dict(grid=grid, knots=H, look_ahead_s=s["look_ahead_s"],
                     spiral_rms_m=s["rms_error_m"], spiral_final10_rms_m=s["final10s_rms_error_m"],
                     figure8_rms_m=f["rms_error_m"],
                     replan_median_us=0.5 * (s["replan_time_us_median"] + f["replan_time_us_median"]),
                     replan_p99_us=max(s["replan_time_us_p99"], f["replan_time_us_p99"]),
                     failed_replans=s["failed_replans"] + f["failed_replans"],
                     min_tension_n=min(s["min_tension_n"], f["min_tension_n"])))
with open(f"{out}/grid_study.csv", "w", newline="") as fh:
    w = csv.DictWriter(fh, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
print("| grid (knots) | ahead [s] | spiral rms / final-10-s [m] | figure-eight 12 s rms [m] | replan median / p99 [µs] | failed replans | min tension [N] |")
print("|---|---|---|---|---|---|---|")
for r in rows:
    print(f"| {r['grid']} ({r['knots']}) | {r['look_ahead_s']:g} | {r['spiral_rms_m']:.4f} / "
          f"{r['spiral_final10_rms_m']:.4f} | {r['figure8_rms_m']:.4f} | "
          f"{r['replan_median_us']:.0f} / {r['replan_p99_us']:.0f} | {r['failed_replans']} | "
          f"{r['min_tension_n']:.2f} |")
PY
py="$here/.venv/bin/python"
if [ -x "$py" ] && "$py" -c "import matplotlib" 2> /dev/null; then
  "$py" - "$out" <<'PY'
import csv, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
out = sys.argv[1]
rows = list(csv.DictReader(open(f"{out}/grid_study.csv")))
fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
for a, key, title in ((ax[0], "spiral_final10_rms_m", "spiral, final 10 s"),
                      (ax[1], "figure8_rms_m", "figure-eight, 12 s")):
    for r in rows:
        graded = "+" in r["grid"]
        a.scatter(float(r["replan_median_us"]), float(r[key]), marker="o" if graded else "s",
                  color="tab:green" if graded else "tab:blue")
        a.annotate(r["grid"], (float(r["replan_median_us"]), float(r[key])), fontsize=7,
                   xytext=(3, 3), textcoords="offset points")
    a.set_xlabel("replan median [µs]")
    a.set_ylabel("payload rms error [m]")
    a.set_title(title + " (squares uniform, circles graded)")
    a.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(f"{out}/grid_study.png", dpi=120)
print(f"grid_study: {out}/grid_study.png", file=sys.stderr)
PY
fi
