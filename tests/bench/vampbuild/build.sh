#!/usr/bin/env bash
# Build VAMP 0.6.4 (vamp-planner, the fastest published motion planner) into the project's
# venv, for tests/bench/bench_clutter.py to run beside cellseq's planner. A benchmark
# companion only: nothing in `make test` or `make demo` needs it.
#
# `pip install vamp-planner` fails without GitHub: its CMake build downloads CPM.cmake and
# CPM then clones nigh, pdqsort, SIMDxorshift and nanobind (with its robin-map submodule).
# This script builds the PyPI sdist with those dependencies fetched beforehand, at the
# commits the sdist pins, and Debian's libeigen3-dev for Eigen:
#   * CPM.cmake v0.40.1 is placed where FetchInitCPM.cmake downloads it; CMake skips a
#     download whose file is already there with the expected SHA-256;
#   * each CPMAddPackage gets -DCPM_<name>_SOURCE=DIR (CPM takes a given source first).
#
# Sources of the dependencies: $VAMP_MIRROR/<owner>+<name>/repo bare git directories (the
# default, /work/.mirror, is where this workplace's fetch tool puts them) or, where that is
# missing and GitHub is reachable, a clone. Usage: tests/bench/vampbuild/build.sh [WORKDIR]
set -euo pipefail

VERSION=0.6.4
ROOT=$(cd "$(dirname "$0")/../../.." && pwd)
PYTHON=${PYTHON:-$ROOT/.venv/bin/python}
WORK=${1:-${TMPDIR:-/tmp}/vamp-build}
MIRROR=${VAMP_MIRROR:-/work/.mirror}
ROBOTS=${VAMP_ROBOTS:-"sphere;ur5;panda"}  # the bench needs the Panda and the UR5 only

# name, GitHub owner/repo, the commit the sdist's cmake/*.cmake pins (robin-map: the
# commit nanobind's ext/robin_map submodule points at, at nanobind's pinned commit) and,
# optionally, the paths the build uses (nigh's tests carry a large data file, not needed).
DEPS=(
  "nigh KavrakiLab/nigh 97130999440647c204e0265d05a997dbd8da4e70 src LICENSE"
  "pdqsort orlp/pdqsort b1ef26a55cdb60d236a5cb199c4234c704f46726"
  "SIMDxorshift lemire/SIMDxorshift 857c1a01df53cf1ee1ae8db3238f0ef42ef8e490"
  "nanobind wjakob/nanobind 9a25aed8a7edfe60ef9ad1c911e57667bc4916c4"
  "robin_map Tessil/robin-map 4ec1bf19c6a96125ea22062f38c2cf5b958e448e"
  "CPM.cmake cpm-cmake/CPM.cmake v0.40.1"
)
CPM_SHA256=117cbf2711572f113bab262933eb5187b08cfc06dce0714a1ee94f2183ddc3ec

if ! dpkg -s libeigen3-dev >/dev/null 2>&1; then
  echo "build.sh: libeigen3-dev is not installed (apt-get install libeigen3-dev)" >&2
  exit 1
fi
for tool in cmake git tar; do
  command -v "$tool" >/dev/null || { echo "build.sh: $tool not found" >&2; exit 1; }
done

mkdir -p "$WORK/src"
cd "$WORK"

# tree NAME REPO REV [PATH...]: the repository's tree at REV (or those paths of it) in src/NAME.
tree() {
  local name=$1 repo=$2 rev=$3 dest=$WORK/src/$1 gitdir=$MIRROR/${2/\//+}/repo
  shift 3
  rm -rf "$dest" && mkdir -p "$dest"
  if [ ! -d "$gitdir" ]; then
    gitdir=$WORK/git/$name.git
    [ -d "$gitdir" ] || git clone --bare --quiet "https://github.com/$repo" "$gitdir"
  fi
  git --git-dir="$gitdir" archive "$rev" "$@" | tar -x -C "$dest"
  echo "$name: $repo at $(git --git-dir="$gitdir" rev-parse --short "$rev^{commit}")"
}
for dep in "${DEPS[@]}"; do
  # shellcheck disable=SC2086
  tree $dep
done
rmdir "$WORK/src/nanobind/ext/robin_map" 2>/dev/null || true
mv "$WORK/src/robin_map" "$WORK/src/nanobind/ext/robin_map"

# The sdist itself, from PyPI (the version pinned above).
if [ ! -f "vamp_planner-$VERSION.tar.gz" ]; then
  "$PYTHON" -m pip download "vamp-planner==$VERSION" --no-deps --no-binary vamp-planner -d .
fi

# CPM.cmake as its release ships it: the tagged file with its version filled in.
BUILD=$WORK/build
mkdir -p "$BUILD/cmake"
sed "s/1.0.0-development-version/${DEPS[5]##* v}/" "$WORK/src/CPM.cmake/cmake/CPM.cmake" \
  >"$BUILD/cmake/CPM.cmake"
echo "$CPM_SHA256  $BUILD/cmake/CPM.cmake" | sha256sum -c --quiet

SRC=$WORK/src
"$PYTHON" -m pip install -v "vamp_planner-$VERSION.tar.gz" \
  --no-deps \
  --config-settings=build-dir="$BUILD" \
  --config-settings=cmake.define.CPM_nigh_SOURCE="$SRC/nigh" \
  --config-settings=cmake.define.CPM_pdqsort_SOURCE="$SRC/pdqsort" \
  --config-settings=cmake.define.CPM_SIMDxorshift_SOURCE="$SRC/SIMDxorshift" \
  --config-settings=cmake.define.CPM_nanobind_SOURCE="$SRC/nanobind" \
  --config-settings=cmake.define.VAMP_ROBOT_MODULES="$ROBOTS" \
  --config-settings=cmake.define.VAMP_ROBOT_STRUCTS="$(echo "$ROBOTS" | sed 's/sphere/Sphere/;s/ur5/UR5/;s/panda/Panda/')" \
  >"$WORK/pip.log" 2>&1 || { tail -40 "$WORK/pip.log" >&2; echo "build.sh: pip failed, log $WORK/pip.log" >&2; exit 1; }

"$PYTHON" -c "import vamp; print('vamp', vamp.robots)"
