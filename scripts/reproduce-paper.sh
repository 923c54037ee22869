#!/usr/bin/env bash
# Reproduces the paper's tables and tire figures into out/paper/ and prints a
# comparison of computed against published values.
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
  for pair in 0.0474:0.0525 0.0474:0.2522 0.1374:0.0470; do
    sx=${pair%%:*}
    sy=${pair#*:}
    for model in combined exact; do
      capture "$OUT/tire_Sx${sx}_Sy${sy}_${model}.json" \
        "$VBIF" tire --Fz 5000 --Sx "$sx" --Sy "$sy" --model "$model" --json
    done
  done
  "$PY" scripts/compare_paper.py tableB1 --dir "$OUT"
}

# Fig 6: the adhesion ellipse (18) at Fz = 5000 N, from a slip grid.
# TODO(lead): set the tire-grid flags to the final interface of `vbif tire-grid`.
step_fig6() {
  capture "$OUT/fig6_grid.csv" \
    "$VBIF" tire-grid --Fz 5000 --Sx=-0.5:0.5:201 --Sy=-0.5:0.5:201 --model combined
}

# Fig 7 (and B.3): Fx, Fy, Mz over (Sx, Sy) for both tire models, then the plots
# of Figs 6 and 7 from the CSVs.
# TODO(lead): set the tire-grid flags to the final interface of `vbif tire-grid`.
step_fig7() {
  local model
  for model in combined exact; do
    capture "$OUT/fig7_${model}.csv" \
      "$VBIF" tire-grid --Fz 5000 --Sx=-0.5:0.5:101 --Sy=-0.5:0.5:101 --model "$model"
  done
  # TODO(lead): remove this skip once scripts/plot_tire.py exists.
  if [[ ! -f scripts/plot_tire.py ]]; then
    skip "fig6/fig7 plots: scripts/plot_tire.py does not exist yet (CSVs are in $OUT)"
    return 0
  fi
  "$PY" scripts/plot_tire.py --in "$OUT" --out "$OUT"
}

# The comparison table: computed against published values (stdout).
step_compare() {
  "$PY" scripts/compare_paper.py compare --dir "$OUT"
}

all_steps=(table2 tableB1 fig6 fig7 compare)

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
