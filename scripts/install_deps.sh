#!/usr/bin/env bash
# Installs everything rcm needs to build, test and run, from Debian's archive.
# Idempotent; run as root (or with sudo) on Debian 12.
set -euo pipefail
SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO=sudo; fi
PACKAGES=(
  build-essential cmake ccache pkg-config
  strace                  # scripts/check_install.sh: which models an installed rcm reads
  libtorch-dev            # LibTorch 1.13 (network, training)
  libopenblas0-openmp     # fast BLAS for LibTorch (the reference BLAS is ~30x slower)
  libdnnl-dev             # oneDNN's headers: attention's CPU products call it directly (model/cpu_matmul.cc)
  libopencv-dev           # images, drawing, geometry
  libgtest-dev libgmock-dev libbenchmark-dev
  libcli11-dev nlohmann-json3-dev
  python3-torch python3-numpy   # checkpoint converter (scripts/convert_checkpoint.py)
  pybind11-dev python3-dev python3-pytest python3-opencv   # `import rcm` (python/), its tests and example
  opencv-doc              # real sample pairs (graf, box) for the README's first command
  colmap libsqlite3-dev   # rcm sfm: COLMAP 3.8's verification and mapper, its database
  python3-distributed     # rcm sfm on a Dask cluster (python/rcm/distributed.py) and its tests
  clang libclang-rt-14-dev   # fuzzing and sanitizer builds (scripts/fuzz.sh, build-asan)
  libcpp-httplib-dev      # rcm serve's HTTP server (src/rcm/serve/)
  libhdf5-dev python3-h5py   # hloc's features.h5 / matches.h5 (rcm match --pairs --hloc) and its test
  chromium                # rcm serve's page in a real browser (tests/browser/; node and npm are the machine's own)
)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
# playwright-core (npm) for the browser test of rcm serve's page: it drives
# Debian's Chromium and downloads no browser of its own. Without npm the test
# is skipped with a message.
if command -v npm >/dev/null; then
  (cd "$(dirname "$0")/../tests/browser" && npm ci --no-audit --no-fund --loglevel=error) ||
    echo "install_deps: npm ci failed in tests/browser; the browser test will be skipped" >&2
fi
