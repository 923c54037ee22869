#!/usr/bin/env bash
# The test command: builds (scripts/setup.sh), runs the GoogleTest suites with
# ctest, then checks the installed package: installs build/ into a temporary
# prefix, builds tests/consumer against it with find_package(vbif) and runs it.
#
#   scripts/test.sh               # VBIF_JOBS=N to limit parallelism
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
root=$(pwd)

log() { printf '[test] %s\n' "$*"; }

bash scripts/setup.sh

jobs=${VBIF_JOBS:-$(nproc 2>/dev/null || echo 1)}

log "ctest (-j$jobs)"
ctest --test-dir build --output-on-failure -j "$jobs" | tee build/ctest-summary.log
# The suites' count, for the closing summary line.
ctest_total=$(sed -n 's/.*tests passed, 0 tests failed out of \([0-9]*\).*/\1/p' build/ctest-summary.log)
ctest_total=${ctest_total:-0}

# --- install check -----------------------------------------------------------
tmp=$(mktemp -d -t vbif-install-check.XXXXXX)
trap 'rm -rf "$tmp"' EXIT
prefix=$tmp/prefix

passed=0
failed=0
pass() { log "PASS $1"; passed=$((passed + 1)); }
fail() { log "FAIL $1"; failed=$((failed + 1)); }

log "installing build/ into a temporary prefix"
cmake --install build --prefix "$prefix" >"$tmp/install.log" ||
  { cat "$tmp/install.log"; log "cmake --install failed"; exit 1; }

# 1. A downstream CMake project: find_package(vbif) + vbif::vehicle.
log "consumer project (tests/consumer) against the installed package"
if cmake -S tests/consumer -B "$tmp/consumer-build" -DCMAKE_BUILD_TYPE=Release \
      -DCMAKE_PREFIX_PATH="$prefix" >"$tmp/consumer.log" 2>&1 &&
   cmake --build "$tmp/consumer-build" -j "$jobs" >>"$tmp/consumer.log" 2>&1 &&
   "$tmp/consumer-build/vbif_consumer" >"$tmp/consumer.out" 2>&1 &&
   grep -qx 'consumer ok' "$tmp/consumer.out"; then
  sed 's/^/  /' "$tmp/consumer.out"
  pass "consumer builds, links and runs"
else
  cat "$tmp/consumer.log" "$tmp/consumer.out" 2>/dev/null || true
  fail "consumer builds, links and runs"
fi

# 2. The installed program runs from the installed tree (its RPATH).
if "$prefix/bin/vbif" --help >"$tmp/vbif-help.out" 2>&1; then
  pass "installed bin/vbif runs"
else
  cat "$tmp/vbif-help.out"
  fail "installed bin/vbif runs"
fi

# 3. Nothing installed refers back to the source or build tree.
if grep -rIlF "$root/" "$prefix" >"$tmp/leaks.out" 2>/dev/null; then
  sed 's/^/  refers to the source or build tree: /' "$tmp/leaks.out"
  fail "installed files are relocatable"
elif command -v readelf >/dev/null 2>&1 &&
     find "$prefix" -type f \( -name 'vbif' -o -name '*.so*' \) -exec readelf -d {} + 2>/dev/null |
       grep -E 'R(UN)?PATH' | grep -qF "$root"; then
  fail "installed files are relocatable (an RPATH points into the build tree)"
else
  pass "installed files are relocatable"
fi

echo "consumer: $passed passed, $failed failed"
# One closing line over everything this script ran (ctest suites + install checks).
echo "tests: $((ctest_total + passed)) passed, $failed failed"
((failed == 0))
