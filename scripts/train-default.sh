#!/usr/bin/env bash
# Rebuild models/default: synthetic divers from the transfer protocol's training families (`train`:
# cameras standard + far, noise clean + tank + murky, gear handling) with both performance families
# (`a` and `b`: every form of every sign docs/synthetic-divers.md lists, since a diver may sign any of
# them), seed 42, 320 clips per class from 160 divers, plus 640 negative clips of gear handling (NONE:
# hovering, then mask, inflator, gauge, computer, straps instead of a sign), no recordings; then the
# paper's ST-TR and the per-frame MLP trained by `train`'s defaults (body coordinates, the transfer
# augmentation, diver-grouped validation, None from the negatives and from windows built out of the clips),
# seed 0, up to 100 ST-TR epochs (stopping after 40 without a better validation accuracy), with a test
# split of 20% of the divers (32 of 160; `train`'s default was 0.2 when the bundle was made, and with 160
# divers a test side costs the models little) and the raw weights (`--ema-epochs 0`: the bundle predates
# the moving average). Held out of
# it, the families the bundle is judged on (docs/evaluation.md, "Held-out families"): cameras near +
# above, noise flicker + silt, social and look-alike activity. The committed engine.toml is left as it
# is (its policy is TUNE=1's thresholds for this bundle, STOP's enter and exit kept, hold 4; docs/arbiter.md); TUNE=1 fits a new
# one on other divers (seed 101, the same families, with recordings: the thresholds need idle time to be
# tuned against). About 11 to 16 minutes on a 2-core AMD
# EPYC VM (the ST-TR 6 to 9 s an epoch).
#   bash scripts/train-default.sh [EXTRA TRAIN ARGS...]
# Environment: EPOCHS, MLP_EPOCHS, TUNE, FAMILIES, CLIPS (per class), DIVERS, NEGATIVES, OUT (default
# models/default), DATA and VAL (where the synthetic sets go), DIVERLINK_BIN (a prebuilt binary; otherwise
# the release binary is built).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${DATA:-target/synth-default}
VAL=${VAL:-target/synth-default-val}
TUNE=${TUNE:-0}
OUT=${OUT:-models/default}
BIN=${DIVERLINK_BIN:-target/release/diverlink}
FAMILIES=${FAMILIES:-train/perf=a,b}
if [ -z "${DIVERLINK_BIN:-}" ]; then
  cargo build --release --bin diverlink
fi
"$BIN" synth --out "$DATA" --families "$FAMILIES" --seed 42 --clips-per-class "${CLIPS:-320}" \
  --divers "${DIVERS:-160}" --negatives "${NEGATIVES:-640}" --streams 0 --force
"$BIN" train --data "$DATA/holistic" --out "$OUT" --epochs "${EPOCHS:-100}" --mlp-epochs "${MLP_EPOCHS:-20}" \
  --patience 40 --holdout 0.2 --ema-epochs 0 --seed 0 "$@"
if [ "$TUNE" = 1 ]; then
  "$BIN" synth --out "$VAL" --families "$FAMILIES" --seed 101 --clips-per-class 12 --divers 8 --streams 16 \
    --stream-secs 90 120 --force
  "$BIN" tune --data "$VAL/holistic" --bundle "$OUT" --holdout 0 --val-frac 0.9 --out "$OUT/engine.toml"
fi
