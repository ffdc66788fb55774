"""Fixtures of the Python bindings' tests: the Rust engine's own decisions on the same frames.

The reference is `examples/engine_json.rs` (the engine called directly). DIVERLINK_ENGINE_JSON names its
binary (.ci/run builds it); without it, the tests build it with cargo (release, as the module is)."""

import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]


def engine_json() -> str:
    exe = os.environ.get("DIVERLINK_ENGINE_JSON")
    if exe:
        return exe
    subprocess.run(
        ["cargo", "build", "--release", "--quiet", "--example", "engine_json"], cwd=ROOT, check=True
    )
    return str(ROOT / "target" / "release" / "examples" / "engine_json")


@pytest.fixture(scope="session")
def reference(tmp_path_factory):
    """(frames (N, F) float64, the Rust engine's decisions on them at 30 FPS as dicts)."""
    path = tmp_path_factory.mktemp("reference") / "frames.npy"
    out = subprocess.run(
        [engine_json(), "write", str(path), "900"], check=True, capture_output=True, text=True
    ).stdout
    decisions = [json.loads(line) for line in out.splitlines()]
    return np.load(path), decisions
