#!/usr/bin/env bash
# Rebuild models/default: synthetic divers (seed 42, tank degradation, holistic layout), then the paper's
# ST-TR and the per-frame MLP trained on them (seed 0). Run from anywhere; takes a while on 2 cores.
#   bash scripts/train-default.sh [EXTRA TRAIN ARGS...]
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=target/synth-default
BIN=${DIVERLINK_BIN:-target/release/diverlink}
if [ -z "${DIVERLINK_BIN:-}" ]; then
  cargo build --release --bin diverlink
fi
"$BIN" synth --out "$DATA" --seed 42 --degrade tank --force
"$BIN" train --data "$DATA/holistic" --out models/default \
  --preset paper --epochs "${EPOCHS:-40}" --mlp-epochs "${MLP_EPOCHS:-15}" --seed 0 "$@"
