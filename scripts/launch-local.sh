#!/usr/bin/env bash
# Starts N ranks of a data-parallel `motionspace train` on this machine, the torchrun way
# (MASTER_ADDR, MASTER_PORT, WORLD_SIZE, RANK, LOCAL_RANK), and waits for all of them.
#
#   scripts/launch-local.sh N train --data D.npz --config C.json --out RUN [more train flags]
#
# Rank 0 prints the progress and writes RUN; rank K > 0 logs to rank-K.log beside RUN. Each rank
# gets THREADS threads (default: the cores divided by N) unless the flags give --threads. Ctrl-C
# or SIGTERM reaches every rank: they stop at the same step and rank 0 saves RUN/last.pt. When a
# rank fails, the others are stopped too. The exit status is the first failing rank's.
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
out=. threads_given=0
args=("$@")
for ((i = 0; i < ${#args[@]}; ++i)); do
  case "${args[$i]}" in
    --out) [ $((i + 1)) -lt ${#args[@]} ] && out=$(dirname "${args[$((i + 1))]}") ;;
    --out=*) out=$(dirname "${args[$i]#--out=}") ;;
    --threads | --threads=*) threads_given=1 ;;
  esac
done
extra=()
[ "$threads_given" -eq 1 ] || extra=(--threads "${THREADS:-$(( $(nproc) / N > 0 ? $(nproc) / N : 1 ))}")
mkdir -p "$out"
export MASTER_ADDR=${MASTER_ADDR:-127.0.0.1} MASTER_PORT=${MASTER_PORT:-29500} WORLD_SIZE=$N
pids=()
stop_all() { [ ${#pids[@]} -eq 0 ] || kill -TERM "${pids[@]}" 2> /dev/null || true; }
trap stop_all INT TERM
for ((rank = N - 1; rank >= 0; --rank)); do
  if [ "$rank" -eq 0 ]; then
    RANK=0 LOCAL_RANK=0 "$cli" "$@" "${extra[@]}" &
  else
    RANK=$rank LOCAL_RANK=$rank "$cli" "$@" "${extra[@]}" > "$out/rank-$rank.log" 2>&1 &
  fi
  pids+=($!)
done
status=0
while [ -n "$(jobs -rp)" ]; do
  code=0
  wait -n || code=$?
  if [ "$code" -ne 0 ]; then  # a rank failed, or a signal interrupted the wait: stop the others
    [ "$status" -ne 0 ] || status=$code
    stop_all
  fi
done
exit $status
