#!/usr/bin/env python3
"""Assembles the paper's tables from vbif outputs and compares them with the
published values of "From donuts to drifting" (Table 2, Table B1, the LQR gains
of eq (41)).

  compare_paper.py table2  --dir out/paper   # steady_<row>.json -> table2.json, table2.csv
  compare_paper.py tableB1 --dir out/paper   # tire_Sx*_Sy*_<model>.json -> tableB1.json, tableB1.csv
  compare_paper.py compare --dir out/paper   # prints quantity, published, computed, difference
                                             # (also reads lqr_drifting.json, lqr_donut.json of vbif lqr --json)

Exits 1 with a one-line message on stderr when an input is missing or malformed.
"""
import argparse
import csv
import io
import json
import math
import os
import sys
import tempfile

GAMMA_DEG = 5.0

# Table 2: steady states of the 5-DoF model at gamma = 5 deg (published, 2 decimals).
TABLE2_QUANTITIES = [
    ("v", "m/s"), ("sigma", "m/s"), ("omega", "rad/s"), ("Omega_r", "rad/s"),
    ("Omega_f", "rad/s"), ("Sx_r", "-"), ("Sy_r", "-"), ("Sx_f", "-"), ("Sy_f", "-"),
]
TABLE2 = [
    {"name": "cornering", "type": "cornering", "Md_Nm": 200.0,
     "v": 14.96, "sigma": -0.84, "omega": 0.29, "Omega_r": 50.56, "Omega_f": 49.75,
     "Sx_r": 0.01, "Sy_r": 0.09, "Sx_f": 0.0, "Sy_f": 0.13},
    {"name": "donut", "type": "donut", "Md_Nm": 622.0,
     "v": 5.52, "sigma": -1.31, "omega": 0.91, "Omega_r": 24.79, "Omega_f": 18.22,
     "Sx_r": 0.26, "Sy_r": 0.36, "Sx_f": 0.0, "Sy_f": 0.16},
    {"name": "drifting", "type": "drifting", "Md_Nm": 545.0,
     "v": 13.63, "sigma": 4.02, "omega": -0.39, "Omega_r": 54.64, "Omega_f": 46.33,
     "Sx_r": 0.17, "Sy_r": -0.28, "Sx_f": 0.0, "Sy_f": -0.18},
]

# Eq (41): the LQR gains at the drifting state C and the donut D (gamma = 10 deg,
# Md = 696.7 N m, Q = I, R = I/2); rows gamma, Md; columns v, sigma, omega,
# Omega_r, Omega_f.
EQ41 = {
    "drifting": ("K_C", [[-3.2418, 2.0429, -7.9585, -0.0197, -1.1311],
                         [-0.2272, -0.1002, 0.2201, -0.0315, -0.0023]]),
    "donut": ("K_D", [[2.1612, 5.2897, -13.0428, 0.1002, 0.9900],
                      [-0.2204, 0.0926, -0.3553, -0.0235, -0.0023]]),
}
EQ41_ROWS = ("gamma", "Md")
EQ41_COLS = ("v", "sigma", "omega", "Omega_r", "Omega_f")

# Table B1: tire forces at Fz = 5000 N; "combined" is the paper's analytical
# approximation (20), "exact" its numerical computation (App. B).
TABLEB1_FZ = 5000.0
# The analytical column is model (20) to every printed digit at the round slips
# "Sx_used", "Sy_used", not at the printed ones (README, "Model notes"); both
# are computed and shown.
TABLEB1 = [
    {"Sx": "0.0474", "Sy": "0.0525", "Sx_used": "0.05", "Sy_used": "0.05",
     "combined": {"Fx": 2332.0, "Fy": 1438.0, "Mz": -21.54},
     "exact": {"Fx": 2427.0, "Fy": 1235.0, "Mz": -15.53}},
    {"Sx": "0.0474", "Sy": "0.2522", "Sx_used": "0.05", "Sy_used": "0.25",
     "combined": {"Fx": 689.0, "Fy": 3038.0, "Mz": 6.89},
     "exact": {"Fx": 735.0, "Fy": 3027.0, "Mz": 15.59}},
    {"Sx": "0.1374", "Sy": "0.0470", "Sx_used": "0.14", "Sy_used": "0.05",
     "combined": {"Fx": 2914.0, "Fy": 991.0, "Mz": 1.41},
     "exact": {"Fx": 2999.0, "Fy": 755.0, "Mz": 1.15}},
]
TABLEB1_UNITS = {"Fx": "N", "Fy": "N", "Mz": "N m"}


class InputError(Exception):
    pass


def load_json(path):
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        raise InputError(f"{path}: missing (run its step of scripts/reproduce-paper.sh)")
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not valid JSON ({e})")


def number(obj, key, where):
    if not isinstance(obj, dict) or key not in obj:
        raise InputError(f"{where}: no field '{key}'")
    x = obj[key]
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise InputError(f"{where}: field '{key}' is not a finite number: {x!r}")
    return float(x)


def write_atomic(path, text):
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=os.path.basename(path) + ".tmp.", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; outputs are ordinary files
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def to_csv(header, rows):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["%.17g" % x if isinstance(x, float) else x for x in r])
    return buf.getvalue()


# --- Table 2 ------------------------------------------------------------------

def pick_state(row, doc, where):
    """The state of the row's type; among several, the nearest to the published one."""
    states = doc.get("states") if isinstance(doc, dict) else None
    if not isinstance(states, list):
        raise InputError(f"{where}: no 'states' list")
    cands = [s for s in states if isinstance(s, dict) and s.get("type") == row["type"]]
    if not cands:
        found = ", ".join(str(s.get("type")) for s in states if isinstance(s, dict)) or "none"
        raise InputError(f"{where}: no state of type '{row['type']}' (found: {found})")

    def distance(s):
        return sum(((number(s, q, where) - row[q]) / max(abs(row[q]), 1.0)) ** 2
                   for q in ("v", "sigma", "omega"))

    return min(cands, key=distance), len(cands)


def cmd_table2(d):
    out_rows = []
    for row in TABLE2:
        where = os.path.join(d, f"steady_{row['name']}.json")
        doc = load_json(where)
        inputs = doc.get("inputs", {}) if isinstance(doc, dict) else {}
        md = number(inputs, "Md_Nm", where + " inputs")
        gamma = number(inputs, "gamma_rad", where + " inputs")
        if abs(md - row["Md_Nm"]) > 1e-9 or abs(gamma - math.radians(GAMMA_DEG)) > 1e-9:
            raise InputError(f"{where}: inputs Md={md}, gamma={gamma} rad are not those of "
                             f"the {row['name']} row (Md={row['Md_Nm']}, gamma={GAMMA_DEG} deg)")
        state, n = pick_state(row, doc, where)
        for q, _ in TABLE2_QUANTITIES:
            number(state, q, where)
        out_rows.append({"name": row["name"], "Md_Nm": md, "gamma_rad": gamma,
                         "n_candidates": n, "state": state})
    write_atomic(os.path.join(d, "table2.json"),
                 json.dumps({"gamma_deg": GAMMA_DEG, "rows": out_rows}, indent=2) + "\n")
    header = ["row", "Md [N m]"] + [f"{q} [{u}]" for q, u in TABLE2_QUANTITIES] + \
             ["n_unstable", "type"]
    rows = [[r["name"], r["Md_Nm"]] + [float(r["state"][q]) for q, _ in TABLE2_QUANTITIES] +
            [r["state"].get("n_unstable", ""), r["state"].get("type", "")] for r in out_rows]
    write_atomic(os.path.join(d, "table2.csv"), to_csv(header, rows))
    print(f"[paper]   wrote {d}/table2.json, {d}/table2.csv")


# --- Table B1 -----------------------------------------------------------------

def slip_pairs(row):
    return [(row["Sx"], row["Sy"], "printed"), (row["Sx_used"], row["Sy_used"], "round")]


def cmd_tableB1(d):
    out_rows = []
    for row in TABLEB1:
        for sx, sy, kind in slip_pairs(row):
            for model in ("combined", "exact"):
                where = os.path.join(d, f"tire_Sx{sx}_Sy{sy}_{model}.json")
                doc = load_json(where)
                out_rows.append({"Sx": float(sx), "Sy": float(sy), "slips": kind,
                                 "model": model,
                                 **{q: number(doc, q, where) for q in ("Fx", "Fy", "Mz")}})
    write_atomic(os.path.join(d, "tableB1.json"),
                 json.dumps({"Fz_N": TABLEB1_FZ, "rows": out_rows}, indent=2) + "\n")
    header = ["Sx [-]", "Sy [-]", "slips", "model", "Fx [N]", "Fy [N]", "Mz [N m]"]
    rows = [[r["Sx"], r["Sy"], r["slips"], r["model"], r["Fx"], r["Fy"], r["Mz"]]
            for r in out_rows]
    write_atomic(os.path.join(d, "tableB1.csv"), to_csv(header, rows))
    print(f"[paper]   wrote {d}/tableB1.json, {d}/tableB1.csv")


# --- comparison ---------------------------------------------------------------

def comparison_rows(d):
    """(label, published, computed, note) rows."""
    rows = []
    t2 = load_json(os.path.join(d, "table2.json"))
    by_name = {r.get("name"): r for r in t2.get("rows", [])}
    for row in TABLE2:
        got = by_name.get(row["name"])
        if got is None:
            raise InputError(f"{d}/table2.json: no row '{row['name']}'")
        for q, unit in TABLE2_QUANTITIES:
            label = f"Table 2 {row['name']} (Md={row['Md_Nm']:g}) {q} [{unit}]"
            value = number(got["state"], q, f"{d}/table2.json")
            # Two printed decimals: matched when the value rounds to them.
            note = "printed digits" if abs(value - row[q]) <= 0.005 + 1e-12 else "differs, README"
            rows.append((label, row[q], value, note))
    tb = load_json(os.path.join(d, "tableB1.json"))

    def find(model, sx, sy):
        got = [r for r in tb.get("rows", []) if r.get("model") == model and
               abs(r.get("Sx", math.nan) - float(sx)) < 1e-12 and
               abs(r.get("Sy", math.nan) - float(sy)) < 1e-12]
        if not got:
            raise InputError(f"{d}/tableB1.json: no {model} row for Sx={sx}, Sy={sy}")
        return got[0]

    for row in TABLEB1:
        for model, column in (("combined", "analytical"), ("exact", "numerical")):
            used = find(model, row["Sx_used"], row["Sy_used"])
            printed = find(model, row["Sx"], row["Sy"])
            for q in ("Fx", "Fy", "Mz"):
                label = (f"Table B1 {column} Sx={row['Sx_used']} Sy={row['Sy_used']} "
                         f"{q} [{TABLEB1_UNITS[q]}]")
                pub = row[model][q]
                got = number(used, q, f"{d}/tableB1.json")
                rel = 100.0 * (got - pub) / abs(pub)
                note = (f"{rel:+.1f} %; at printed slips Sx={row['Sx']} Sy={row['Sy']}: "
                        f"{number(printed, q, f'{d}/tableB1.json'):.6g}")
                rows.append((label, pub, got, note))
    for state, (name, published) in EQ41.items():
        path = os.path.join(d, f"lqr_{state}.json")
        k = load_json(path).get("K")
        if not (isinstance(k, list) and len(k) == 2 and all(len(r) == 5 for r in k)):
            raise InputError(f"{path}: no 2 x 5 gain 'K'")
        for i, rname in enumerate(EQ41_ROWS):
            for j, cname in enumerate(EQ41_COLS):
                pub, got = published[i][j], float(k[i][j])
                # Four printed decimals: matched when the value rounds to them.
                note = ("printed digits" if abs(got - pub) <= 0.00005 + 1e-12 else
                        f"ratio {got / pub:.3g}; not an LQR gain of vbif's A, B (README)")
                rows.append((f"Eq 41 {name}[{rname},{cname}]", pub, got, note))
    return rows


def cmd_compare(d):
    rows = comparison_rows(d)
    w = max(len("quantity"), max(len(r[0]) for r in rows))
    print(f"{'quantity':<{w}}  {'published':>10}  {'computed':>12}  {'difference':>11}  note")
    print("-" * (w + 60))
    for label, pub, got, note in rows:
        print(f"{label:<{w}}  {pub:>10.4g}  {got:>12.6g}  {got - pub:>+11.4g}  {note}")


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("command", choices=["table2", "tableB1", "compare"])
    ap.add_argument("--dir", default="out/paper", help="folder of the outputs (default out/paper)")
    args = ap.parse_args(argv)
    try:
        {"table2": cmd_table2, "tableB1": cmd_tableB1, "compare": cmd_compare}[args.command](
            args.dir)
    except InputError as e:
        print(f"compare_paper.py {args.command}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
