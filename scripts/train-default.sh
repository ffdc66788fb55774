#!/usr/bin/env bash
# Rebuild models/default: synthetic divers (seed 42, tank degradation, holistic layout; 200 clips per class
# from 100 divers, 12 recordings), then the paper's ST-TR and the per-frame MLP trained on them (seed 0)
# with body-centred normalisation and the paper's augmentation. Run from anywhere; takes about 15 minutes
# on 2 cores.
#   bash scripts/train-default.sh [EXTRA TRAIN ARGS...]
# Environment: EPOCHS, MLP_EPOCHS, OUT (default models/default), DATA (where the synthetic set goes),
# DIVERLINK_BIN (a prebuilt binary; otherwise the release binary is built).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${DATA:-target/synth-default}
OUT=${OUT:-models/default}
BIN=${DIVERLINK_BIN:-target/release/diverlink}
if [ -z "${DIVERLINK_BIN:-}" ]; then
  cargo build --release --bin diverlink
fi
"$BIN" synth --out "$DATA" --seed 42 --degrade tank --clips-per-class 200 --divers 100 --streams 12 --force
# --augment paper and --split stratified: the recipe and split the committed bundle was trained with (the
# defaults of `train` have changed since).
"$BIN" train --data "$DATA/holistic" --out "$OUT" --coords body --augment paper --split stratified \
  --preset paper --epochs "${EPOCHS:-40}" --mlp-epochs "${MLP_EPOCHS:-15}" --seed 0 "$@"
