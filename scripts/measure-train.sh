#!/usr/bin/env bash
# ST-TR training per window, side by side: each round trains with every DiverLink binary given (one
# thread, pinned to one core, `step_seconds` of its training log: forward, backward, Adam) and then runs
# the authors' ActionTransformer in PyTorch on as many random windows (`scripts/peer_bench.py --train`,
# which times only its optimisation loop), so the sides alternate under the same load.
# docs/performance.md, "Training on AVX2".
#
#   bash scripts/measure-train.sh DATA PYTHON ROUNDS EPOCHS BIN [BIN...]
#   e.g. bash scripts/measure-train.sh S/holistic venv-torch/bin/python 3 5 target/release/diverlink
#   (DATA from `diverlink synth --out S --seed 42 --degrade tank`; PYTHON with torch and numpy)
#
# With TOGETHER=1 each build instead trains at the same time as PyTorch, one on each core (cores swapped
# every round; the build runs twice the epochs so that both run throughout): on a shared host whose speed
# moves from minute to minute, both sides then see the same host, at the price of sharing its caches.
set -euo pipefail
data=$1 python=$2 rounds=$3 epochs=$4
shift 4
here=$(cd "$(dirname "$0")" && pwd)
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
per_window() { python3 -c '
import json, statistics, sys
name, n, secs = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3])
print(f"{name:24s} median {1000 * statistics.median(secs) / n:.3f} ms/window, min {1000 * min(secs) / n:.3f}; "
      "epochs " + " ".join(f"{s:.3f}" for s in secs) + f" s of {n}")' "$@"; }
train_log() { # BIN CORE EPOCHS DIR
  rm -rf "$4"
  CANDLE_NUM_THREADS=1 taskset -c "$2" "$1" train --data "$data" --model sttr --epochs "$3" --threads 1 \
    --no-family-check --out "$4" >/dev/null 2>&1
}
column() { python3 -c 'import csv,json,sys; print(json.dumps([r[sys.argv[2]] for r in csv.DictReader(open(sys.argv[1]))]))' "$@"; }
if [ "${TOGETHER:-0}" = 1 ]; then
  train_log "$1" 1 1 "$out/probe"
  samples=$(column "$out/probe/train-log-sttr.csv" samples | python3 -c 'import json,sys; print(json.load(sys.stdin)[0])')
  for round in $(seq "$rounds"); do
    if [ $((round % 2)) = 1 ]; then ours=1 theirs=0; else ours=0 theirs=1; fi
    for bin in "$@"; do
      train_log "$bin" "$ours" $((2 * epochs)) "$out/run" &
      peer=$(taskset -c "$theirs" "$python" "$here/peer_bench.py" --train --clips "$samples" --epochs "$epochs" \
        --threads 1 | python3 -c 'import json,sys; print(json.dumps(json.load(sys.stdin)["epoch_s"]))')
      wait
      mine=$(column "$out/run/train-log-sttr.csv" step_seconds | python3 -c 'import json,sys; print(json.dumps([float(v) for v in json.load(sys.stdin)]))')
      per_window "$bin" "$samples" "$mine"
      per_window "  pytorch, at once" "$samples" "$peer"
      python3 -c 'import json,statistics,sys; a,b=json.loads(sys.argv[1]),json.loads(sys.argv[2]); print(f"  ratio {statistics.median(a) / statistics.median(b):.2f}")' "$mine" "$peer"
    done
    echo "round $round done $(date -u +%H:%M:%S), load $(cut -d' ' -f1-3 /proc/loadavg)"
  done
  exit 0
fi
for round in $(seq "$rounds"); do
  samples=0
  for bin in "$@"; do
    rm -rf "$out/run"
    CANDLE_NUM_THREADS=1 taskset -c 1 "$bin" train --data "$data" --model sttr --epochs "$epochs" --threads 1 \
      --out "$out/run" >/dev/null 2>&1
    log="$out/run/train-log-sttr.csv"
    samples=$(python3 -c 'import csv,sys; print(next(csv.DictReader(open(sys.argv[1])))["samples"])' "$log")
    secs=$(python3 -c 'import csv,json,sys; print(json.dumps([float(r["step_seconds"]) for r in csv.DictReader(open(sys.argv[1]))]))' "$log")
    losses=$(python3 -c 'import csv,sys; print(" ".join(r["train_loss"] for r in csv.DictReader(open(sys.argv[1]))))' "$log")
    per_window "$bin" "$samples" "$secs"
    echo "  train losses $losses"
  done
  secs=$(taskset -c 1 "$python" "$here/peer_bench.py" --train --clips "$samples" --epochs "$epochs" --threads 1 |
    python3 -c 'import json,sys; print(json.dumps(json.load(sys.stdin)["epoch_s"]))')
  per_window pytorch "$samples" "$secs"
  echo "round $round done $(date -u +%H:%M:%S), load $(cut -d' ' -f1-3 /proc/loadavg)"
done
