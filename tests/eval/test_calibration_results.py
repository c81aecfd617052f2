"""The evaluation JSON carries the calibration of p_careful (ECE and reliability bins), and the report draws it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.eval.offline import BagOutcome
from carefulness_ros.eval.report import write_report
from carefulness_ros.eval.results import LabelledSegment, build_results, score_bag

S = 1_000_000_000


def _segments_and_results() -> tuple[list[LabelledSegment], dict]:
    truth = ["C", "C", "NC", "NC", "C"]
    p = [0.92, 0.88, 0.15, 0.35, 0.31]  # the last one: careful, said 31%
    annotations = [Annotation(i * 10 * S, (i * 10 + 2) * S, "transport", t, "s1", "shelves")
                   for i, t in enumerate(truth)]
    speeds = np.linspace(10, 40, 30).astype(np.float32)
    segments = [LabelledSegment("b", i * 10 * S, (i * 10 + 2) * S, "C" if q >= 0.5 else "NC", q, 5.0, speeds)
                for i, q in enumerate(p)]
    segments.append(LabelledSegment("b", 60 * S, 62 * S, "C", 0.99, 5.0, speeds))  # matches no transport
    return segments, build_results([score_bag(segments, annotations, 0)], annotated=True)


def test_ece_and_reliability_bins_of_the_detected_transports() -> None:
    cal = _segments_and_results()[1]["calibration"]
    bins = {b["lo"]: b for b in cal["bins"]}
    assert cal["n"] == 5  # the unmatched segment has no truth to be calibrated against
    assert (bins[0.8]["count"], bins[0.8]["accuracy"]) == (1, 1.0)
    assert (bins[0.9]["count"], bins[0.9]["confidence"], bins[0.9]["accuracy"]) == (1, 0.92, 1.0)
    assert (bins[0.3]["count"], bins[0.3]["confidence"], bins[0.3]["accuracy"]) == (2, 0.33, 0.5)
    # 1/5 (0.08 + 0.12 + 0.15) + 2/5 * |0.33 - 0.5|
    assert cal["ece"] == pytest.approx((0.08 + 0.12 + 0.15) / 5 + 2 / 5 * 0.17, abs=1e-4)


def test_the_report_draws_the_reliability_diagram(tmp_path: Path) -> None:
    segments, results = _segments_and_results()
    report = write_report(results, [BagOutcome(Path("b"), segments)], tmp_path / "r")
    assert (tmp_path / "r" / "reliability.png").stat().st_size > 1000
    assert "reliability.png" in report.read_text()
