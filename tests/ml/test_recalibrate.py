"""Recalibrating p_careful on a lab's transports: the fit, its floor, the model it writes, `carefulness calibrate`."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from carefulness_ros.ml.calibration import (
    calibration_error,
    careful_log_odds,
    careful_probability,
    ece_floor,
    fit_temperature_and_bias,
    reliability,
)
from carefulness_ros.ml.errors import ModelError
from carefulness_ros.ml.infer import CarefulnessClassifier
from carefulness_ros.ml.recalibrate import Calibration, LabelledLogits, fit_calibration, recalibrate
from carefulness_ros.ml.store import load_model, save_calibrated
from tests.io.foreign_bags import camera_stream, movement_spans, moving_pattern, write_rosbags

MOVES = 12


def _draw(n: int, temperature: float, bias: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Logits, and labels drawn from p_careful at this temperature and bias (what a calibrated model promises)."""
    rng = np.random.default_rng(seed)
    logits = rng.normal(0.0, 3.0, size=(n, 2))
    return logits, rng.random(n) < careful_probability(logits, temperature, bias)


def test_the_bias_moves_every_log_odds_by_the_same_amount_and_zero_is_the_old_rule() -> None:
    logits = np.random.default_rng(1).normal(0.0, 4.0, size=(300, 2))
    c, nc = 1 / (1 + np.exp(-logits[:, 0] / 0.7)), 1 / (1 + np.exp(-logits[:, 1] / 0.7))
    assert careful_probability(logits, 0.7) == pytest.approx(c / (c + nc))
    shifted = careful_probability(logits, 0.7, -1.25)
    assert np.log(shifted / (1 - shifted)) == pytest.approx(careful_log_odds(logits, 0.7) - 1.25, abs=1e-6)


@pytest.mark.parametrize(("temperature", "bias"), [(0.5, 1.0), (2.0, -0.8)])
def test_the_fitted_temperature_and_bias_are_the_ones_that_drew_the_labels(temperature: float, bias: float) -> None:
    logits, careful = _draw(20000, temperature, bias)
    t, b = fit_temperature_and_bias(logits, careful)
    assert t == pytest.approx(temperature, rel=0.1) and b == pytest.approx(bias, abs=0.1)


def test_the_regularized_fit_moves_as_far_as_the_transports_insist() -> None:
    start = Calibration(1.0)
    few, many = _draw(20, 2.0, 0.8, seed=4), _draw(5000, 2.0, 0.8, seed=4)
    free = fit_calibration(*few, fit="temperature-bias")
    held = fit_calibration(*few, fit="regularized", around=start)
    assert abs(np.log(held.temperature)) < abs(np.log(free.temperature)) and abs(held.bias) < abs(free.bias)
    assert 0.0 < held.bias < 0.8 and 1.0 < held.temperature < 2.0  # toward the truth, not all the way
    followed = fit_calibration(*many, fit="regularized", around=start)
    assert followed.temperature == pytest.approx(2.0, rel=0.1) and followed.bias == pytest.approx(0.8, abs=0.1)
    assert fit_calibration(*many, fit="temperature").bias == 0.0
    shifted_start = fit_calibration(*few, fit="regularized", around=Calibration(1.0, -0.5))
    assert shifted_start.bias < held.bias  # the prior is the calibration it starts from


def test_calibration_error_is_reliabilitys_ece_and_the_floor_is_what_perfect_labels_score() -> None:
    rng = np.random.default_rng(3)
    p = rng.uniform(0.0, 1.0, 40)
    careful = rng.random(40) < 0.5
    assert calibration_error(p, careful)[0] == pytest.approx(reliability(p, careful)["ece"], abs=5e-5)
    perfect = np.mean([calibration_error(p, rng.random(40) < p)[0] for _ in range(3000)])
    assert ece_floor(p) == pytest.approx(perfect, abs=0.006)
    assert 0.08 < ece_floor(p) < 0.2  # 40 transports cannot show an ECE below about 0.1
    assert ece_floor(np.tile(p, 10)) < 0.5 * ece_floor(p)  # more transports, a lower floor


def _labelled(n: int, temperature: float, bias: float, seed: int = 0) -> LabelledLogits:
    logits, careful = _draw(n, temperature, bias, seed)
    return LabelledLogits(logits, careful, np.array([f"s{i % 3}" for i in range(n)]))


def test_recalibrating_an_overconfident_shifted_model_lowers_its_ece() -> None:
    data = _labelled(1000, 3.0, -0.7)
    result = recalibrate(data, Calibration(1.0), "temperature-bias")
    assert result.after.temperature == pytest.approx(3.0, rel=0.25) and result.after.bias < -0.4
    assert result.ece_after < 0.5 * result.ece_before and result.ece_after < 2 * result.ece_floor
    assert result.nll_after < result.nll_before and result.subjects == ("s0", "s1", "s2")


@pytest.mark.parametrize(("careful", "message"), [
    (np.array([True, False] * 4), "8 labelled transports matched a segment; calibrating needs at least 10"),
    (np.ones(12, bool), "all 12 labelled transports are careful (C); calibrating needs both labels"),
])
def test_too_few_transports_or_one_label_only_is_one_sentence(careful: np.ndarray, message: str) -> None:
    data = LabelledLogits(np.zeros((len(careful), 2)), careful, np.array(["s"] * len(careful)))
    with pytest.raises(ValueError, match=re.escape(message)):
        recalibrate(data, Calibration(1.0))


def test_a_recalibrated_model_keeps_its_weights_and_labels_and_its_card_says_so(random_model: Path,
                                                                                 tmp_path: Path) -> None:
    record = {"temperature": 2.5, "bias": -0.75, "recalibrated": {"transports": 40}, "previous": {}}
    card = save_calibrated(random_model, tmp_path / "lab" / "mine", record)
    assert sorted(p.name for p in (tmp_path / "lab").iterdir()) == ["mine.json", "mine.safetensors"]  # no leftovers
    original, mine = load_model(random_model), load_model(tmp_path / "lab" / "mine")
    assert (mine.temperature, mine.bias) == (2.5, -0.75) and (original.temperature, original.bias) == (1.0, 0.0)
    assert mine.sha256 == original.sha256 and mine.name == "mine"
    assert json.loads(card.read_text())["calibration"]["recalibrated"] == {"transports": 40}
    seqs = [np.random.default_rng(i).uniform(5, 80, 15 + i).astype(np.float32) for i in range(6)]
    before, after = CarefulnessClassifier(original), CarefulnessClassifier(mine)
    logits = before.logits(seqs)
    for b, a, expected in zip(before.predict_batch(seqs), after.predict_batch(seqs),
                              careful_probability(logits, 2.5, -0.75), strict=True):
        assert a.label == b.label and a.scores == pytest.approx(b.scores)
        assert a.p_careful == pytest.approx(float(expected), abs=1e-5)


@pytest.mark.parametrize("bias", [7.0, float("inf"), "left"])
def test_a_broken_bias_is_rejected(random_model: Path, tmp_path: Path, bias: object) -> None:
    save_calibrated(random_model, tmp_path / "m", {"temperature": 1.0, "bias": 0.0})
    card = json.loads((tmp_path / "m.json").read_text())
    card["calibration"]["bias"] = bias
    (tmp_path / "m.json").write_text(json.dumps(card))
    with pytest.raises(ModelError, match="calibration bias"):
        load_model(tmp_path / "m")


def test_an_interrupted_write_leaves_no_model_that_loads(random_model: Path, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    real = os.replace

    def fail_on_the_card(src: str | Path, dst: str | Path) -> None:
        if str(dst).endswith(".json"):
            raise KeyboardInterrupt
        real(src, dst)

    monkeypatch.setattr(os, "replace", fail_on_the_card)
    with pytest.raises(KeyboardInterrupt):
        save_calibrated(random_model, tmp_path / "m", {"temperature": 1.0})
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.safetensors"]
    with pytest.raises(ModelError, match=r"m\.json is missing"):
        load_model(tmp_path / "m")


@pytest.fixture(scope="module")
def lab_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A rectangle sliding back and forth 12 times (no annotation topic), its transports in BAG.csv beside it."""
    bag = tmp_path_factory.mktemp("lab") / "session"
    write_rosbags(bag, [camera_stream("/camera/image_raw", moving_pattern(320, 240, 15.0, MOVES), 15.0)])
    rows = [f"{s:.3f},{e:.3f},transport,{'C' if k % 3 else 'NC'}" for k, (s, e) in enumerate(movement_spans(MOVES))]
    bag.with_name("session.csv").write_text("start_s,end_s,movement,label\n" + "\n".join(rows) + "\n")
    return bag


Run = Callable[..., tuple[int, str, str]]


@pytest.fixture()
def calibrate(capsys: pytest.CaptureFixture[str]) -> Run:
    """`carefulness calibrate ARGS...` in this process."""
    from carefulness_ros.cli import main

    def run(*argv: str) -> tuple[int, str, str]:
        status = main.run(["calibrate", *argv])
        out, err = capsys.readouterr()
        return status, out, err

    return run


def test_calibrate_writes_a_model_recalibrated_on_the_bags_own_csv(lab_bag: Path, random_model: Path,
                                                                 tmp_path: Path, calibrate: Run) -> None:
    status, out, err = calibrate(str(random_model), str(lab_bag), "--out", str(tmp_path / "mine"), "--fit",
                                 "temperature", "--json", str(tmp_path / "record.json"))
    assert status == 0, err
    assert f"annotations from {lab_bag.with_name('session.csv')}" in err  # the CSV found by name, said once
    assert f"1 bags: {MOVES} annotated transports, {MOVES} matched to a segment" in out
    assert "ECE (10 bins) on these 12 transports (8 careful)" in out and "perfectly calibrated" in out
    mine, original = load_model(tmp_path / "mine"), load_model(random_model)
    assert mine.sha256 == original.sha256 and mine.bias == 0.0 and mine.temperature != original.temperature
    card = json.loads((tmp_path / "mine.json").read_text())["calibration"]
    assert card == json.loads((tmp_path / "record.json").read_text())
    recal = card["recalibrated"]
    assert (recal["transports"], recal["careful"], recal["bags"]) == (MOVES, 8, [str(lab_bag)])
    assert recal["from"] == {"name": original.name, "sha256": original.sha256} and card["previous"] == {}
    assert recal["ece"]["after"] <= recal["ece"]["before"] + 1e-9 and recal["ece"]["floor"] > 0.05
    assert recal["command"].startswith("carefulness calibrate ")


def test_calibrate_refuses_too_few_transports_and_its_own_model_in_one_line(lab_bag: Path, random_model: Path,
                                                                           tmp_path: Path, calibrate: Run) -> None:
    few = tmp_path / "few.csv"
    few.write_text("start_s,end_s,movement,label\n0.5,2.0,transport,C\n3.0,4.5,transport,NC\n5.5,7.0,transport,\n")
    status, out, err = calibrate(str(random_model), str(lab_bag), "--annotations", str(few), "--out",
                                 str(tmp_path / "mine"))
    lines = err.strip().splitlines()
    assert status == 1 and lines[-1] == ("carefulness calibrate: 2 labelled transports matched a segment; calibrating "
                                         "needs at least 10 (label more transports, or check that the annotations "
                                         "belong to these bags)")
    assert "skipping 1 unlabelled row (line 4)" in err and not list(tmp_path.glob("mine*"))
    status, _, err = calibrate(str(random_model), str(lab_bag), "--out", str(random_model))
    assert status == 2 and err.count("\n") == 1 and "is the model being calibrated" in err
    status, _, err = calibrate(str(random_model), str(lab_bag), "--annotations", str(few), "--annotations",
                               str(few), "--out", str(tmp_path / "mine"))
    assert status == 1 and "2 annotation files for 1 bags" in err and err.count("\n") == 1
    status, _, err = calibrate(str(tmp_path / "nothing"), str(lab_bag), "--out", str(tmp_path / "mine"))
    assert status == 1 and "nothing.json is missing" in err and err.count("\n") == 1
