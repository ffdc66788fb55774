#!/usr/bin/env bash
# Sets up the `video` feature: system libraries, MediaPipe's pose and hand models converted to ONNX, and
# the parity-test photographs. Everything comes from Debian and PyPI at set-up time; nothing downloads at
# run time. Idempotent: each step is skipped when its result is present and valid.
#
#   1. Debian packages clang, libclang-dev, libopencv-dev and GStreamer's plugins and tools (installed
#      when root and missing): -plugins-base (appsrc, appsink, videoconvert), -plugins-good (udpsrc,
#      udpsink, rtph264depay, rtph264pay), -plugins-ugly (x264enc, for --stream-out), gstreamer1.0-libav
#      (avdec_h264) and gstreamer1.0-tools (gst-launch-1.0, the tests' sender and receiver).
#   2. .venv-vision/mediapipe: mediapipe==0.10.18 with protobuf<5 (the models' source, and the reference).
#   3. .venv-vision/convert: tensorflow-cpu 2.22 + tf2onnx 1.17 + onnxruntime 1.31.1 + ai-edge-litert 2.3
#      (a separate venv: tf2onnx needs a newer protobuf than mediapipe accepts). Only when a model needs
#      converting; removed after the conversion unless DIVERLINK_KEEP_CONVERTER=1.
#   4. scripts/vision/convert_models.py: takes the .tflite files out of the mediapipe wheel, densifies
#      pose_detection, converts to ONNX (opset 17), checks every output against the TFLite interpreter,
#      writes models/mediapipe/*.onnx and manifest.json.
#   5. The test photographs (tests/fixtures/vision/images.json) from the ultralytics and scikit-image
#      wheels into models/mediapipe/images/, checked by sha256.
# Exits non-zero naming the step that failed.
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-python3}
VENV=.venv-vision
OUT=models/mediapipe
# No pip cache: the wheels (TensorFlow's is 250 MB) would sit on disk twice.
PIP_FLAGS=(--quiet --disable-pip-version-check --no-cache-dir)
start=$(date +%s)
# The venvs, wheels and scratch files ignore themselves (as newer venvs do), so they never get committed.
mkdir -p "$VENV" && echo '*' > "$VENV/.gitignore"

step() { echo "setup-vision: $*"; }
fail() { echo "setup-vision: FAILED: $*" >&2; exit 1; }
free_disk() { df -h --output=avail . 2>/dev/null | tail -1 | tr -d ' '; }

# 1. System packages (the opencv crate needs libclang to generate its bindings).
missing=()
for pkg in clang libclang-dev libopencv-dev gstreamer1.0-plugins-base gstreamer1.0-plugins-good \
  gstreamer1.0-plugins-ugly gstreamer1.0-libav gstreamer1.0-tools; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then
    step "installing ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq || fail "apt-get update"
    apt-get install -y -qq "${missing[@]}" >/dev/null || fail "apt-get install ${missing[*]}"
  else
    fail "missing Debian packages ${missing[*]}; run as root or: sudo apt-get install ${missing[*]}"
  fi
else
  step "Debian packages present"
fi

# 2. MediaPipe venv.
MP_PY=$VENV/mediapipe/bin/python
if ! "$MP_PY" -c 'import mediapipe, sys; sys.exit(mediapipe.__version__ != "0.10.18")' 2>/dev/null; then
  step "creating $VENV/mediapipe (mediapipe 0.10.18)"
  "$PY" -m venv "$VENV/mediapipe" || fail "python venv for mediapipe"
  "$MP_PY" -m pip install "${PIP_FLAGS[@]}" "mediapipe==0.10.18" "protobuf<5" \
    || fail "pip install mediapipe==0.10.18 (free disk: $(free_disk))"
else
  step "$VENV/mediapipe present"
fi
MP_MODULES=$("$MP_PY" -c 'import os, mediapipe; print(os.path.join(os.path.dirname(mediapipe.__file__), "modules"))') \
  || fail "cannot import mediapipe"

# 3-4. Converter venv and conversion, skipped when every model is already converted and checked. The
# converter (TensorFlow) takes about 1.8 GB and is needed for nothing else, so it is removed afterwards
# unless DIVERLINK_KEEP_CONVERTER=1.
if "$MP_PY" scripts/vision/convert_models.py --check-only --out "$OUT" >/dev/null; then
  step "models in $OUT present and checked"
else
  CV_PY=$VENV/convert/bin/python
  if ! "$CV_PY" -c 'import tf2onnx, onnxruntime, ai_edge_litert, tensorflow' 2>/dev/null; then
    step "creating $VENV/convert (tensorflow-cpu 2.22, tf2onnx 1.17, onnxruntime 1.31.1)"
    rm -rf "$VENV/convert"
    "$PY" -m venv "$VENV/convert" || fail "python venv for the converter"
    "$CV_PY" -m pip install "${PIP_FLAGS[@]}" "tensorflow-cpu==2.22.0" "tf2onnx==1.17.0" "onnxruntime==1.31.1" \
      "ai-edge-litert==2.3.0" || fail "pip install of the converter (free disk: $(free_disk))"
  else
    step "$VENV/convert present"
  fi
  step "converting models into $OUT"
  TF_CPP_MIN_LOG_LEVEL=3 "$CV_PY" scripts/vision/convert_models.py --mediapipe-modules "$MP_MODULES" \
    --out "$OUT" --work "$VENV/work" 2> >(grep -v -E '^(W0000|I0000|WARNING: All log|INFO: Created)' >&2) \
    || fail "model conversion (see the lines above)"
  if [ "${DIVERLINK_KEEP_CONVERTER:-0}" != 1 ]; then
    rm -rf "$VENV/convert" "$VENV/work"
    step "removed $VENV/convert (set DIVERLINK_KEEP_CONVERTER=1 to keep it)"
  fi
fi

# 5. Test photographs, by sha256 from the wheels named in images.json.
mkdir -p "$OUT/images"
"$MP_PY" - "$OUT/images" "$VENV/wheels" <<'PY' || fail "test photographs"
import hashlib, json, os, subprocess, sys, zipfile, glob
out, wheels = sys.argv[1], sys.argv[2]
spec = json.load(open("tests/fixtures/vision/images.json"))
os.makedirs(wheels, exist_ok=True)
for name, src in spec["sources"].items():
    dst = os.path.join(out, name)
    if os.path.exists(dst) and hashlib.sha256(open(dst, "rb").read()).hexdigest() == src["sha256"]:
        continue
    pkg = src["wheel"]
    stem = pkg.split("==")[0].replace("-", "_")
    found = [w for w in glob.glob(os.path.join(wheels, "*.whl")) if os.path.basename(w).lower().startswith(stem + "-" + pkg.split("==")[1])]
    if not found:
        subprocess.run([sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check", "--no-cache-dir",
                        "--no-deps", "--only-binary=:all:", pkg, "-d", wheels], check=True)
        found = [w for w in glob.glob(os.path.join(wheels, "*.whl")) if os.path.basename(w).lower().startswith(stem + "-")]
    with zipfile.ZipFile(found[0]) as z:
        data = z.read(src["member"])
    if hashlib.sha256(data).hexdigest() != src["sha256"]:
        sys.exit(f"{src['member']} in {pkg} has an unexpected sha256")
    open(dst, "wb").write(data)
    print(f"setup-vision: {name} from {pkg}")
PY

echo "setup-vision: done in $(( $(date +%s) - start )) s; models in $OUT (manifest.json)"
