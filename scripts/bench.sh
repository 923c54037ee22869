#!/usr/bin/env bash
# Builds vbif (scripts/setup.sh) and runs every benchmark program
# build/bin/bench_* (from bench/*.cc), printing their output. Exits non-zero if
# any benchmark fails.
#
#   scripts/bench.sh              # all benchmarks
#   scripts/bench.sh continuation # only bench_continuation
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."

log() { printf '[bench] %s\n' "$*"; }

bash scripts/setup.sh

shopt -s nullglob
if (($#)); then
  programs=()
  for name in "$@"; do
    [[ -x build/bin/bench_$name ]] || { log "no benchmark build/bin/bench_$name" >&2; exit 2; }
    programs+=("build/bin/bench_$name")
  done
else
  programs=(build/bin/bench_*)
fi

if ((${#programs[@]} == 0)); then
  log "no benchmark programs (bench/*.cc) yet"
  exit 0
fi

failed=0
for prog in "${programs[@]}"; do
  [[ -x "$prog" ]] || continue
  log "running $prog"
  start=$(date +%s.%N)
  if "$prog"; then
    log "$(basename "$prog"): ok ($(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN{printf "%.2f", b-a}') s)"
  else
    log "$(basename "$prog"): FAILED"
    failed=$((failed + 1))
  fi
done
log "${#programs[@]} benchmark(s), $failed failed"
((failed == 0))
