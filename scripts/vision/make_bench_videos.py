#!/usr/bin/env python3
"""Make the benchmark videos, 30 fps, mp4v, at 640x480 and 1280x720:

- bench_<W>x<H>.mp4: a slow pan and zoom over the two men in bus.jpg (pose visible in every frame; neither
  extractor finds a hand on the man it locks onto).
- hands_<W>x<H>.mp4: the man in the black coat from bus.jpg (the `bus_man` parity crop, both hands
  visible: one at his chest, one holding a phone) on a blurred backdrop of the same photograph, with a slow
  pan and zoom, so that Holistic finds and tracks the pose and both hands in every frame and the hand
  models' full cost is in the figures.

  .venv-vision/mediapipe/bin/python scripts/vision/make_bench_videos.py [--frames 150]

Writes models/mediapipe/bench/ (git-ignored; derived from the photograph that scripts/setup-vision.sh
extracts).
"""

import argparse
import os

import cv2
import numpy as np

SIZES = [(640, 480), (1280, 720)]
# The `bus_man` crop of tests/fixtures/vision/images.json: [x, y, width, height].
BUS_MAN = (200, 380, 240, 520)


def pan_zoom(src, w, h, t, win_h0, win_h_amp, cx0, cx_span, cy):
    """A window of the target aspect ratio drifting right and zooming a little, resampled to w x h."""
    win_h = win_h0 - win_h_amp * np.sin(np.pi * t)
    win_w = win_h * w / h
    cx = cx0 + cx_span * t
    m = np.array([[w / win_w, 0, -(cx - win_w / 2) * w / win_w],
                  [0, h / win_h, -(cy - win_h / 2) * h / win_h]], dtype=np.float64)
    return cv2.warpAffine(src, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def hands_scene(src):
    """The bus_man crop pasted on a wide, blurred backdrop of the photograph (no other person in focus)."""
    x, y, cw, ch = BUS_MAN
    man = src[y:y + ch, x:x + cw]
    bh, bw = ch + 80, int((ch + 80) * 16 / 9)
    backdrop = cv2.GaussianBlur(cv2.resize(src, (bw, bh)), (0, 0), 25)
    ox, oy = (bw - cw) // 2, 40
    backdrop[oy:oy + ch, ox:ox + cw] = man
    return backdrop, (ox + cw / 2, oy + ch / 2)


def write(path, frames, w, h):
    vw = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (w, h))
    n = 0
    for frame in frames:
        vw.write(frame)
        n += 1
    vw.release()
    print(f"wrote {path} ({n} frames)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", default="models/mediapipe/images")
    ap.add_argument("--out", default="models/mediapipe/bench")
    ap.add_argument("--frames", type=int, default=150)
    args = ap.parse_args()
    src = cv2.imread(os.path.join(args.images, "bus.jpg"))
    if src is None:
        raise SystemExit("bus.jpg missing: run scripts/setup-vision.sh")
    os.makedirs(args.out, exist_ok=True)
    scene, (mx, my) = hands_scene(src)
    ts = [i / max(1, args.frames - 1) for i in range(args.frames)]
    for w, h in SIZES:
        write(os.path.join(args.out, f"bench_{w}x{h}.mp4"),
              (pan_zoom(src, w, h, t, 560, 80, 190, 80, 640) for t in ts), w, h)
        write(os.path.join(args.out, f"hands_{w}x{h}.mp4"),
              (pan_zoom(scene, w, h, t, 600, 60, mx - 30, 60, my) for t in ts), w, h)


if __name__ == "__main__":
    main()
