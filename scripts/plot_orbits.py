#!/usr/bin/env python3
"""Fig 9(b-g): periodic-orbit branches of the 5-DoF car from `vbif orbits` run folders.

    plot_orbits.py fig9bg --in out/paper/fig9bg --out out/paper

reads IN/gamma_5, IN/gamma_10, IN/gamma_15 (each with orbits-<k>.csv, special_points.json
and run.json, as the fig9bg step of scripts/reproduce-paper.sh writes them) and draws, per steering angle, the
amplitude of v, (v_max - v_min) / 2, against Md: the full range (b, d, f) and a zoom near the
Hopf point (c, e, g). The paper's code: green solid stable orbits, red dashed unstable (dotted:
multipliers not reliable, the trivial multiplier lost; green or red by the estimate from the
linearisation on a finer mesh, n_unstable_estimated, gray where it is not settled), olive
star the Hopf point (amplitude 0), light-blue diamonds period doubling (PD), teal pentagons
folds of cycles (LPC), hollow where located from the estimate (special point test
"estimated_..."), gray dashed vertical lines the nonsmooth (grazing) points. Labelled orbits
(run.json "labelled" with a value label, e.g. G and H) are black dots. Writes OUT/fig9bg.png.
"""
import argparse
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.lines  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402

GREEN = "#1a9641"
RED = "#d7191c"
OLIVE = "#808000"
LIGHT_BLUE = "#6baed6"
TEAL = "#008080"
GRAY = "#808080"


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return rows


def column(rows, name):
    for key in rows[0].keys():
        if key == name or key.startswith(name + " ["):
            return [float(r[key]) for r in rows]
    raise KeyError(name)


def segments(md, amp, state):
    """Consecutive runs of equal state, each as (md, amp, state)."""
    out, start = [], 0
    for i in range(1, len(md) + 1):
        if i == len(md) or state[i] != state[start]:
            end = min(i + 1, len(md))
            out.append((md[start:end], amp[start:end], state[start]))
            start = i
    return out


# Line styles by state: stable, unstable, and multipliers not reliable (the
# trivial multiplier farther than trivial_tol from 1), dotted in the colour
# of the estimate from the linearisation on a finer mesh
# (n_unstable_estimated), gray where it is not settled.
STYLE = {
    "stable": dict(color=GREEN, lw=2.0, ls="-"),
    "unstable": dict(color=RED, lw=1.0, ls="--"),
    "unreliable": dict(color=GRAY, lw=1.0, ls=":"),
    "estimated stable": dict(color=GREEN, lw=1.5, ls=":"),
    "estimated unstable": dict(color=RED, lw=1.5, ls=":"),
}


def point_state(r):
    if r.get("multipliers_reliable", "1") != "0":
        return "stable" if int(r["stable"]) else "unstable"
    est = float(r.get("n_unstable_estimated", "nan") or "nan")
    if est != est:  # nan: no estimate
        return "unreliable"
    return "estimated stable" if est == 0 else "estimated unstable"


MARKERS = {"PD": ("D", LIGHT_BLUE), "LPC": ("p", TEAL), "NS": ("s", "navy")}


def draw(ax, folder, zoom):
    run = json.load(open(os.path.join(folder, "run.json")))
    sps = json.load(open(os.path.join(folder, "special_points.json")))
    hopf = [b["hopf"]["Md"] for b in run["branches"] if "hopf" in b]  # not the period-doubled ones
    curves = []
    doubled = False
    k = 1
    while os.path.exists(os.path.join(folder, f"orbits-{k}.csv")):
        rows = read_csv(os.path.join(folder, f"orbits-{k}.csv"))
        md = column(rows, "Md")
        amp = [(b - a) / 2 for a, b in zip(column(rows, "v_min"), column(rows, "v_max"))]
        state = [point_state(r) for r in rows]
        curves.append((md, amp))
        # A period-doubled branch (vbif orbits --switch-pd) thinner and lighter.
        branch = run["branches"][k - 1] if k - 1 < len(run["branches"]) else {}
        thin = "period_doubling" in branch
        doubled = doubled or thin
        for x, y, st in segments(md, amp, state):
            style = dict(STYLE[st])
            if thin:
                style.update(lw=0.6 * style["lw"], alpha=0.7)
            ax.plot(x, y, **style)
        k += 1
    for sp in sps:
        x = sp["params"]["Md"]
        if sp["type"] == "NSM":
            ax.axvline(x, color=GRAY, ls="--", lw=0.8)
        elif sp["type"] in ("PD", "LPC", "NS"):
            y = (sp["data"]["v_max"] - sp["data"]["v_min"]) / 2
            marker, color = MARKERS[sp["type"]]
            # Hollow where located from the estimate (the branch's own
            # multipliers lost the trivial one there: test "estimated_...").
            face = "white" if sp.get("test", "").startswith("estimated_") else color
            ax.plot([x], [y], marker=marker, color=color, mfc=face, ms=7, mec="k", mew=0.5, ls="none",
                    zorder=5)
    for lo in run.get("labelled", []):
        if lo["label"].startswith("Md=") and lo.get("profile"):
            rows = read_csv(os.path.join(folder, lo["profile"]))
            v = column(rows, "v")
            ax.plot([lo["Md"]], [(max(v) - min(v)) / 2], "ko", ms=5, zorder=6)
    for h in hopf:
        ax.plot([h], [0.0], marker="*", color=OLIVE, ms=12, mec="k", mew=0.5, ls="none", zorder=6)
    gamma = run["inputs"]["gamma_rad"] * 180 / 3.141592653589793
    lo, hi = run["inputs"]["from"], run["inputs"]["continue_to"]
    if zoom and hopf:
        # The Hopf point and the PD / LPC / NS / grazing points within 5 N m
        # of it, with a margin; the amplitude range of the orbits inside.
        h = min(hopf)
        near = [sp["params"]["Md"] for sp in sps
                if sp["type"] in ("PD", "LPC", "NS", "NSM") and abs(sp["params"]["Md"] - h) < 5.0]
        x0, x1 = min([h] + near), max([h] + near)
        pad = max(0.25 * (x1 - x0), 0.1)
        ax.set_xlim(x0 - pad, x1 + pad)
        inside = [a for md, amp in curves for x, a in zip(md, amp) if x0 - pad <= x <= x1 + pad]
        ax.set_ylim(-0.05 * max(inside + [1.0]), 1.1 * max(inside + [1.0]))
        ax.set_title(f"gamma = {gamma:.0f} deg (zoom)")
    else:
        ax.set_xlim(lo, hi)
        ax.set_title(f"gamma = {gamma:.0f} deg")
    ax.set_xlabel("Md [N m]")
    ax.set_ylabel("amplitude of v [m/s]")
    ax.grid(alpha=0.3)
    return doubled


def fig9bg(inp, out):
    folders = [os.path.join(inp, f"gamma_{g}") for g in (5, 10, 15)]
    folders = [f for f in folders if os.path.exists(os.path.join(f, "run.json"))]
    if not folders:
        sys.exit(f"plot_orbits.py: no gamma_<G>/run.json under {inp}")
    fig, axes = plt.subplots(len(folders), 2, figsize=(11, 3.4 * len(folders)), squeeze=False)
    doubled = False
    for row, folder in enumerate(folders):
        doubled = draw(axes[row][0], folder, zoom=False) or doubled
        draw(axes[row][1], folder, zoom=True)
    handles = [matplotlib.lines.Line2D([], [], **STYLE[k]) for k in STYLE]
    labels = [k.replace("unreliable", "stability unknown") for k in STYLE]
    for name, (marker, color) in MARKERS.items():
        for est in (False, True):
            handles.append(matplotlib.lines.Line2D([], [], marker=marker, color=color, ls="none", mec="k",
                                                   mew=0.5, mfc="white" if est else color))
            labels.append(name + (" (located from the estimate)" if est else ""))
    if doubled:
        handles.append(matplotlib.lines.Line2D([], [], color=GREEN, lw=1.2, alpha=0.7))
        labels.append("period-doubled orbits (thin)")
    axes[0][0].legend(handles, labels, fontsize=6, loc="lower right")
    fig.tight_layout()
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, "fig9bg.png")
    fig.savefig(path, dpi=120)
    print(path)


def main(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("figure", choices=["fig9bg"])
    p.add_argument("--in", dest="inp", required=True)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    fig9bg(a.inp, a.out)


if __name__ == "__main__":
    main(sys.argv[1:])
