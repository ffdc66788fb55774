#!/usr/bin/env bash
# Installs what DiverLink's tests and optional features need, from PyPI only, into ./.venv:
#   onnxruntime 1.31.1  (the shared library the `onnx` feature loads through ORT_DYLIB_PATH)
#   pymavlink           (the real MAVLink peer in the integration tests)
#   numpy               (used by the helper scripts and the Python bindings)
#   maturin, pytest     (build and test the Python bindings, bindings/python: docs/bindings.md)
# Idempotent: re-running only installs what is missing. Prints the environment line to source.
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-python3}
VENV=.venv
if [ ! -x "$VENV/bin/python" ]; then
  echo "setup: creating $VENV with $($PY --version)"
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --no-cache-dir \
  "onnxruntime==1.31.1" "pymavlink==2.4.50" "numpy>=1.26" "maturin==1.16.0" "pytest==9.2.0"

ORT_LIB=$("$VENV/bin/python" - <<'PY'
import glob, os, onnxruntime
capi = os.path.join(os.path.dirname(onnxruntime.__file__), "capi")
libs = sorted(glob.glob(os.path.join(capi, "libonnxruntime.so.*")))
print(os.path.abspath(libs[-1]) if libs else "")
PY
)
if [ -z "$ORT_LIB" ]; then
  echo "setup: the onnxruntime wheel did not contain libonnxruntime.so.*" >&2
  exit 1
fi
cat > "$VENV/diverlink.env" <<ENV
export ORT_DYLIB_PATH="$ORT_LIB"
export DIVERLINK_PYTHON="$(pwd)/$VENV/bin/python"
ENV
echo "setup: done. For the onnx feature and the MAVLink tests run:  source $VENV/diverlink.env"
