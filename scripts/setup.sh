#!/usr/bin/env bash
# Installs the Debian 12 packages vbif needs (only those missing), then
# configures a Release build in build/ and builds it.
#
#   scripts/setup.sh              # idempotent; safe to re-run
#   VBIF_JOBS=1 scripts/setup.sh  # build parallelism (default: nproc)
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."

log() { printf '[setup] %s\n' "$*"; }
die() { printf '[setup] error: %s\n' "$*" >&2; exit 1; }

packages=(
  build-essential
  cmake
  libeigen3-dev
  libsundials-dev
  libnlopt-cxx-dev
  libboost-program-options-dev
  googletest
  libgtest-dev
  libtomlplusplus-dev
  nlohmann-json3-dev
  openmpi-bin
  libopenmpi-dev
  python3
  python3-numpy
  python3-matplotlib
  python3-scipy
)

command -v dpkg-query >/dev/null 2>&1 ||
  die "dpkg-query not found: this script supports Debian 12 (install the packages above by hand elsewhere)"

missing=()
for pkg in "${packages[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null || true)
  if [[ "$status" != *" installed" ]]; then
    missing+=("$pkg")
  fi
done

if ((${#missing[@]} == 0)); then
  log "all ${#packages[@]} Debian packages present"
else
  log "installing ${#missing[@]} missing package(s): ${missing[*]}"
  if [[ $(id -u) -eq 0 ]]; then
    as_root=()
  elif command -v sudo >/dev/null 2>&1; then
    as_root=(sudo)
  else
    die "not root and sudo is not available; install as root: apt-get install ${missing[*]}"
  fi
  "${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update
  "${as_root[@]}" env DEBIAN_FRONTEND=noninteractive \
    apt-get install -y --no-install-recommends "${missing[@]}"
fi

jobs=${VBIF_JOBS:-$(nproc 2>/dev/null || echo 1)}
[[ "$jobs" =~ ^[1-9][0-9]*$ ]] || die "VBIF_JOBS must be a positive integer, got '$jobs'"

log "configuring build/ (Release)"
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
log "building with -j$jobs"
cmake --build build -j "$jobs"
log "done: build/bin/vbif"
