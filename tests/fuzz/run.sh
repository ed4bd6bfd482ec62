#!/usr/bin/env bash
# Builds the fuzz targets with clang's libFuzzer (+ AddressSanitizer and UBSan) and runs each on
# a copy of its seed corpus, for SECONDS each or, with RUNS set, for RUNS executions each.
#   run.sh CLANGXX BUILD_DIR SECONDS CLI [TARGET…]
# BUILD_DIR: the project's build folder (its libmotionspace.a links what the targets do not
# instrument, its CLI writes seed files); targets: bvh and file_fuzz.cpp's (default: all).
# Prints one line per target: executions, crashes; exits non-zero on any crash (kept in
# BUILD_DIR/fuzz/TARGET/crash-*; copy it to tests/fuzz/regressions/TARGET/ with a unit test).
set -euo pipefail
clangxx=$1 build=$(cd "$2" && pwd) seconds=${3:-60} cli=$(cd "$(dirname "$4")" && pwd)/$(basename "$4")
shift 4
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(bvh npz npy ply obj xyz markers_csv train_config checkpoint)
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
out=${FUZZ_WORK:-$build/fuzz}  # the campaign (scripts/fuzz.sh) works apart from the ctest
mkdir -p "$out/obj"
flags=(-std=c++17 -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-sanitize=vptr
       -I"$root/include" -I"$build/generated" -I/usr/include/torch/csrc/api/include -Wno-deprecated-declarations)

# 1. The instrumented parsers; the rest of the library links from the release build, uninstrumented.
sources=(io/bvh io/npz io/mesh_io io/point_cloud io/parse_error io/atomic_file train/train_config train/checkpoint train/run_folder)
train_objects=("$out/obj/train_train_config.o" "$out/obj/train_checkpoint.o" "$out/obj/train_run_folder.o")
pids=()
for s in "${sources[@]}" harness; do
  src=$root/src/$s.cpp obj=$out/obj/${s//\//_}.o
  [ "$s" = harness ] && src=$here/file_fuzz.cpp
  # Rebuilt when its source or any header is newer: an object of an older layout links, and fails at run time.
  if [ ! -f "$obj" ] || [ "$src" -nt "$obj" ] || [ -n "$(find "$root/include" "$root/src" -name '*.h' -newer "$obj" -print -quit)" ]; then
    "$clangxx" "${flags[@]}" -fsanitize=fuzzer-no-link -c "$src" -o "$obj" &
    pids+=($!)
  fi
  # two compilers at a time (the machine has two cores)
  if [ ${#pids[@]} -ge 2 ]; then wait "${pids[0]}"; pids=("${pids[@]:1}"); fi
done
for p in "${pids[@]}"; do wait "$p"; done
link_libs=("$build/libmotionspace.a" -ltorch -ltorch_cpu -lc10 -lzip -lz -lfmt -lOSMesa -ldnnl -l:libgomp.so.1 -lpthread -ldl)
"$clangxx" "${flags[@]}" -fsanitize=fuzzer "$out/obj/harness.o" "$out"/obj/io_*.o "${train_objects[@]}" "${link_libs[@]}" -o "$out/file_fuzz"
"$clangxx" -std=c++17 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -I"$root/include" \
  "$here/bvh_fuzz.cpp" "$root/src/io/bvh.cpp" "$root/src/io/parse_error.cpp" "$root/src/io/atomic_file.cpp" -lfmt -o "$out/bvh_fuzz"

# 2. Seed corpora from the test data: files the CLI writes, and small hand-made ones.
seeds=$out/seeds
if [ ! -d "$seeds" ]; then
  mkdir -p "$seeds"/{npz,npy,ply,obj,xyz,markers_csv,train_config,checkpoint}
  mkdir -p "$seeds/bvh" && cp "$here"/corpus/*.bvh "$seeds/bvh/"
  /usr/bin/python3 - "$seeds" <<'PY'
import io, sys, zipfile
import numpy as np
d = sys.argv[1]
np.savez(f"{d}/npz/small.npz", points=np.zeros((4, 3), np.float32), vids=np.arange(3), times=np.linspace(0, 1, 4),
         label=np.array("walk"), names=np.array(["a", "bc"]), flag=np.array(True))
np.savez_compressed(f"{d}/npz/compressed.npz", markers=np.ones((2, 3, 3)), mocap_framerate=np.array(120.0))
for name, a in {"f4": np.ones((2, 3), np.float32), "i8": np.arange(5), "u1": np.zeros(3, np.uint8), "str": np.array(["x", "yz"]),
                "fortran": np.asfortranarray(np.ones((2, 3))), "bytes": np.array([b"ab"])}.items():
    buf = io.BytesIO(); np.save(buf, a); open(f"{d}/npy/{name}.npy", "wb").write(buf.getvalue())
PY
  printf 'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n' > "$seeds/ply/ascii.ply"
  printf 'ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n' > "$seeds/ply/binary.ply"
  head -c 24 /dev/zero >> "$seeds/ply/binary.ply"
  printf '# mesh\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1 2 3\nf 1//1 2//1 3//1\n' > "$seeds/obj/tri.obj"
  printf '# x y z\n0 0 0\n1.5 2 3 extra\n-1e-3 4 5\n' > "$seeds/xyz/points.xyz"
  printf '0\n0.1, 0.2\n# comment\n0.3\n' > "$seeds/xyz/times.txt"
  printf 'frame,vertex,x,y,z\n0,10,0.1,0.2,0.3\n0,20,0,0,0\n1,10,0.1,0.2,nan\n' > "$seeds/markers_csv/markers.csv"
  cp "$root"/configs/*.json "$seeds/train_config/"
  echo '{"model": {"latent_dim": 4, "hidden": 8}, "epochs_phase1": 1, "epochs_phase2": 0, "batch_size": 4}' > "$seeds/train_config/tiny.json"
  # A tiny trained run: its best.pt is the checkpoint seed.
  "$cli" synth --count 6 --seed 1 --out "$out/raw.npz" --anchored-out "$out/a.npz" --anchors 4 > /dev/null
  "$cli" train --data "$out/a.npz" --config "$seeds/train_config/tiny.json" --out "$out/tiny-run" > /dev/null 2>&1
  cp "$out/tiny-run/best.pt" "$seeds/checkpoint/"
fi

# 3. The runs.
status=0
for t in "${targets[@]}"; do
  mkdir -p "$out/$t" && rm -rf "$out/$t/corpus" "$out/$t"/crash-* "$out/$t"/timeout-* "$out/$t"/oom-* && cp -r "$seeds/$t" "$out/$t/corpus"
  # Every crash found so far is replayed first (and has a unit test).
  [ -d "$here/regressions/$t" ] && cp "$here/regressions/$t"/* "$out/$t/corpus/"
  bin=$out/file_fuzz dict=()
  [ "$t" = bvh ] && bin=$out/bvh_fuzz dict=(-dict="$here/bvh.dict")
  budget=(-max_total_time="$seconds")
  [ -n "${RUNS:-}" ] && budget=(-runs="$RUNS")
  max_len=8192
  [ "$t" = checkpoint ] && max_len=65536
  log=$out/$t/fuzz.log
  ( cd "$out/$t" && FUZZ_TARGET=$t ASAN_OPTIONS=detect_leaks=0:alloc_dealloc_mismatch=0 "$bin" "${budget[@]}" -timeout=10 -rss_limit_mb=4096 \
      -max_len=$max_len "${dict[@]}" -print_final_stats=1 corpus ) > "$log" 2>&1 && code=0 || code=$?
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo '?')
  crashes=$( (ls "$out/$t"/crash-* "$out/$t"/timeout-* "$out/$t"/oom-* 2> /dev/null || true) | wc -l)
  echo "fuzz $t: $runs executions, $crashes crashes (exit $code)"
  if [ "$code" -ne 0 ] || [ "$crashes" -gt 0 ]; then
    status=1
    grep -m 5 -E "ERROR|SUMMARY|terminate|what\(\)" "$log" || true
  fi
done
exit $status
