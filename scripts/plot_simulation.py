#!/usr/bin/env python3
"""Figures 10-13 of the paper from vbif phase-portrait run folders.

  plot_simulation.py fig10 --in A B C D --out OUT     phase portraits (arctan(sigma/v), omega)
  plot_simulation.py fig11 --in A B C D --out OUT     traces of the centre of gravity
  plot_simulation.py fig12 --in B --out OUT           time profiles and slips of orbit G
  plot_simulation.py fig13 --in C --out OUT           the same for orbit H

Each input folder is written by `vbif phase-portrait ... --orbit-t-end T`:
steady_states.json, trajectories.csv, orbit.csv (the last periods of the
attractor, found by a long simulation and a Poincare section) and run.json.
The periodic orbits drawn here are these simulated attractors (stable orbits
only), not continuation results. Colours follow the paper: green stable, red
unstable; the drifting state as an open red circle, the donut as a red dot.
Reads only these files.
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

GREEN, RED = "#2ca02c", "#d62728"


def read_csv(path):
    """CSV with a header row -> dict of column (name without unit) -> float array."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    names = [h.split(" [")[0] for h in rows[0]]
    cols = {n: [] for n in names}
    for r in rows[1:]:
        for n, v in zip(names, r):
            try:
                cols[n].append(float(v))
            except ValueError:
                cols[n].append(math.nan)  # "null": not finite (a slip at Omega = 0)
    return {n: np.array(v) for n, v in cols.items()}


def load(folder):
    run = json.load(open(os.path.join(folder, "run.json")))
    steady = json.load(open(os.path.join(folder, "steady_states.json")))["states"]
    traj = read_csv(os.path.join(folder, "trajectories.csv"))
    orbit_path = os.path.join(folder, "orbit.csv")
    orbit = read_csv(orbit_path) if os.path.exists(orbit_path) else None
    if orbit is not None:
        grid = orbit["event"] < 0  # grid rows only
        orbit = {k: v[grid] for k, v in orbit.items()}
    return run, steady, traj, orbit


def last_period(run, orbit):
    """Mask of the orbit rows in the last detected period (Poincare section)."""
    o = run.get("orbit", {})
    if not o.get("found"):
        return np.ones_like(orbit["t"], dtype=bool)
    return (orbit["t"] >= o["t_start"] - 1e-9) & (orbit["t"] <= o["t_end"] + 1e-9)


def steady_marker(ax, s, xy):
    stable = s["n_unstable"] == 0
    color = GREEN if stable else RED
    if s["type"] == "drifting":
        ax.plot(*xy, "o", mfc="none", mec=color, mew=2, ms=9, zorder=5)
    else:
        ax.plot(*xy, "o", color=color, ms=7, zorder=5)


def md_of(run):
    return run["inputs"]["Md"]


def fig10(folders, out):
    fig, axes = plt.subplots(2, 2, figsize=(10, 8.5))
    for k, (ax, folder) in enumerate(zip(axes.flat, folders)):
        run, steady, traj, orbit = load(folder)
        ids = np.unique(traj["id"])
        for i in ids:
            m = traj["id"] == i
            ax.plot(traj["beta"][m], traj["omega"][m], "k-", lw=0.6, alpha=0.7)
            ax.plot(traj["beta"][m][0], traj["omega"][m][0], "k.", ms=3)
        if orbit is not None:
            m = last_period(run, orbit)
            ax.plot(np.arctan(orbit["sigma"][m] / orbit["v"][m]), orbit["omega"][m], "-",
                    color=GREEN, lw=2.2, zorder=4)
        for s in steady:
            steady_marker(ax, s, (s["beta"], s["x"][2]))
        g = run["grid"]
        ax.set_xlim(*g["beta_range"])
        ax.set_ylim(*g["omega_range"])
        ax.set_xlabel(r"$\arctan(\sigma/v)$ [rad]")
        ax.set_ylabel(r"$\omega$ [rad/s]")
        ax.set_title(f"({'abcd'[k]}) $M_d$ = {md_of(run):g} Nm")
        # Zoomed inset around a small orbit (G at 487.7 Nm).
        if orbit is not None:
            m = last_period(run, orbit)
            b = np.arctan(orbit["sigma"][m] / orbit["v"][m])
            w = orbit["omega"][m]
            span = max(np.ptp(b) / np.ptp(g["beta_range"]), np.ptp(w) / np.ptp(g["omega_range"]))
            if span < 0.15:
                ins = ax.inset_axes([0.58, 0.06, 0.38, 0.38])
                ins.plot(b, w, "-", color=GREEN, lw=1.8)
                for s in steady:
                    steady_marker(ins, s, (s["beta"], s["x"][2]))
                for i in ids:
                    mm = traj["id"] == i
                    ins.plot(traj["beta"][mm], traj["omega"][mm], "k-", lw=0.4, alpha=0.5)
                pad_b, pad_w = 0.6 * np.ptp(b) + 1e-3, 0.6 * np.ptp(w) + 1e-3
                ins.set_xlim(b.min() - pad_b, b.max() + pad_b)
                ins.set_ylim(w.min() - pad_w, w.max() + pad_w)
                ins.tick_params(labelsize=7)
                ax.indicate_inset_zoom(ins, edgecolor="gray")
    fig.suptitle(r"Fig 10: phase portraits, $\gamma$ = 10 deg (black: simulations; green curve: "
                 "stable orbit = simulated attractor, last period)", fontsize=10)
    fig.tight_layout()
    save(fig, out, "fig10.png")


def circle_trace(x, n=400):
    """The latent trace (6) of a steady state from the origin, psi(0) = 0."""
    v, sigma, omega = x[0], x[1], x[2]
    t = np.linspace(0.0, 2.0 * math.pi / abs(omega), n)
    psi = omega * t
    # Closed form of x' = v cos psi - sigma sin psi, y' = v sin psi + sigma cos psi.
    xs = (v * np.sin(psi) + sigma * (np.cos(psi) - 1.0)) / omega
    ys = (v * (1.0 - np.cos(psi)) + sigma * np.sin(psi)) / omega
    return xs, ys


def orbit_trace(orbit):
    """The attractor's x-y trace moved so that it starts at the origin heading along x."""
    x0, y0, p0 = orbit["x"][0], orbit["y"][0], orbit["psi"][0]
    c, s = math.cos(-p0), math.sin(-p0)
    dx, dy = orbit["x"] - x0, orbit["y"] - y0
    return c * dx - s * dy, s * dx + c * dy


def fig11(folders, out):
    fig, axes = plt.subplots(2, 2, figsize=(10, 9))
    for k, (ax, folder) in enumerate(zip(axes.flat, folders)):
        run, steady, _, orbit = load(folder)
        for s in steady:
            xs, ys = circle_trace(s["x"])
            color = GREEN if s["n_unstable"] == 0 else RED
            ax.plot(xs, ys, "--" if s["type"] == "drifting" else "-", color=color, lw=1.8,
                    label=f"{s['type']} ({'stable' if s['n_unstable'] == 0 else 'unstable'})")
        if orbit is not None:
            xs, ys = orbit_trace(orbit)
            ax.plot(xs, ys, "-", color=GREEN, lw=1.0,
                    label=f"attractor, {run['orbit'].get('periods_kept', '')} periods")
        ax.plot(0, 0, "k.", ms=6)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"({'abcd'[k]}) $M_d$ = {md_of(run):g} Nm")
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(r"Fig 11: traces of the centre of gravity G, $\gamma$ = 10 deg", fontsize=10)
    fig.tight_layout()
    save(fig, out, "fig11.png")


def ellipse(tires, which):
    fz = tires["Fz_r" if which == "r" else "Fz_f"]
    c = 3.0 * tires["mu0"] * fz / (2.0 * tires["a"] ** 2)  # (18)
    th = np.linspace(0, 2 * math.pi, 400)
    return c / tires["kx"] * np.cos(th), c / tires["ky"] * np.sin(th)


def time_profiles(folder, out, name, label):
    run, _, _, orbit = load(folder)
    if orbit is None:
        sys.exit(f"{folder}: no orbit.csv (run vbif phase-portrait with --orbit-t-end)")
    o = run["orbit"]
    # Two periods ending at the last section crossing.
    t_end = o["t_end"] if o.get("found") else orbit["t"][-1]
    per = o["period_s"] if o.get("found") else 0.5 * (orbit["t"][-1] - orbit["t"][0])
    m = orbit["t"] >= t_end - 2.0 * per - 1e-9
    m &= orbit["t"] <= t_end + 1e-9
    t = orbit["t"][m] - orbit["t"][m][0]
    fig, axes = plt.subplots(3, 2, figsize=(11, 10))
    ax = axes.flat
    ax[0].plot(t, orbit["v"][m], color=GREEN)
    ax[0].set_ylabel("v [m/s]")
    ax[1].plot(t, orbit["sigma"][m], color=GREEN)
    ax[1].set_ylabel(r"$\sigma$ [m/s]")
    ax[2].plot(t, orbit["omega"][m], color=GREEN)
    ax[2].set_ylabel(r"$\omega$ [rad/s]")
    ax[3].plot(t, orbit["Sx_r"][m], label=r"$S_{x,r}$")
    ax[3].plot(t, orbit["Sx_f"][m], label=r"$S_{x,f}$")
    ax[3].set_ylabel(r"$S_x$ [-]")
    ax[4].plot(t, orbit["Sy_r"][m], label=r"$S_{y,r}$")
    ax[4].plot(t, orbit["Sy_f"][m], label=r"$S_{y,f}$")
    ax[4].set_ylabel(r"$S_y$ [-]")
    for a in ax[:5]:
        a.set_xlabel("t [s]")
        a.grid(alpha=0.3)
    for a in ax[3:5]:
        a.legend(fontsize=8)
        lim = 1.5 if name == "fig13.png" else None
        if lim:
            a.set_ylim(-lim, lim)
    tires = run["tires"]
    a = ax[5]
    for which, col in (("r", "C0"), ("f", "C1")):
        ex, ey = ellipse(tires, which)
        a.plot(ex, ey, "--", color=col, lw=1, label=f"adhesion ellipse ({'rear' if which == 'r' else 'front'})")
        a.plot(orbit[f"Sx_{which}"][m], orbit[f"Sy_{which}"][m], "-", color=col, lw=1.6,
               label=f"orbit, {'rear' if which == 'r' else 'front'}")
    a.set_xlabel(r"$S_x$ [-]")
    a.set_ylabel(r"$S_y$ [-]")
    a.set_aspect("equal", adjustable="datalim")
    rx = max(1.2 * max(ellipse(tires, w)[0].max() for w in "rf"), 0.1)
    ry = max(1.2 * max(ellipse(tires, w)[1].max() for w in "rf"), 0.1)
    if name == "fig13.png":
        rx, ry = 3 * rx, 3 * ry
    a.set_xlim(-rx, rx)
    a.set_ylim(-ry, ry)
    a.legend(fontsize=7)
    a.grid(alpha=0.3)
    for k, aa in enumerate(ax):
        aa.set_title(f"({'abcdef'[k]})", loc="left", fontsize=9)
    fig.suptitle(f"{label}: orbit at $M_d$ = {md_of(run):g} Nm, $\\gamma$ = 10 deg, period "
                 f"{o.get('period_s', float('nan')):.3f} s (simulated attractor, 2 periods)",
                 fontsize=10)
    fig.tight_layout()
    save(fig, out, name)


def save(fig, out, name):
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, name)
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)
    plt.close(fig)
    print(f"[plot] {path}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("figure", choices=["fig10", "fig11", "fig12", "fig13"])
    ap.add_argument("--in", dest="inputs", nargs="+", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    if a.figure in ("fig10", "fig11") and len(a.inputs) != 4:
        sys.exit(f"{a.figure}: need 4 run folders (54.1, 487.7, 541.5, 696.7 Nm)")
    if a.figure == "fig10":
        fig10(a.inputs, a.out)
    elif a.figure == "fig11":
        fig11(a.inputs, a.out)
    elif a.figure == "fig12":
        time_profiles(a.inputs[0], a.out, "fig12.png", "Fig 12 (orbit G)")
    else:
        time_profiles(a.inputs[0], a.out, "fig13.png", "Fig 13 (orbit H)")


if __name__ == "__main__":
    main()
