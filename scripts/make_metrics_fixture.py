#!/usr/bin/env python3
"""Write tests/fixtures/metrics/sklearn_cases.json: label pairs and the metrics scikit-learn computes.

Run once (needs scikit-learn) from the repo root; the output is committed and read by
tests/library/eval_metrics.rs, so CI never needs scikit-learn.
"""
import json
import pathlib

import numpy as np
import sklearn
from sklearn.metrics import (accuracy_score, confusion_matrix, f1_score,
                             precision_recall_fscore_support)

NAMES = ["ASCEND", "DESCEND", "ME", "STOP", "RIGHT", "BUDDY_UP", "FOLLOW_ME",
         "OKAY", "LEFT", "YOU", "LEVEL", "NONE"]


def case(name, y_true, y_pred):
    y_true = [int(v) for v in y_true]
    y_pred = [int(v) for v in y_pred]
    labels = sorted(set(y_true) | set(y_pred))
    p, r, f, s = precision_recall_fscore_support(y_true, y_pred, labels=labels, zero_division=0)
    cm = confusion_matrix(y_true, y_pred, labels=list(range(len(NAMES))))
    return {
        "name": name,
        "y_true": [NAMES[v] for v in y_true],
        "y_pred": [NAMES[v] for v in y_pred],
        "accuracy": accuracy_score(y_true, y_pred),
        "macro_f1": f1_score(y_true, y_pred, average="macro", zero_division=0),
        "weighted_f1": f1_score(y_true, y_pred, average="weighted", zero_division=0),
        "labels": [NAMES[v] for v in labels],
        "precision": [float(v) for v in p],
        "recall": [float(v) for v in r],
        "f1": [float(v) for v in f],
        "support": [int(v) for v in s],
        "confusion": cm.tolist(),
    }


def main():
    rng = np.random.default_rng(20240611)
    cases = []
    # A decent classifier on all eleven classes, no NONE.
    t = rng.integers(0, 11, 132)
    p = np.where(rng.random(132) < 0.8, t, rng.integers(0, 11, 132))
    cases.append(case("good_11_classes", t, p))
    # A poor classifier that also answers NONE, which never occurs as truth.
    t = rng.integers(0, 11, 90)
    p = np.where(rng.random(90) < 0.4, t, rng.integers(0, 12, 90))
    cases.append(case("poor_with_none_predictions", t, p))
    # Some classes never predicted, some never true (zero_division paths).
    t = rng.choice([0, 1, 2, 3, 5], 40)
    p = rng.choice([0, 1, 4, 5, 11], 40)
    cases.append(case("disjoint_label_sets", t, p))
    # Imbalanced supports so that macro and weighted F1 differ.
    t = np.array([0] * 30 + [5] * 5 + [7] * 2)
    p = np.array([0] * 25 + [7] * 5 + [5] * 3 + [0] * 2 + [7, 11])
    cases.append(case("imbalanced", t, p))
    # Everything predicted as one class.
    t = rng.integers(0, 11, 33)
    cases.append(case("constant_prediction", t, np.full(33, 3)))
    out = pathlib.Path("tests/fixtures/metrics/sklearn_cases.json")
    out.write_text(json.dumps({"sklearn_version": sklearn.__version__, "cases": cases}, indent=1) + "\n")
    print(f"wrote {out} ({len(cases)} cases, scikit-learn {sklearn.__version__})")


if __name__ == "__main__":
    main()
