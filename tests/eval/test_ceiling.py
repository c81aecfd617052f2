"""`carefulness ceiling`: the same recipe on the pipeline's and the ideal V(t), with a logistic regression beside."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from carefulness_ros.eval.ceiling import Split, _logistic_right, format_summary, summarize
from carefulness_ros.ml.train import Sample
from tests.conftest import cli


def _samples(subject: str, careful_len: int, hurried_len: int) -> list[Sample]:
    return [Sample(np.full(n, 100.0, np.float32), label, subject, "shelves", "bag")
            for n, label in ((careful_len, "C"), (hurried_len, "NC")) for _ in range(3)]


def test_the_logistic_regression_reads_duration_on_subjects_it_was_not_fitted_on() -> None:
    train = _samples("a", 30, 12) + _samples("b", 28, 14)
    assert _logistic_right(train, _samples("c", 26, 15), 1 / 15).all()
    # a held-out subject whose careful movements are the short ones is read the other way round
    assert not _logistic_right(train, _samples("d", 12, 30), 1 / 15).any()


def test_the_summary_pools_calibration_over_splits_and_names_each_input() -> None:
    logits = np.array([[3.0, -3.0], [-3.0, 3.0], [2.0, -2.0], [-2.0, 2.0]])
    careful = np.array([True, False, True, False])
    scenarios = np.array(["shelves", "shelves", "advanced_table", "advanced_table"])
    splits = [Split(seed, [f"s{seed}"], ["v"], {"pipeline": 1.0}, {"pipeline": 0.75}, {"pipeline": 4},
                    {"pipeline": logits}, {"pipeline": careful}, {}, {"pipeline": scenarios},
                    {"pipeline": np.array([True, True, True, seed == 0])}) for seed in (0, 1)]
    summary = summarize(splits)
    row = summary["inputs"]["pipeline"]
    # per scenario, the held-out transports of both splits pooled
    assert row["per_scenario"] == {
        "advanced_table": {"transports": 4, "network_accuracy": 1.0, "logistic_accuracy": 0.75},
        "shelves": {"transports": 4, "network_accuracy": 1.0, "logistic_accuracy": 1.0}}
    assert "| pipeline V(t) | 100.0 / 75.0 % (4) | 100.0 / 100.0 % (4) |" in format_summary(summary)
    assert row["network_mean"] == 1.0 and row["logistic_mean"] == 0.75 and row["transports"] == [4, 4]
    # right every time, but p_careful only 0.95 and 0.88 (1 - 0.05 and 1 - 0.12 away from the truth): the pooled ECE
    # says so, and the sharper temperature fitted to these transports cures it
    assert row["ece_pooled"] == pytest.approx((0.0474 + 0.1192) / 2, abs=1e-3)
    assert row["ece_test_temperature"]["temperature"] < 1 and row["ece_test_temperature"]["pooled"] < 0.02
    assert [s["test_subjects"] for s in summary["splits"]] == [["s0"], ["s1"]]
    assert "| pipeline V(t) | 100.0 / 100.0 % | 100.0 % | 75.0 / 75.0 % | 75.0 % |" in format_summary(summary)


def test_ceiling_trains_both_inputs_on_the_same_held_out_subject(four_subjects: Path, tmp_path: Path) -> None:
    out = tmp_path / "ceiling.json"
    result = cli("ceiling", str(four_subjects), "--seeds", "0", "--members", "1", "--epochs", "2",
                 "--workers", "1", "--json", str(out))
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    (split,) = data["splits"]
    assert len(split["test_subjects"]) == 1 and split["test_subjects"] != split["validation_subjects"]
    pipeline, ideal = data["inputs"]["pipeline"], data["inputs"]["ideal"]
    # the ideal front end finds every transport of the held-out subject (2 trials of 2 transports at most)
    assert 0 < pipeline["transports"][0] <= ideal["transports"][0] <= 4
    for row in (pipeline, ideal):
        assert all(0.0 <= a <= 1.0 for a in row["network_accuracy"] + row["logistic_accuracy"])
        assert row["ece_pooled"] is not None
        confusion = row["network_confusion"][0]  # rows truth: every held-out transport counted once
        assert sum(n for truth in confusion.values() for n in truth.values()) == row["transports"][0]
    assert data["recipe"]["model"]["members"] == 1 and data["command"].startswith("carefulness ceiling ")
    assert "| ideal V(t) (true image speed) |" in result.stdout and "seed 0: test subjects" in result.stdout


def test_bags_without_the_true_hand_track_are_refused_in_one_line(four_subjects: Path, tmp_path: Path) -> None:
    bag = tmp_path / "recorded"
    shutil.copytree(four_subjects, bag)  # the annotation topic travels inside; the truth file stays behind
    result = cli("ceiling", str(bag), "--seeds", "0", "--members", "1", "--epochs", "1", "--workers", "1")
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert "1 of 1 bags have no NAME.truth.csv" in result.stderr
    assert result.stderr.startswith("carefulness ceiling: ") and len(result.stderr.strip().splitlines()) == 1


def test_one_persons_sessions_are_refused_in_one_line(short_bag: Path) -> None:
    result = cli("ceiling", str(short_bag), "--members", "1", "--epochs", "1", "--workers", "1")
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert "ceiling holds out whole subjects and needs at least 3 (the data has 1" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
