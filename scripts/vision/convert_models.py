#!/usr/bin/env python3
"""Convert MediaPipe 0.10.18's pose and hand TFLite models to ONNX and check them against TFLite.

Run by scripts/setup-vision.sh inside the converter venv (tensorflow-cpu, tf2onnx, onnxruntime,
ai-edge-litert). Steps per model:
  1. copy the .tflite out of the installed mediapipe wheel (path given with --mediapipe-modules);
  2. pose_detection only: densify its sparse weights (tf2onnx cannot convert DENSIFY ops);
  3. tf2onnx --opset 17;
  4. run ONNX Runtime and the TFLite interpreter on one fixed seeded input in the model's value range and
     compare every output (max abs diff against a tolerance relative to the output's magnitude);
  5. record size, sha256 and the source version in manifest.json.
A model whose ONNX file exists, matches the manifest's sha256 and was checked is skipped (idempotent).
Exit status 1 names every model that failed and why. `--check-only --out DIR` converts nothing: it exits 0
when every model in DIR is up to date, so set-up can skip installing the converter (it needs only numpy).
"""

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np

MEDIAPIPE_VERSION = "0.10.18"
OPSET = 17

# name -> (path inside mediapipe/modules, input value range)
MODELS = {
    "pose_detection": ("pose_detection/pose_detection.tflite", (-1.0, 1.0)),
    "pose_landmark_full": ("pose_landmark/pose_landmark_full.tflite", (0.0, 1.0)),
    "palm_detection_full": ("palm_detection/palm_detection_full.tflite", (0.0, 1.0)),
    "palm_detection_lite": ("palm_detection/palm_detection_lite.tflite", (0.0, 1.0)),
    "hand_landmark_full": ("hand_landmark/hand_landmark_full.tflite", (0.0, 1.0)),
    "hand_landmark_lite": ("hand_landmark/hand_landmark_lite.tflite", (0.0, 1.0)),
    "hand_recrop": ("holistic_landmark/hand_recrop.tflite", (0.0, 1.0)),
}

# ORT and TFLite use different kernels (and XNNPACK differs from TFLite's own reference kernels by about
# the same amount), so outputs agree to float error, not bit for bit. The tolerance is relative to the
# largest magnitude of the output; segmentation logits are large and least precise.
REL_TOL = 2e-3


def sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def tflite_interpreter(path, preserve=False):
    from ai_edge_litert.interpreter import Interpreter

    kwargs = {"model_path": path}
    if preserve:
        kwargs["experimental_preserve_all_tensors"] = True
        # No delegate: XNNPACK would fold the DENSIFY outputs away.
        from ai_edge_litert.interpreter import OpResolverType

        kwargs["experimental_op_resolver_type"] = OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES
    it = Interpreter(**kwargs)
    it.allocate_tensors()
    return it


def densify(src, dst):
    """Replace each DENSIFY op by a constant buffer holding the dense tensor it produces."""
    from tensorflow.lite.tools import flatbuffer_utils as fbu

    model = fbu.read_model(src)
    it = tflite_interpreter(src, preserve=True)
    inp = it.get_input_details()[0]
    it.set_tensor(inp["index"], np.zeros(inp["shape"], dtype=inp["dtype"]))
    it.invoke()
    densify_code = None
    for i, oc in enumerate(model.operatorCodes):
        code = max(getattr(oc, "builtinCode", 0), getattr(oc, "deprecatedBuiltinCode", 0))
        if code == 124:  # BuiltinOperator.DENSIFY
            densify_code = i
    if densify_code is None:
        raise RuntimeError("no DENSIFY op found in " + src)
    sub = model.subgraphs[0]
    kept, replaced = [], 0
    for op in sub.operators:
        if op.opcodeIndex != densify_code:
            kept.append(op)
            continue
        out = op.outputs[0]
        dense = it.get_tensor(out)
        # The sparse source tensor is now unused; tf2onnx would still try to read it as a dense constant.
        sparse = sub.tensors[op.inputs[0]]
        sparse.sparsity = None
        sparse.buffer = 0
        buf = fbu.schema_fb.BufferT()
        buf.data = np.frombuffer(dense.tobytes(), dtype=np.uint8)
        model.buffers.append(buf)
        sub.tensors[out].buffer = len(model.buffers) - 1
        replaced += 1
    sub.operators = kept
    fbu.write_model(model, dst)
    # The densified model must compute exactly what the original does.
    a, b = tflite_interpreter(src), tflite_interpreter(dst)
    x = fixed_input(a.get_input_details()[0], MODELS["pose_detection"][1])
    for it2 in (a, b):
        it2.set_tensor(it2.get_input_details()[0]["index"], x)
        it2.invoke()
    for da, db in zip(a.get_output_details(), b.get_output_details()):
        diff = float(np.max(np.abs(a.get_tensor(da["index"]) - b.get_tensor(db["index"]))))
        if diff != 0.0:
            raise RuntimeError(f"densified model differs from the original by {diff}")
    return replaced


def fixed_input(detail, value_range):
    rng = np.random.default_rng(20241218)
    lo, hi = value_range
    return rng.uniform(lo, hi, size=detail["shape"]).astype(np.float32)


def check(tflite_path, onnx_path, value_range):
    import onnxruntime as ort

    it = tflite_interpreter(tflite_path)
    inp = it.get_input_details()[0]
    x = fixed_input(inp, value_range)
    it.set_tensor(inp["index"], x)
    it.invoke()
    # Outputs in TFLite order; tf2onnx names them Identity, Identity_1, ... in the same order.
    ref = [it.get_tensor(d["index"]) for d in it.get_output_details()]
    sess = ort.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])
    got = sess.run(None, {sess.get_inputs()[0].name: x})
    if len(got) != len(ref):
        raise RuntimeError(f"{len(got)} ONNX outputs, {len(ref)} TFLite outputs")
    report = []
    for o, r, g in zip(sess.get_outputs(), ref, got):
        g = np.asarray(g).reshape(r.shape)
        diff = float(np.max(np.abs(r - g)))
        scale = max(1.0, float(np.max(np.abs(r))))
        ok = diff <= REL_TOL * scale
        report.append({"name": o.name, "shape": list(r.shape), "max_abs_diff": diff, "scale": scale, "ok": ok})
        if not ok:
            raise RuntimeError(f"output {o.name} differs from TFLite by {diff:.3g} (allowed {REL_TOL * scale:.3g})")
    return {
        "input": {"name": sess.get_inputs()[0].name, "shape": list(x.shape), "range": list(value_range)},
        "outputs": report,
    }


def up_to_date(entries, out, name):
    old = entries.get(name)
    onnx_path = os.path.join(out, name + ".onnx")
    return bool(old and os.path.exists(onnx_path) and old.get("sha256") == sha256(onnx_path) and old.get("checked"))


def read_manifest(out):
    manifest_path = os.path.join(out, "manifest.json")
    if os.path.exists(manifest_path):
        try:
            manifest = json.load(open(manifest_path))
        except ValueError:
            return {}
        if manifest.get("mediapipe_version") == MEDIAPIPE_VERSION and manifest.get("opset") == OPSET:
            return manifest.get("models", {})
    return {}


def check_only(out):
    entries = read_manifest(out)
    stale = [name for name in MODELS if not up_to_date(entries, out, name)]
    if stale:
        print("convert_models: not up to date: " + ", ".join(stale))
        return 1
    return 0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--mediapipe-modules", help="site-packages/mediapipe/modules of 0.10.18")
    ap.add_argument("--out", required=True)
    ap.add_argument("--work", help="scratch folder for .tflite copies")
    ap.add_argument("--check-only", action="store_true", help="exit 0 when every model is up to date")
    args = ap.parse_args()
    if args.check_only:
        return check_only(args.out)
    if not args.mediapipe_modules or not args.work:
        ap.error("--mediapipe-modules and --work are required unless --check-only")
    os.makedirs(args.out, exist_ok=True)
    os.makedirs(args.work, exist_ok=True)
    manifest_path = os.path.join(args.out, "manifest.json")
    entries = read_manifest(args.out)
    failed = []
    for name, (rel, value_range) in MODELS.items():
        onnx_path = os.path.join(args.out, name + ".onnx")
        if up_to_date(entries, args.out, name):
            print(f"  {name}: up to date ({entries[name]['bytes']} bytes)")
            continue
        t0 = time.time()
        try:
            src = os.path.join(args.mediapipe_modules, rel)
            if not os.path.exists(src):
                raise RuntimeError(f"{src} is not in the mediapipe wheel")
            tfl = os.path.join(args.work, name + ".tflite")
            shutil.copyfile(src, tfl)
            notes = []
            if name == "pose_detection":
                dense = os.path.join(args.work, name + "_dense.tflite")
                n = densify(tfl, dense)
                notes.append(f"densified {n} DENSIFY ops (outputs identical to the original)")
                tfl = dense
            tmp = onnx_path + ".tmp"
            proc = subprocess.run(
                [sys.executable, "-m", "tf2onnx.convert", "--tflite", tfl, "--output", tmp,
                 "--opset", str(OPSET)],
                capture_output=True, text=True)
            if proc.returncode != 0:
                tail = "\n".join(proc.stderr.strip().splitlines()[-5:])
                raise RuntimeError("tf2onnx failed:\n" + tail)
            result = check(tfl, tmp, value_range)
            os.replace(tmp, onnx_path)
            entries[name] = {
                "file": name + ".onnx",
                "bytes": os.path.getsize(onnx_path),
                "sha256": sha256(onnx_path),
                "source": f"mediapipe=={MEDIAPIPE_VERSION} mediapipe/modules/{rel}",
                "source_sha256": sha256(src),
                "opset": OPSET,
                "checked": True,
                "check": result,
                "notes": notes,
            }
            worst = max(o["max_abs_diff"] for o in result["outputs"])
            print(f"  {name}: converted and checked in {time.time() - t0:.1f} s (max |ORT-TFLite| {worst:.2g})")
        except Exception as e:  # noqa: BLE001 - every failure is reported by model name
            failed.append((name, str(e)))
            entries.pop(name, None)
            print(f"  {name}: FAILED: {e}", file=sys.stderr)
        manifest = {"mediapipe_version": MEDIAPIPE_VERSION, "opset": OPSET, "models": entries}
        with open(manifest_path, "w") as f:
            json.dump(manifest, f, indent=1, sort_keys=True)
    if failed:
        print("convert_models: these models failed: " + ", ".join(n for n, _ in failed), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
