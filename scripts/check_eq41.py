#!/usr/bin/env python3
"""Is the published gain of eq (41) an LQR gain of vbif's linearisation?

  check_eq41.py [--vbif build/bin/vbif] [--rows]

For the drifting state C and the donut D (gamma = 10 deg, Md = 696.7 N m) it
reads A, B and vbif's K from `vbif lqr --json` and asks, for a gain K, whether
there are weights Q = diag(q) >= 0, R = diag(r) > 0 and a symmetric P with
    R K + B^T P = 0,    A^T P + P A - K^T R K + Q = 0
(eqs (39)-(40) with K = -R^-1 B^T P, so -P B R^-1 B^T P = -K^T R K). These are
linear in (P, q, r); r_gamma = 1/2 fixes the free overall scale of (Q, R), and
bounded least squares (scipy lsq_linear) gives the smallest relative residual.
A residual at the level of the printed rounding means K is the LQR gain of
(A, B) for some diagonal weights; the calibration rounds vbif's own K to the
paper's four decimals. Prints one line per gain.

Three further checks (README, "Model notes", LQR gains):
  * best weights: the gain error left by the best diagonal weights, found by
    nonlinear least squares on the gain itself (started from the weights of the
    linear fit and from Q = I, R = I/2): the largest entrywise error relative to
    max(|K_ij|, 5e-4). An interpretable companion of the residual.
  * implied B: with Q = I, R = I/2 and vbif's A, eq (40) is a Lyapunov
    equation for P alone (K^T R K = P B R^-1 B^T P), so K fixes P and then
    B = -P^-1 K^T R. An LQR gain needs P > 0, and any B of eq (7) has
    B[Omega_r, gamma] = 0 (the rear-wheel equation has no gamma) and, at a
    steady state, B[Omega_f, Md] = 0 (Md enters it only through F_z,f, and
    dF_x,f/dF_z = 0 at S_x,f = 0). If P is indefinite or these entries are far
    from 0, no B makes K the eq (37) LQR gain of vbif's A: the A differs.
  * --rows: which single equation of (7) (a row of A) or input column of B,
    changed freely, makes K the Q = I, R = I/2 LQR gain with the rest of vbif's
    (A, B)? Nonlinear least squares in (P, that row or column); prints the
    residual norm of (39)-(40) for each (rounding-level for vbif's rounded K).
    Slower (some seconds per state).
"""
import argparse
import json
import os
import subprocess
import sys

import numpy as np
from scipy.linalg import solve_continuous_are, solve_continuous_lyapunov
from scipy.optimize import least_squares, lsq_linear

# The published gains: one table, in compare_paper.py (EQ41: state -> (name, K)).
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from compare_paper import EQ41  # noqa: E402

N = 5
R_EQ37 = 0.5 * np.eye(2)  # eq (37); Q = I
OMEGA_R, OMEGA_F = 3, 4  # state rows
GAMMA, MD = 0, 1  # input columns


def sym_index():
    idx, k = {}, 0
    for i in range(N):
        for j in range(i, N):
            idx[(i, j)] = k
            k += 1
    return lambda i, j: idx[(min(i, j), max(i, j))]


def fit(a, b, k):
    """Smallest relative residual of the inverse LQR equations, and the weights."""
    pv = sym_index()
    nu = 15 + N + 2  # P (symmetric), q, r
    rows = []
    for s in range(2):  # R K + B^T P = 0
        for j in range(N):
            row = np.zeros(nu)
            row[20 + s] += k[s, j]
            for i in range(N):
                row[pv(i, j)] += b[i, s]
            rows.append(row)
    for i in range(N):  # A^T P + P A - K^T R K + Q = 0
        for j in range(i, N):
            row = np.zeros(nu)
            for m in range(N):
                row[pv(m, j)] += a[m, i]
                row[pv(i, m)] += a[m, j]
            for s in range(2):
                row[20 + s] -= k[s, i] * k[s, j]
            if i == j:
                row[15 + i] += 1.0
            rows.append(row)
    m = np.array(rows)
    rhs = -0.5 * m[:, 20]  # r_gamma = 1/2
    mr = np.delete(m, 20, axis=1)
    lb = np.r_[np.full(15, -np.inf), np.zeros(N), 1e-12]
    res = lsq_linear(mr, rhs, bounds=(lb, np.full(21, np.inf)))
    x = res.x
    return np.linalg.norm(mr @ x - rhs) / np.linalg.norm(rhs), x[15:20], x[20]


def lqr_gain(a, b, q, r):
    """K = -R^-1 B^T P of eqs (39)-(40)."""
    return -np.linalg.solve(r, b.T @ solve_continuous_are(a, b, q, r))


def best_weights(a, b, k, starts, floor=5e-4):
    """The largest relative gain error |K_LQR - k| / max(|k|, floor) left by the best
    diagonal weights (r_gamma = 1/2; log-parametrised, so Q > 0, R > 0)."""
    w = 1.0 / np.maximum(np.abs(k), floor)

    def err(z):
        e = np.exp(np.clip(z, -40.0, 40.0))
        try:
            kk = lqr_gain(a, b, np.diag(e[:N]), np.diag([0.5, e[N]]))
        except (ValueError, np.linalg.LinAlgError):
            return np.full(k.size, 1e3)
        if not np.all(np.isfinite(kk)):
            return np.full(k.size, 1e3)
        return ((kk - k) * w).ravel()

    best = min((least_squares(err, z0, method="lm", max_nfev=3000) for z0 in starts),
               key=lambda s: s.cost)
    return np.abs(err(best.x)).max()


def implied_b(a, k):
    """With Q = I, R = I/2: P from the Lyapunov form of (40), then B from (39)."""
    p = solve_continuous_lyapunov(a.T, k.T @ R_EQ37 @ k - np.eye(N))
    p = 0.5 * (p + p.T)
    return np.linalg.eigvalsh(p).min(), -np.linalg.solve(p, k.T @ R_EQ37)


def free_row_residual(a, b, k, row=None, col=None):
    """Residual norm of (39)-(40) with Q = I, R = I/2 when P and one row of A (or one
    column of B) are free and the rest is vbif's."""
    pv = sym_index()

    def unpack(z):
        p = np.array([[z[pv(i, j)] for j in range(N)] for i in range(N)])
        aa, bb = a.copy(), b.copy()
        if row is not None:
            aa[row, :] += z[15:]
        if col is not None:
            bb[:, col] += z[15:]
        return p, aa, bb

    def res(z):
        p, aa, bb = unpack(z)
        return np.r_[10.0 * (bb.T @ p + R_EQ37 @ k).ravel(),
                     (aa.T @ p + p @ aa - k.T @ R_EQ37 @ k + np.eye(N))[np.triu_indices(N)]]

    p0 = solve_continuous_lyapunov(a.T, k.T @ R_EQ37 @ k - np.eye(N))
    z0 = np.r_[[p0[i, j] for i in range(N) for j in range(i, N)], np.zeros(N)]
    s = least_squares(res, z0, method="lm", max_nfev=20000, xtol=1e-15, ftol=1e-15)
    return np.linalg.norm(res(s.x))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--vbif", default="build/bin/vbif")
    ap.add_argument("--rows", action="store_true",
                    help="also the single-row/column test (slower)")
    args = ap.parse_args()
    for state in ("drifting", "donut"):
        out = subprocess.run([args.vbif, "lqr", "--model", "5dof", "--gamma-deg", "10", "--Md",
                              "696.7", "--state", state, "--json"], capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(f"vbif lqr --state {state} failed: {out.stderr.strip()}")
        d = json.loads(out.stdout)
        a, b, k = np.array(d["A"]), np.array(d["B"]), np.array(d["K"])
        gains = (("vbif K", k), ("vbif K rounded to 4 decimals", np.round(k, 4)),
                 ("published eq (41)", np.array(EQ41[state][1])))
        for label, gain in gains:
            r, q, r_md = fit(a, b, gain)
            print(f"{state:8s} {label:30s} residual {r:.2e}  q = {np.array2string(q, precision=4)}"
                  f"  r = [0.5, {r_md:.4g}]")
        for label, gain in gains[1:]:
            _, q, r_md = fit(a, b, gain)
            starts = [np.r_[np.log(np.maximum(q, 1e-6)), np.log(r_md)],
                      np.r_[np.zeros(N), np.log(0.5)]]
            print(f"{state:8s} {label:30s} best diagonal weights: max relative gain error "
                  f"{best_weights(a, b, gain, starts):.3g}")
        for label, gain in gains[1:]:
            p_min, bi = implied_b(a, gain)
            print(f"{state:8s} {label:30s} Q = I, R = I/2 with vbif's A: min eig P {p_min:.4g};"
                  f" implied B[Omega_r, gamma] = {bi[OMEGA_R, GAMMA]:.4g} (vbif"
                  f" {b[OMEGA_R, GAMMA] + 0.0:.3g}), B[Omega_f, Md] = {bi[OMEGA_F, MD]:.4g} (vbif"
                  f" {b[OMEGA_F, MD] + 0.0:.3g}), B[Omega_r, Md] = {bi[OMEGA_R, MD]:.4g} (vbif"
                  f" {b[OMEGA_R, MD]:.4g})")
        if args.rows:
            names = ("v", "sigma", "omega", "Omega_r", "Omega_f")
            for label, gain in gains[1:]:
                parts = [f"A row {names[i]} {free_row_residual(a, b, gain, row=i):.1e}"
                         for i in range(N)]
                parts += [f"B col {c} {free_row_residual(a, b, gain, col=j):.1e}"
                          for j, c in enumerate(("gamma", "Md"))]
                print(f"{state:8s} {label:30s} one part free, residual: " + ", ".join(parts))


if __name__ == "__main__":
    main()
