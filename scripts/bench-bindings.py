#!/usr/bin/env python3
"""Per-frame cost of the Python binding against the Rust engine called directly (docs/performance.md).

    .venv/bin/python scripts/bench-bindings.py [--passes N] [--rounds R]

Both sides push the same 900 frames of synthetic recording 0 through the default bundle's engine at
30 FPS, PASSES times each (a fresh stream per pass), after one warm-up pass; the rounds alternate Rust
and Python so that a change in machine load hits both. The Rust side is examples/engine_json.rs
(`bench`), built in release; DIVERLINK_ENGINE_JSON names it, else cargo builds it."""

import argparse
import json
import os
import pathlib
import platform
import statistics
import subprocess
import tempfile
import time

import numpy as np

import diverlink

ROOT = pathlib.Path(__file__).resolve().parents[1]
FPS = 30.0


def engine_json() -> str:
    exe = os.environ.get("DIVERLINK_ENGINE_JSON")
    if exe:
        return exe
    subprocess.run(["cargo", "build", "--release", "--quiet", "--example", "engine_json"], cwd=ROOT, check=True)
    return str(ROOT / "target" / "release" / "examples" / "engine_json")


def python_ns_per_frame(engine, rows, passes):
    start = time.perf_counter_ns()
    for _ in range(passes):
        engine.reset()
        for i, row in enumerate(rows):
            engine.push(row, i / FPS)
    return (time.perf_counter_ns() - start) / (passes * len(rows))


def cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--passes", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    exe = engine_json()
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "frames.npy"
        subprocess.run([exe, "write", str(path), "900"], check=True, capture_output=True)
        frames = np.load(path)
        rows = [np.ascontiguousarray(r) for r in frames]
        engine = diverlink.Engine()
        python_ns_per_frame(engine, rows, 1)  # warm-up
        rust, rust_conv, py = [], [], []
        for _ in range(args.rounds):
            out = subprocess.run([exe, "bench", str(path), str(args.passes)], check=True, capture_output=True, text=True)
            r = json.loads(out.stdout)
            rust.append(r["ns_per_frame"])
            rust_conv.append(r["ns_per_frame_with_conversion"])
            py.append(python_ns_per_frame(engine, rows, args.passes))
    m = {k: statistics.median(v) for k, v in (("rust", rust), ("rust_conv", rust_conv), ("python", py))}
    print(f"CPU: {cpu_name()}; load average {os.getloadavg()[0]:.1f}")
    print(f"frames: {len(rows)} x {args.passes} passes x {args.rounds} rounds (medians of the rounds)")
    print(f"Rust, Frame built beforehand:   {m['rust'] / 1e3:8.2f} us/frame  (rounds: {[round(x / 1e3, 2) for x in rust]})")
    print(f"Rust, Frame::from_values each:  {m['rust_conv'] / 1e3:8.2f} us/frame  (rounds: {[round(x / 1e3, 2) for x in rust_conv]})")
    print(f"Python, numpy row each:         {m['python'] / 1e3:8.2f} us/frame  (rounds: {[round(x / 1e3, 2) for x in py]})")
    print(f"Python vs Rust with conversion: {100 * (m['python'] / m['rust_conv'] - 1):+.1f} %")
    print(f"Python vs Rust, Frame prebuilt: {100 * (m['python'] / m['rust'] - 1):+.1f} %")


if __name__ == "__main__":
    main()
