#!/usr/bin/env python3
"""Figures 14-16 of the paper from vbif maneuver run folders.

  plot_maneuver.py fig14 --in DONUT DRIFT --out OUT [--name fig14]
  plot_maneuver.py fig15 --in DIR --out OUT [--name fig15]
  plot_maneuver.py fig16 --in DIR --out OUT [--name fig16]

Each input folder is written by `vbif maneuver FILE.toml --out DIR`:
trajectory.csv (t, x, y, psi, v, sigma, omega, Omega_r, Omega_f, gamma, Md,
phase) and summary.json (the phases with their targets and controllers).
Panels as in the paper: (a) the trace of the centre of gravity G in the (x, y)
plane, (b)-(d) the states v, sigma, omega, (e)-(f) the inputs gamma and M_d;
(g), not in the paper, the wheel speeds Omega_r and Omega_f.
Colours follow the paper: a donut phase cyan, a drifting phase dark blue; the
steady state a phase aims at is drawn dashed in the same colour. Reads only
these files.
"""
import argparse
import csv
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLOURS = {"donut": "#17becf", "drifting": "#08306b", "cornering": "#2ca02c"}
OTHER = "#7f7f7f"
STATE_PANELS = [("v", "v [m/s]"), ("sigma", r"$\sigma$ [m/s]"), ("omega", r"$\omega$ [rad/s]")]


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        sys.exit(f"{path}: no data rows")
    names = rows[0]
    data = np.array([[float(v) for v in r] for r in rows[1:]])
    return {n: data[:, i] for i, n in enumerate(names)}


def load(folder):
    for f in ("trajectory.csv", "summary.json"):
        if not os.path.exists(os.path.join(folder, f)):
            sys.exit(f"{folder}: no {f} (written by vbif maneuver --out {folder})")
    traj = read_csv(os.path.join(folder, "trajectory.csv"))
    summary = json.load(open(os.path.join(folder, "summary.json")))
    return traj, summary


def phase_colour(phase):
    return COLOURS.get(phase.get("target", {}).get("type", ""), OTHER)


def phase_label(phase):
    tgt = phase.get("target", {})
    g = tgt.get("gamma")
    txt = phase.get("name", f"phase {phase.get('index', '?')}")
    if g is not None:
        txt += f" ($\\gamma^*$ = {math.degrees(g):.3g}°)"
    if phase.get("converged"):
        txt += f", converged after {phase['t_converge']:.1f} s"
    else:
        txt += ", not converged"
    return txt


def plot_run(axes, traj, summary, colour_override=None, label_prefix=""):
    """Draws one maneuver into the six panels, each phase in its colour."""
    phases = summary["phases"]
    ph = traj["phase"].astype(int)
    for p in phases:
        k = p["index"]
        m = ph == k
        if not m.any():
            continue
        # Join each phase to the next row so that the curves have no gaps.
        idx = np.nonzero(m)[0]
        sl = slice(idx[0], min(idx[-1] + 2, len(ph)))
        c = colour_override or phase_colour(p)
        lab = label_prefix + phase_label(p)
        axes[0].plot(traj["x"][sl], traj["y"][sl], "-", color=c, lw=1.2, label=lab)
        t = traj["t"][sl]
        for ax, (key, _) in zip(axes[1:4], STATE_PANELS):
            ax.plot(t, traj[key][sl], "-", color=c, lw=1.2)
            st = p.get("target", {}).get("state", {})
            if key in st:
                ax.plot([t[0], t[-1]], [st[key], st[key]], "--", color=c, lw=0.8, alpha=0.8)
        axes[4].plot(t, np.degrees(traj["gamma"][sl]), "-", color=c, lw=1.0)
        axes[5].plot(t, traj["Md"][sl], "-", color=c, lw=1.0)
        axes[6].plot(t, traj["Omega_r"][sl], "-", color=c, lw=1.0)
        axes[6].plot(t, traj["Omega_f"][sl], ":", color=c, lw=1.0)
        for ax in axes[1:]:
            if p["t_start"] > traj["t"][0]:
                ax.axvline(p["t_start"], color="gray", ls=":", lw=0.8)
    axes[0].plot(traj["x"][0], traj["y"][0], "k.", ms=6)


def make_axes():
    fig = plt.figure(figsize=(13, 8))
    gs = fig.add_gridspec(3, 3)
    ax_xy = fig.add_subplot(gs[:, 0])
    axes = [ax_xy] + [fig.add_subplot(gs[i, j]) for j in (1, 2) for i in range(3)]
    # axes: a, then b, c, d (column 2), e, f, g (column 3)
    return fig, axes


def finish(fig, axes, title, out, name):
    ax_xy = axes[0]
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.set_title("(a) trace of G")
    ax_xy.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.08))
    for ax, (_, ylab), letter in zip(axes[1:4], STATE_PANELS, "bcd"):
        ax.set_ylabel(ylab)
        ax.set_title(f"({letter})", fontsize=9, loc="left")
    axes[4].set_ylabel(r"$\gamma$ [deg]")
    axes[4].set_title("(e)", fontsize=9, loc="left")
    axes[5].set_ylabel(r"$M_d$ [Nm]")
    axes[5].set_title("(f)", fontsize=9, loc="left")
    axes[6].set_ylabel(r"$\Omega_r$ (solid), $\Omega_f$ (dotted) [rad/s]", fontsize=8)
    axes[6].set_title("(g) wheel speeds", fontsize=9, loc="left")
    for ax in axes[1:]:
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, name + ".png")
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=130)
    os.replace(tmp, path)
    plt.close(fig)
    print(f"[plot] wrote {path}")


def gains_text(summary):
    src = {p["controller"]["source"] for p in summary["phases"]}
    return "published gains (41)" if src == {"explicit"} else (
        "computed LQR gains" if src == {"lqr"} else "mixed gains")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("figure", choices=["fig14", "fig15", "fig16"])
    ap.add_argument("--in", dest="inputs", nargs="+", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--name", help="output file name without .png (default: the figure)")
    a = ap.parse_args()
    name = a.name or a.figure
    fig, axes = make_axes()
    if a.figure == "fig14":
        if len(a.inputs) != 2:
            sys.exit("fig14: --in DONUT DRIFT (two maneuver folders)")
        runs = [load(d) for d in a.inputs]
        for (traj, summary), colour in zip(runs, (COLOURS["donut"], COLOURS["drifting"])):
            plot_run(axes, traj, summary, colour_override=colour)
        title = ("Fig 14: from standstill, the donut controller (cyan) and the drifting "
                 f"controller (dark blue), {gains_text(runs[0][1])}")
    else:
        if len(a.inputs) != 1:
            sys.exit(f"{a.figure}: --in DIR (one maneuver folder)")
        traj, summary = load(a.inputs[0])
        plot_run(axes, traj, summary)
        what = ("donut D, then at 40 s the counter-clockwise drifting controller"
                if a.figure == "fig15" else
                "figure eights: CCW donut, CW donut (30 s), CCW drift (62.5 s), CW drift (95 s)")
        title = f"{'Fig 15' if a.figure == 'fig15' else 'Fig 16'}: {what}, {gains_text(summary)}"
    finish(fig, axes, title, a.out, name)


if __name__ == "__main__":
    main()
