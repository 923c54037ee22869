#!/usr/bin/python3
"""Bifurcation diagrams of branches of steady states from `vbif continue` run folders.

  plot_branches.py fig8 --in out/paper/fig8 --out out/paper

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

NEEDED_COLUMNS = ("Md", "v", "sigma", "omega", "stable", "type")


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


def read_branch_csv(path):
    """The columns Md, v, sigma, omega (float arrays), stable (bool array), type (list)."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: missing")
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise InputError(f"{path}: cannot read CSV ({e})") from None
    if not rows:
        raise InputError(f"{path}: empty")
    # Header names carry their unit in brackets: "Md [N m]".
    header = [h.split("[")[0].strip() for h in rows[0]]
    index = {}
    for name in NEEDED_COLUMNS:
        if name not in header:
            raise InputError(f"{path}: no column {name!r}")
        index[name] = header.index(name)
    body = rows[1:]
    if len(body) < 2:
        raise InputError(f"{path}: fewer than 2 points")
    out = {name: [] for name in NEEDED_COLUMNS}
    for line_no, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise InputError(f"{path}:{line_no}: {len(row)} fields, header has {len(header)}")
        for name in ("Md", "v", "sigma", "omega"):
            out[name].append(_finite(row[index[name]], f"{path}:{line_no}: {name}"))
        s = row[index["stable"]].strip()
        if s not in ("0", "1"):
            raise InputError(f"{path}:{line_no}: stable is {s!r}, not 0 or 1")
        out["stable"].append(s == "1")
        out["type"].append(row[index["type"]].strip())
    data = {name: np.asarray(out[name], dtype=float) for name in ("Md", "v", "sigma", "omega")}
    data["stable"] = np.asarray(out["stable"], dtype=bool)
    data["type"] = out["type"]
    return data


def read_run(folder, gamma_deg):
    """A run folder: gamma [rad], the branches {k: data} and the special points."""
    if not os.path.isdir(folder):
        raise InputError(f"{folder}: missing run folder")
    run = read_json(os.path.join(folder, "run.json"))
    try:
        gamma = _finite(run["inputs"]["gamma_rad"], f"{folder}/run.json: inputs.gamma_rad")
        ks = [int(b["branch"]) for b in run["branches"]]
    except (KeyError, TypeError, ValueError) as e:
        raise InputError(f"{folder}/run.json: malformed ({e!r})") from None
    if not math.isclose(gamma, math.radians(gamma_deg), rel_tol=1e-9, abs_tol=1e-12):
        raise InputError(f"{folder}/run.json: gamma is {math.degrees(gamma):g} deg, "
                         f"expected {gamma_deg:g} deg")
    if not ks:
        raise InputError(f"{folder}/run.json: no branches")
    branches = {k: read_branch_csv(os.path.join(folder, f"branch-{k}.csv")) for k in ks}
    sp_path = os.path.join(folder, "special_points.json")
    raw = read_json(sp_path)
    if not isinstance(raw, list):
        raise InputError(f"{sp_path}: not an array")
    points = []
    for i, p in enumerate(raw):
        try:
            k = int(p["branch"])
            kind = str(p["type"])
            md = _finite(p["params"]["Md"], f"{sp_path}[{i}]: params.Md")
            state = {q: _finite(p["state"][q], f"{sp_path}[{i}]: state.{q}")
                     for q in ("v", "sigma", "omega")}
            data = p.get("data") or {}
            if not isinstance(data, dict):
                raise TypeError("data is not an object")
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(f"{sp_path}[{i}]: malformed ({e!r})") from None
        if k not in branches:
            raise InputError(f"{sp_path}[{i}]: branch {k} is not in run.json")
        pt = {"branch": k, "type": kind, "Md": md, **state}
        if kind == "SING":
            if "asymptote" not in data:
                raise InputError(f"{sp_path}[{i}]: SING point without data.asymptote")
            pt["asymptote"] = _finite(data["asymptote"], f"{sp_path}[{i}]: data.asymptote")
        points.append(pt)
    return {"folder": folder, "gamma": gamma, "branches": branches, "points": points}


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


def draw_branch(axes, b, gamma, quantities, negative=False):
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
            ax.plot(b["Md"][sl], b[q][sl], solid_capstyle="butt", dash_capstyle="butt", **style)


def draw_special(axes, quantities, run, negative=False):
    gamma = run["gamma"]
    for p in run["points"]:
        drift = is_drifting(p["omega"], gamma)
        if negative and not drift:
            continue
        for ax, q in zip(axes, quantities):
            kind = p["type"]
            if kind == "LP":
                ax.plot(p["Md"], p[q], ls="none", marker="p", ms=7.5, mfc=TEAL, mec="k",
                        mew=0.5, zorder=6)
            elif kind == "HB":
                ax.plot(p["Md"], p[q], ls="none", marker="*", ms=11, mfc=OLIVE, mec="k",
                        mew=0.5, zorder=6)
            elif kind == "NSM":
                lo, hi = ax.get_ylim()
                dy = 0.035 * (hi - lo)
                ax.plot([p["Md"]] * 2, [p[q] - dy, p[q] + dy], color=GRAY, lw=0.9,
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


def main(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="figure", required=True)
    f8 = sub.add_parser("fig8", help="Figure 8: v, sigma, omega against Md at gamma = 5, 10, 15 deg")
    f8.add_argument("--in", dest="in_dir", required=True, help="folder with the gamma_<G> run folders")
    f8.add_argument("--out", dest="out_dir", required=True, help="folder for fig8_branches.png")
    a = p.parse_args(argv)
    try:
        out = fig8(a.in_dir, a.out_dir)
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
