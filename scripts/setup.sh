#!/usr/bin/env bash
# Installs what is missing (Debian 12 packages only), then configures and builds rheodem (Release) in build/.
# Usage: bash scripts/setup.sh            (as root, or with sudo available; otherwise prints the apt-get line)
# Environment: BUILD_DIR (default build), BUILD_TYPE (default Release), JOBS (default nproc).
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(g++ cmake make pkg-config libopenmpi-dev openmpi-bin libeigen3-dev libhdf5-openmpi-dev hdf5-tools
          libmetis-dev catch2 libcli11-dev libtoml11-dev nlohmann-json3-dev python3-h5py python3-matplotlib
          python3-numpy python3-scipy clang-format lammps slurm-wlm munge)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  if [ "$(id -u)" -eq 0 ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
  elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
    sudo apt-get update -qq
    sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
  else
    echo "setup: missing packages; run as root:" >&2
    echo "  apt-get install -y --no-install-recommends ${missing[*]}" >&2
    exit 1
  fi
fi

build_dir=${BUILD_DIR:-build}
cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE="${BUILD_TYPE:-Release}" -DRHEODEM_WERROR=ON >/dev/null
cmake --build "$build_dir" -j "${JOBS:-$(nproc)}"
echo "setup: built $build_dir/rheodem"
