"""`carefulness learning-curve` end to end: nested training subjects, the held-out ones tested, JSON and table."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import cli


def test_learning_curve_trains_on_growing_subject_sets_and_tests_on_the_held_out_one(
        four_subjects: Path, tmp_path: Path, random_model: Path) -> None:
    out = tmp_path / "curve.json"
    result = cli("learning-curve", str(four_subjects), "--test-count", "1", "--sizes", "1,2", "--draws", "1",
                 "--epochs", "3", "--init", str(random_model), "-o", str(out), "--workers", "1")
    assert result.returncode == 0, result.stderr
    curve = json.loads(out.read_text())
    assert len(curve["test_subjects"]) == 1
    rows = {(r["subjects"], r["start"]): r for r in curve["summary"]}
    # the init model as it is (0 subjects), then 1 and 2 subjects from scratch and from the init model
    assert sorted(rows) == sorted([(0, "init"), (1, "scratch"), (1, "init"), (2, "scratch"), (2, "init")]), rows
    assert all(0.0 <= r["mean_accuracy"] <= 1.0 for r in rows.values())
    assert 0 < curve["test_transports"] <= 2 * 2  # the held-out subject's transports, two a trial at most
    assert curve["command"].startswith("carefulness learning-curve ")
    assert f"test subjects {curve['test_subjects'][0]}" in result.stdout and "wrote" in result.stdout


def test_asking_to_test_on_every_subject_is_one_clear_line(four_subjects: Path, tmp_path: Path) -> None:
    result = cli("learning-curve", str(four_subjects), "--test-count", "4", "--out", str(tmp_path / "c.json"),
                 "--workers", "1")
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert "--test-count must be between 1 and 3 (the data has 4 subjects)" in result.stderr


@pytest.mark.parametrize(("extra", "words"), [
    (["--channels", "speed,elapsed"], "drop --channels"),  # the init model reads V(t) only
    (["--members", "0"], "--members must be between 1 and 16"),
    (["--stretch-augment", "0.5"], "--stretch-augment must be between 1 (off) and 3"),
])
def test_network_options_that_cannot_apply_fail_in_one_line(
        four_subjects: Path, tmp_path: Path, random_model: Path, extra: list[str], words: str) -> None:
    out = tmp_path / "curve.json"
    result = cli("learning-curve", str(four_subjects), "--test-count", "1", "--init", str(random_model),
                 "--out", str(out), "--workers", "1", *extra)
    assert result.returncode != 0 and words in result.stderr, result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()
