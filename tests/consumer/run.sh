#!/usr/bin/env bash
# Installs the build tree BUILD into a scratch prefix, builds the embedding example SOURCE against
# it through find_package(motionspace) alone, and runs it.
set -euo pipefail
build=$1 source=$2 work=$3
rm -rf "$work"
mkdir -p "$work"
cmake --install "$build" --prefix "$work/prefix" > "$work/install.log"
test -f "$work/prefix/lib/cmake/motionspace/motionspaceConfig.cmake"
test -f "$work/prefix/include/motionspace/config.h"
cmake -S "$source" -B "$work/build" -DCMAKE_PREFIX_PATH="$work/prefix" -DCMAKE_BUILD_TYPE=Release > "$work/configure.log"
cmake --build "$work/build" -j 2 > "$work/build.log"
out=$("$work/build/embed_motionspace")
echo "$out"
grep -q "^body: 6140 vertices, 24 joints$" <<< "$out"
grep -q "^decoded: 100 anchors" <<< "$out"
# The Python package from the installed tree alone (no build tree on the path).
site=$(find "$work/prefix/lib" -maxdepth 3 -type d -name dist-packages | head -1)
test -n "$site"
(cd "$work" && PYTHONPATH="$site" /usr/bin/python3 -c "import motionspace, sys; assert motionspace.__file__.startswith('$site'), motionspace.__file__; print('python:', motionspace.BodyModel.load('procedural'))")
