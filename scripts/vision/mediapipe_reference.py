#!/usr/bin/env python3
"""MediaPipe Python reference landmarks for the vision parity test (tests/vision/vision_parity.rs).

Runs mediapipe==0.10.18's legacy Holistic and Hands solutions in static-image mode (model_complexity=1,
the only pose model shipped in the wheel) on the test photographs listed in
tests/fixtures/vision/images.json and writes tests/fixtures/vision/reference.json.

  .venv-vision/mediapipe/bin/python scripts/vision/mediapipe_reference.py

The images come from models/mediapipe/images/ (extracted by scripts/setup-vision.sh). Each entry also
records the sha256 of the decoded, cropped RGB pixels, so that the Rust side can tell a decoder
difference apart from a pipeline difference.
"""

import argparse
import hashlib
import json
import os
import sys

import cv2
import mediapipe as mp
import numpy as np


def load(images_dir, spec, sources):
    src = sources[spec["source"]]
    path = os.path.join(images_dir, spec["source"])
    data = open(path, "rb").read()
    if hashlib.sha256(data).hexdigest() != src["sha256"]:
        sys.exit(f"{path}: sha256 does not match images.json; rerun scripts/setup-vision.sh")
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if spec["crop"]:
        x, y, w, h = spec["crop"]
        bgr = bgr[y:y + h, x:x + w]
    return np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


def lms(landmark_list, visibility=False):
    if landmark_list is None:
        return None
    out = []
    for p in landmark_list.landmark:
        row = [p.x, p.y, p.z]
        if visibility:
            row.append(p.visibility)
        out.append(row)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", default="models/mediapipe/images")
    ap.add_argument("--spec", default="tests/fixtures/vision/images.json")
    ap.add_argument("--out", default="tests/fixtures/vision/reference.json")
    args = ap.parse_args()
    spec = json.load(open(args.spec))
    results = []
    for item in spec["images"]:
        rgb = load(args.images, item, spec["sources"])
        h, w = rgb.shape[:2]
        with mp.solutions.holistic.Holistic(static_image_mode=True, model_complexity=1) as hol:
            r = hol.process(rgb)
        with mp.solutions.hands.Hands(static_image_mode=True, max_num_hands=2, model_complexity=1) as hands:
            rh = hands.process(rgb)
        hand_list = []
        for lm, hd in zip(rh.multi_hand_landmarks or [], rh.multi_handedness or []):
            c = hd.classification[0]
            hand_list.append({"label": c.label, "score": c.score, "landmarks": lms(lm)})
        entry = {
            "name": item["name"],
            "width": w,
            "height": h,
            "rgb_sha256": hashlib.sha256(rgb.tobytes()).hexdigest(),
            "holistic": {
                "pose": lms(r.pose_landmarks, visibility=True),
                "left_hand": lms(r.left_hand_landmarks),
                "right_hand": lms(r.right_hand_landmarks),
            },
            "hands": hand_list,
        }
        results.append(entry)
        hol_parts = [k for k, v in entry["holistic"].items() if v is not None]
        print(f"{item['name']} {w}x{h}: holistic {hol_parts}; hands {[x['label'] for x in hand_list]}")
    out = {
        "generator": "scripts/vision/mediapipe_reference.py",
        "mediapipe_version": mp.__version__,
        "settings": "static_image_mode=True, model_complexity=1, min_detection_confidence=0.5, "
                    "min_tracking_confidence=0.5, max_num_hands=2",
        "coordinates": "normalised image coordinates as MediaPipe returns them; pose rows x,y,z,visibility",
        "images": results,
    }
    with open(args.out, "w") as f:
        json.dump(out, f, indent=None, separators=(",", ":"))
        f.write("\n")


if __name__ == "__main__":
    main()
