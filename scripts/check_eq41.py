#!/usr/bin/env python3
"""Is the published gain of eq (41) an LQR gain of vbif's linearisation?

  check_eq41.py [--vbif build/bin/vbif]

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
"""
import argparse
import json
import os
import subprocess
import sys

import numpy as np
from scipy.optimize import lsq_linear

# The published gains: one table, in compare_paper.py (EQ41: state -> (name, K)).
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from compare_paper import EQ41  # noqa: E402

N = 5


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


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--vbif", default="build/bin/vbif")
    args = ap.parse_args()
    for state in ("drifting", "donut"):
        out = subprocess.run([args.vbif, "lqr", "--model", "5dof", "--gamma-deg", "10", "--Md",
                              "696.7", "--state", state, "--json"], capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(f"vbif lqr --state {state} failed: {out.stderr.strip()}")
        d = json.loads(out.stdout)
        a, b, k = np.array(d["A"]), np.array(d["B"]), np.array(d["K"])
        for label, gain in (("vbif K", k), ("vbif K rounded to 4 decimals", np.round(k, 4)),
                            ("published eq (41)", np.array(EQ41[state][1]))):
            r, q, r_md = fit(a, b, gain)
            print(f"{state:8s} {label:30s} residual {r:.2e}  q = {np.array2string(q, precision=4)}"
                  f"  r = [0.5, {r_md:.4g}]")


if __name__ == "__main__":
    main()
