#!/usr/bin/env bash
# Rebuild models/default: synthetic divers from the transfer protocol's training families with the
# held-out ones left out (perf a, cameras standard + far, noise clean + tank + murky, no activity between
# signals: every activity family is held out), seed 42, 160 clips per class from 80 divers, clips only (no
# recordings, as SDG11 gives none); then the paper's ST-TR and the per-frame MLP trained by `train`'s
# defaults (body coordinates, the transfer augmentation, diver-grouped validation, None from windows built
# out of the clips), seed 0. The committed engine.toml is left as it is (the previous bundle's tuned fusion
# and thresholds without its temperatures; not re-tuned for this bundle); TUNE=1 fits a new one on other
# divers (seed 101, the same families, with recordings: the thresholds need idle time to be tuned against).
# Judged on the held-out families (docs/evaluation.md, "Held-out families"). About 50 minutes on a
# contended 2-core machine (the ST-TR took 2,793 s at a load of about 20).
#   bash scripts/train-default.sh [EXTRA TRAIN ARGS...]
# Environment: EPOCHS, MLP_EPOCHS, TUNE, OUT (default models/default), DATA and VAL (where the synthetic sets
# go), DIVERLINK_BIN (a prebuilt binary; otherwise the release binary is built).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${DATA:-target/synth-default}
VAL=${VAL:-target/synth-default-val}
TUNE=${TUNE:-0}
OUT=${OUT:-models/default}
BIN=${DIVERLINK_BIN:-target/release/diverlink}
FAMILIES=train/activity=none
if [ -z "${DIVERLINK_BIN:-}" ]; then
  cargo build --release --bin diverlink
fi
"$BIN" synth --out "$DATA" --families "$FAMILIES" --seed 42 --clips-per-class 160 --divers 80 --streams 0 --force
"$BIN" train --data "$DATA/holistic" --out "$OUT" --epochs "${EPOCHS:-60}" --mlp-epochs "${MLP_EPOCHS:-20}" \
  --patience 15 --seed 0 "$@"
if [ "$TUNE" = 1 ]; then
  "$BIN" synth --out "$VAL" --families "$FAMILIES" --seed 101 --clips-per-class 12 --divers 8 --streams 16 \
    --stream-secs 90 120 --force
  "$BIN" tune --data "$VAL/holistic" --bundle "$OUT" --holdout 0 --val-frac 0.9 --out "$OUT/engine.toml"
fi
