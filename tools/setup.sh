#!/usr/bin/env bash
# graspmap set-up for a fresh Debian 12 machine, run as root from the repository root.
#   bash tools/setup.sh demo   install dependencies, build, run the default job
#   bash tools/setup.sh test   install dependencies, build, run every test
# Both are idempotent: apt skips what is installed and the build is incremental.
set -euo pipefail
mode=${1:-}
case "$mode" in demo|test) ;; *) echo "usage: bash tools/setup.sh demo|test" >&2; exit 2 ;; esac
cd "$(dirname "$0")/.."

packages=(build-essential cmake ninja-build pkg-config python3
  libeigen3-dev libfcl-dev libcgal-dev libtbb-dev libassimp-dev liburdfdom-dev libtinyxml2-dev
  libtomlplusplus-dev libcli11-dev libspdlog-dev libfmt-dev nlohmann-json3-dev libnanoflann-dev
  libxxhash-dev libgtest-dev libgmock-dev libbenchmark-dev libqhull-dev libglpk-dev libssl-dev openssl
  libhdf5-dev hdf5-tools hdf5-filter-plugin hdf5-filter-plugin-blosc-serial libopenmpi-dev openmpi-bin
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler python3-grpcio python3-protobuf
  libmujoco-dev pybind11-dev python3-dev python3-numpy chromium fonts-dejavu-core)
# The viewer's three.js and esbuild come from the npm registry (viewer/package-lock.json);
# Node.js and npm from Debian when the machine has none.
command -v npm >/dev/null 2>&1 || packages+=(nodejs npm)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# npm ci only when the lock file changed since the last install (the stamp), so reruns
# need no network.
if ! cmp -s viewer/package-lock.json viewer/node_modules/.graspmap-lock; then
  npm ci --prefix viewer --no-audit --no-fund --loglevel=error
  cp viewer/package-lock.json viewer/node_modules/.graspmap-lock
fi

jobs=$(nproc)
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DGRASPMAP_WERROR=ON
cmake --build build -j "$jobs"

if [ "$mode" = demo ]; then
  # The default job: a small map of the bundled DLR-HIT Hand II-like hand on the thesis
  # cylinder (jobs/examples/default.toml), then its statistics. An interrupted run
  # resumes when rerun.
  mkdir -p build/maps
  ./build/cli/graspmap build jobs/examples/default.toml -o build/maps/default.h5
  ./build/cli/graspmap stats build/maps/default.h5
  # ... and the map as a page that opens offline in any browser (viewer/README.md).
  ./build/cli/graspmap view build/maps/default.h5 -o build/maps/default.html --min-share 0.3
else
  ctest --test-dir build --output-on-failure -j "$jobs"
fi
