"""Scoring a front end against ground truth: found movements, their boundaries, and what they keep of C/NC.

Pure numpy, so the same numbers come from any bag with annotations (and, where known, the hand's true image
speed). Detected, split, merged and false segments follow core.matching; besides:

- rest time is the time outside every annotated movement, so false segments are counted per 10 minutes of rest;
- start and end errors are segment minus annotation, for detected transports;
- the separability ceiling is a leave-one-subject-out logistic regression on three numbers per detected
  transport (duration, path length, time of the speed peak): how much C/NC information a V(t) keeps,
  whatever the classifier.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.flow import NS_PER_S
from carefulness_ros.core.matching import TransportMatch
from carefulness_ros.core.segmentation import Segment


def rest_seconds(annotations: Sequence[Annotation], start_ns: int, end_ns: int) -> float:
    """Time between start_ns and end_ns outside every annotated movement."""
    busy = 0
    cursor = start_ns
    for a in sorted(annotations, key=lambda x: x.start_ns):
        a0, a1 = max(a.start_ns, cursor), min(a.end_ns, end_ns)
        if a1 > a0:
            busy += a1 - a0
            cursor = a1
    return max(0, end_ns - start_ns - busy) / NS_PER_S


def kinematic_features(segment: Segment) -> np.ndarray:
    """Duration MD [s], path length [px] and time of the speed peak AD/MD [fraction] of one segment."""
    v = np.asarray(segment.speeds, float)
    if not len(v):
        return np.array([segment.duration_s, 0.0, 0.0])
    return np.array([segment.duration_s, float(v.sum()) * segment.sample_period_s, segment.asymmetry])


def _fit_logistic(x: np.ndarray, y: np.ndarray, l2: float = 1e-2, iterations: int = 50) -> np.ndarray:
    """Weights (bias first) of an L2-regularised logistic regression by Newton's method."""
    xb = np.hstack([np.ones((len(x), 1)), x])
    w = np.zeros(xb.shape[1])
    reg = l2 * np.eye(len(w))
    reg[0, 0] = 0.0
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-np.clip(xb @ w, -30, 30)))
        grad = xb.T @ (p - y) + reg @ w
        hess = (xb * (p * (1 - p))[:, None]).T @ xb + reg + 1e-9 * np.eye(len(w))
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.abs(step).max() < 1e-8:
            break
    return w


def separability(features: np.ndarray, careful: np.ndarray, groups: Sequence[str]) -> float | None:
    """Held-out accuracy of a logistic regression on `features` predicting `careful`.

    Leave one group (subject) out when there are at least three groups; otherwise five interleaved folds.
    None when there is too little data (fewer than 10 samples or one class only).
    """
    x = np.asarray(features, float)
    y = np.asarray(careful, float)
    if len(y) < 10 or y.min() == y.max():
        return None
    names = sorted(set(groups))
    folds = [np.asarray([g == name for g in groups]) for name in names] if len(names) >= 3 else \
        [np.arange(len(y)) % 5 == k for k in range(5)]
    correct = 0
    for test in folds:
        train = ~test
        if not test.any() or y[train].min() == y[train].max():
            continue
        correct += int((logistic_predict(x[train], y[train], x[test]) == (y[test] > 0.5)).sum())
    return correct / len(y)


def logistic_predict(train_x: np.ndarray, train_y: np.ndarray, test_x: np.ndarray) -> np.ndarray:
    """Careful (True) or not for `test_x`, by a logistic regression fitted on z-scored `train_x` (both classes)."""
    train_x, test_x = np.asarray(train_x, float), np.asarray(test_x, float)
    mu, sd = train_x.mean(axis=0), train_x.std(axis=0) + 1e-9
    w = _fit_logistic((train_x - mu) / sd, np.asarray(train_y, float))
    return np.asarray(w[0] + ((test_x - mu) / sd) @ w[1:] > 0)


def median_duration_ratio(matches: Sequence[TransportMatch[Segment]]) -> float | None:
    """Median duration of careful over not-careful transports' segments (MD ratio), None without both."""
    c = [m.segment.duration_s for m in matches if m.segment is not None and m.annotation.label == "C"]
    nc = [m.segment.duration_s for m in matches if m.segment is not None and m.annotation.label == "NC"]
    return float(np.median(c) / np.median(nc)) if c and nc else None


def speed_agreement(stamps: np.ndarray, speeds: np.ndarray, true_stamps: np.ndarray, true_speeds: np.ndarray,
                    tau: float) -> dict[str, float | int | None]:
    """How V(t) follows the true image speed on the samples both have (paired by stamp within 10 ms)."""
    if not len(stamps) or not len(true_stamps):
        return {"paired": 0, "moving_r": None, "moving_ratio_median": None, "rest_median": None,
                "rest_above_tau": None}
    idx = np.clip(np.searchsorted(true_stamps, stamps), 0, len(true_stamps) - 1)
    prev = np.clip(idx - 1, 0, len(true_stamps) - 1)
    closer = np.abs(true_stamps[prev] - stamps) < np.abs(true_stamps[idx] - stamps)
    idx = np.where(closer, prev, idx)
    ok = np.abs(true_stamps[idx] - stamps) <= 10_000_000
    v, t = np.asarray(speeds, float)[ok], np.asarray(true_speeds, float)[idx[ok]]
    moving, rest = t > tau, t <= tau
    r = float(np.corrcoef(v[moving], t[moving])[0, 1]) if moving.sum() > 2 and v[moving].std() > 0 else None
    return {
        "paired": int(ok.sum()),
        "moving_r": r,
        "moving_ratio_median": float(np.median(v[moving] / t[moving])) if moving.any() else None,
        "rest_median": float(np.median(v[rest])) if rest.any() else None,
        "rest_above_tau": float((v[rest] > tau).mean()) if rest.any() else None,
    }
