#!/usr/bin/env bash
# Builds the BVH fuzz target with clang's libFuzzer (+ AddressSanitizer and UBSan) and runs it for
# a bounded time on a copy of the seed corpus. Usage: run.sh CLANGXX BUILD_DIR SECONDS
set -euo pipefail
clangxx=$1 build=$2 seconds=${3:-60}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
mkdir -p "$build"
"$clangxx" -std=c++17 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -I"$root/include" \
  "$here/bvh_fuzz.cpp" "$root/src/io/bvh.cpp" "$root/src/io/parse_error.cpp" "$root/src/io/atomic_file.cpp" -o "$build/bvh_fuzz"
rm -rf "$build/corpus" && cp -r "$here/corpus" "$build/corpus"
cd "$build"
./bvh_fuzz -max_total_time="$seconds" -timeout=5 -rss_limit_mb=2048 -max_len=8192 -dict="$here/bvh.dict" -print_final_stats=1 corpus
