"""The Python engine gives the Rust engine's decisions, and refuses bad frames with the Rust messages."""

import json
import pathlib
import threading

import numpy as np
import pytest

import diverlink

FPS = 30.0
TOL = 1e-6


def decide(engine, frames):
    out = []
    for i, f in enumerate(frames):
        d = engine.push(f, i / FPS)
        if d is not None:
            out.append(d)
    return out


def assert_same(py, rust):
    assert py.gesture == rust["gesture"]
    assert py.confidence == pytest.approx(rust["confidence"], abs=TOL)
    assert py.t == pytest.approx(rust["t"], abs=TOL)
    assert py.sttr[0] == rust["sttr"][0]
    assert py.sttr[1] == pytest.approx(rust["sttr"][1], abs=TOL)
    assert py.mlp[0] == rust["mlp"][0]
    assert py.mlp[1] == pytest.approx(rust["mlp"][1], abs=TOL)
    assert py.weights == pytest.approx(tuple(rust["weights"]), abs=TOL)
    c = rust["coverage"]
    assert py.coverage == pytest.approx((c["pose"], c["left_hand"], c["right_hand"]), abs=TOL)
    assert py.frames == (rust["frames"]["start"], rust["frames"]["end"])
    assert py.fired == rust["fired"]
    assert py.stalled == rust["stalled"]


def test_decisions_match_the_rust_engine(reference):
    frames, rust = reference
    assert any(d["fired"] for d in rust), "the reference should fire a command"
    py = decide(diverlink.Engine(), frames)
    assert len(py) == len(rust)
    for p, r in zip(py, rust):
        assert_same(p, r)
    assert py[0].to_dict()["gesture"] == rust[0]["gesture"]


def test_float32_and_strided_frames_decide_the_same(reference):
    frames, rust = reference
    as_f32 = decide(diverlink.Engine(), frames.astype(np.float32))
    # Every other column of a wider array: not contiguous, still one frame per row.
    wide = np.repeat(frames, 2, axis=1)[:, ::2]
    strided = decide(diverlink.Engine(), wide)
    for p, q, r in zip(as_f32, strided, rust):
        assert_same(p, r)
        assert_same(q, r)
    assert len(as_f32) == len(strided) == len(rust)


def test_wrong_length_raises_the_rust_message():
    engine = diverlink.Engine()
    with pytest.raises(diverlink.FrameError) as e:
        engine.push(np.zeros(100), 0.0)
    assert str(e.value) == "expected 225 (holistic) or 126 (hands) values per frame, found 100"
    assert engine.stats()["frames_in"] == 0


def test_wrong_rank_and_dtype_raise_frame_errors():
    engine = diverlink.Engine()
    with pytest.raises(diverlink.FrameError, match=r"shape \[2, 225\]"):
        engine.push(np.zeros((2, 225)), 0.0)
    with pytest.raises(diverlink.FrameError, match="float32 or float64"):
        engine.push(np.zeros(225, dtype=np.int64), 0.0)
    with pytest.raises(diverlink.FrameError, match="float32 or float64"):
        engine.push([0.0] * 225, 0.0)
    assert isinstance(diverlink.FrameError("x"), diverlink.DiverlinkError)


def test_nan_frame_raises_the_rust_message_and_the_engine_goes_on(reference):
    frames, _ = reference
    engine = diverlink.Engine()
    bad = frames[0].copy()
    bad[33 * 3] = np.nan  # first value of the left hand
    with pytest.raises(diverlink.FrameError) as e:
        engine.push(bad, 0.0)
    assert str(e.value) == (
        "left_hand has 1 NaN values out of 63; a part must be all NaN (missing) or finite"
    )
    # The same frame with the left hand marked absent is a valid frame.
    assert engine.push(bad, 0.0, presence=(True, False, True)) is None
    # A part all NaN is the missing-part convention, not an error.
    missing = frames[1].copy()
    missing[: 33 * 3] = np.nan
    assert engine.push(missing, 1 / FPS) is None
    stats = engine.stats()
    assert stats["frames_accepted"] == 2


def test_missing_bundle_raises_the_rust_message(tmp_path):
    path = tmp_path / "no-bundle"
    with pytest.raises(diverlink.BundleError) as e:
        diverlink.Engine(bundle=path)
    assert str(e.value) == (
        f"{path} is not a model bundle: bundle.json is missing (No such file or directory (os error 2))"
    )


def test_invalid_config_raises_a_config_error(tmp_path):
    path = tmp_path / "engine.toml"
    path.write_text("[window]\nlen = 7\n")
    expected = f"config {path}: `window.min_frames` is 20, expected a value in 1..=7"
    with pytest.raises(diverlink.ConfigError) as e:
        diverlink.Engine(config=path)
    assert str(e.value) == expected
    engine = diverlink.Engine()
    before = engine.config_toml
    with pytest.raises(diverlink.ConfigError) as e:
        engine.set_config(path)
    assert str(e.value) == expected
    assert engine.config_toml == before


def test_two_threads_share_one_engine_step_by_step(reference):
    frames, rust = reference
    engine = diverlink.Engine()
    errors = []

    def worker(rows):
        try:
            for i in rows:
                engine.push(frames[i], i / FPS)
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    # Each thread pushes alternate frames; the lock serialises the steps, out-of-order ones are dropped.
    threads = [threading.Thread(target=worker, args=(range(k, 200, 2),)) for k in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    s = engine.stats()
    assert s["frames_in"] == 200
    assert s["frames_accepted"] + s["out_of_order"] == 200


def test_eval_returns_the_report_as_a_dict(reference, tmp_path):
    frames, _ = reference
    data = tmp_path / "data"
    for k, name in enumerate(diverlink.GESTURES[:-1]):
        (data / name).mkdir(parents=True)
        np.save(data / name / "0.npy", frames[k * 60 : (k + 1) * 60])
    out = tmp_path / "report"
    report = diverlink.eval(data=data, bundle=diverlink.default_bundle_dir(), out=out)
    assert isinstance(report, dict)
    assert report == json.loads((out / "report.json").read_text())
    assert str(data) in report["data"]
    # How far to trust it: the bundle on synthetic families it was not trained on, unless turned off.
    assert 0.0 <= report["family_check"]["fused"] <= 1.0
    assert report["family_check"]["families"].startswith("perf=b/")
    quick = diverlink.eval(data=data, bundle=diverlink.default_bundle_dir(), out=out, family_check=False)
    assert quick["family_check"] is None
    with pytest.raises(diverlink.EvalError):
        diverlink.eval(data=tmp_path / "nothing", bundle=diverlink.default_bundle_dir(), out=out)
