#!/usr/bin/env python3
"""Make the benchmark videos: a slow pan and zoom over the people in bus.jpg (pose and hands visible in
every frame), at 640x480 and 1280x720, 30 fps, mp4v.

  .venv-vision/mediapipe/bin/python scripts/vision/make_bench_videos.py [--frames 150]

Writes models/mediapipe/bench/bench_640x480.mp4 and bench_1280x720.mp4 (git-ignored; derived from the
photograph that scripts/setup-vision.sh extracts).
"""

import argparse
import os

import cv2
import numpy as np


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
    for w, h in [(640, 480), (1280, 720)]:
        path = os.path.join(args.out, f"bench_{w}x{h}.mp4")
        vw = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (w, h))
        for i in range(args.frames):
            t = i / max(1, args.frames - 1)
            # A window of the target aspect ratio around the two men, drifting right and zooming a little.
            win_h = 560 - 80 * np.sin(np.pi * t)
            win_w = win_h * w / h
            cx = 190 + 80 * t
            cy = 640
            m = np.array([[w / win_w, 0, -(cx - win_w / 2) * w / win_w],
                          [0, h / win_h, -(cy - win_h / 2) * h / win_h]], dtype=np.float64)
            frame = cv2.warpAffine(src, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            vw.write(frame)
        vw.release()
        print(f"wrote {path} ({args.frames} frames)")


if __name__ == "__main__":
    main()
