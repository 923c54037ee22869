#!/usr/bin/env bash
# Reproduces the paper's tables, tire figures and bifurcation diagrams into
# out/paper/ and prints a comparison of computed against published values.
#
#   scripts/reproduce-paper.sh            # all steps
#   scripts/reproduce-paper.sh table2 fig7  # only the named steps
#
# Each step is a shell function step_<name>; a failing step stops the run with
# a non-zero exit status and names the step. Outputs are written to a temporary
# name and renamed, so a failed step never leaves a half-written file.
set -Eeuo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."

OUT=out/paper
VBIF=build/bin/vbif
PY=/usr/bin/python3

log() { printf '[paper] %s\n' "$*"; }
skip() { printf '[paper] SKIP %s\n' "$*"; }

current_step=setup
trap 'printf "[paper] FAILED in step %s (exit %s)\n" "$current_step" "$?" >&2' ERR

# capture FILE CMD...: runs CMD with stdout to FILE (atomically).
capture() {
  local file=$1 tmp
  shift
  tmp=$(mktemp "$file.tmp.XXXXXX")
  printf '[paper]   %s > %s\n' "$*" "$file"
  if ! "$@" >"$tmp"; then
    rm -f "$tmp"
    printf '[paper] command failed: %s\n' "$*" >&2
    return 1
  fi
  mv -f "$tmp" "$file"
}

# --- steps -------------------------------------------------------------------

# Table 2: the three steady states at gamma = 5 deg (MDBM over the default box).
step_table2() {
  local name md
  for row in cornering:200 donut:622 drifting:545; do
    name=${row%%:*}
    md=${row#*:}
    capture "$OUT/steady_${name}.json" \
      "$VBIF" steady --model 5dof --gamma-deg 5 --Md "$md" --json
  done
  # Picks the state of the row's type from each run -> table2.json, table2.csv.
  "$PY" scripts/compare_paper.py table2 --dir "$OUT"
}

# Table B1: combined-slip (analytical) and exact (App. B) tire at Fz = 5000 N.
step_tableB1() {
  local pair sx sy model
  # The printed slips, and the round slips at which the analytical column is
  # model (20) to every printed digit (README, "Model notes").
  for pair in 0.0474:0.0525 0.0474:0.2522 0.1374:0.0470 0.05:0.05 0.05:0.25 0.14:0.05; do
    sx=${pair%%:*}
    sy=${pair#*:}
    for model in combined exact; do
      capture "$OUT/tire_Sx${sx}_Sy${sy}_${model}.json" \
        "$VBIF" tire --Fz 5000 --Sx "$sx" --Sy "$sy" --model "$model" --json
    done
  done
  "$PY" scripts/compare_paper.py tableB1 --dir "$OUT"
}

# run_study FIG [POST]: runs the study examples/studies/FIG.toml into a fresh
# temporary folder, then POST TMP if given (to add files before the rename),
# and renames it to $OUT/FIG once everything in it is there (no stale task
# folders from an older study, no half-written folder on failure).
run_study() {
  local fig=$1 dir="$OUT/$1" tmp
  tmp=$(mktemp -d "$dir.tmp.XXXXXX")
  chmod 755 "$tmp"
  printf '[paper]   vbif run examples/studies/%s.toml -> %s\n' "$fig" "$dir"
  if ! "$VBIF" run "examples/studies/$fig.toml" --out "$tmp" >"$tmp.log" ||
      { (($# > 1)) && ! "$2" "$tmp"; }; then
    cat "$tmp.log" >&2
    rm -rf "$tmp" "$tmp.log"
    printf '[paper] command failed: vbif run examples/studies/%s.toml\n' "$fig" >&2
    return 1
  fi
  rm -f "$tmp.log"
  replace_dir "$tmp" "$dir"
}

# replace_dir TMP DIR: TMP becomes DIR.
replace_dir() {
  rm -rf "$2"
  mv "$1" "$2"
}

# Fig 3: the traditional 2.5-DoF model at gamma = 10 deg (examples/studies/fig3.toml):
# branches of steady states in v (task folder branches/) and the five steady states
# at v = 6.3 m/s (task steady_v6.3, saved as steady_v6.3.json beside them), then the
# plot from these files.
# The steady states at v = 6.3 m/s, saved beside the branches (before the rename).
fig3_steady_json() { cp "$1/steady_v6.3/log.txt" "$1/steady_v6.3.json"; }

step_fig3() {
  run_study fig3 fig3_steady_json
  "$PY" scripts/plot_branches.py fig3 --in "$OUT/fig3/branches" \
    --steady "$OUT/fig3/steady_v6.3.json" --out "$OUT"
}

# Fig 6: the adhesion ellipse (18) at Fz = 5000 N.
step_fig6() {
  mkdir -p "$OUT/tire"
  "$VBIF" tire-grid --Fz 5000 --Sx=-0.5:0.5:101 --Sy=-0.5:0.5:101 --model combined \
    --out "$OUT/tire/combined.csv" --ellipse-out "$OUT/tire/ellipse.csv"
}

# Fig 7 (and Fig B3): Fx, Fy, Mz over (Sx, Sy), the pure-slip curves, the exact
# model on the same grid, then the plots of Figs 6, 7 and B3 from the CSVs.
step_fig7() {
  mkdir -p "$OUT/tire"
  [[ -f "$OUT/tire/combined.csv" ]] || step_fig6
  "$VBIF" tire-grid --Fz 5000 --Sx=-0.5:0.5:401 --Sy 0 --out "$OUT/tire/pure_x.csv"
  "$VBIF" tire-grid --Fz 5000 --Sx 0 --Sy=-0.5:0.5:401 --out "$OUT/tire/pure_y.csv"
  "$VBIF" tire-grid --Fz 5000 --Sx=-0.5:0.5:101 --Sy=-0.5:0.5:101 --model exact \
    --out "$OUT/tire/exact.csv"
  "$PY" scripts/plot_tire.py --in "$OUT/tire" --out "$OUT"
}

# Fig 8: branches of steady states in Md at gamma = +-5, +-10, +-15 deg
# (examples/studies/fig8.toml: one task folder gamma_<G> each; the negative
# steering gives the light-red drifting branches), then the 3x3 bifurcation
# diagram from the task folders.
step_fig8() {
  run_study fig8
  "$PY" scripts/plot_branches.py fig8 --in "$OUT/fig8" --out "$OUT"
}

# Fig 9(a): the Hopf curve of the cornering/donut steady state in the (Md, gamma)
# plane for gamma = 3..20 deg and the fold curves (examples/studies/fig9a.toml:
# task folders hopf/ and fold/), then the stability diagram from the Hopf curve.
step_fig9a() {
  run_study fig9a
  "$PY" scripts/plot_branches.py fig9a --in "$OUT/fig9a/hopf" --out "$OUT"
}

# Fig 9(b-g): the periodic orbits from the Hopf point at gamma = 5, 10, 15 deg
# along the paper's segments (examples/studies/fig9bg.toml: Md in [460, 530],
# [480, 550], [500, 550] N m; at 10 deg with the labelled orbits G = 487.7 and
# H = 541.5 N m; task folders gamma_<G>), then the amplitude of v against Md
# with zooms near the Hopf point.
step_fig9bg() {
  run_study fig9bg
  "$PY" scripts/plot_orbits.py fig9bg --in "$OUT/fig9bg" --out "$OUT"
}

# Figs 10-13 (gamma = 10 deg): vbif phase-portrait at the paper's four torques
# into $OUT/sim/md<M>/ (trajectories from a 6 x 6 grid in (arctan(sigma/v),
# omega), the steady states, and the periodic attractor of a long simulation,
# its period detected on a Poincare section: at 487.7 and 541.5 N m these are
# the stable orbits G and H). The attractor runs are long at 487.7 N m, where
# the orbit G is weakly attracting (Re lambda = 0.002 1/s at E).
sim_portraits() {
  local spec md t_orbit dir tmp
  mkdir -p "$OUT/sim"
  for spec in 54.1:0 487.7:6000 541.5:400 696.7:200; do
    md=${spec%%:*}
    t_orbit=${spec#*:}
    dir="$OUT/sim/md$md"
    tmp=$(mktemp -d "$dir.tmp.XXXXXX")
    chmod 755 "$tmp"
    printf '[paper]   vbif phase-portrait --Md %s -> %s\n' "$md" "$dir"
    if ! "$VBIF" phase-portrait --model 5dof --gamma-deg 10 --Md "$md" --grid 6 --t-end 30 \
        --orbit-t-end "$t_orbit" --orbit-periods 3 --out "$tmp" >"$tmp.log"; then
      cat "$tmp.log" >&2
      rm -rf "$tmp" "$tmp.log"
      return 1
    fi
    rm -f "$tmp.log"
    replace_dir "$tmp" "$dir"
  done
}

sim_dirs() { printf '%s ' "$OUT/sim/md54.1" "$OUT/sim/md487.7" "$OUT/sim/md541.5" "$OUT/sim/md696.7"; }

# Fig 10: the phase portraits (simulated attractors drawn as the orbits).
step_fig10() {
  sim_portraits
  # shellcheck disable=SC2046
  "$PY" scripts/plot_simulation.py fig10 --in $(sim_dirs) --out "$OUT"
}

# Fig 11: traces of the centre of gravity (steady-state circles, attractors).
step_fig11() {
  [[ -f "$OUT/sim/md696.7/run.json" ]] || sim_portraits
  # shellcheck disable=SC2046
  "$PY" scripts/plot_simulation.py fig11 --in $(sim_dirs) --out "$OUT"
}

# Figs 12 and 13: time profiles and slips of the orbits G (487.7 N m) and H
# (541.5 N m), the slips against each tire's adhesion ellipse.
step_fig12_13() {
  [[ -f "$OUT/sim/md541.5/orbit.csv" ]] || sim_portraits
  "$PY" scripts/plot_simulation.py fig12 --in "$OUT/sim/md487.7" --out "$OUT"
  "$PY" scripts/plot_simulation.py fig13 --in "$OUT/sim/md541.5" --out "$OUT"
}

# Figs 14-16 (Section 5): closed-loop maneuvers from standstill with the LQR
# controllers (42) at the donut D and the drifting C (gamma = +-10 deg, Md =
# 696.7 N m), run by vbif maneuver from examples/maneuvers/<name>.toml into
# $OUT/maneuvers/<name>/ (trajectory.csv, summary.json). Each figure is drawn
# twice: with the published gains of eq (41) and with the gains vbif computes
# (files *_lqr.toml); the README says which converge.
run_maneuver() {
  local name=$1 dir="$OUT/maneuvers/$1" tmp
  mkdir -p "$OUT/maneuvers"
  tmp=$(mktemp -d "$dir.tmp.XXXXXX")
  chmod 755 "$tmp"
  printf '[paper]   vbif maneuver examples/maneuvers/%s.toml -> %s\n' "$name" "$dir"
  if ! "$VBIF" maneuver "examples/maneuvers/$name.toml" --out "$tmp" >"$tmp.log"; then
    cat "$tmp.log" >&2
    rm -rf "$tmp" "$tmp.log"
    printf '[paper] command failed: vbif maneuver examples/maneuvers/%s.toml\n' "$name" >&2
    return 1
  fi
  sed 's/^/[paper]     /' "$tmp.log"
  rm -f "$tmp.log"
  replace_dir "$tmp" "$dir"
}

step_fig14() {
  local sfx
  for sfx in "" _lqr; do
    run_maneuver "fig14_donut$sfx"
    run_maneuver "fig14_drift$sfx"
    "$PY" scripts/plot_maneuver.py fig14 --in "$OUT/maneuvers/fig14_donut$sfx" \
      "$OUT/maneuvers/fig14_drift$sfx" --out "$OUT" --name "fig14$sfx"
  done
}

# maneuver_figure FIG: runs examples/maneuvers/FIG.toml and FIG_lqr.toml and
# draws each (fig15, fig16: one maneuver folder a figure).
maneuver_figure() {
  local fig=$1 sfx
  for sfx in "" _lqr; do
    run_maneuver "$fig$sfx"
    "$PY" scripts/plot_maneuver.py "$fig" --in "$OUT/maneuvers/$fig$sfx" --out "$OUT" --name "$fig$sfx"
  done
}

step_fig15() { maneuver_figure fig15; }
step_fig16() { maneuver_figure fig16; }

# Eq (41): vbif's LQR gains at C and D (lqr_drifting.json, lqr_donut.json, for
# the comparison table), and whether the published gain is an LQR gain of
# vbif's linearisation for some diagonal weights (scripts/check_eq41.py;
# README, "Model notes").
step_eq41() {
  local state
  for state in drifting donut; do
    capture "$OUT/lqr_$state.json" "$VBIF" lqr --model 5dof --gamma-deg 10 --Md 696.7 \
      --state "$state" --json
  done
  capture "$OUT/eq41.txt" "$PY" scripts/check_eq41.py --vbif "$VBIF"
  sed 's/^/[paper]     /' "$OUT/eq41.txt"
}

# The comparison table: computed against published values (stdout).
step_compare() {
  "$PY" scripts/compare_paper.py compare --dir "$OUT"
}

all_steps=(table2 tableB1 fig3 fig6 fig7 fig8 fig9a fig9bg fig10 fig11 fig12_13 fig14 fig15 fig16 eq41 compare)

# --- main --------------------------------------------------------------------
steps=("$@")
((${#steps[@]})) || steps=("${all_steps[@]}")
for s in "${steps[@]}"; do
  if ! declare -F "step_$s" >/dev/null; then
    printf '[paper] unknown step %s (steps: %s)\n' "$s" "${all_steps[*]}" >&2
    exit 2
  fi
done

bash scripts/setup.sh
mkdir -p "$OUT"

for s in "${steps[@]}"; do
  current_step=$s
  log "step $s"
  "step_$s"
done
current_step=done
log "all steps done; outputs in $OUT/"
