"""How many labelled transports a lab needs to recalibrate p_careful: the ECE on other people after refitting.

Each draw stands in for one lab: subjects drawn at random until they hold `size` transports, `size` of those
transports labelled and fitted on (ml.recalibrate), and the ECE, log-likelihood and accuracy measured on every
transport of the other subjects. Beside each ECE, its sampling floor: the ECE a perfectly calibrated p_careful
with the same values scores on that many transports (ml.calibration.ece_floor); and the "test-fitted" row: a
temperature and a bias fitted to those test transports themselves, which no fit on other people can beat.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from carefulness_ros.ml.calibration import calibration_error, ece_floor, negative_log_likelihood
from carefulness_ros.ml.recalibrate import Calibration, LabelledLogits, fit_calibration

SIZES = (10, 20, 40)
STUDY_FITS = ("regularized", "temperature", "temperature-bias")
TEST_FITTED = "test-fitted"  # the bound: fitted by likelihood to the test transports themselves
FLOOR_DRAWS = 500  # label draws per floor estimate: the floor's own error is well below 0.005


def _scores(calibration: Calibration, test: LabelledLogits) -> dict[str, float]:
    """ECE, its floor, log-loss and the accuracies on `test`: of the network's label (never changed by a
    calibration) and of p_careful >= 0.5 (which a bias moves)."""
    p = calibration.p_careful(test.logits)
    network_label = test.logits[:, 0] >= test.logits[:, 1]
    return {"ece": float(calibration_error(p, test.careful)[0]),
            "ece_floor": ece_floor(p, FLOOR_DRAWS),
            "nll": negative_log_likelihood(p, test.careful),
            "accuracy": float(np.mean(network_label == test.careful)),
            "accuracy_p_half": float(np.mean((p >= 0.5) == test.careful))}


def draw_lab(data: LabelledLogits, size: int, rng: np.random.Generator) -> tuple[np.ndarray, list[str]]:
    """Indices of `size` transports of subjects drawn at random until they hold that many, and those subjects."""
    subjects = sorted(set(data.subjects.tolist()))
    order = [subjects[i] for i in rng.permutation(len(subjects))]
    chosen: list[str] = []
    for subject in order:
        chosen.append(subject)
        pool = np.flatnonzero(np.isin(data.subjects, chosen))
        if len(pool) >= size:
            return np.sort(rng.choice(pool, size, replace=False)), sorted(chosen)
    raise ValueError(f"the data's {len(data)} transports are fewer than {size}; give more bags or smaller --sizes")


def recalibration_curve(data: LabelledLogits, before: Calibration, sizes: Sequence[int] = SIZES, draws: int = 20,
                        seed: int = 0, fits: Sequence[str] = STUDY_FITS) -> dict[str, Any]:
    """Every draw's scores on the other subjects, before (the model's own calibration) and after each fit, and a
    summary per size and fit: mean and 90 % range (5th to 95th percentile over the draws)."""
    if len(set(data.subjects.tolist())) < 2:
        raise ValueError("the study holds out whole subjects and needs at least 2 among the transports")
    rng = np.random.default_rng(seed)
    runs = []
    for size in sizes:
        for draw in range(draws):
            index, subjects = draw_lab(data, size, rng)
            test = data.take(np.flatnonzero(~np.isin(data.subjects, subjects)))
            if len(test) == 0:
                raise ValueError(f"{size} transports take every subject; give more subjects or smaller --sizes")
            lab = data.take(index)
            row: dict[str, Any] = {"size": size, "draw": draw, "subjects": subjects, "careful": int(lab.careful.sum()),
                                   "test_transports": len(test), "before": _scores(before, test)}
            fitted = {fit: fit_calibration(lab.logits, lab.careful, fit, before) for fit in fits}
            fitted[TEST_FITTED] = fit_calibration(test.logits, test.careful, "temperature-bias")
            for fit, calibration in fitted.items():
                row[fit] = {"temperature": calibration.temperature, "bias": calibration.bias,
                            **_scores(calibration, test)}
            runs.append(row)
    return {"transports": len(data), "careful": int(data.careful.sum()),
            "subjects": sorted(set(data.subjects.tolist())), "sizes": list(sizes), "draws": draws, "seed": seed,
            "before": {"temperature": before.temperature, "bias": before.bias,
                       **_scores(before, data)},
            "summary": summarize(runs, fits), "runs": runs}


def _spread(values: Sequence[float]) -> dict[str, float]:
    v = np.asarray(values, np.float64)
    return {"mean": round(float(v.mean()), 4), "p5": round(float(np.percentile(v, 5)), 4),
            "p95": round(float(np.percentile(v, 95)), 4)}


def summarize(runs: Sequence[dict[str, Any]], fits: Sequence[str] = STUDY_FITS) -> list[dict[str, Any]]:
    """Per size and fit (and 'before', the model's own calibration on the same test sets, and the test-fitted
    bound): the spread of each score over the draws."""
    rows = []
    for size in sorted({r["size"] for r in runs}):
        of_size = [r for r in runs if r["size"] == size]
        for fit in ("before", *fits, TEST_FITTED):
            scores = [r[fit] for r in of_size]
            row: dict[str, Any] = {"size": size, "fit": fit, "draws": len(of_size),
                                   "test_transports": _spread([r["test_transports"] for r in of_size])}
            for key in ("ece", "ece_floor", "nll", "accuracy", "accuracy_p_half"):
                row[key] = _spread([s[key] for s in scores])
            if fit != "before":
                row["temperature"] = _spread([s["temperature"] for s in scores])
                row["bias"] = _spread([s["bias"] for s in scores])
            rows.append(row)
    return rows


def format_summary(curve: dict[str, Any]) -> str:
    """The summary as a Markdown table: ECE (90 % range), its floor, accuracy, per size and fit."""
    b = curve["before"]
    lines = [f"{curve['transports']} transports of {len(curve['subjects'])} subjects; the model's own calibration "
             f"(T {b['temperature']:.3f}, bias {b['bias']:.3f}) on all of them: ECE {b['ece']:.3f} (floor "
             f"{b['ece_floor']:.3f}), accuracy {b['accuracy']:.3f}",
             "",
             "| labelled | fit | ECE on the other subjects, mean (90 % range) | floor | T, bias (means) | accuracy "
             "| p >= 0.5 accuracy |",
             "|---|---|---|---|---|---|---|"]
    for row in curve["summary"]:
        e = row["ece"]
        fitted = "" if row["fit"] == "before" else f"{row['temperature']['mean']:.2f}, {row['bias']['mean']:+.2f}"
        lines.append(f"| {row['size']} | {row['fit']} | {e['mean']:.3f} ({e['p5']:.3f}-{e['p95']:.3f}) | "
                     f"{row['ece_floor']['mean']:.3f} | {fitted} | {row['accuracy']['mean']:.3f} | "
                     f"{row['accuracy_p_half']['mean']:.3f} |")
    return "\n".join(lines)
