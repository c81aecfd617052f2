"""Temperature scaling and the calibration error: recovered temperatures, hand-computed reliability tables."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from carefulness_ros.ml.calibration import careful_probability, fit_temperature, reliability
from carefulness_ros.ml.errors import ModelError
from carefulness_ros.ml.infer import CarefulnessClassifier
from carefulness_ros.ml.model import CarefulnessBiLSTM, Normalization
from carefulness_ros.ml.recipe import ModelConfig
from carefulness_ros.ml.store import load_model, save_model


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-z))


@pytest.mark.parametrize("true_t", [0.5, 2.5])
def test_the_fitted_temperature_is_the_one_that_generated_the_labels(true_t: float) -> None:
    rng = np.random.default_rng(1)
    logits = rng.normal(0.0, 3.0, size=(20000, 2))
    c, nc = _sigmoid(logits[:, 0] / true_t), _sigmoid(logits[:, 1] / true_t)
    careful = rng.random(len(logits)) < c / (c + nc)  # labels drawn from the model at temperature true_t
    assert fit_temperature(logits, careful) == pytest.approx(true_t, rel=0.1)


def test_temperature_never_changes_the_label() -> None:
    logits = np.random.default_rng(2).normal(0.0, 4.0, size=(500, 2))
    for t in (0.1, 1.0, 7.0):
        p = careful_probability(logits, t)
        assert np.all(logits[p > 0.5, 0] > logits[p > 0.5, 1]) and np.all(logits[p < 0.5, 0] < logits[p < 0.5, 1])
        assert np.mean(p != 0.5) > 0.95  # ties only where both units saturate


def test_reliability_table_by_hand() -> None:
    p = [0.05, 0.05, 0.95, 0.95, 0.55]
    careful = [False, True, True, True, False]
    r = reliability(p, careful)
    bins = {b["lo"]: b for b in r["bins"]}  # type: ignore[attr-defined]
    assert (bins[0.0]["count"], bins[0.0]["confidence"], bins[0.0]["accuracy"]) == (2, 0.05, 0.5)
    assert (bins[0.9]["count"], bins[0.9]["confidence"], bins[0.9]["accuracy"]) == (2, 0.95, 1.0)
    assert (bins[0.5]["count"], bins[0.5]["accuracy"]) == (1, 0.0)
    assert sum(b["count"] for b in r["bins"]) == 5  # type: ignore[attr-defined]
    # 2/5 * 0.45 + 2/5 * 0.05 + 1/5 * 0.55
    assert r["ece"] == pytest.approx(0.31, abs=1e-4)
    assert reliability([1.0], [True])["bins"][-1]["count"] == 1  # type: ignore[index]  # p = 1 is in the last bin


def _save(tmp_path: Path, calibration: object | None) -> Path:
    torch.manual_seed(4)
    extra = {} if calibration is None else {"calibration": calibration}
    save_model(tmp_path / "m", CarefulnessBiLSTM(ModelConfig()), Normalization(30.0, 20.0), extra)
    return tmp_path / "m"


def test_a_card_without_calibration_loads_with_temperature_one(tmp_path: Path) -> None:
    path = _save(tmp_path, None)
    assert "calibration" not in json.loads((tmp_path / "m.json").read_text())
    assert load_model(path).temperature == 1.0


def test_inference_applies_the_stored_temperature(tmp_path: Path) -> None:
    seqs = [np.random.default_rng(i).uniform(5, 80, 20 + i).astype(np.float32) for i in range(8)]
    plain = CarefulnessClassifier(_save(tmp_path / "a", None)).predict_batch(seqs)
    scaled = CarefulnessClassifier(_save(tmp_path / "b", {"temperature": 0.25})).predict_batch(seqs)
    for p, s in zip(plain, scaled, strict=True):
        assert p.label == s.label and p.scores == pytest.approx(s.scores)
        c_logit, nc_logit = np.log(np.array(s.scores) / (1 - np.array(s.scores)))  # back from the raw units
        c, nc = _sigmoid(c_logit / 0.25), _sigmoid(nc_logit / 0.25)
        assert s.p_careful == pytest.approx(c / (c + nc), abs=1e-5)
    assert max(abs(s.p_careful - 0.5) for s in scaled) > max(abs(p.p_careful - 0.5) for p in plain)


@pytest.mark.parametrize("calibration", [{"temperature": 0.0}, {"temperature": "warm"}, {"temperature": 1e9},
                                         {"temperature": float("nan")}, "hot"])
def test_a_broken_temperature_is_rejected(tmp_path: Path, calibration: object) -> None:
    path = _save(tmp_path, {"temperature": 1.0})
    card_path = tmp_path / "m.json"
    card = json.loads(card_path.read_text())
    card["calibration"] = calibration
    card_path.write_text(json.dumps(card))
    with pytest.raises(ModelError, match="calibration"):
        load_model(path)
