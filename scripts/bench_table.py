#!/usr/bin/env python3
"""Builds the benchmark table of docs/benchmarks.md from the Google Benchmark JSON of scripts/bench.sh.

Usage: python3 scripts/bench_table.py [--results build/bench/results] [--update [FILE]]

Reads <results>/*.json (the default build: -O3, no -march) and, when present,
<results>/native/*.json (NATIVE=1: -march=native). Prints the Markdown table; with --update
it replaces the text between the markers
    <!-- bench-table:begin -->  and  <!-- bench-table:end -->
of FILE, by default docs/benchmarks.md (the page that holds them). A README.md without the
markers (scripts/bench.sh --update-readme passes the README) is redirected to the
docs/benchmarks.md beside it. Exit 2 when the markers are missing, 1 when a listed benchmark
is absent from the default results, so a stale or partial run cannot produce a table.
"""
import argparse
import glob
import json
import os
import sys

BEGIN, END = "<!-- bench-table:begin -->", "<!-- bench-table:end -->"
DOC_PAGE = os.path.join("docs", "benchmarks.md")  # the page with the markers, from the repo root
UNIT_TO_US = {"ns": 1e-3, "us": 1.0, "ms": 1e3, "s": 1e6}

# (label, benchmark name, value: "time" (real time) or a counter, display unit, target or None)
# target: (comparison value in the display unit, text[, the -march=native column's value]);
# a target missed is shown with its distance (measured / target)
ROWS = [
    ("M (`mass_matrix`)", "BM_MassMatrix", "time", "us", None),
    ("f (`forcing`)", "BM_Forcing", "time", "us", None),
    ("q̈ (`accelerations`)", "BM_Accelerations", "time", "us", None),
    ("continuous Jacobians (closed form)", "BM_ContinuousJacobians", "time", "us", None),
    ("discrete linearisation, semi-implicit Euler (closed-form Jacobian)",
     "BM_DiscreteLinearize/semi_implicit_euler", "time", "us", (4.0, "≤ 4 µs")),
    ("discrete linearisation, RK4 (autodiff)", "BM_DiscreteLinearize/rk4", "time", "us", None),
    ("DARE 26×8 (structured doubling + PBH checks)", "BM_Dare/with_pbh_checks", "time", "ms",
     (2.0, "≤ 2 ms")),
    ("LQR control step", "BM_LqrControl", "time", "us", None),
    ("iLQR backward pass per knot, without linearisation (structured)", "BM_BackwardPass/1000",
     "us_per_knot", "us", (8.0, "≤ 8 µs, ≤ 5 µs native (issue 21)", 5.0)),
    ("iLQR backward pass per knot, with linearisation", "BM_BackwardPassWithLinearize/1000",
     "us_per_knot", "us", None),
    ("iLQR backward pass per knot, dense [A B]ᵀP[A B] (comparison)", "BM_BackwardPassDense/1000",
     "us_per_knot", "us", None),
    ("iLQR forward pass per knot", "BM_ForwardPass/1000", "us_per_knot", "us", None),
    ("one iLQR iteration, 100 knots", "BM_Iteration/100", "time", "ms", None),
    ("one iLQR iteration, 1 000 knots", "BM_Iteration/1000", "time", "ms", None),
    ("one iLQR iteration, 40 000 knots", "BM_Iteration/40000", "time", "ms", None),
    ("whole 40 s, 40 000-knot spiral optimisation to convergence", "BM_Spiral40s", "time", "s",
     (2.5, "≤ 2.5 s (issue 21)")),
    ("  its iterations", "BM_Spiral40s", "iterations", "", None),
    ("  iLQR memory per knot (arrays + linearisation cache)", "BM_Spiral40s", "bytes_per_knot",
     "B", None),
    ("  solver memory at 40 000 knots", "BM_Spiral40s", "solver_MB", "MB", None),
    ("MPC replan (100 knots, 1 iteration), median", "BM_MpcReplan/100",
     "replan_us_median", "us", (800.0, "≤ 0.8 ms (issue 21)")),
    ("MPC replan, p99", "BM_MpcReplan/100", "replan_us_p99", "us",
     (1500.0, "≤ 1.5 ms")),
    ("MPC replan, max", "BM_MpcReplan/100", "replan_us_max", "us", None),
    ("MPC workspace (object + solver + three plans)", "BM_MpcReplan/100",
     "workspace_bytes", "kB", None),
    ("MPC feedback call (kExternal, no replan in it), median", "BM_MpcFeedback/100",
     "feedback_us_median", "us", None),
    ("MPC feedback call, p99", "BM_MpcFeedback/100", "feedback_us_p99", "us", (5.0, "≤ 5 us")),
    ("MPC feedback call, max", "BM_MpcFeedback/100", "feedback_us_max", "us", (50.0, "≤ 50 us")),
    ("CVODE plant per simulated second (Adams, 1 ms ZOH)", "BM_Plant/method:0/hint:1/adjac:1",
     "time", "ms", None),
    ("40 s closed-loop LQR spiral on the CVODE plant", "BM_LqrSpiralClosedLoop/40000",
     "time", "s", (1.0, "≤ 1 s")),
]


def load(folder):
    out, context = {}, None
    for path in sorted(glob.glob(os.path.join(folder, "*.json"))):
        with open(path) as f:
            text = f.read()
        if not text.strip():
            # a suite whose every benchmark a --benchmark_filter left out writes an empty file
            print(f"bench_table: {path} is empty (no benchmark of that suite ran)", file=sys.stderr)
            continue
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            print(f"bench_table: {path} is not benchmark JSON ({e}): skipped", file=sys.stderr)
            continue
        context = context or data.get("context")
        for b in data.get("benchmarks", []):
            if b.get("run_type", "iteration") != "iteration" or "error_occurred" in b:
                continue
            out[b["name"]] = b
            out.setdefault(short_name(b["name"]), b)
    return out, context


def short_name(name):
    """The benchmark's name without the run options Google Benchmark appends
    (iterations:N, real_time, manual_time), so a row need not repeat them."""
    parts = [p for p in name.split("/")
             if not p.startswith("iterations:") and p not in ("real_time", "manual_time")]
    return "/".join(parts)


def value(b, what, unit):
    if what == "time":
        us = b["real_time"] * UNIT_TO_US[b["time_unit"]]
        return {"us": us, "ms": us / 1e3, "s": us / 1e6}[unit]
    v = float(b[what])
    if unit == "kB":
        return v / 1e3
    return v


def fmt(v, unit):
    if v is None:
        return "–"
    digits = 3 if abs(v) < 10 else (1 if abs(v) < 1000 else 0)
    txt = f"{v:,.{digits}f}".replace(",", " ")
    names = {"us": "µs", "": "", "B": "B", "MB": "MB", "kB": "kB", "ms": "ms", "s": "s"}
    return f"{txt} {names[unit]}".strip()


def table(default, native):
    lines = ["| what | measured (-O3) | -march=native | target | |", "|---|---|---|---|---|"]
    missing = []
    for label, name, what, unit, target in ROWS:
        b = default.get(name)
        if b is None:
            if name not in missing:
                missing.append(name)
            continue
        v = value(b, what, unit)
        nb = native.get(name)
        nv = value(nb, what, unit) if nb is not None else None
        verdict = ""
        if target is not None and len(target) > 2:  # a target for each column
            parts = []
            for col, val, tv in (("-O3", v, target[0]), ("native", nv, target[2])):
                if val is None:
                    continue
                parts.append(f"{col} met" if val <= tv else f"{col} **missed** by {val / tv:.2f}×")
            verdict = ", ".join(parts)
        elif target is not None:
            verdict = "met" if v <= target[0] else f"**missed** by {v / target[0]:.2f}×"
            if nv is not None and v > target[0] and nv <= target[0]:
                verdict = "met with -march=native"
        lines.append(f"| {label} | {fmt(v, unit)} | {fmt(nv, unit)} | "
                     f"{target[1] if target else '–'} | {verdict} |")
    return "\n".join(lines), missing


def marked_file(path):
    """The file whose marked table to replace: PATH itself when it has the markers; a README.md
    without them is redirected to docs/benchmarks.md in the same folder (the table moved there)."""
    with open(path) as f:
        doc = f.read()
    if BEGIN in doc and END in doc:
        return path
    page = os.path.join(os.path.dirname(os.path.abspath(path)), DOC_PAGE)
    if os.path.basename(path) == "README.md" and os.path.isfile(page):
        print(f"bench_table: the table is in {page}, not {path}: updating that", file=sys.stderr)
        return page
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ap.add_argument("--results", default=os.path.join(here, "build", "bench", "results"))
    ap.add_argument("--update", metavar="FILE", nargs="?", const=os.path.join(here, DOC_PAGE),
                    help=f"replace the marked table in FILE (default {DOC_PAGE})")
    ap.add_argument("--partial", action="store_true",
                    help="print the rows the results have (a filtered run) and name the others; "
                         "not with --update, whose table needs every row")
    a = ap.parse_args()
    if a.partial and a.update:
        print("bench_table: --partial cannot --update (the table needs every row)", file=sys.stderr)
        return 2
    default, ctx = load(a.results)
    native, _ = load(os.path.join(a.results, "native"))
    if not default:
        print(f"bench_table: no benchmark JSON in {a.results} (run bash scripts/bench.sh)",
              file=sys.stderr)
        return 1
    text, missing = table(default, native)
    if missing and not a.partial:
        print("bench_table: missing from the results: " + ", ".join(missing), file=sys.stderr)
        return 1
    if missing:
        print("bench_table: not in this (filtered) run: " + ", ".join(missing), file=sys.stderr)
    host = ""
    if ctx:
        host = (f"\n\nMeasured {ctx.get('date', '?')} on {ctx.get('host_name', '?')} "
                f"({ctx.get('num_cpus', '?')} CPUs at {ctx.get('mhz_per_cpu', '?')} MHz, "
                f"load average {', '.join(f'{x:.2f}' for x in ctx.get('load_avg', []))}).")
    body = text + host
    if not a.update:
        print(body)
        return 0
    a.update = marked_file(a.update)
    with open(a.update) as f:
        doc = f.read()
    if BEGIN not in doc or END not in doc:
        print(f"bench_table: markers {BEGIN} / {END} not found in {a.update}", file=sys.stderr)
        return 2
    head, rest = doc.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    tmp = a.update + ".tmp"
    with open(tmp, "w") as f:
        f.write(head + BEGIN + "\n" + body + "\n" + END + tail)
    os.replace(tmp, a.update)
    print(f"bench_table: updated {a.update}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
