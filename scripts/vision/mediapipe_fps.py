#!/usr/bin/env python3
"""MediaPipe Python's frame rate on a video (the peer for `examples/vision_fps.rs`).

  taskset -c 0 .venv-vision/mediapipe/bin/python scripts/vision/mediapipe_fps.py VIDEO --mode holistic

Video mode (tracking) with the defaults of the legacy solutions (model_complexity=1, Holistic with
landmark smoothing). Frames are decoded first; only `process()` is timed, as on the Rust side. Prints
one JSON line: fps, mean and median ms per frame, and the share of frames with each part found.
"""

import argparse
import json
import statistics
import time

import cv2
import mediapipe as mp


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("video")
    ap.add_argument("--mode", choices=["holistic", "hands"], default="holistic")
    ap.add_argument("--warmup", type=int, default=5)
    args = ap.parse_args()
    cap = cv2.VideoCapture(args.video)
    frames = []
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    if not frames:
        raise SystemExit(f"{args.video}: no frames")
    if args.mode == "holistic":
        solution = mp.solutions.holistic.Holistic(static_image_mode=False, model_complexity=1)
    else:
        solution = mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=2, model_complexity=1)
    times, found = [], {"pose": 0, "left": 0, "right": 0, "hands": 0}
    with solution:
        for i, rgb in enumerate(frames):
            t0 = time.perf_counter()
            r = solution.process(rgb)
            dt = time.perf_counter() - t0
            if i >= args.warmup:
                times.append(dt)
            if args.mode == "holistic":
                found["pose"] += r.pose_landmarks is not None
                found["left"] += r.left_hand_landmarks is not None
                found["right"] += r.right_hand_landmarks is not None
            else:
                found["hands"] += len(r.multi_hand_landmarks or [])
    n = len(frames)
    print(json.dumps({
        "peer": f"mediapipe {mp.__version__} python",
        "video": args.video,
        "mode": args.mode,
        "frames": n,
        "fps": len(times) / sum(times),
        "mean_ms": 1000 * statistics.mean(times),
        "median_ms": 1000 * statistics.median(times),
        "found": {k: v / n for k, v in found.items()},
    }))


if __name__ == "__main__":
    main()
