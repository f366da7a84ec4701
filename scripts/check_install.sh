#!/usr/bin/env bash
# Checks rcm as an installed library (issue 49), on a built build folder:
#   scripts/check_install.sh BUILD_DIR [WORK_DIR]
# 1. `cmake --install BUILD --prefix P`, then the prefix moved (mv P Q): Q/bin/rcm
#    matches graf 1 -> 3 with the shipped model, found under Q/share/rcm/models
#    (not through the source tree), and loads its LibTorch commands from Q/lib/rcm;
# 2. examples/cpp built against Q (find_package(rcm), not the build tree) gives
#    the same matches as `rcm match`;
# 3. `import rcm` from Q's site folder, pkg-config's rcm.pc, and one version
#    everywhere (CMake package, rcm --version, rcm.__version__, .deb);
# 4. `cpack -G DEB`: rcm_<version>_amd64.deb whose Depends names Debian packages
#    and whose files hold usr/bin/rcm, the models, the libraries and the package.
set -euo pipefail
BUILD=$(cd "$1" && pwd)
SRC=$(cd "$(dirname "$0")/.." && pwd)
WORK=${2:-$(mktemp -d)}
SAMPLES=/usr/share/doc/opencv-doc/examples/data
# Debian's interpreter, the one the install targets (a pyenv python3 first on PATH has no numpy).
PY=${RCM_PYTHON:-$( [ -x /usr/bin/python3 ] && echo /usr/bin/python3 || echo python3 )}
rm -rf "$WORK" && mkdir -p "$WORK"
fail() { echo "check_install: FAILED: $*" >&2; exit 1; }

VERSION=$(sed -n 's/^CMAKE_PROJECT_VERSION:STATIC=//p' "$BUILD/CMakeCache.txt")
[ -n "$VERSION" ] || fail "no CMAKE_PROJECT_VERSION in $BUILD/CMakeCache.txt"
echo "== install (version $VERSION)"
cmake --install "$BUILD" --prefix "$WORK/P" > "$WORK/install.log"
mv "$WORK/P" "$WORK/Q"
Q=$WORK/Q
for f in bin/rcm lib/librcm_cv.so lib/librcm_cv.so.${VERSION%.*} lib/librcm_learned.so.${VERSION%.*} \
         lib/rcm/librcm_torch_commands.so include/rcm/matching/matcher.h \
         share/rcm/models/rcm.safetensors share/rcm/models/rcm_lite.safetensors \
         share/rcm/models/MODEL_CARD.md share/rcm/models/LICENSE.alike \
         share/rcm/models/LICENSE.magicpoint share/rcm/models/LICENSE.lund lib/cmake/rcm/rcmConfig.cmake \
         lib/cmake/rcm/rcmConfigVersion.cmake lib/pkgconfig/rcm.pc; do
  [ -e "$Q/$f" ] || fail "the install has no $f"
done
soname=$(objdump -p "$Q/lib/librcm_cv.so" | awk '/SONAME/ {print $2}')
[ "$soname" = "librcm_cv.so.${VERSION%.*}" ] || fail "librcm_cv's SONAME is '$soname'"
if grep -rl --include='*.cmake' "$SRC\|$BUILD" "$Q/lib/cmake/rcm" >/dev/null; then
  fail "the CMake package names the source or build tree: $(grep -rl "$SRC\|$BUILD" "$Q/lib/cmake/rcm")"
fi

echo "== the moved prefix's rcm, from a folder of its own"
cd "$WORK"
got=$(env -u RCM_MODELS_DIR "$Q/bin/rcm" --version)
[ "$got" = "rcm $VERSION" ] || fail "rcm --version says '$got'"
env -u RCM_MODELS_DIR "$Q/bin/rcm" match "$SAMPLES/graf1.png" "$SAMPLES/graf3.png" \
    --output "$WORK/graf.txt" 2>&1 | tee "$WORK/match.log"
grep -q "^rcm: [1-9][0-9]* matches" "$WORK/match.log" || fail "rcm match did not match"
# The models it used are the prefix's, not the source tree's.
(cd "$WORK" && strace -f -e trace=openat -o "$WORK/strace.txt" env -u RCM_MODELS_DIR \
   "$Q/bin/rcm" match "$SAMPLES/graf1.png" "$SAMPLES/graf3.png" --resize 320 > /dev/null 2>&1) ||
  true
if [ -s "$WORK/strace.txt" ]; then
  grep -q "$Q/share/rcm/models/rcm.safetensors" "$WORK/strace.txt" ||
    grep -q "$Q/lib/../share/rcm/models/rcm.safetensors" "$WORK/strace.txt" ||
    fail "rcm match did not read $Q/share/rcm/models/rcm.safetensors"
  if grep -q "$SRC/models" "$WORK/strace.txt"; then fail "rcm match read the source tree's models"; fi
fi
env -u RCM_MODELS_DIR "$Q/bin/rcm" train --help > /dev/null ||
  fail "rcm train (the LibTorch commands in lib/rcm) did not start"

echo "== examples/cpp against the moved prefix"
cmake -S "$SRC/examples/cpp" -B "$WORK/example" -DCMAKE_PREFIX_PATH="$Q" \
      -DCMAKE_BUILD_TYPE=Release > "$WORK/example_configure.log" ||
  { cat "$WORK/example_configure.log"; fail "examples/cpp does not configure against $Q"; }
grep -q "rcm_DIR:PATH=$Q/lib/cmake/rcm" "$WORK/example/CMakeCache.txt" ||
  fail "examples/cpp found another rcm: $(grep rcm_DIR "$WORK/example/CMakeCache.txt")"
cmake --build "$WORK/example" -j2 > "$WORK/example_build.log" ||
  { cat "$WORK/example_build.log"; fail "examples/cpp does not build"; }
env -u RCM_MODELS_DIR "$WORK/example/match_two_images" "$SAMPLES/graf1.png" "$SAMPLES/graf3.png" \
    1000000 > "$WORK/example.txt"
head -1 "$WORK/example.txt"
"$PY" - "$WORK/graf.txt" "$WORK/example.txt" <<'PY' || fail "examples/cpp's matches differ from rcm match's"
import sys
import numpy as np
cli = np.loadtxt(sys.argv[1], comments="#", dtype=np.float32, ndmin=2)
lines = open(sys.argv[2]).read().split("\n")
count = int(lines[0].split()[0])
ex = np.array([[float(v) for v in l.split()] for l in lines[1:] if l.strip()], np.float32)
assert count == len(cli) == len(ex), (count, len(cli), len(ex))
err = np.abs(cli - ex).max() if len(ex) else 0.0
assert err == 0.0, f"largest difference {err}"
print(f"examples/cpp: the same {count} matches as rcm match (largest difference {err:.2g})")
PY

echo "== Python and pkg-config from the moved prefix"
PYDIR=$(ls -d "$Q"/lib/python3*/*-packages 2>/dev/null | head -1)
[ -n "$PYDIR" ] || fail "no Python package under $Q/lib"
pyver=$(cd "$WORK" && PYTHONPATH="$PYDIR" "$PY" -c "import rcm; print(rcm.__version__)")
[ "$pyver" = "$VERSION" ] || fail "rcm.__version__ is '$pyver'"
pcver=$(PKG_CONFIG_PATH="$Q/lib/pkgconfig" pkg-config --modversion rcm)
[ "$pcver" = "$VERSION" ] || fail "pkg-config says '$pcver'"
pcflags=$(PKG_CONFIG_PATH="$Q/lib/pkgconfig" pkg-config --cflags --libs rcm)
case "$pcflags" in *"-I$Q/"*) ;; *) fail "rcm.pc does not point into $Q: $pcflags" ;; esac

echo "== the Debian package"
(cd "$BUILD" && cpack -G DEB -B "$WORK/deb" > "$WORK/cpack.log" 2>&1) ||
  { cat "$WORK/cpack.log"; fail "cpack -G DEB failed"; }
DEB=$WORK/deb/rcm_${VERSION}_amd64.deb
[ -f "$DEB" ] || fail "no $DEB ($(ls "$WORK/deb"))"
depends=$(dpkg-deb -f "$DEB" Depends)
echo "Depends: $depends"
for p in libtorch1.13 libopencv-core406 libopenblas0-openmp python3; do
  echo "$depends" | grep -q "\b$p\b" || fail "Depends does not name $p"
done
dpkg-deb -f "$DEB" Version | grep -qx "$VERSION" || fail "the package's version is not $VERSION"
dpkg-deb -c "$DEB" > "$WORK/deb_contents.txt"
for f in ./usr/bin/rcm ./usr/share/rcm/models/rcm.safetensors ./usr/share/rcm/models/rcm_lite.safetensors \
         ./usr/lib/rcm/librcm_torch_commands.so ./usr/include/rcm/matching/matcher.h \
         ./usr/lib/cmake/rcm/rcmConfig.cmake ./usr/lib/python3/dist-packages/rcm/__init__.py; do
  grep -q " $f\( \|$\)" "$WORK/deb_contents.txt" || fail "the package has no $f"
done
if grep -q "python3\.[0-9]*/dist-packages" "$WORK/deb_contents.txt"; then
  fail "the package puts the Python module where /usr's python3 does not look"
fi
echo "check_install: all passed ($DEB, $(du -h "$DEB" | cut -f1))"
