#!/usr/bin/env python3
"""ONNX graphs of the ST-TR presets, the LSTM and the MLP built from their safetensors (PyTorch's parameter
names) with the `onnx` package alone, for the ONNX Runtime side of the peer benchmark on a machine without
torch (developer tool, not CI). The graphs are the ones `torch.onnx.export` writes for these models, op for
op (MatMul + Add linears, the attention as Reshape / Transpose / MatMul / Softmax, LayerNormalization,
ONNX's LSTM op), so ONNX Runtime applies the same fusions; `--check` runs each graph on the fixture's
inputs and compares with PyTorch's logits.

  python scripts/peer_onnx.py --out DIR [--check]    # DIR/<name>.onnx for every model below

Models: the fixtures in tests/fixtures/torch (paper, authors-demo, authors-4enc, mlp), and the LSTM
2 x 128 on 225 features with seeded random weights (`lstm_random.safetensors` written beside it, for
`diverlink bench --peer`). Needs numpy, onnx, safetensors, onnxruntime (for --check).
"""

import argparse
import json
import math
import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper
from safetensors.numpy import load_file, save_file

FIXTURES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "fixtures", "torch")

# (features, classes, d_model, heads, layers, ff, cls, norm_first, final_norm), as make_torch_fixture.py.
STTR = {
    "paper": (225, 11, 64, 4, 4, 128, False, False, False),
    "authors-demo": (126, 12, 64, 4, 1, 128, False, False, False),
    "authors-4enc": (225, 12, 128, 8, 4, 256, True, True, True),
}


class Graph:
    def __init__(self, weights):
        self.w, self.nodes, self.inits, self.n = weights, [], [], 0

    def const(self, value, name=None):
        name = name or f"c{len(self.inits)}"
        self.inits.append(numpy_helper.from_array(np.asarray(value), name))
        return name

    def op(self, kind, inputs, **attrs):
        self.n += 1
        out = f"t{self.n}"
        self.nodes.append(helper.make_node(kind, inputs, [out], **attrs))
        return out

    def linear(self, x, name, weight=None, bias=None):
        w = self.w[f"{name}.weight"] if weight is None else weight
        b = self.w[f"{name}.bias"] if bias is None else bias
        return self.op("Add", [self.op("MatMul", [x, self.const(np.ascontiguousarray(w.T))]), self.const(b)])

    def norm(self, x, name):
        return self.op("LayerNormalization", [x, self.const(self.w[f"{name}.weight"]),
                                              self.const(self.w[f"{name}.bias"])], axis=-1, epsilon=1e-5)

    def model(self, inp, out, features, classes, shape):
        g = helper.make_graph(self.nodes, "peer", [helper.make_tensor_value_info("x", TensorProto.FLOAT, shape)],
                              [helper.make_tensor_value_info(out, TensorProto.FLOAT, [shape[0], classes])],
                              self.inits)
        return helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)], ir_version=8)


def positional_encoding(t, d):
    pe = np.zeros((t, d), np.float32)
    pos = np.arange(t, dtype=np.float32)[:, None]
    div = np.exp(np.arange(0, d, 2, dtype=np.float32) * (-math.log(10000.0) / d))
    pe[:, 0::2], pe[:, 1::2] = np.sin(pos * div), np.cos(pos * div)
    return pe


def sttr(w, features, classes, d, heads, layers, ff, cls, norm_first, final_norm, window=60):
    g, dk = Graph(w), d // heads
    x = g.linear("x", "input_proj")
    t = window
    if cls:
        x = g.op("Concat", [g.const(w["cls_token"].reshape(1, 1, d)), x], axis=1)
        t += 1
    x = g.op("Add", [x, g.const(positional_encoding(t, d)[None])])
    split = g.const(np.array([1, t, heads, dk], np.int64))
    merge = g.const(np.array([1, t, d], np.int64))
    scale = g.const(np.array(1.0 / math.sqrt(dk), np.float32))
    for layer in range(layers):
        n = f"transformer_encoder.layers.{layer}"
        iw, ib = w[f"{n}.self_attn.in_proj_weight"], w[f"{n}.self_attn.in_proj_bias"]

        def attention(src):
            q, k, v = (g.op("Transpose", [g.op("Reshape", [g.linear(src, None, iw[i * d:(i + 1) * d],
                                                                       ib[i * d:(i + 1) * d]), split])],
                            perm=[0, 2, 1, 3]) for i in range(3))
            s = g.op("MatMul", [g.op("Mul", [q, scale]), g.op("Transpose", [k], perm=[0, 1, 3, 2])])
            a = g.op("MatMul", [g.op("Softmax", [s], axis=-1), v])
            a = g.op("Reshape", [g.op("Transpose", [a], perm=[0, 2, 1, 3]), merge])
            return g.linear(a, f"{n}.self_attn.out_proj")

        def feed_forward(src):
            return g.linear(g.op("Relu", [g.linear(src, f"{n}.linear1")]), f"{n}.linear2")

        if norm_first:
            x = g.op("Add", [x, attention(g.norm(x, f"{n}.norm1"))])
            x = g.op("Add", [x, feed_forward(g.norm(x, f"{n}.norm2"))])
        else:
            x = g.norm(g.op("Add", [x, attention(x)]), f"{n}.norm1")
            x = g.norm(g.op("Add", [x, feed_forward(x)]), f"{n}.norm2")
    if final_norm:
        x = g.norm(x, "transformer_encoder.norm")
    if cls:
        x = g.op("Gather", [x, g.const(np.array(0, np.int64))], axis=1)
    else:
        x = g.op("ReduceMean", [x], axes=[1], keepdims=0)
    return g.model("x", g.linear(x, "fc_out"), features, classes, [1, window, features])


def lstm(w, features, hidden, layers, classes, window=60):
    g = Graph(w)
    # PyTorch's gates are (i, f, g, o); ONNX's (i, o, f, c).
    order = lambda m: np.concatenate([m[0:hidden], m[3 * hidden:], m[hidden:2 * hidden], m[2 * hidden:3 * hidden]])
    x = g.op("Transpose", ["x"], perm=[1, 0, 2])  # (T, 1, F): ONNX's LSTM is sequence-first
    for layer in range(layers):
        wi, wh = order(w[f"lstm.weight_ih_l{layer}"]), order(w[f"lstm.weight_hh_l{layer}"])
        b = np.concatenate([order(w[f"lstm.bias_ih_l{layer}"]), order(w[f"lstm.bias_hh_l{layer}"])])
        y = g.op("LSTM", [x, g.const(wi[None]), g.const(wh[None]), g.const(b[None])], hidden_size=hidden)
        x = g.op("Squeeze", [y, g.const(np.array([1], np.int64))])  # (T, 1, 1, H) -> (T, 1, H)
    last = g.op("Gather", [x, g.const(np.array(window - 1, np.int64))], axis=0)
    return g.model("x", g.linear(last, "fc"), features, classes, [1, window, features])


def mlp(w, widths):
    g, x = Graph(w), "x"
    for i in range(len(widths) - 1):
        x = g.linear(x, f"layers.{i}")
        if i + 2 < len(widths):
            x = g.op("Relu", [x])
    return g.model("x", x, widths[0], widths[-1], [1, widths[0]])


def random_lstm(features=225, hidden=128, layers=2, classes=11, seed=4):
    rng, w = np.random.default_rng(seed), {}
    for layer in range(layers):
        inp = features if layer == 0 else hidden
        s = 1.0 / math.sqrt(hidden)
        w[f"lstm.weight_ih_l{layer}"] = rng.uniform(-s, s, (4 * hidden, inp)).astype(np.float32)
        w[f"lstm.weight_hh_l{layer}"] = rng.uniform(-s, s, (4 * hidden, hidden)).astype(np.float32)
        w[f"lstm.bias_ih_l{layer}"] = rng.uniform(-s, s, 4 * hidden).astype(np.float32)
        w[f"lstm.bias_hh_l{layer}"] = rng.uniform(-s, s, 4 * hidden).astype(np.float32)
    w["fc.weight"] = rng.uniform(-s, s, (classes, hidden)).astype(np.float32)
    w["fc.bias"] = rng.uniform(-s, s, classes).astype(np.float32)
    return w


def lstm_reference(w, x, hidden, layers):
    sig = lambda v: 1.0 / (1.0 + np.exp(-v))
    for layer in range(layers):
        wi, wh = w[f"lstm.weight_ih_l{layer}"], w[f"lstm.weight_hh_l{layer}"]
        b = w[f"lstm.bias_ih_l{layer}"] + w[f"lstm.bias_hh_l{layer}"]
        h, c, out = np.zeros(hidden, np.float64), np.zeros(hidden, np.float64), []
        for xt in x:
            z = wi @ xt + wh @ h + b
            i, f, gg, o = sig(z[:hidden]), sig(z[hidden:2 * hidden]), np.tanh(z[2 * hidden:3 * hidden]), sig(z[3 * hidden:])
            c = f * c + i * gg
            h = o * np.tanh(c)
            out.append(h)
        x = np.array(out)
    return w["fc.weight"] @ x[-1] + w["fc.bias"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    made = {}
    for name, arch in STTR.items():
        made[name] = (sttr(load_file(os.path.join(FIXTURES, f"{name}.safetensors")), *arch), name)
    made["mlp"] = (mlp(load_file(os.path.join(FIXTURES, "mlp.safetensors")), [225, 128, 64, 12]), "mlp")
    lw = random_lstm()
    save_file(lw, os.path.join(args.out, "lstm_random.safetensors"))
    made["lstm_random"] = (lstm(lw, 225, 128, 2, 11), None)
    report = {}
    for name, (model, fixture) in made.items():
        onnx.checker.check_model(model)
        path = os.path.join(args.out, f"{name}.onnx")
        onnx.save(model, path)
        if not args.check:
            continue
        import onnxruntime as ort
        sess = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
        if fixture:
            xs = np.load(os.path.join(FIXTURES, f"{fixture}.input.npy"))
            want = np.load(os.path.join(FIXTURES, f"{fixture}.logits.npy"))
        else:
            xs = np.random.default_rng(1).standard_normal((2, 60, 225)).astype(np.float32)
            want = np.stack([lstm_reference(lw, x.astype(np.float64), 128, 2) for x in xs])
        got = np.concatenate([sess.run(None, {"x": x[None]})[0] for x in xs])
        report[name] = float(np.abs(got - want).max())
    if args.check:
        print(json.dumps({"max_abs_diff": report}))


if __name__ == "__main__":
    main()
