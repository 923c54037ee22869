#!/usr/bin/python3
"""Figures 6, 7 and B3 of the paper from the CSV files of `vbif tire-grid`.

Reads from --in DIR (the file names are fixed):
  combined.csv  required: the analytical model (20) on a grid, e.g.
                  vbif tire-grid --Fz 5000 --Sx -0.5:0.5:101 --Sy -0.5:0.5:101 \\
                      --out DIR/combined.csv --ellipse-out DIR/ellipse.csv
  ellipse.csv   optional: the adhesion ellipse (18) (phi_rad,Sx,Sy); without it the
                  ellipse is drawn from the sign of h in combined.csv
  pure_x.csv    optional: pure longitudinal slip, vbif tire-grid ... --Sy 0 --out DIR/pure_x.csv
  pure_y.csv    optional: pure lateral slip,      vbif tire-grid ... --Sx 0 --out DIR/pure_y.csv
                  (without them the grid lines Sy = 0 / Sx = 0 are used)
  exact.csv     optional: the exact model (App. B) on the same grid as combined.csv,
                  vbif tire-grid ... --model exact --out DIR/exact.csv
Writes to --out DIR: fig6_adhesion_ellipse.png, fig7_forces.png and, with exact.csv,
figB3_differences.png.
"""
import argparse
import os
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d import Axes3D  # noqa: E402,F401  (registers the 3d projection)

QUANTITIES = [("Fx_N", r"$F_x$ [N]"), ("Fy_N", r"$F_y$ [N]"), ("Mz_Nm", r"$M_z$ [Nm]")]


def save_atomic(fig, path, dpi):
    """Writes the figure to a temporary file beside path, then renames it."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".", suffix=".tmp")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi, format="png")
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_csv(path):
    data = np.genfromtxt(path, delimiter=",", names=True)
    if data.size == 0:
        raise ValueError(f"{path}: no rows")
    return np.atleast_1d(data)


def to_grid(data, path):
    """Reshape rows (Sx outer, Sy inner) into 2-D arrays indexed [i_sx, i_sy]."""
    sx = np.unique(data["Sx"])
    sy = np.unique(data["Sy"])
    if sx.size * sy.size != data.size or sx.size < 2 or sy.size < 2:
        raise ValueError(f"{path}: not a full Sx x Sy grid with at least 2 x 2 points")
    order = np.lexsort((data["Sy"], data["Sx"]))
    grid = {name: data[name][order].reshape(sx.size, sy.size) for name in data.dtype.names}
    return sx, sy, grid


def pure_curve(in_dir, name, sx, sy, grid, axis):
    """Pure-slip curve (slip, row) along Sx (axis 0, Sy = 0) or Sy (axis 1, Sx = 0)."""
    path = os.path.join(in_dir, name)
    if os.path.exists(path):
        d = read_csv(path)
        key = "Sx" if axis == 0 else "Sy"
        order = np.argsort(d[key])
        return d[key][order], {n: d[n][order] for n in d.dtype.names}
    if axis == 0:
        j = int(np.argmin(np.abs(sy)))
        return sx, {n: grid[n][:, j] for n in grid}
    i = int(np.argmin(np.abs(sx)))
    return sy, {n: grid[n][i, :] for n in grid}


def fig6(in_dir, out_dir, sx, sy, grid):
    fig, ax = plt.subplots(figsize=(5.2, 5.0))
    path = os.path.join(in_dir, "ellipse.csv")
    if os.path.exists(path):
        e = read_csv(path)
        ax.fill(e["Sx"], e["Sy"], color="tab:blue", alpha=0.45, lw=0)
        ax.plot(e["Sx"], e["Sy"], color="tab:blue", lw=1.5)
    else:
        ax.contourf(sx, sy, grid["h"].T, levels=[-np.inf, 0.0], colors=["tab:blue"], alpha=0.45)
        ax.contour(sx, sy, grid["h"].T, levels=[0.0], colors=["tab:blue"])
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlim(sx[0], sx[-1])
    ax.set_ylim(sy[0], sy[-1])
    ax.set_aspect("equal")
    ax.set_xlabel(r"$S_x$ [-]")
    ax.set_ylabel(r"$S_y$ [-]")
    ax.set_title("Fig 6: adhesion ellipse (18), $F_z$ = 5000 N\n(inside: adhesion region; outside: total sliding)", fontsize=10)
    fig.tight_layout()
    save_atomic(fig, os.path.join(out_dir, "fig6_adhesion_ellipse.png"), 150)
    plt.close(fig)


def surface(ax, sx, sy, z, zlabel, cmap="viridis"):
    X, Y = np.meshgrid(sx, sy, indexing="ij")
    ax.plot_surface(X, Y, z, cmap=cmap, linewidth=0, antialiased=True, alpha=0.85,
                    rstride=max(1, sx.size // 50), cstride=max(1, sy.size // 50))
    ax.set_xlabel(r"$S_x$")
    ax.set_ylabel(r"$S_y$")
    ax.set_zlabel(zlabel)
    ax.view_init(elev=25, azim=-130)


def fig7(in_dir, out_dir, sx, sy, grid):
    px, cx = pure_curve(in_dir, "pure_x.csv", sx, sy, grid, 0)
    py, cy = pure_curve(in_dir, "pure_y.csv", sx, sy, grid, 1)
    fig = plt.figure(figsize=(11, 13))
    letters = "abcdef"
    for row, (name, label) in enumerate(QUANTITIES):
        ax3 = fig.add_subplot(3, 2, 2 * row + 1, projection="3d")
        surface(ax3, sx, sy, grid[name], label)
        # Red: pure longitudinal slip for Fx (a, b), pure lateral slip for Fy, Mz (c-f).
        if row == 0:
            ax3.plot(px, np.zeros_like(px), cx[name], color="red", lw=2.2, zorder=10)
        else:
            ax3.plot(np.zeros_like(py), py, cy[name], color="red", lw=2.2, zorder=10)
        ax3.set_title(f"({letters[2 * row]}) {label}")
        ax2 = fig.add_subplot(3, 2, 2 * row + 2)
        # Slices: the quantity against the slip of its pure-slip curve, one gray
        # curve per value of the other slip (darker = larger |other slip|).
        others = np.linspace(0, 1, 9)[1:]
        if row == 0:
            for f in others:
                j = int(np.argmin(np.abs(sy - f * sy[-1])))
                ax2.plot(sx, grid[name][:, j], color=str(0.75 - 0.6 * f), lw=1)
            ax2.plot(px, cx[name], color="red", lw=2, label=r"pure slip $S_y=0$")
            ax2.set_xlabel(r"$S_x$ [-]  (gray: $S_y>0$ slices)")
        else:
            for f in others:
                i = int(np.argmin(np.abs(sx - f * sx[-1])))
                ax2.plot(sy, grid[name][i, :], color=str(0.75 - 0.6 * f), lw=1)
            ax2.plot(py, cy[name], color="red", lw=2, label=r"pure slip $S_x=0$")
            ax2.set_xlabel(r"$S_y$ [-]  (gray: $S_x>0$ slices)")
        ax2.set_ylabel(label)
        ax2.grid(True, lw=0.3)
        ax2.legend(loc="best", fontsize=8)
        ax2.set_title(f"({letters[2 * row + 1]}) {label}")
    fig.suptitle("Fig 7: combined-slip brush model (20), $F_z$ = 5000 N")
    fig.tight_layout()
    save_atomic(fig, os.path.join(out_dir, "fig7_forces.png"), 130)
    plt.close(fig)


def figb3(in_dir, out_dir, sx, sy, grid):
    path = os.path.join(in_dir, "exact.csv")
    if not os.path.exists(path):
        return False
    ex_sx, ex_sy, ex = to_grid(read_csv(path), path)
    if ex_sx.shape != sx.shape or ex_sy.shape != sy.shape or \
            not (np.allclose(ex_sx, sx) and np.allclose(ex_sy, sy)):
        raise ValueError(f"{path}: grid differs from combined.csv")
    fig = plt.figure(figsize=(11, 13))
    letters = "abcdef"
    for row, (name, label) in enumerate(QUANTITIES):
        d = ex[name] - grid[name]
        dlabel = r"$\Delta$" + label
        ax3 = fig.add_subplot(3, 2, 2 * row + 1, projection="3d")
        surface(ax3, sx, sy, d, dlabel, cmap="coolwarm")
        ax3.set_title(f"({letters[2 * row]}) exact $-$ analytical {label}")
        ax2 = fig.add_subplot(3, 2, 2 * row + 2)
        lim = float(np.max(np.abs(d))) or 1.0
        cf = ax2.contourf(sx, sy, d.T, levels=np.linspace(-lim, lim, 41), cmap="coolwarm")
        ax2.contour(sx, sy, grid["h"].T, levels=[0.0], colors="k", linewidths=0.8)
        fig.colorbar(cf, ax=ax2, label=dlabel)
        ax2.set_xlabel(r"$S_x$ [-]")
        ax2.set_ylabel(r"$S_y$ [-]")
        ax2.set_aspect("equal")
        ax2.set_title(f"({letters[2 * row + 1]}) max |{dlabel}| = {lim:.3g} (black: ellipse)")
    fig.suptitle("Fig B3: exact (App. B) minus analytical (20), $F_z$ = 5000 N")
    fig.tight_layout()
    save_atomic(fig, os.path.join(out_dir, "figB3_differences.png"), 130)
    plt.close(fig)
    return True


def main(argv):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--in", dest="in_dir", required=True, help="folder with the CSV files")
    p.add_argument("--out", dest="out_dir", required=True, help="folder for the PNG files")
    a = p.parse_args(argv)
    try:
        path = os.path.join(a.in_dir, "combined.csv")
        sx, sy, grid = to_grid(read_csv(path), path)
        os.makedirs(a.out_dir, exist_ok=True)
        fig6(a.in_dir, a.out_dir, sx, sy, grid)
        fig7(a.in_dir, a.out_dir, sx, sy, grid)
        b3 = figb3(a.in_dir, a.out_dir, sx, sy, grid)
    except (OSError, ValueError) as e:
        print(f"plot_tire.py: {e}", file=sys.stderr)
        return 2
    print(f"wrote fig6_adhesion_ellipse.png, fig7_forces.png{', figB3_differences.png' if b3 else ''} to {a.out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
