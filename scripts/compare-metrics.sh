#!/usr/bin/env bash
# Runs every analysis of the command line, and the sequence commands, with two builds on the same
# run and data, and compares what they write as scripts/compare-outputs.py does (JSON without
# timings, npz array by array, the rest byte for byte). A refactoring keeps the outputs
# (docs/architecture.md). Usage:
#   scripts/compare-metrics.sh BEFORE_CLI AFTER_CLI RUN ANCHORED.npz RAW.npz [OUT_DIR]
# e.g. on the demo's folder: RUN=DEMO/run, ANCHORED=DEMO/synthetic_test_anchored.npz,
# RAW=DEMO/synthetic_raw.npz. PLAN: the plan `generate` is given (default walk:2,run:2).
set -euo pipefail
if [ $# -lt 5 ]; then
  sed -n '2,8p' "$0" >&2
  exit 2
fi
BEFORE=$1 AFTER=$2 RUN=$3 DATA=$4 RAW=$5 OUT=${6:-/tmp/motionspace-compare}
rm -rf "$OUT" && mkdir -p "$OUT"

analyses=(
  "recon --data $DATA"
  "structure --data $DATA"
  "interpolate --data $DATA"
  "morphology --data $DATA"
  "generation --data $DATA --samples 64"
  "plausibility --data $DATA --samples 64"
  "sequence --data $RAW"
)
for build in before after; do
  cli=$BEFORE
  [ "$build" = after ] && cli=$AFTER
  mkdir -p "$OUT/$build"
  for analysis in "${analyses[@]}"; do
    name=${analysis%% *}
    # shellcheck disable=SC2086
    "$cli" eval $analysis --model "$RUN" --out "$OUT/$build/$name" > "$OUT/$build/$name.log" 2>&1 ||
      { echo "$build: eval $analysis failed (see $OUT/$build/$name.log)" >&2; exit 1; }
  done
  "$cli" report --model "$RUN" --data "$DATA" --out "$OUT/$build/report" > "$OUT/$build/report.log" 2>&1 ||
    { echo "$build: report failed (see $OUT/$build/report.log)" >&2; exit 1; }
  # The sequence commands: a recording encoded and decoded, a plan generated.
  mkdir -p "$OUT/$build/sequence-commands"
  { "$cli" encode-sequence --model "$RUN" --data "$RAW" --motion 0 --out "$OUT/$build/sequence-commands/seq.npz" &&
    "$cli" decode-sequence --model "$RUN" --seq "$OUT/$build/sequence-commands/seq.npz" --out "$OUT/$build/sequence-commands/decoded" &&
    "$cli" generate --model "$RUN" --plan "${PLAN:-walk:2,run:2}" --no-viewer --out "$OUT/$build/sequence-commands/generated"; } \
    > "$OUT/$build/sequence-commands.log" 2>&1 || { echo "$build: a sequence command failed (see $OUT/$build/sequence-commands.log)" >&2; exit 1; }
done

/usr/bin/python3 "$(dirname "$0")/compare-outputs.py" "$OUT/before" "$OUT/after"
