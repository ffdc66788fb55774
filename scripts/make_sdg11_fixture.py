#!/usr/bin/env python3
"""Write the committed SDG11 test fixture (tests/fixtures/sdg11/) with numpy, once.

Run from the repository root:  .venv/bin/python scripts/make_sdg11_fixture.py

holistic/ is a small tree in the authors' exact layout (<CLASS>/<seq>/<frame>.npy, one float64
vector of 225 values per frame written by numpy.save, missing parts as zeros):
  ASCEND/1   60 frames, both hands zero-filled (not detected) in frames 20..34
  STOP/1     60 frames, frame file 17.npy missing, left hand zero-filled throughout
  ToLeft/1   30 frames (the authors' 30-frame sets; older folder name for LEFT)
  YOU/1      6 frames, 4.npy truncated (the one broken file)
  manifest.csv  clip,group
npy/ holds single files in numpy's format variants and dtype/value defects.
The values are a plausible upper body in normalised image coordinates, not real recordings.
"""

import os
import shutil

import numpy as np

OUT = os.path.join("tests", "fixtures", "sdg11")
RNG = np.random.default_rng(11)


def body(t, n_frames):
    """One 225-value holistic frame at time step t: pose 33x3 | left hand 21x3 | right hand 21x3."""
    phase = 2 * np.pi * t / max(n_frames, 1)
    pose = np.zeros((33, 3))
    pose[:, 0] = 0.5 + 0.08 * np.cos(np.linspace(0, 2 * np.pi, 33))
    pose[:, 1] = np.linspace(0.2, 0.95, 33)
    pose[:, 2] = -0.1 + 0.02 * np.sin(np.linspace(0, np.pi, 33))
    pose[:, 1] += 0.005 * np.sin(phase)  # breathing sway
    hands = []
    for side, x0 in ((0, 0.62), (1, 0.38)):
        h = np.zeros((21, 3))
        h[:, 0] = x0 + 0.03 * np.cos(np.linspace(0, np.pi, 21))
        h[:, 1] = 0.45 - 0.1 * np.linspace(0, 1, 21) - (0.05 * np.sin(phase) if side == 1 else 0.0)
        h[:, 2] = -0.02 * np.linspace(0, 1, 21)
        hands.append(h)
    v = np.concatenate([pose.ravel(), hands[0].ravel(), hands[1].ravel()])
    return v + RNG.normal(0.0, 0.002, v.shape)


LEFT = slice(99, 162)
RIGHT = slice(162, 225)


def clip(folder, seq, n, edit=None, skip=()):
    d = os.path.join(OUT, "holistic", folder, str(seq))
    os.makedirs(d, exist_ok=True)
    for t in range(n):
        if t in skip:
            continue
        v = body(t, n)
        if edit:
            edit(t, v)
        np.save(os.path.join(d, f"{t}.npy"), v.astype(np.float64))


def main():
    if os.path.isdir(OUT):
        shutil.rmtree(OUT)
    def hands_gone(t, v):
        if 20 <= t < 35:
            v[LEFT] = 0.0
            v[RIGHT] = 0.0

    clip("ASCEND", 1, 60, hands_gone)

    def no_left(t, v):
        v[LEFT] = 0.0

    clip("STOP", 1, 60, no_left, skip={17})
    clip("ToLeft", 1, 30)
    clip("YOU", 1, 6)
    broken = os.path.join(OUT, "holistic", "YOU", "1", "4.npy")
    with open(broken, "rb") as f:
        data = f.read()
    with open(broken, "wb") as f:
        f.write(data[: len(data) - 100])
    with open(os.path.join(OUT, "holistic", "manifest.csv"), "w") as f:
        f.write("clip,group\nASCEND/1,diver1\nSTOP/1,diver1\nToLeft/1,diver2\nYOU/1,diver1\n")

    npy = os.path.join(OUT, "npy")
    os.makedirs(npy)
    frame = body(0, 60)
    np.save(os.path.join(npy, "f8_le_v1.npy"), frame.astype("<f8"))
    np.save(os.path.join(npy, "f8_be.npy"), frame.astype(">f8"))
    np.save(os.path.join(npy, "f4_le.npy"), frame.astype("<f4"))
    np.save(os.path.join(npy, "f4_be.npy"), frame.astype(">f4"))
    for version in ((2, 0), (3, 0)):
        with open(os.path.join(npy, f"f8_v{version[0]}.npy"), "wb") as f:
            np.lib.format.write_array(f, frame.astype("<f8"), version=version)
    small_clip = np.stack([body(t, 4) for t in range(4)])
    np.save(os.path.join(npy, "clip_c.npy"), small_clip)
    np.save(os.path.join(npy, "clip_fortran.npy"), np.asfortranarray(small_clip))
    np.save(os.path.join(npy, "hands.npy"), frame[99:])
    nan_hand = frame.copy()
    nan_hand[RIGHT] = np.nan
    np.save(os.path.join(npy, "nan_right_hand.npy"), nan_hand)
    # Defects.
    np.save(os.path.join(npy, "int64.npy"), (frame * 1000).astype(np.int64))
    np.save(os.path.join(npy, "complex128.npy"), frame.astype(np.complex128))
    np.save(os.path.join(npy, "object.npy"), np.array([frame, "x"], dtype=object), allow_pickle=True)
    np.save(os.path.join(npy, "square.npy"), frame.reshape(15, 15))
    np.save(os.path.join(npy, "len100.npy"), frame[:100])
    inf = frame.copy()
    inf[5] = np.inf
    np.save(os.path.join(npy, "inf.npy"), inf)
    partly = frame.copy()
    partly[100:110] = np.nan
    np.save(os.path.join(npy, "partly_nan_left.npy"), partly)


if __name__ == "__main__":
    main()
