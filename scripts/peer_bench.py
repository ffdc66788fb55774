#!/usr/bin/env python3
"""Peer benchmark (developer tool, not CI): the same models with the same weights in PyTorch eager
(1 thread), TorchScript (1 thread) and ONNX Runtime (1 thread), batch-1 medians and p99 of N calls, to set
beside `diverlink bench --json` (with `--presets`, the same architectures under the same keys) on the same
machine, in one go.

  python scripts/peer_bench.py [--bundle models/default] [--calls 2000] [--json]
  python scripts/peer_bench.py --train [--clips 528] [--threads 1]   # PyTorch CPU seconds per epoch
      (the optimisation loop only: compare with `step_seconds` of DiverLink's train-log-sttr.csv, and pass
      --clips equal to its `samples` column, e.g. 548 for the default synthetic split)

Without torch (ONNX Runtime only, same weights, interleaved in one process):
  python scripts/peer_onnx.py --out DIR && diverlink bench --peer DIR     # build with --features onnx

Models: every model of the bundle (weights read from its safetensors, PyTorch's names), plus the three
ST-TR presets and the MLP/LSTM with random weights when --presets is given. Needs torch, safetensors,
onnxruntime, numpy.
"""

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np
import torch
import torch.nn as nn

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from make_torch_fixture import ActionTransformer, FrameMlp as Mlp  # noqa: E402


class Lstm(nn.Module):
    def __init__(self, features, hidden, layers, classes):
        super().__init__()
        self.lstm = nn.LSTM(features, hidden, layers, batch_first=True)
        self.fc = nn.Linear(hidden, classes)

    def forward(self, x):
        out, _ = self.lstm(x)
        return self.fc(out[:, -1])


def build(entry):
    a = entry["arch"]
    if a["type"] == "sttr":
        return ActionTransformer(a["features"], a["classes"], d_model=a["d_model"], nhead=a["heads"],
                                 num_layers=a["layers"], dim_feedforward=a["ff"], dropout=a["dropout"],
                                 cls=a["pooling"] == "cls", norm_first=a.get("norm_first", False),
                                 final_norm=a.get("final_norm", False)), (1, a["window"], a["features"])
    if a["type"] == "mlp":
        return Mlp([a["features"], *a["hidden"], a["classes"]]), (1, a["features"])
    return Lstm(a["features"], a["hidden"], a["layers"], a["classes"]), (1, a["window"], a["features"])


def time_calls(f, calls, warmup):
    for _ in range(warmup):
        f()
    us = []
    for _ in range(calls):
        t = time.perf_counter()
        f()
        us.append((time.perf_counter() - t) * 1e6)
    us.sort()
    return {"median_us": us[len(us) // 2], "p99_us": us[min(len(us) - 1, round((len(us) - 1) * 0.99))]}


def bench_model(name, model, shape, calls):
    import onnxruntime as ort
    model.eval()
    x = torch.randn(*shape)
    out = {}
    with torch.inference_mode():
        out["torch_eager"] = time_calls(lambda: model(x), calls, calls // 10)
        ts = torch.jit.trace(model, (x,))
        ts = torch.jit.freeze(ts)
        out["torchscript"] = time_calls(lambda: ts(x), calls, calls // 10)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, f"{name}.onnx")
        torch.onnx.export(model, (x,), path, input_names=["x"], output_names=["logits"], opset_version=17,
                          dynamo=False)
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        so.inter_op_num_threads = 1
        sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
        xn = x.numpy()
        out["onnxruntime"] = time_calls(lambda: sess.run(None, {"x": xn}), calls, calls // 10)
    return out


def train_bench(args):
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = ActionTransformer(225, 11, d_model=64, nhead=4, num_layers=4, dim_feedforward=128)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    x = torch.randn(args.clips, 60, 225)
    y = torch.randint(0, 11, (args.clips,))
    secs = []
    for _ in range(args.epochs):
        t = time.perf_counter()
        perm = torch.randperm(args.clips)
        model.train()
        for i in range(0, args.clips, 64):
            idx = perm[i:i + 64]
            opt.zero_grad()
            loss = nn.functional.cross_entropy(model(x[idx]), y[idx])
            loss.backward()
            opt.step()
        secs.append(time.perf_counter() - t)
    print(json.dumps({"torch_train_epoch_s": sorted(secs)[len(secs) // 2], "clips": args.clips,
                      "threads": args.threads, "epochs": args.epochs, "epoch_s": secs}))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bundle", default=os.path.join("models", "default"))
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--presets", action="store_true", help="also time the three ST-TR presets (random weights)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--train", action="store_true")
    ap.add_argument("--clips", type=int, default=528)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    if args.train:
        return train_bench(args)
    torch.set_num_threads(1)
    from safetensors.torch import load_file
    meta = json.load(open(os.path.join(args.bundle, "bundle.json")))
    results = {}
    for key in ("sttr", "mlp", "lstm"):
        entry = meta.get(key)
        if not entry:
            continue
        model, shape = build(entry)
        model.load_state_dict(load_file(os.path.join(args.bundle, entry["weights"])), strict=True)
        results[key] = bench_model(key, model, shape, args.calls)
    if args.presets:
        presets = {"sttr_paper": dict(num_layers=4), "sttr_authors_demo": dict(num_layers=1),
                   "sttr_authors_4enc": dict(d_model=128, nhead=8, num_layers=4, dim_feedforward=256, cls=True,
                                             norm_first=True, final_norm=True)}
        for name, kw in presets.items():
            results[name] = bench_model(name, ActionTransformer(225, 11, **kw), (1, 60, 225), args.calls)
        results["mlp_random"] = bench_model("mlp_random", Mlp([225, 128, 64, 12]), (1, 225), args.calls)
        results["lstm_random"] = bench_model("lstm_random", Lstm(225, 128, 2, 11), (1, 60, 225), args.calls)
    if args.json:
        print(json.dumps(results))
    else:
        for k, v in results.items():
            print(k, "  ".join(f"{peer} {r['median_us']:.1f} us (p99 {r['p99_us']:.1f})" for peer, r in v.items()))


if __name__ == "__main__":
    main()
