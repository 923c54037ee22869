#!/usr/bin/python3
"""Bifurcation diagrams of branches of steady states from `vbif continue` run folders.

  plot_branches.py fig8 --in out/paper/fig8 --out out/paper
  plot_branches.py fig3 --in out/paper/fig3 --out out/paper
  plot_branches.py fig9a --in out/paper/fig9a --out out/paper

fig8: Figure 8 of the paper. Reads the run folders gamma_5, gamma_10, gamma_15 (the
cornering/donut and drifting branches) and gamma_-5, gamma_-10, gamma_-15 (their
drifting branches only, drawn in a lighter red on the sigma and omega panels; by
symmetry their v coincides with that of the positive steering), each written by

  vbif continue --model 5dof --gamma-deg G --vary Md --from 1 --to 900 --out DIR/gamma_G

and renders fig8_branches.png: rows gamma = 5, 10, 15 deg, columns v, sigma, omega
against Md. From each folder it reads run.json (the branch list and gamma),
branch-<k>.csv (one row per point, in branch order) and special_points.json.

Plot code (DESIGN, "Data and outputs"): green stable (solid, thick), red unstable
(thin), dashed drifting (omega * gamma < 0), teal pentagon fold (LP), olive star
Hopf (HB), navy square singular point (SING, the branch escapes to infinity: drawn
on the omega panel at the extrapolated asymptote, where omega -> 0; a dotted
vertical line at the asymptote on the v and sigma panels), short gray dashed tick
nonsmooth event (NSM). Stability comes from the per-point `stable` column; each
maximal run of equal stability and state type is one line, joined to the next run
at their shared point. The points A-E of the paper (Section 4.3) are marked on the
gamma = 10 deg row.

fig3: Figure 3 of the paper, the traditional 2.5-DoF model at gamma = 10 deg. Reads one
run folder written by

  vbif continue --model 2.5dof --gamma-deg 10 --vary v --from 0.5 --to 30 --out DIR

(run.json, branch-<k>.csv, special_points.json) and DIR/steady_v6.3.json, the output of
`vbif steady --model 2.5dof --gamma-deg 10 --v 6.3 --json`, and renders
fig3_traditional.png: (a) sigma and (b) omega against v (as in the paper, which uses the
lateral velocity and yaw rate there), with the v = 6.3 m/s line dotted blue and the fold
as a teal pentagon (the paper's blue triangle; DESIGN's fold marker); (c) the five states
A-E at v = 6.3 m/s in the plane of sideslip angle arctan(sigma/v) [deg] and omega (green
dot stable, red dots donuts, red circles drifting; the letters by type in order of
|sigma|, the type of equilibrium from the eigenvalues; no trajectories, which are not
exported); (d) the circles traced by G for A, B, C, of radius sqrt(v^2 + sigma^2)/|omega|,
counterclockwise for omega > 0.

fig9a: Figure 9(a) of the paper, the stability diagram of the cornering/donut steady state
of the 5-DoF model. Reads one folder written by

  vbif hopf-curve --model 5dof --gamma-deg-range 3:20 --out DIR

(hopf_curve.csv, special_points.json, run.json) and renders fig9a_hopf_curve.png: the Hopf
curve in the (Md, gamma [deg]) plane in gold, solid where supercritical (l1 < 0) and dashed
where subcritical (l1 > 0), the generalized Hopf point (GH) as a black dot, light green
shading on the stable side (smaller Md) and light red on the unstable side, and the dashed
segments gamma = 5, 10, 15 deg along which the paper continues the periodic orbits.

Exits 1 with a one-line message on stderr when an input is missing or malformed.
"""
import argparse
import csv
import json
import math
import os
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

# Colours of the plot code.
GREEN = "#1a9641"
RED = "#d7191c"
LIGHT_RED = "#f4a3a0"
TEAL = "teal"
OLIVE = "olive"
NAVY = "navy"
GRAY = "0.45"

FIG8_GAMMAS = (5, 10, 15)
FIG8_MD = (0.0, 900.0)
# Axis ranges: the branches escape to infinity (v, sigma) at the singular points.
FIG8_YLIM = {"v": (0.0, 25.0), "sigma": (-10.0, 12.0), "omega": (-1.5, 1.5)}
FIG8_COLUMNS = [
    ("v", r"$v$ [m/s]"),
    ("sigma", r"$\sigma$ [m/s]"),
    ("omega", r"$\omega$ [rad/s]"),
]
# The states A-E at gamma = 10 deg (Section 4.3): (label, Md [N m], drifting?, pick).
# Where a branch has several states at one Md (folds), "low" takes the one of smallest
# |omega| (cornering), "high" the one of largest |omega| (donut side).
FIG8_POINTS = [
    ("A", 54.1, False, "low"),
    ("E", 487.7, False, "low"),
    ("B", 541.5, False, "high"),
    ("D", 696.7, False, "high"),
    ("C", 696.7, True, "high"),
]
FIG8_POINTS_GAMMA = 10
# Label offsets (points) and alignment, by label or (label, quantity): clear of the
# fold and Hopf markers that crowd E and B.
LABEL_OFFSETS = {
    "A": (0, 5, "center", "bottom"),
    "E": (-5, 4, "right", "bottom"),
    "B": (5, -4, "left", "top"),
    ("B", "omega"): (-4, 5, "right", "bottom"),
    "C": (5, 3, "left", "bottom"),
    "D": (5, 3, "left", "bottom"),
}

STATE_COLUMNS = ("v", "sigma", "omega")


class InputError(Exception):
    pass


# --- reading -------------------------------------------------------------------


def _finite(x, what):
    try:
        x = float(x)
    except (TypeError, ValueError):
        raise InputError(f"{what}: not a number ({x!r})") from None
    if not math.isfinite(x):
        raise InputError(f"{what}: not finite ({x!r})")
    return x


def read_json(path):
    if not os.path.isfile(path):
        raise InputError(f"{path}: missing")
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: cannot read JSON ({e})") from None


def read_csv_rows(path, needed):
    """The data rows of a vbif CSV and the column index of each name in needed.
    Header names carry their unit in brackets ("Md [N m]"), which is dropped."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: missing")
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise InputError(f"{path}: cannot read CSV ({e})") from None
    if not rows:
        raise InputError(f"{path}: empty")
    header = [h.split("[")[0].strip() for h in rows[0]]
    index = {}
    for name in needed:
        if name not in header:
            raise InputError(f"{path}: no column {name!r}")
        index[name] = header.index(name)
    body = rows[1:]
    if len(body) < 2:
        raise InputError(f"{path}: fewer than 2 points")
    for line_no, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise InputError(f"{path}:{line_no}: {len(row)} fields, header has {len(header)}")
    return body, index


def read_branch_csv(path, param="Md"):
    """The columns <param>, v, sigma, omega (float arrays), stable (bool array), type (list)."""
    numeric = tuple(dict.fromkeys((param,) + STATE_COLUMNS))
    needed = numeric + ("stable", "type")
    body, index = read_csv_rows(path, needed)
    out = {name: [] for name in needed}
    for line_no, row in enumerate(body, start=2):
        for name in numeric:
            out[name].append(_finite(row[index[name]], f"{path}:{line_no}: {name}"))
        s = row[index["stable"]].strip()
        if s not in ("0", "1"):
            raise InputError(f"{path}:{line_no}: stable is {s!r}, not 0 or 1")
        out["stable"].append(s == "1")
        out["type"].append(row[index["type"]].strip())
    data = {name: np.asarray(out[name], dtype=float) for name in numeric}
    data["stable"] = np.asarray(out["stable"], dtype=bool)
    data["type"] = out["type"]
    return data


def read_run(folder, gamma_deg, param="Md"):
    """A run folder of `vbif continue --vary <param>`: gamma [rad], the branches {k: data}
    and the special points (each with <param> and the state v, sigma, omega)."""
    if not os.path.isdir(folder):
        raise InputError(f"{folder}: missing run folder")
    run = read_json(os.path.join(folder, "run.json"))
    try:
        gamma = _finite(run["inputs"]["gamma_rad"], f"{folder}/run.json: inputs.gamma_rad")
        ks = [int(b["branch"]) for b in run["branches"]]
        vary = run["inputs"].get("vary", param)
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"{folder}/run.json: malformed ({e!r})") from None
    if not math.isclose(gamma, math.radians(gamma_deg), rel_tol=1e-9, abs_tol=1e-12):
        raise InputError(f"{folder}/run.json: gamma is {math.degrees(gamma):g} deg, "
                         f"expected {gamma_deg:g} deg")
    if vary != param:
        raise InputError(f"{folder}/run.json: varies {vary!r}, expected {param!r}")
    if not ks:
        raise InputError(f"{folder}/run.json: no branches")
    branches = {k: read_branch_csv(os.path.join(folder, f"branch-{k}.csv"), param) for k in ks}
    sp_path = os.path.join(folder, "special_points.json")
    raw = read_json(sp_path)
    if not isinstance(raw, list):
        raise InputError(f"{sp_path}: not an array")
    points = []
    for i, p in enumerate(raw):
        try:
            k = int(p["branch"])
            kind = str(p["type"])
            md = _finite(p["params"][param], f"{sp_path}[{i}]: params.{param}")
            state = {q: _finite(p["state"][q], f"{sp_path}[{i}]: state.{q}")
                     for q in STATE_COLUMNS if q != param}
            data = p.get("data") or {}
            if not isinstance(data, dict):
                raise TypeError("data is not an object")
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"{sp_path}[{i}]: malformed ({e!r})") from None
        if k not in branches:
            raise InputError(f"{sp_path}[{i}]: branch {k} is not in run.json")
        pt = {"branch": k, "type": kind, param: md, **state}
        if kind == "SING":
            if "asymptote" not in data:
                raise InputError(f"{sp_path}[{i}]: SING point without data.asymptote")
            pt["asymptote"] = _finite(data["asymptote"], f"{sp_path}[{i}]: data.asymptote")
        points.append(pt)
    return {"folder": folder, "model": run.get("model"), "gamma": gamma, "branches": branches,
            "points": points}


# --- drawing -------------------------------------------------------------------


def runs(stable, drifting):
    """Maximal runs [i0, i1] of equal (stable, drifting), each ending on the first point
    of the next run so that consecutive runs share a point."""
    key = list(zip(stable.tolist(), drifting.tolist()))
    n = len(key)
    out = []
    i0 = 0
    for i in range(1, n + 1):
        if i == n or key[i] != key[i0]:
            out.append((i0, min(i, n - 1), key[i0]))
            i0 = i
    return out


def is_drifting(omega, gamma):
    return omega * gamma < 0


def draw_branch(axes, b, gamma, quantities, negative=False, x="Md"):
    drifting = is_drifting(b["omega"], gamma)
    for i0, i1, (stable, drift) in runs(b["stable"], drifting):
        if negative and not drift:
            continue
        sl = slice(i0, i1 + 1)
        if negative:
            style = dict(color=LIGHT_RED, lw=1.1, zorder=2)
        elif stable:
            style = dict(color=GREEN, lw=2.4, zorder=4)
        else:
            style = dict(color=RED, lw=1.1, zorder=3)
        style["ls"] = (0, (5, 2.5)) if drift else "-"
        for ax, q in zip(axes, quantities):
            ax.plot(b[x][sl], b[q][sl], solid_capstyle="butt", dash_capstyle="butt", **style)


def draw_special(axes, quantities, run, negative=False, x="Md"):
    gamma = run["gamma"]
    for p in run["points"]:
        drift = is_drifting(p["omega"], gamma)
        if negative and not drift:
            continue
        for ax, q in zip(axes, quantities):
            kind = p["type"]
            if kind == "LP":
                ax.plot(p[x], p[q], ls="none", marker="p", ms=7.5, mfc=TEAL, mec="k",
                        mew=0.5, zorder=6)
            elif kind == "HB":
                ax.plot(p[x], p[q], ls="none", marker="*", ms=11, mfc=OLIVE, mec="k",
                        mew=0.5, zorder=6)
            elif kind == "NSM":
                lo, hi = ax.get_ylim()
                dy = 0.035 * (hi - lo)
                ax.plot([p[x]] * 2, [p[q] - dy, p[q] + dy], color=GRAY, lw=0.9,
                        ls=(0, (2, 1.5)), zorder=5)
            elif kind == "SING":
                if q == "omega":
                    ax.plot(p["asymptote"], 0.0, ls="none", marker="s", ms=6.5, mfc=NAVY,
                            mec="k", mew=0.5, zorder=6)
                else:
                    ax.axvline(p["asymptote"], color=NAVY, lw=0.7, ls=":", zorder=1)


def interpolate_at(b, md, mask):
    """States of the branch where Md crosses md, on segments whose two ends satisfy mask."""
    x = b["Md"] - md
    out = []
    for i in range(len(x) - 1):
        if not (mask[i] and mask[i + 1]):
            continue
        if x[i] == 0 or x[i] * x[i + 1] < 0:
            t = 0.0 if x[i] == 0 else x[i] / (x[i] - x[i + 1])
            out.append({q: b[q][i] + t * (b[q][i + 1] - b[q][i]) for q in ("v", "sigma", "omega")})
    if x[-1] == 0 and mask[-1]:
        out.append({q: b[q][-1] for q in ("v", "sigma", "omega")})
    return out


def draw_points(axes, quantities, run):
    gamma = run["gamma"]
    for label, md, want_drift, pick in FIG8_POINTS:
        cands = []
        for b in run["branches"].values():
            mask = is_drifting(b["omega"], gamma) == want_drift
            cands += interpolate_at(b, md, mask)
        if not cands:
            continue
        key = lambda s: abs(s["omega"])  # noqa: E731
        s = min(cands, key=key) if pick == "low" else max(cands, key=key)
        for ax, q in zip(axes, quantities):
            lo, hi = ax.get_ylim()
            if not lo <= s[q] <= hi:
                continue
            ax.plot(md, s[q], ls="none", marker="o", ms=3.8, mfc="k", mec="w", mew=0.5, zorder=7)
            dx, dy, ha, va = LABEL_OFFSETS.get((label, q), LABEL_OFFSETS.get(label, (0, 5, "center", "bottom")))
            ax.annotate(label, (md, s[q]), xytext=(dx, dy), textcoords="offset points",
                        ha=ha, va=va, fontsize=9, fontweight="bold", zorder=8)


def legend_handles():
    return [
        Line2D([], [], color=GREEN, lw=2.4, label="stable"),
        Line2D([], [], color=RED, lw=1.1, label="unstable"),
        Line2D([], [], color=RED, lw=1.1, ls=(0, (5, 2.5)), label=r"drifting ($\omega\gamma<0$)"),
        Line2D([], [], color=LIGHT_RED, lw=1.1, ls=(0, (5, 2.5)), label=r"drifting, $-\gamma$"),
        Line2D([], [], ls="none", marker="p", ms=7.5, mfc=TEAL, mec="k", mew=0.5, label="fold (LP)"),
        Line2D([], [], ls="none", marker="*", ms=11, mfc=OLIVE, mec="k", mew=0.5, label="Hopf (HB)"),
        Line2D([], [], ls="none", marker="s", ms=6.5, mfc=NAVY, mec="k", mew=0.5,
               label="singular point (SING)"),
        Line2D([], [], color=NAVY, lw=0.7, ls=":", label="asymptote"),
        Line2D([], [], color=GRAY, lw=0.9, ls=(0, (2, 1.5)), label="nonsmooth (NSM)"),
        Line2D([], [], ls="none", marker="o", ms=3.8, mfc="k", mec="w", mew=0.5, label="states A–E (Sec. 4.3)"),
    ]


def save_atomic(fig, path, dpi):
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, format="png", dpi=dpi)
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; outputs are ordinary files
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def fig8(in_dir, out_dir):
    pos = {g: read_run(os.path.join(in_dir, f"gamma_{g}"), g) for g in FIG8_GAMMAS}
    neg = {g: read_run(os.path.join(in_dir, f"gamma_{-g}"), -g) for g in FIG8_GAMMAS}

    fig, axs = plt.subplots(3, 3, figsize=(13, 10.5), sharex=True)
    quantities = [q for q, _ in FIG8_COLUMNS]
    for r, g in enumerate(FIG8_GAMMAS):
        row = axs[r]
        for c, (q, label) in enumerate(FIG8_COLUMNS):
            ax = row[c]
            ax.set_xlim(*FIG8_MD)
            ax.set_ylim(*FIG8_YLIM[q])
            ax.set_ylabel(label)
            ax.grid(True, lw=0.3, color="0.85")
            ax.axhline(0.0, color="0.6", lw=0.5, zorder=0)
            ax.text(0.015, 0.975, f"({'abcdefghi'[3 * r + c]})", transform=ax.transAxes,
                    ha="left", va="top", fontsize=10, fontweight="bold")
            if r == 2:
                ax.set_xlabel(r"$M_d$ [N m]")
        # Negative steering: drifting branches only, sigma and omega panels.
        for b in neg[g]["branches"].values():
            draw_branch(row[1:], b, neg[g]["gamma"], quantities[1:], negative=True)
        draw_special(row[1:], quantities[1:], neg[g], negative=True)
        for b in pos[g]["branches"].values():
            draw_branch(row, b, pos[g]["gamma"], quantities)
        draw_special(row, quantities, pos[g])
        if g == FIG8_POINTS_GAMMA:
            draw_points(row, quantities, pos[g])
        row[0].annotate(rf"$\gamma = {g}^\circ$", xy=(0, 0.5), xycoords="axes fraction",
                        xytext=(-52, 0), textcoords="offset points", ha="right", va="center",
                        rotation=90, fontsize=12, fontweight="bold")
    fig.suptitle(r"Fig 8: steady states of the 5-DoF model against the driving torque $M_d$", y=0.995)
    fig.tight_layout(rect=(0.03, 0.06, 1, 0.98))
    fig.legend(handles=legend_handles(), loc="lower center", ncol=5, fontsize=9, frameon=False,
               bbox_to_anchor=(0.5, 0.0))
    os.makedirs(out_dir, exist_ok=True)
    out = os.path.join(out_dir, "fig8_branches.png")
    save_atomic(fig, out, dpi=130)
    plt.close(fig)
    return out

# --- Figure 3: the traditional 2.5-DoF model -------------------------------------

FIG3_GAMMA = 10
FIG3_V = (0.0, 30.0)
# Axis ranges of (a), (b): the donut and drifting branches reach |omega| ~ 12 rad/s and
# |sigma| ~ 12 m/s as v -> 0 (turning radius -> 0); the window keeps the v = 6.3 m/s states
# and the fold legible.
FIG3_YLIM = {"sigma": (-12.0, 24.0), "omega": (-2.0, 2.0)}
FIG3_COLUMNS = [("sigma", r"$\sigma$ [m/s]"), ("omega", r"$\omega$ [rad/s]")]
# Letters of the paper (Section 2.2) by state type, in order of increasing |sigma|.
FIG3_LETTERS = {"cornering": "A", "donut": "BD", "drifting": "CE"}
BLUE = "#1f4fd8"
# Letters on (a), (b): B and D (C and E) have nearly equal omega, so D and E go right.
FIG3_LABEL_RIGHT = {("D", "omega"), ("E", "omega")}
FIG3_STATE_TYPES = ("cornering", "donut", "drifting")


def read_steady(path, gamma):
    """`vbif steady --model 2.5dof --json`: v [m/s] and the states (sigma, omega, type,
    eigenvalues, n_unstable), each with a letter A-E as in the paper."""
    raw = read_json(path)
    try:
        model = str(raw["model"])
        g = _finite(raw["inputs"]["gamma_rad"], f"{path}: inputs.gamma_rad")
        v = _finite(raw["inputs"]["v_mps"], f"{path}: inputs.v_mps")
        states = []
        for i, st in enumerate(raw["states"]):
            kind = str(st["type"])
            if kind not in FIG3_STATE_TYPES:
                raise InputError(f"{path}: states[{i}]: unknown type {kind!r}")
            eig = [complex(_finite(e[0], f"{path}: states[{i}].eigenvalues"),
                           _finite(e[1], f"{path}: states[{i}].eigenvalues"))
                   for e in st["eigenvalues"]]
            if len(eig) != 2:
                raise InputError(f"{path}: states[{i}]: {len(eig)} eigenvalues, expected 2")
            states.append({
                "sigma": _finite(st["sigma"], f"{path}: states[{i}].sigma"),
                "omega": _finite(st["omega"], f"{path}: states[{i}].omega"),
                "type": kind, "eigenvalues": eig, "n_unstable": int(st["n_unstable"]),
            })
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise InputError(f"{path}: malformed ({e!r})") from None
    if model != "2.5dof":
        raise InputError(f"{path}: model is {model!r}, expected '2.5dof'")
    if not math.isclose(g, gamma, rel_tol=1e-9, abs_tol=1e-12):
        raise InputError(f"{path}: gamma is {math.degrees(g):g} deg, run has {math.degrees(gamma):g} deg")
    if v <= 0:
        raise InputError(f"{path}: v is {v:g} m/s, not positive")
    if not states:
        raise InputError(f"{path}: no steady states")
    for kind, letters in FIG3_LETTERS.items():
        group = sorted((s for s in states if s["type"] == kind), key=lambda s: abs(s["sigma"]))
        for s, letter in zip(group, letters):
            s["label"] = letter
    for s in states:
        s["kind"] = classify(s["eigenvalues"])
        s["sideslip"] = math.degrees(math.atan(s["sigma"] / v))
    return {"v": v, "states": sorted(states, key=lambda s: s.get("label", "~"))}


def classify(eig):
    """The type of a planar equilibrium from its two eigenvalues."""
    re = sorted(e.real for e in eig)
    if any(abs(e.imag) > 1e-12 for e in eig):
        return "stable focus" if re[1] < 0 else "unstable focus" if re[0] > 0 else "center"
    if re[1] < 0:
        return "stable node"
    if re[0] > 0:
        return "unstable node"
    return "saddle"


def state_marker(s):
    """Green dot (stable), red dot (unstable donut/cornering), red circle (drifting)."""
    color = GREEN if s["n_unstable"] == 0 else RED
    if s["type"] == "drifting":
        return dict(marker="o", mfc="white", mec=color, mew=1.6)
    return dict(marker="o", mfc=color, mec="k", mew=0.5)


def trace(s, v, n=400):
    """The circle traced by G for a steady state, starting at the origin with the body
    x axis along the world x axis: radius sqrt(v^2 + sigma^2) / |omega|, counterclockwise
    for omega > 0 (last three equations of (1))."""
    speed = math.hypot(v, s["sigma"])
    beta = math.atan2(s["sigma"], v)
    t = np.linspace(0.0, 2 * math.pi / abs(s["omega"]), n)
    w = s["omega"]
    x = speed / w * (np.sin(w * t + beta) - math.sin(beta))
    y = speed / w * (np.cos(beta) - np.cos(w * t + beta))
    return x, y, speed / abs(w)


def fig3_legend_handles():
    return [
        Line2D([], [], color=GREEN, lw=2.4, label="stable (cornering)"),
        Line2D([], [], color=RED, lw=1.1, label="unstable (donut)"),
        Line2D([], [], color=RED, lw=1.1, ls=(0, (5, 2.5)), label=r"drifting ($\omega\gamma<0$)"),
        Line2D([], [], ls="none", marker="p", ms=7.5, mfc=TEAL, mec="k", mew=0.5, label="fold (LP)"),
        Line2D([], [], color=GRAY, lw=0.9, ls=(0, (2, 1.5)), label="nonsmooth (NSM, rear saturation)"),
        Line2D([], [], color=BLUE, lw=1.0, ls=":", label=r"$v = 6.3$ m/s"),
        Line2D([], [], ls="none", ms=6, label="stable state", **state_marker({"n_unstable": 0, "type": "cornering"})),
        Line2D([], [], ls="none", ms=6, label="donut state", **state_marker({"n_unstable": 1, "type": "donut"})),
        Line2D([], [], ls="none", ms=6, label="drifting state", **state_marker({"n_unstable": 1, "type": "drifting"})),
    ]


def fig3(in_dir, out_dir, steady_path=None):
    run = read_run(in_dir, FIG3_GAMMA, param="v")
    if run["model"] != "2.5dof":
        raise InputError(f"{in_dir}/run.json: model is {run['model']!r}, expected '2.5dof'")
    steady_path = steady_path or os.path.join(in_dir, "steady_v6.3.json")
    steady = read_steady(steady_path, run["gamma"])
    v0 = steady["v"]
    if not math.isclose(v0, 6.3, abs_tol=1e-9):
        raise InputError(f"{steady_path}: v is {v0:g} m/s, expected 6.3 m/s")

    fig, axs = plt.subplots(2, 2, figsize=(11.5, 9.2))
    (ax_s, ax_w), (ax_c, ax_d) = axs
    branch_axes = [ax_s, ax_w]
    quantities = [q for q, _ in FIG3_COLUMNS]
    for ax, (q, label) in zip(branch_axes, FIG3_COLUMNS):
        ax.set_xlim(*FIG3_V)
        ax.set_ylim(*FIG3_YLIM[q])
        ax.set_xlabel(r"$v$ [m/s]")
        ax.set_ylabel(label)
        ax.axhline(0.0, color="0.6", lw=0.5, zorder=0)
        ax.axvline(v0, color=BLUE, lw=1.0, ls=":", zorder=1)
    for b in run["branches"].values():
        draw_branch(branch_axes, b, run["gamma"], quantities, x="v")
    draw_special(branch_axes, quantities, run, x="v")
    for s in steady["states"]:
        for ax, q in zip(branch_axes, quantities):
            ax.plot(v0, s[q], ls="none", ms=4.5, zorder=7, **state_marker(s))
            if "label" in s:
                right = (s["label"], q) in FIG3_LABEL_RIGHT
                ax.annotate(s["label"], (v0, s[q]), xytext=(5 if right else -5, 0),
                            textcoords="offset points", ha="left" if right else "right",
                            va="center", fontsize=9, fontweight="bold", zorder=8)
    folds = [p for p in run["points"] if p["type"] == "LP"]
    for p in folds:
        ax_w.annotate(f"fold\n$v = {p['v']:.2f}$ m/s", (p["v"], p["omega"]), xytext=(8, 14),
                      textcoords="offset points", ha="left", va="bottom", fontsize=8.5, color=TEAL)

    # (c) The steady states in the plane of sideslip angle and yaw rate at v = 6.3 m/s.
    for s in steady["states"]:
        ax_c.plot(s["sideslip"], s["omega"], ls="none", ms=9, zorder=5, **state_marker(s))
        if "label" in s:
            ax_c.annotate(s["label"], (s["sideslip"], s["omega"]), xytext=(0, 8),
                          textcoords="offset points", ha="center", va="bottom", fontsize=10,
                          fontweight="bold")
        ax_c.annotate(s["kind"], (s["sideslip"], s["omega"]), xytext=(0, -9),
                      textcoords="offset points", ha="center", va="top", fontsize=8.5)
    ax_c.axhline(0.0, color="0.6", lw=0.5, zorder=0)
    ax_c.axvline(0.0, color="0.6", lw=0.5, zorder=0)
    xs = [s["sideslip"] for s in steady["states"]]
    ws = [s["omega"] for s in steady["states"]]
    pad_x = 0.12 * (max(xs) - min(xs) or 1.0)
    pad_w = 0.25 * (max(ws) - min(ws) or 1.0)
    ax_c.set_xlim(min(xs) - pad_x, max(xs) + pad_x)
    ax_c.set_ylim(min(ws) - pad_w, max(ws) + pad_w)
    ax_c.set_xlabel(r"sideslip angle $\arctan(\sigma/v)$ [deg]")
    ax_c.set_ylabel(r"$\omega$ [rad/s]")
    ax_c.set_title(rf"steady states at $v = {v0:g}$ m/s (no trajectories drawn)", fontsize=9.5)

    # (d) Traces of G for A, B, C (D and E: very large tire slip, not drawn in the paper).
    lo = np.array([0.0, 0.0])
    hi = np.array([0.0, 0.0])
    for s in steady["states"]:
        if s.get("label") not in ("A", "B", "C"):
            continue
        x, y, radius = trace(s, v0)
        color = GREEN if s["n_unstable"] == 0 else RED
        ls = (0, (5, 2.5)) if s["type"] == "drifting" else "-"
        ax_d.plot(x, y, color=color, lw=2.0 if color == GREEN else 1.4, ls=ls, zorder=3,
                  label=f"{s['label']}: $R = {radius:.2f}$ m, "
                        f"{'counterclockwise' if s['omega'] > 0 else 'clockwise'}")
        # Direction of travel: an arrow a quarter turn after the start.
        i = len(x) // 4
        ax_d.annotate("", xy=(x[i + 1], y[i + 1]), xytext=(x[i - 1], y[i - 1]),
                      arrowprops=dict(arrowstyle="-|>", color=color, lw=1.2, mutation_scale=14))
        # The letter just inside the point farthest from the start.
        j = int(np.argmax(x * x + y * y))
        ax_d.annotate(s["label"], (x[j], y[j]), xytext=(0, -6 if y[j] > 0 else 6),
                      textcoords="offset points", ha="center", va="top" if y[j] > 0 else "bottom",
                      fontsize=9, fontweight="bold")
        lo = np.minimum(lo, [x.min(), y.min()])
        hi = np.maximum(hi, [x.max(), y.max()])
    ax_d.plot(0, 0, ls="none", marker="o", ms=4, mfc="k", mec="k", zorder=6)
    ax_d.set_xlabel(r"$x_G$ [m]")
    ax_d.set_ylabel(r"$y_G$ [m]")
    ax_d.legend(loc="lower left", fontsize=8, frameon=True)
    ax_d.set_title("traces of G (start at the origin, heading along x)", fontsize=9.5)

    for ax, letter in zip([ax_s, ax_w, ax_c, ax_d], "abcd"):
        ax.grid(True, lw=0.3, color="0.85")
        ax.text(0.015, 0.975, f"({letter})", transform=ax.transAxes, ha="left", va="top",
                fontsize=10, fontweight="bold")
    fig.suptitle(rf"Fig 3: traditional 2.5-DoF single track model, $\gamma = {FIG3_GAMMA}^\circ$",
                 y=0.995)
    fig.tight_layout(rect=(0, 0.07, 1, 0.98))
    # (d) at equal scale filling its box, with room below the circles for the legend.
    span = hi - lo
    y0, y1 = lo[1] - 0.3 * span[1], hi[1] + 0.08 * span[1]
    box = ax_d.get_position()
    w, h = fig.get_size_inches()
    half = 0.5 * (y1 - y0) * (box.width * w) / (box.height * h)
    xc = 0.5 * (lo[0] + hi[0])
    ax_d.set_xlim(xc - half, xc + half)
    ax_d.set_ylim(y0, y1)
    ax_d.set_aspect("equal", adjustable="box")
    fig.legend(handles=fig3_legend_handles(), loc="lower center", ncol=5, fontsize=9,
               frameon=False, bbox_to_anchor=(0.5, 0.0))
    os.makedirs(out_dir, exist_ok=True)
    out = os.path.join(out_dir, "fig3_traditional.png")
    save_atomic(fig, out, dpi=130)
    plt.close(fig)
    return out

# --- Figure 9(a): the Hopf curve in the (Md, gamma) plane ---------------------------

GOLD = "#d4a000"
FIG9A_MD = (440.0, 560.0)
FIG9A_GAMMA_DEG = (3.0, 20.0)
# The horizontal segments along which the paper continues the periodic orbits
# (Section 4.3, Fig 9(b)-(g)): (gamma [deg], Md from, Md to [N m]).
FIG9A_SEGMENTS = [(5, 460.0, 530.0), (10, 480.0, 550.0), (15, 500.0, 550.0)]
HOPF_COLUMNS = ("gamma", "Md", "l1")


def read_hopf_curve(folder):
    """A folder of `vbif hopf-curve`: gamma [rad], Md [N m] and l1 along the curve (in
    gamma order) and the generalized Hopf points (GH) as {gamma, Md}."""
    if not os.path.isdir(folder):
        raise InputError(f"{folder}: missing run folder")
    run = read_json(os.path.join(folder, "run.json"))
    if not isinstance(run, dict) or run.get("command") != "hopf-curve":
        raise InputError(f"{folder}/run.json: not a hopf-curve run")
    path = os.path.join(folder, "hopf_curve.csv")
    body, index = read_csv_rows(path, HOPF_COLUMNS)
    out = {name: [] for name in HOPF_COLUMNS}
    for line_no, row in enumerate(body, start=2):
        for name in HOPF_COLUMNS:
            out[name].append(_finite(row[index[name]], f"{path}:{line_no}: {name}"))
    data = {name: np.asarray(v, dtype=float) for name, v in out.items()}
    if np.any(np.diff(data["gamma"]) <= 0):
        raise InputError(f"{path}: rows are not in increasing gamma")
    sp_path = os.path.join(folder, "special_points.json")
    raw = read_json(sp_path)
    if not isinstance(raw, list):
        raise InputError(f"{sp_path}: not an array")
    gh = []
    for i, p in enumerate(raw):
        try:
            if str(p["type"]) != "GH":
                continue
            gh.append({q: _finite(p["params"][q], f"{sp_path}[{i}]: params.{q}")
                       for q in ("gamma", "Md")})
        except (KeyError, TypeError) as e:
            raise InputError(f"{sp_path}[{i}]: malformed ({e!r})") from None
    data["gh"] = gh
    return data


def criticality_pieces(gamma, md, l1):
    """Maximal runs of equal sign of l1 as (gamma, Md, supercritical?), consecutive runs
    joined at the zero of l1 interpolated linearly between their neighbouring points."""
    sup = l1 < 0
    pieces = []
    start_g, start_m = [], []
    i0 = 0
    for i in range(1, len(l1) + 1):
        if i < len(l1) and sup[i] == sup[i0]:
            continue
        g = start_g + list(gamma[i0:i])
        m = start_m + list(md[i0:i])
        if i < len(l1):
            t = l1[i - 1] / (l1[i - 1] - l1[i])
            gz = gamma[i - 1] + t * (gamma[i] - gamma[i - 1])
            mz = md[i - 1] + t * (md[i] - md[i - 1])
            g.append(gz)
            m.append(mz)
            start_g, start_m = [gz], [mz]
        pieces.append((np.asarray(g), np.asarray(m), bool(sup[i0])))
        i0 = i
    return pieces


def fig9a_legend_handles():
    from matplotlib.patches import Patch
    return [
        Line2D([], [], color=GOLD, lw=2.4, label=r"Hopf, supercritical ($l_1 < 0$)"),
        Line2D([], [], color=GOLD, lw=2.4, ls=(0, (4, 2)), label=r"Hopf, subcritical ($l_1 > 0$)"),
        Line2D([], [], ls="none", marker="o", ms=7, mfc="k", mec="w", mew=0.8,
               label="generalized Hopf (GH)"),
        Patch(facecolor=GREEN, alpha=0.18, edgecolor="none", label="steady state stable"),
        Patch(facecolor=RED, alpha=0.18, edgecolor="none", label="steady state unstable"),
        Line2D([], [], color="k", lw=1.0, ls=(0, (5, 3)), label="continuation of orbits, Fig 9(b)–(g)"),
    ]


def fig9a(in_dir, out_dir):
    h = read_hopf_curve(in_dir)
    gdeg = np.degrees(h["gamma"])
    md = h["Md"]
    fig, ax = plt.subplots(figsize=(7.6, 6.2))
    x0, x1 = FIG9A_MD
    y0, y1 = FIG9A_GAMMA_DEG
    # The steady state is stable for Md below the Hopf curve's Md (left / above it).
    ax.fill_betweenx(gdeg, x0, md, color=GREEN, alpha=0.18, lw=0, zorder=0)
    ax.fill_betweenx(gdeg, md, x1, color=RED, alpha=0.18, lw=0, zorder=0)
    ax.text(0.06, 0.80, "stable", transform=ax.transAxes, color=GREEN, fontsize=11,
            fontweight="bold", ha="left")
    ax.text(0.95, 0.25, "unstable", transform=ax.transAxes, color=RED, fontsize=11,
            fontweight="bold", ha="right")
    for g, m, sup in criticality_pieces(gdeg, md, h["l1"]):
        ax.plot(m, g, color=GOLD, lw=2.4, ls="-" if sup else (0, (4, 2)), zorder=4,
                solid_capstyle="butt", dash_capstyle="butt")
    for g, a, b in FIG9A_SEGMENTS:
        ax.plot([a, b], [g, g], color="k", lw=1.0, ls=(0, (5, 3)), zorder=3)
        ax.annotate(rf"$\gamma = {g}^\circ$", (b, g), xytext=(4, 0), textcoords="offset points",
                    ha="left", va="center", fontsize=8.5)
    for p in h["gh"]:
        gd = math.degrees(p["gamma"])
        ax.plot(p["Md"], gd, ls="none", marker="o", ms=7, mfc="k", mec="w", mew=0.8, zorder=6)
        ax.annotate("GH", (p["Md"], gd), xytext=(-7, 5), textcoords="offset points",
                    ha="right", va="bottom", fontsize=10, fontweight="bold", zorder=7)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel(r"$M_d$ [N m]")
    ax.set_ylabel(r"$\gamma$ [deg]")
    ax.grid(True, lw=0.3, color="0.85")
    ax.text(0.015, 0.975, "(a)", transform=ax.transAxes, ha="left", va="top", fontsize=10,
            fontweight="bold")
    ax.set_title("Fig 9(a): stability of the cornering/donut steady state, 5-DoF model",
                 fontsize=10.5)
    fig.tight_layout(rect=(0, 0.11, 1, 1))
    fig.legend(handles=fig9a_legend_handles(), loc="lower center", ncol=2, fontsize=8.5,
               frameon=False, bbox_to_anchor=(0.5, 0.0))
    os.makedirs(out_dir, exist_ok=True)
    out = os.path.join(out_dir, "fig9a_hopf_curve.png")
    save_atomic(fig, out, dpi=130)
    plt.close(fig)
    return out


def main(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="figure", required=True)
    f8 = sub.add_parser("fig8", help="Figure 8: v, sigma, omega against Md at gamma = 5, 10, 15 deg")
    f8.add_argument("--in", dest="in_dir", required=True, help="folder with the gamma_<G> run folders")
    f8.add_argument("--out", dest="out_dir", required=True, help="folder for fig8_branches.png")
    f3 = sub.add_parser("fig3", help="Figure 3: the 2.5-DoF model, sigma and omega against v at "
                        "gamma = 10 deg, the states at v = 6.3 m/s and their traces")
    f3.add_argument("--in", dest="in_dir", required=True,
                    help="run folder of vbif continue --vary v, with steady_v6.3.json")
    f3.add_argument("--out", dest="out_dir", required=True, help="folder for fig3_traditional.png")
    f3.add_argument("--steady", dest="steady", default=None,
                    help="the vbif steady --json output at v = 6.3 m/s (default: IN/steady_v6.3.json)")
    f9 = sub.add_parser("fig9a", help="Figure 9(a): the Hopf curve of the cornering/donut "
                        "steady state in the (Md, gamma) plane")
    f9.add_argument("--in", dest="in_dir", required=True,
                    help="folder of vbif hopf-curve (hopf_curve.csv, special_points.json, run.json)")
    f9.add_argument("--out", dest="out_dir", required=True, help="folder for fig9a_hopf_curve.png")
    a = p.parse_args(argv)
    try:
        extra = {"steady_path": a.steady} if a.figure == "fig3" else {}
        out = {"fig8": fig8, "fig3": fig3, "fig9a": fig9a}[a.figure](a.in_dir, a.out_dir, **extra)
    except InputError as e:
        print(f"plot_branches.py: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"plot_branches.py: {e}", file=sys.stderr)
        return 1
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
