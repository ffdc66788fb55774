#!/usr/bin/env python3
"""Make the PyTorch parity fixtures in tests/fixtures/torch/ (run once by a developer; CI only reads them).

For each ST-TR preset it builds the authors' `ActionTransformer` in PyTorch with random, non-default
weights (every tensor drawn independently, so deep-copied encoder layers differ and a layer-order bug
shows), then saves
  <name>.safetensors      the state dict with PyTorch's own parameter names
  <name>.input.npy        a few (N, 60, F) windows
  <name>.logits.npy       PyTorch's logits for them (eval mode)
  <name>.onnx             the same model exported with torch.onnx.export (input "x", output "logits"),
                          for the paper and authors-demo presets
and a normaliser fixture norm.npz (mu, std) for the import path, and a per-frame MLP (225-128-64-12,
DiverLink's parameter names `layers.N.*`) as
  mlp.safetensors, mlp.input.npy (N, 225) frames, mlp.logits.npy, mlp.onnx (input "x" (N, 225))
for the ONNX bundle tests. Each part draws from its own seeded generator, so adding one leaves the
others' files unchanged.

Usage (a venv with torch, safetensors and onnx):  python scripts/make_torch_fixture.py [--out DIR]
"""

import argparse
import math
import os

import numpy as np
import torch
import torch.nn as nn
from safetensors.torch import save_file


class PositionalEncoding(nn.Module):
    """The authors' sinusoidal encoding, as a buffer named `pe` (kept out of the state dict)."""

    def __init__(self, d_model, max_len=512):
        super().__init__()
        pe = torch.zeros(max_len, d_model)
        position = torch.arange(0, max_len, dtype=torch.float).unsqueeze(1)
        div_term = torch.exp(torch.arange(0, d_model, 2).float() * (-math.log(10000.0) / d_model))
        pe[:, 0::2] = torch.sin(position * div_term)
        pe[:, 1::2] = torch.cos(position * div_term)
        self.register_buffer("pe", pe.unsqueeze(0), persistent=False)

    def forward(self, x):
        return x + self.pe[:, : x.size(1)]


class ActionTransformer(nn.Module):
    def __init__(self, feature_dim, num_classes, d_model=64, nhead=4, num_layers=4, dim_feedforward=128,
                 dropout=0.1, cls=False, norm_first=False, final_norm=False):
        super().__init__()
        self.input_proj = nn.Linear(feature_dim, d_model)
        self.cls = cls
        if cls:
            self.cls_token = nn.Parameter(torch.zeros(1, 1, d_model))
        self.pos_encoder = PositionalEncoding(d_model)
        layer = nn.TransformerEncoderLayer(d_model=d_model, nhead=nhead, dim_feedforward=dim_feedforward,
                                           dropout=dropout, batch_first=True, norm_first=norm_first)
        norm = nn.LayerNorm(d_model) if final_norm else None
        self.transformer_encoder = nn.TransformerEncoder(layer, num_layers=num_layers, norm=norm,
                                                         enable_nested_tensor=False)
        self.fc_out = nn.Linear(d_model, num_classes)

    def forward(self, x):
        x = self.input_proj(x)
        if self.cls:
            x = torch.cat([self.cls_token.expand(x.size(0), -1, -1), x], dim=1)
        x = self.pos_encoder(x)
        x = self.transformer_encoder(x)
        x = x[:, 0] if self.cls else x.mean(dim=1)
        return self.fc_out(x)


class FrameMlp(nn.Module):
    """DiverLink's per-frame MLP: Linear layers named layers.N, ReLU between them (dropout is off in eval)."""

    def __init__(self, widths):
        super().__init__()
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))

    def forward(self, x):
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i + 1 < len(self.layers):
                x = torch.relu(x)
        return x


def make_mlp(out, samples):
    gen = torch.Generator().manual_seed(4321)
    model = FrameMlp([225, 128, 64, 12])
    randomise(model, gen)
    model.eval()
    state = {k: v.detach().contiguous() for k, v in model.state_dict().items()}
    save_file(state, os.path.join(out, "mlp.safetensors"))
    x = torch.randn(samples, 225, generator=gen)
    with torch.no_grad():
        logits = model(x)
    np.save(os.path.join(out, "mlp.input.npy"), x.numpy().astype(np.float32))
    np.save(os.path.join(out, "mlp.logits.npy"), logits.numpy().astype(np.float32))
    torch.onnx.export(model, (x[:1],), os.path.join(out, "mlp.onnx"), input_names=["x"], output_names=["logits"],
                      dynamic_axes={"x": {0: "batch"}, "logits": {0: "batch"}}, opset_version=17, dynamo=False)
    print(f"mlp: {sum(p.numel() for p in model.parameters())} parameters, logits {tuple(logits.shape)}")


PRESETS = {
    # name: (features, classes, kwargs)
    "paper": (225, 11, dict(d_model=64, nhead=4, num_layers=4, dim_feedforward=128)),
    "authors-demo": (126, 12, dict(d_model=64, nhead=4, num_layers=1, dim_feedforward=128)),
    "authors-4enc": (225, 12, dict(d_model=128, nhead=8, num_layers=4, dim_feedforward=256, cls=True,
                                   norm_first=True, final_norm=True)),
}


def randomise(model, gen):
    """Overwrite every parameter with independent draws: weights ~ N(0, 1/fan_in), norms ~ 1 + N(0, 0.1)."""
    with torch.no_grad():
        for name, p in model.named_parameters():
            if "norm" in name and name.endswith("weight"):
                p.copy_(1.0 + 0.1 * torch.randn(p.shape, generator=gen))
            elif p.dim() >= 2:
                fan_in = p.shape[-1]
                p.copy_(torch.randn(p.shape, generator=gen) / math.sqrt(fan_in))
            else:
                p.copy_(0.1 * torch.randn(p.shape, generator=gen))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=os.path.join("tests", "fixtures", "torch"))
    ap.add_argument("--samples", type=int, default=3)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    torch.manual_seed(1234)
    gen = torch.Generator().manual_seed(1234)
    for name, (features, classes, kw) in PRESETS.items():
        model = ActionTransformer(features, classes, **kw)
        randomise(model, gen)
        model.eval()
        state = {k: v.detach().contiguous() for k, v in model.state_dict().items()}
        layers = [k for k in state if k.startswith("transformer_encoder.layers.")]
        w0 = state["transformer_encoder.layers.0.linear1.weight"]
        w1 = state.get("transformer_encoder.layers.1.linear1.weight")
        assert w1 is None or not torch.equal(w0, w1), "encoder layers must differ"
        save_file(state, os.path.join(args.out, f"{name}.safetensors"))
        x = torch.randn(args.samples, 60, features, generator=gen)
        with torch.no_grad():
            logits = model(x)
        np.save(os.path.join(args.out, f"{name}.input.npy"), x.numpy().astype(np.float32))
        np.save(os.path.join(args.out, f"{name}.logits.npy"), logits.numpy().astype(np.float32))
        if name != "authors-4enc":  # keep the fixture small: the two presets CI times
            torch.onnx.export(model, (x[:1],), os.path.join(args.out, f"{name}.onnx"), input_names=["x"],
                              output_names=["logits"], dynamic_axes={"x": {0: "batch"}, "logits": {0: "batch"}},
                              opset_version=17, dynamo=False)
        print(f"{name}: {sum(p.numel() for p in model.parameters())} parameters, {len(layers)} layer tensors, "
              f"logits {tuple(logits.shape)}")
    rng = np.random.default_rng(7)
    mu = rng.normal(0.5, 0.1, 225).astype(np.float32)
    std = rng.uniform(0.05, 0.3, 225).astype(np.float32)
    np.savez(os.path.join(args.out, "norm.npz"), mu=mu, std=std)
    make_mlp(args.out, 4)
    for f in os.listdir(args.out):
        os.chmod(os.path.join(args.out, f), 0o644)


if __name__ == "__main__":
    main()
