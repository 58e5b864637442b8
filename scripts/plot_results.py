#!/usr/bin/env python3
"""Figures like the paper's figures 2-9 from spiral_sim's CSV files.

Usage: plot_results.py RESULTS_DIR
Reads RESULTS_DIR/lqr.csv, ilqr.csv, mpc.csv and open_loop.csv (those present) and writes PNGs
into RESULTS_DIR/figures/.
"""
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

STYLE = {"lqr": dict(color="tab:blue", label="LQR"),
         "ilqr": dict(color="tab:red", label="iLQR"),
         "mpc": dict(color="tab:green", label="MPC"),
         "open_loop": dict(color="tab:gray", label="open loop")}


def load(path):
    with open(path, newline="") as f:
        rows = csv.reader(f)
        header = [h.split(" [")[0] for h in next(rows)]
        data = np.array([[float(v) for v in r] for r in rows])
    return {name: data[:, i] for i, name in enumerate(header)}


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: plot_results.py RESULTS_DIR")
    res = sys.argv[1]
    runs = {}
    for name in ("lqr", "ilqr", "mpc", "open_loop"):
        p = os.path.join(res, name + ".csv")
        if os.path.exists(p):
            runs[name] = load(p)
    if not runs:
        sys.exit(f"plot_results.py: no lqr.csv, ilqr.csv, mpc.csv or open_loop.csv in {res}")
    out = os.path.join(res, "figures")
    os.makedirs(out, exist_ok=True)
    written = []

    def save(fig, name):
        fig.tight_layout()
        path = os.path.join(out, name)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    any_run = next(iter(runs.values()))
    # Fig. 2: payload position vs reference
    fig, axs = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for ax, c in zip(axs, ("xP", "yP", "zP")):
        ax.plot(any_run["t"], any_run[c + "_ref"], "k--", lw=1.2, label="reference")
        for name, d in runs.items():
            ax.plot(d["t"], d[c], lw=1.0, **STYLE[name])
        ax.set_ylabel(c + " [m]")
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper left")
    axs[-1].set_xlabel("time [s]")
    fig.suptitle("Payload position (fig. 2)")
    save(fig, "fig2_payload_position.png")
    # Figs. 3-4: Euler angles of each quadrotor
    for k, fig_no in ((1, 3), (2, 4)):
        fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        for ax, a in zip(axs, ("phi", "theta", "psi")):
            for name, d in runs.items():
                ax.plot(d["t"], d[f"{a}{k}"], lw=1.0, **STYLE[name])
            ax.set_ylabel(f"{a}{k} [rad]")
            ax.grid(alpha=0.3)
        axs[0].legend(loc="upper left")
        axs[-1].set_xlabel("time [s]")
        fig.suptitle(f"Quadrotor {k} Euler angles (fig. {fig_no})")
        save(fig, f"fig{fig_no}_quad{k}_angles.png")
    # Figs. 5-6: rope angles
    for k, fig_no in ((1, 5), (2, 6)):
        fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
        for ax, a in zip(axs, ("alpha", "beta")):
            for name, d in runs.items():
                ax.plot(d["t"], d[f"{a}{k}"], lw=1.0, **STYLE[name])
            ax.set_ylabel(f"{a}{k} [rad]")
            ax.grid(alpha=0.3)
        axs[0].legend(loc="upper left")
        axs[-1].set_xlabel("time [s]")
        fig.suptitle(f"Rope {k} angles (fig. {fig_no})")
        save(fig, f"fig{fig_no}_rope{k}_angles.png")
    # Fig. 7: 3-D payload path
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(111, projection="3d")
    ax.plot(any_run["xP_ref"], any_run["yP_ref"], any_run["zP_ref"], "k--", lw=1.0,
            label="reference")
    for name, d in runs.items():
        ax.plot(d["xP"], d["yP"], d["zP"], lw=1.0, **STYLE[name])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend()
    fig.suptitle("3-D payload path (fig. 7)")
    save(fig, "fig7_payload_3d.png")
    # Figs. 8-9: 2-D projections per controller
    for name, fig_no in (("lqr", 8), ("ilqr", 9), ("mpc", 10)):
        if name not in runs:
            continue
        d = runs[name]
        fig, ax = plt.subplots(figsize=(6, 6))
        ax.plot(d["xP_ref"], d["yP_ref"], "k--", lw=1.0, label="reference")
        ax.plot(d["xP"], d["yP"], lw=1.0, **STYLE[name])
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.suptitle(f"2-D payload path, {STYLE[name]['label']} (fig. {fig_no})")
        save(fig, f"fig{fig_no}_payload_2d_{name}.png")
    # Tracking error
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for name, d in runs.items():
        e = np.sqrt((d["xP"] - d["xP_ref"]) ** 2 + (d["yP"] - d["yP_ref"]) ** 2 +
                    (d["zP"] - d["zP_ref"]) ** 2)
        ax.semilogy(d["t"], np.maximum(e, 1e-9), lw=1.0, **STYLE[name])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|payload error| [m]")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    save(fig, "tracking_error.png")
    for p in written:
        print(p)


if __name__ == "__main__":
    main()
