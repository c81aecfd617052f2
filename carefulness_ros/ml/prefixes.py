"""Early recognition: how good the label is on what has been seen of a movement so far (its prefixes)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from carefulness_ros.core.baseline import Baseline
from carefulness_ros.ml.infer import CarefulnessClassifier

FRACTIONS = (0.25, 0.5, 0.75, 1.0)  # of the movement's samples seen
ONSETS_S = (0.5, 0.75, 1.0, 1.5)  # time since the segment started


def samples_at_fraction(length: int, fraction: float) -> int:
    """Samples seen once `fraction` of a `length`-sample movement has gone by (at least one)."""
    return min(length, max(1, math.ceil(fraction * length - 1e-9)))


def samples_at_time(elapsed_s: float, rate_hz: float) -> int:
    """Samples known `elapsed_s` after onset: the onset sample plus one per period."""
    return math.floor(elapsed_s * rate_hz + 1e-9) + 1


def prefix_accuracy(classifier: CarefulnessClassifier, sequences: Sequence[np.ndarray], labels: Sequence[str],
                    rate_hz: float = 15.0, fractions: Sequence[float] = FRACTIONS,
                    onsets_s: Sequence[float] = ONSETS_S,
                    baselines: Sequence[Baseline | None] | None = None) -> dict[str, object]:
    """Accuracy of the label given what was seen of each transport, by fraction seen and by time since onset.

    The fields are those of the evaluation's `early_recognition` table: n, accuracy, of_final (accuracy over
    the final label's; issue 17's target is >= 0.9 at half of the movement); by time, a movement that has
    ended counts with its final label, and still_moving / accuracy_still_moving are those not yet ended.
    A model that reads the person's baseline gets each transport's (`baselines`).
    """
    if len(sequences) != len(labels):
        raise ValueError(f"{len(sequences)} sequences for {len(labels)} labels")
    truth = list(labels)

    def correct(prefixes: list[np.ndarray]) -> list[bool]:
        return [p.label == t for p, t in zip(classifier.predict_batch(prefixes, baselines), truth, strict=True)]

    def mean(values: Sequence[bool]) -> float | None:
        return round(sum(values) / len(values), 4) if values else None

    final = mean(correct(list(sequences)))

    def row(right: list[bool]) -> dict[str, object]:
        acc = mean(right)
        return {"n": len(right), "accuracy": acc,
                "of_final": round(acc / final, 4) if acc is not None and final else None}

    by_fraction = {f"{f:g}": row(correct([s[:samples_at_fraction(len(s), f)] for s in sequences]))
                   for f in fractions}
    by_time = {}
    for t in onsets_s:
        k = samples_at_time(t, rate_hz)
        right = correct([s[:k] for s in sequences])
        moving = [len(s) > k for s in sequences]
        still = [r for r, m in zip(right, moving, strict=True) if m]
        by_time[f"{t:g}"] = {**row(right), "still_moving": len(still), "accuracy_still_moving": mean(still)}
    return {"final_accuracy": final, "by_time_since_onset_s": by_time, "by_fraction_seen": by_fraction,
            "rate_hz": rate_hz}
