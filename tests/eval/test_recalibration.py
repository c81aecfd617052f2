"""The recalibration study: labs drawn from whole subjects, ECE measured on the others, beside its floor."""

from __future__ import annotations

import json

import numpy as np
import pytest

from carefulness_ros.eval.recalibration import draw_lab, format_summary, recalibration_curve
from carefulness_ros.ml.calibration import careful_probability
from carefulness_ros.ml.recalibrate import Calibration, LabelledLogits


def _subjects(count: int, per_subject: int, temperature: float, bias: float, seed: int = 0) -> LabelledLogits:
    """Transports of `count` subjects whose labels follow p_careful at this temperature and bias."""
    rng = np.random.default_rng(seed)
    n = count * per_subject
    logits = rng.normal(0.0, 3.0, size=(n, 2))
    careful = rng.random(n) < careful_probability(logits, temperature, bias)
    return LabelledLogits(logits, careful, np.repeat([f"s{i:02d}" for i in range(count)], per_subject))


def test_a_lab_is_the_fewest_whole_subjects_that_hold_its_transports() -> None:
    data = _subjects(6, 16, 1.0, 0.0)
    rng = np.random.default_rng(0)
    for size in (10, 16, 20, 40):
        index, subjects = draw_lab(data, size, rng)
        assert len(index) == len(set(index.tolist())) == size
        assert set(data.subjects[index].tolist()) <= set(subjects)
        assert len(subjects) == -(-size // 16)  # 16 transports a subject: as many subjects as needed, no more
    with pytest.raises(ValueError, match="fewer than 200"):
        draw_lab(data, 200, rng)


def test_recalibrating_on_40_transports_brings_a_shifted_overconfident_model_near_its_floor() -> None:
    data = _subjects(12, 20, 2.5, -0.8)  # the model's own p_careful (T 1, no bias) is too sure and too high
    curve = recalibration_curve(data, Calibration(1.0), sizes=(10, 40), draws=10, seed=1)
    rows = {(r["size"], r["fit"]): r for r in curve["summary"]}
    fits = ("before", "regularized", "temperature", "temperature-bias", "test-fitted")
    assert set(rows) == {(n, fit) for n in (10, 40) for fit in fits}
    before, after = rows[40, "before"]["ece"], rows[40, "temperature-bias"]["ece"]
    assert before["mean"] > 0.15 and after["mean"] < 0.65 * before["mean"]
    assert after["mean"] < 1.7 * rows[40, "temperature-bias"]["ece_floor"]["mean"]  # near a perfect p_careful's
    assert after["mean"] < 0.75 * rows[40, "temperature"]["ece"]["mean"]  # the shift needs the bias
    assert rows[10, "temperature-bias"]["ece"]["mean"] > after["mean"]  # fewer labels, a worse fit
    assert after["p5"] <= after["mean"] <= after["p95"]
    assert rows[40, "regularized"]["ece"]["mean"] < 0.8 * before["mean"]  # pulled back, it still corrects
    bound = rows[40, "test-fitted"]["ece"]["mean"]
    assert all(bound <= rows[40, fit]["ece"]["mean"] for fit in fits)  # no fit on other people beats it
    for run in curve["runs"]:  # each draw tests on every transport of the other subjects, and only those
        assert run["test_transports"] == 20 * (12 - len(run["subjects"]))
        assert run["temperature"]["accuracy"] == run["before"]["accuracy"]  # a calibration never changes a label
    json.dumps(curve)  # what calibration-curve writes
    table = format_summary(curve)
    assert table.count("\n| 40 | ") == 5 and "240 transports of 12 subjects" in table


def test_a_calibrated_model_is_left_calibrated_by_the_regularized_fit() -> None:
    data = _subjects(10, 24, 1.0, 0.0, seed=2)
    curve = recalibration_curve(data, Calibration(1.0), sizes=(10,), draws=12, seed=3,
                                fits=("regularized", "temperature-bias"))
    rows = {r["fit"]: r["ece"]["mean"] for r in curve["summary"]}
    assert rows["before"] < 1.6 * curve["summary"][0]["ece_floor"]["mean"]
    assert rows["regularized"] < rows["before"] + 0.02  # little to gain, little lost
    assert rows["temperature-bias"] > rows["regularized"]  # ten transports fitted freely overshoot


def test_the_study_needs_two_subjects() -> None:
    with pytest.raises(ValueError, match="at least 2"):
        recalibration_curve(_subjects(1, 50, 1.0, 0.0), Calibration(1.0), sizes=(10,), draws=1)
