#!/usr/bin/env python3
"""Figures of a campaign folder (runs.csv, campaign_summary.json) and its table in docs/robustness.md.

Usage: plot_campaign.py CAMPAIGN_DIR [--table] [--update-doc [FILE] --section NAME]
Writes CAMPAIGN_DIR/figures/error_distribution.png (the payload rms and max error of the
completed flights per controller, as empirical CDFs) and success_vs_perturbation.png (the
success rate per controller in quintile bins of each drawn perturbation). --table prints the
markdown table of campaign_summary.json; --update-doc replaces the block between
<!-- campaign-table:NAME:begin --> and <!-- campaign-table:NAME:end --> of FILE with it, by
default docs/robustness.md (the page that holds the markers). --update-readme FILE is the
same option under its old name: a README.md without the markers (scripts/campaign.sh
--update-readme passes the README) is redirected to the docs/robustness.md beside it.
"""
import argparse
import csv
import json
import os
import sys

DOC_PAGE = os.path.join("docs", "robustness.md")  # the page with the markers, from the repo root
COLORS = {"lqr": "tab:blue", "ilqr": "tab:red", "mpc": "tab:green"}
DRAWS = [("payload_mass_factor", "payload mass factor"),
         ("rope1_length_factor", "rope 1 length factor"),
         ("quad1_mass_factor", "quadrotor 1 mass factor"),
         ("k_thrust_factor", "kF factor"),
         ("wind_speed_m_s", "steady wind [m/s]"),
         ("gust_amplitude_m_s", "gust amplitude [m/s]"),
         ("noise_scale", "noise scale"),
         ("delay_steps", "delay [control periods]"),
         ("rotor_tau_s", "rotor time constant [s]"),
         ("offset_position_m", "initial position offset [m]"),
         ("offset_angle_max_deg", "largest initial angle offset [deg]")]


def table(summary):
    c = summary["campaign"]
    lines = [f"{c['runs']} runs, seed {c['seed']}, reference {c['reference']}, {c['duration_s']:g} s, "
             f"success bound rms < {c['rms_bound_m']:g} m",
             "",
             "| controller | success | rms p50 / p90 / p99 [m] | max p50 / p90 / p99 [m] | "
             "failures (reason: count) | worst run (seed) |",
             "|---|---|---|---|---|---|"]

    def f(v):
        return "-" if v is None else f"{v:.4f}"

    for name, s in summary["controllers"].items():
        r, m = s["rms_error_m"], s["max_error_m"]
        reasons = ", ".join(f"{k}: {v}" for k, v in sorted(s["failure_reasons"].items())) or "none"
        w = s.get("worst", {})
        worst = (f"run {w.get('run')} ({w.get('run_seed')}): {'ok' if w.get('success') else w.get('reason')}, "
                 f"max {f(w.get('max_error_m'))} m")
        lines.append(f"| {name} | {s['successes']}/{s['runs']} ({100 * s['success_rate']:.1f} %) | "
                     f"{f(r['p50'])} / {f(r['p90'])} / {f(r['p99'])} | {f(m['p50'])} / {f(m['p90'])} / "
                     f"{f(m['p99'])} | {reasons} | {worst} |")
    return "\n".join(lines)


def plots(d, rows, summary):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    out = os.path.join(d, "figures")
    os.makedirs(out, exist_ok=True)
    ctrls = list(summary["controllers"].keys())
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for c in ctrls:
        mine = [r for r in rows if r["controller"] == c and r["status"] == "completed"]
        for i, key in enumerate(["rms_error_m", "max_error_m"]):
            v = np.sort([float(r[key]) for r in mine])
            if len(v):
                ax[i].step(v, np.arange(1, len(v) + 1) / len(v), where="post", color=COLORS.get(c),
                           label=f"{c} ({len(v)} completed)")
    bound = summary["campaign"]["rms_bound_m"]
    ax[0].axvline(bound, color="k", ls="--", lw=0.8, label=f"bound {bound:g} m")
    for a, t in zip(ax, ["payload rms error [m]", "payload max error [m]"]):
        a.set_xscale("log")
        a.set_xlabel(t)
        a.set_ylabel("fraction of completed flights")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(f"{summary['campaign']['reference']}: error distributions")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "error_distribution.png"), dpi=120)
    plt.close(fig)

    n = len(DRAWS)
    cols = 4
    fig, axs = plt.subplots((n + cols - 1) // cols, cols, figsize=(14, 3 * ((n + cols - 1) // cols)))
    for a, (key, label) in zip(axs.flat, DRAWS):
        for c in ctrls:
            mine = [r for r in rows if r["controller"] == c]
            x = np.array([float(r[key]) for r in mine])
            ok = np.array([int(r["success"]) for r in mine])
            if len(x) == 0:
                continue
            if key == "delay_steps":
                edges = np.arange(-0.5, x.max() + 1.0, 1.0)
            else:
                edges = np.unique(np.quantile(x, np.linspace(0, 1, 6)))
            if len(edges) < 2:
                continue
            idx = np.clip(np.digitize(x, edges[1:-1]), 0, len(edges) - 2)
            centers, rates = [], []
            for b in range(len(edges) - 1):
                sel = idx == b
                if sel.any():
                    centers.append(x[sel].mean())
                    rates.append(ok[sel].mean())
            a.plot(centers, rates, "o-", color=COLORS.get(c), label=c, ms=3)
        a.set_xlabel(label, fontsize=8)
        a.set_ylim(-0.05, 1.05)
        a.grid(alpha=0.3)
    for a in list(axs.flat)[n:]:
        a.axis("off")
    axs.flat[0].set_ylabel("success rate")
    axs.flat[0].legend(fontsize=8)
    fig.suptitle(f"{summary['campaign']['reference']}: success rate against each drawn perturbation "
                 "(quintile bins)")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "success_vs_perturbation.png"), dpi=110)
    plt.close(fig)


def marked_file(path, begin, end):
    """The file whose marked table to replace: PATH itself when it has the markers; a README.md
    without them is redirected to docs/robustness.md in the same folder (the tables moved there)."""
    with open(path) as f:
        doc = f.read()
    if begin in doc and end in doc:
        return path
    page = os.path.join(os.path.dirname(os.path.abspath(path)), DOC_PAGE)
    if os.path.basename(path) == "README.md" and os.path.isfile(page):
        print(f"plot_campaign: the table is in {page}, not {path}: updating that", file=sys.stderr)
        return page
    return path


def main():
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--update-doc", "--update-readme", dest="update_doc", metavar="FILE", nargs="?",
                    const=os.path.join(here, DOC_PAGE),
                    help=f"replace the marked table of --section in FILE (default {DOC_PAGE})")
    ap.add_argument("--section", default="figure8")
    a = ap.parse_args()
    summary = json.load(open(os.path.join(a.dir, "campaign_summary.json")))
    rows = list(csv.DictReader(open(os.path.join(a.dir, "runs.csv"), newline="")))
    if not a.no_plots:
        plots(a.dir, rows, summary)
    t = table(summary)
    if a.table:
        print(t)
    if a.update_doc:
        begin, end = f"<!-- campaign-table:{a.section}:begin -->", f"<!-- campaign-table:{a.section}:end -->"
        path = marked_file(a.update_doc, begin, end)
        doc = open(path).read()
        if begin not in doc or end not in doc:
            print(f"plot_campaign: markers {begin} / {end} not found in {path}", file=sys.stderr)
            return 2
        head, rest = doc.split(begin, 1)
        _, tail = rest.split(end, 1)
        open(path, "w").write(head + begin + "\n" + t + "\n" + end + tail)
        print(f"plot_campaign: updated {path} ({a.section})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
