"""Recalibrating a model's p_careful on a lab's own labelled transports, without retraining it.

The network and its labels stay; only the map from its two output logits to p_careful changes: a temperature
(the model is over- or under-confident on these people) and a bias (its p_careful is shifted, too high or too
low for every movement). A lab labels tens of transports of a few people, and people differ more from each other
than labs do (measured: models/MODEL_CARD.md, Recalibration), so by default both are pulled toward the model's
own calibration by a prior and move only as far as the transports insist (`fit="regularized"`); the maximum-
likelihood fits are there to compare against.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from carefulness_ros.ml.calibration import (
    calibration_error,
    careful_probability,
    ece_floor,
    fit_temperature_and_bias,
    negative_log_likelihood,
)

if TYPE_CHECKING:
    from carefulness_ros.core.front_end import FrontEndConfig
    from carefulness_ros.io.extract import ExtractOutcome
    from carefulness_ros.ml.infer import CarefulnessClassifier
    from carefulness_ros.ml.train import MatchStats

# The prior of the regularized fit, around the model's own calibration: log T within ±0.4 (×0.67 to ×1.5) and the
# bias within ±0.2 at one standard deviation. Chosen on two tuning sets of fresh synthetic subjects (Shelves seed
# 9101, Advanced Table seed 9102; the card's figures are on other seeds): wider let 40 transports of 2-3 people
# move p_careful away from other people's, narrower kept what they could correct.
PRIOR_SPREAD = (0.4, 0.2)
FITS = {
    "regularized": "a temperature and a bias, both pulled toward the model's own calibration (a prior), so a few "
                   "people's transports correct it only as far as they agree",
    "temperature": "a temperature only, by maximum likelihood",
    "temperature-bias": "a temperature and a bias, by maximum likelihood",
}
MIN_TRANSPORTS = 10  # fewer cannot tell a temperature from noise


@dataclass(frozen=True)
class LabelledLogits:
    """The network's raw logits on labelled transports, with their truth and whose they are."""

    logits: np.ndarray  # (N, 2): the C and NC units
    careful: np.ndarray  # (N,) bool
    subjects: np.ndarray  # (N,) str

    def __len__(self) -> int:
        return len(self.careful)

    def take(self, index: np.ndarray) -> LabelledLogits:
        return LabelledLogits(self.logits[index], self.careful[index], self.subjects[index])


@dataclass(frozen=True)
class Calibration:
    """A fitted calibration: p_careful = σ(bias + log σ(c/T) − log σ(nc/T))."""

    temperature: float
    bias: float = 0.0

    def p_careful(self, logits: np.ndarray) -> np.ndarray:
        return careful_probability(logits, self.temperature, self.bias)


def fit_calibration(logits: np.ndarray, careful: np.ndarray, fit: str = "regularized",
                    around: Calibration | None = None) -> Calibration:
    """The calibration `fit` (FITS) asks for, fitted to these transports; `around` is the calibration the
    regularized fit starts from and is pulled toward (the model's; default T 1, no bias)."""
    if fit not in FITS:
        raise ValueError(f"fit {fit!r} is not one of {', '.join(FITS)}")
    start = around or Calibration(1.0)
    spread = {"regularized": PRIOR_SPREAD, "temperature": (math.inf, 0.0),
              "temperature-bias": (math.inf, math.inf)}[fit]
    centre = (start.temperature, 0.0 if fit == "temperature" else start.bias)
    return Calibration(*fit_temperature_and_bias(logits, np.asarray(careful, bool), around=centre, spread=spread))


def lab_transports(outcomes: Sequence[ExtractOutcome], classifier: CarefulnessClassifier
                   ) -> tuple[LabelledLogits, MatchStats]:
    """The logits of every annotated transport a segment of the bags detects (core.matching), as training has them."""
    from carefulness_ros.ml.train import collect_samples

    samples, stats = collect_samples([o.features for o in outcomes if o.features is not None],
                                     baseline=classifier.baseline)
    transports = [s for s in samples if s.is_transport]
    logits = (classifier.logits([s.speeds for s in transports], [s.baseline for s in transports]) if transports
              else np.zeros((0, 2), np.float32))
    return (LabelledLogits(np.asarray(logits, np.float64), np.array([s.label == "C" for s in transports], bool),
                           np.array([s.subject for s in transports], dtype=str)), stats)


def extract_lab_bags(bags: Sequence[Path], config: FrontEndConfig, topic: str | None = None,
                     annotations: Sequence[Path] | None = None, workers: int = 2, use_cache: bool = True,
                     progress: bool = True) -> list[ExtractOutcome]:
    """The bags' V(t) segments and annotations, with the front end the model will run on (cached)."""
    from carefulness_ros.io.extract import extract_many

    return extract_many(list(bags), config, topic, list(annotations) if annotations else None, workers, use_cache,
                        progress, desc="calibrate")


@dataclass(frozen=True)
class Recalibration:
    """A model's calibration before and after refitting on a lab's transports, measured on those transports."""

    before: Calibration
    after: Calibration
    transports: int
    careful: int
    subjects: tuple[str, ...]
    ece_before: float
    ece_after: float
    ece_floor: float  # what a perfectly calibrated p_careful scores on this many transports (ml.calibration)
    nll_before: float
    nll_after: float


def recalibrate(data: LabelledLogits, before: Calibration, fit: str = "regularized") -> Recalibration:
    """Refit the calibration on `data`; ValueError (one sentence) when the transports cannot support a fit."""
    n, careful = len(data), int(data.careful.sum())
    if n < MIN_TRANSPORTS:
        raise ValueError(f"{n} labelled transports matched a segment; calibrating needs at least {MIN_TRANSPORTS} "
                         "(label more transports, or check that the annotations belong to these bags)")
    if careful in (0, n):
        only = "careful (C)" if careful else "not careful (NC)"
        raise ValueError(f"all {n} labelled transports are {only}; calibrating needs both labels among them")
    after = fit_calibration(data.logits, data.careful, fit, before)
    p_before, p_after = before.p_careful(data.logits), after.p_careful(data.logits)
    return Recalibration(before, after, n, careful, tuple(sorted(set(data.subjects.tolist()))),
                         float(calibration_error(p_before, data.careful)[0]),
                         float(calibration_error(p_after, data.careful)[0]), ece_floor(p_after),
                         negative_log_likelihood(p_before, data.careful),
                         negative_log_likelihood(p_after, data.careful))


def calibration_record(result: Recalibration, model_name: str, model_sha256: str, previous: dict[str, Any],
                       bags: Sequence[Path], fit: str, command: str) -> dict[str, Any]:
    """The card's `calibration` section of a recalibrated model; the calibration it replaced is kept in it."""
    return {
        "temperature": result.after.temperature,
        "bias": result.after.bias,
        "method": ("temperature scaling of both output logits" if result.after.bias == 0.0 else
                   "temperature scaling of both output logits and a bias on the log-odds of careful"),
        "fit": fit + (f" (prior spread: log T {PRIOR_SPREAD[0]}, bias {PRIOR_SPREAD[1]}, around the previous "
                      "calibration)" if fit == "regularized" else ""),
        "fitted_on": f"{result.transports} labelled transports of a lab ({result.careful} careful) in "
                     f"{len(bags)} bags",
        "recalibrated": {
            "from": {"name": model_name, "sha256": model_sha256},
            "bags": [str(b) for b in bags], "subjects": list(result.subjects),
            "transports": result.transports, "careful": result.careful,
            "ece": {"before": round(result.ece_before, 4), "after": round(result.ece_after, 4),
                    "floor": round(result.ece_floor, 4),
                    "note": "on the transports fitted on (in-sample); 10 bins; floor: the ECE a perfectly calibrated "
                            "p_careful scores on this many transports"},
            "nll": {"before": round(result.nll_before, 4), "after": round(result.nll_after, 4)},
            "command": command,
        },
        "previous": previous,
    }
