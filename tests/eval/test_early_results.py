"""The early-recognition table: labels from prefixes by time since onset and fraction seen, and their scores."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.segmentation import Segment
from carefulness_ros.eval.offline import prefix_labels
from carefulness_ros.eval.results import LabelledSegment, PrefixLabels, build_results, score_bag

S = 1_000_000_000


@dataclass
class _Prediction:
    label: str


class ByLength:
    """A stand-in classifier: careful once it has seen more than `n` samples; records what it was shown."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.seen: list[int] = []

    def predict(self, speeds: np.ndarray, baseline: object = None) -> _Prediction:
        self.seen.append(len(speeds))
        return _Prediction("C" if len(speeds) > self.n else "NC")


def test_prefixes_are_the_samples_seen_by_each_time_and_fraction() -> None:
    stamps = np.array([7 * S + round(i * S / 15) for i in range(100)], np.int64)  # 15 Hz from t=7 s
    start = int(stamps[10])
    segment = Segment(start, int(stamps[10 + 18]), np.arange(18, dtype=np.float32) + 10, 1 / 15, 1)  # 1.2 s
    classifier = ByLength(10)
    labels = prefix_labels(segment, stamps, "final", classifier)
    # 0.5 s since onset: samples 0..7 (0.467 s) seen, 0.533 s not yet; 0.75 s: 0..11; 1.0 s: 0..15; 1.5 s: ended
    assert classifier.seen[:3] == [8, 12, 16]
    assert labels.by_time == ("NC", "C", "C", "final") and labels.still_moving == (True, True, True, False)
    # 25 / 50 / 75 % of 18 samples: 4 (4.5 rounds to even), 9, 14; 100 % is the final label itself
    assert classifier.seen[3:] == [4, 9, 14]
    assert labels.by_fraction == ("NC", "NC", "C", "final")


def _segment(start_s: float, end_s: float, final: str, by_time: tuple[str, ...], moving: tuple[bool, ...],
             by_fraction: tuple[str, ...]) -> LabelledSegment:
    return LabelledSegment("bag", int(start_s * S), int(end_s * S), final, 0.5, 10.0, np.ones(10, np.float32),
                           PrefixLabels(by_time, moving, by_fraction))


def test_the_table_scores_what_was_known_against_the_truth() -> None:
    truth = [Annotation(10 * S, 12 * S, "transport", "C", "s1", "shelves"),
             Annotation(20 * S, 22 * S, "transport", "NC", "s1", "shelves"),
             Annotation(30 * S, 31 * S, "transport", "NC", "s2", "simple_table")]
    moving = (True, True, True, False)
    segments = [_segment(10, 12, "C", ("NC", "C", "C", "C"), moving, ("NC", "C", "C", "C")),
                _segment(20, 22, "NC", ("NC", "NC", "C", "NC"), moving, ("C", "NC", "NC", "NC")),
                _segment(30, 31, "C", ("NC", "NC", "C", "C"), (True, True, False, False), ("NC", "NC", "C", "C"))]
    scored, transports = score_bag(segments, truth, 0)
    results = build_results([(scored, transports)], annotated=True)
    table = results["early_recognition"]  # type: ignore[index]
    by_time = table["by_time_since_onset_s"]
    assert list(by_time) == ["0.5", "0.75", "1", "1.5"]
    rounded = 1e-4  # the JSON keeps 4 digits
    assert [by_time[t]["accuracy"] for t in by_time] == pytest.approx([2 / 3, 1, 1 / 3, 2 / 3], abs=rounded)
    assert [by_time[t]["still_moving"] for t in by_time] == [3, 3, 2, 0]
    assert by_time["1"]["accuracy_still_moving"] == pytest.approx(1 / 2)
    assert by_time["1.5"]["accuracy_still_moving"] is None
    assert by_time["0.5"]["of_final"] == pytest.approx(1.0)  # final accuracy is 2/3 too
    by_fraction = table["by_fraction_seen"]
    assert list(by_fraction) == ["0.25", "0.5", "0.75", "1"]
    assert [row["accuracy"] for row in by_fraction.values()] == pytest.approx([1 / 3, 1, 2 / 3, 2 / 3], abs=rounded)
    assert all(row["n"] == 3 for row in by_fraction.values())
    simple = results["per_scenario"]["simple_table"]["early_recognition"]  # type: ignore[index]
    assert simple["by_time_since_onset_s"]["0.5"] == {"n": 1, "accuracy": 1.0, "of_final": None, "still_moving": 1,
                                                      "accuracy_still_moving": 1.0}  # its final label was wrong
