#!/usr/bin/env bash
# Starts N ranks of a data-parallel `motionspace train` on this machine, the torchrun way
# (MASTER_ADDR, MASTER_PORT, WORLD_SIZE, RANK, LOCAL_RANK), and waits for all of them.
#
#   scripts/launch-local.sh N train --data D.npz --config C.json --out RUN [more train flags]
#
# Rank 0 prints the progress and writes RUN; the others write rank-K.log in RUN's parent folder
# (kept when they fail). Each rank gets THREADS threads (default: the cores divided by N). Ctrl-C
# or SIGTERM reaches every rank: they stop at the same step and rank 0 saves RUN/last.pt.
# Environment: MOTIONSPACE (the CLI; default build/release/motionspace), MASTER_PORT (29500),
# THREADS. docs/distributed.md shows several machines and a cluster scheduler.
set -euo pipefail
if [ $# -lt 2 ] || ! [[ "$1" =~ ^[1-9][0-9]*$ ]]; then
  echo "usage: $0 N train --data D.npz --out RUN [train flags]" >&2
  exit 2
fi
N=$1
shift
cli=${MOTIONSPACE:-"$(dirname "$0")/../build/release/motionspace"}
[ -x "$cli" ] || { echo "$0: $cli not found (build first: scripts/build.sh motionspace)" >&2; exit 2; }
threads=${THREADS:-$(( $(nproc) / N > 0 ? $(nproc) / N : 1 ))}
out=.
args=("$@")
for ((i = 0; i < ${#args[@]}; ++i)); do
  [ "${args[$i]}" = "--out" ] && out=$(dirname "${args[$((i + 1))]}")
done
mkdir -p "$out"
export MASTER_ADDR=${MASTER_ADDR:-127.0.0.1} MASTER_PORT=${MASTER_PORT:-29500} WORLD_SIZE=$N
pids=()
for ((rank = N - 1; rank >= 0; --rank)); do
  if [ "$rank" -eq 0 ]; then
    RANK=0 LOCAL_RANK=0 "$cli" "$@" --threads "$threads" &
  else
    RANK=$rank LOCAL_RANK=$rank "$cli" "$@" --threads "$threads" > "$out/rank-$rank.log" 2>&1 &
  fi
  pids+=($!)
done
trap 'kill -TERM "${pids[@]}" 2> /dev/null || true' INT TERM
status=0
for pid in "${pids[@]}"; do
  wait "$pid" || status=$?
done
exit $status
