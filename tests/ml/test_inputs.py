"""Network inputs: V(t) and the channels derived from it causally (elapsed samples, path so far)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from carefulness_ros.ml.infer import CarefulnessClassifier
from carefulness_ros.ml.inputs import input_channels
from carefulness_ros.ml.model import CarefulnessBiLSTM, Normalization
from carefulness_ros.ml.recipe import ModelConfig, TrainConfig
from carefulness_ros.ml.store import load_model, save_model
from carefulness_ros.ml.train import split_samples, train
from tests.ml.test_training_options import _kinematic

CHANNELS = ("speed", "elapsed", "path")


def test_channels_by_hand_and_a_prefix_gets_the_prefix_of_its_channels() -> None:
    v = np.array([10.0, 20.0, np.nan, 40.0], np.float32)
    x = input_channels(v, CHANNELS)
    assert x.tolist() == [[10.0, 0.0, 10.0], [20.0, 1.0, 30.0], [0.0, 2.0, 30.0], [40.0, 3.0, 70.0]]
    assert np.array_equal(input_channels(v[:2], CHANNELS), x[:2])  # causal: provisional labels read the same
    assert input_channels(v, ("speed",)).shape == (4, 1)
    with pytest.raises(ValueError, match="unknown network input 'depth'"):
        input_channels(v, ("speed", "depth"))


def test_a_three_channel_model_round_trips_and_old_single_channel_cards_still_load(tmp_path: Path) -> None:
    torch.manual_seed(0)
    config = ModelConfig(inputs=CHANNELS)
    norm = Normalization((80.0, 20.0, 900.0), (70.0, 12.0, 800.0))
    save_model(tmp_path / "m", CarefulnessBiLSTM(config), norm, {})
    card = json.loads((tmp_path / "m.json").read_text())
    assert card["config"]["inputs"] == list(CHANNELS) and card["config"]["input_size"] == 3
    loaded = load_model(tmp_path / "m")
    assert loaded.module.config == config and loaded.normalization == norm
    seq = np.linspace(5, 90, 25).astype(np.float32)
    assert CarefulnessClassifier(loaded).predict(seq).p_careful == pytest.approx(
        CarefulnessClassifier(loaded).predict_batch([seq, seq[:9]])[0].p_careful, abs=1e-6)
    save_model(tmp_path / "old", CarefulnessBiLSTM(ModelConfig()), Normalization(88.0, 72.0), {})
    old = json.loads((tmp_path / "old.json").read_text())
    assert old["normalization"] == {"mean": 88.0, "std": 72.0}  # one channel: plain numbers, as always
    del old["config"]["inputs"]
    (tmp_path / "old.json").write_text(json.dumps(old))
    assert load_model(tmp_path / "old").module.config.inputs == ("speed",)


@pytest.mark.parametrize(("change", "words"), [
    (lambda c: c["config"].update(inputs=["speed", "depth", "path"]), "inputs"),
    (lambda c: c["config"].update(input_size=2), "inputs"),
    (lambda c: c["normalization"].update(mean=[1.0, 2.0]), "one mean and std per input"),
    (lambda c: c["normalization"].update(std=[1.0, 0.0, 1.0]), "finite and positive"),
])
def test_cards_whose_inputs_do_not_fit_are_refused(tmp_path: Path, change, words: str) -> None:  # type: ignore[no-untyped-def]
    from carefulness_ros.ml.errors import ModelError

    save_model(tmp_path / "m", CarefulnessBiLSTM(ModelConfig(inputs=CHANNELS)),
               Normalization((1.0, 2.0, 3.0), (1.0, 1.0, 1.0)), {})
    card = json.loads((tmp_path / "m.json").read_text())
    change(card)
    (tmp_path / "m.json").write_text(json.dumps(card))
    with pytest.raises(ModelError, match=words):
        load_model(tmp_path / "m")


def test_training_on_derived_channels_fits_one_normalisation_per_channel_and_learns() -> None:
    samples = _kinematic(6, seed=5)
    config = TrainConfig(seed=0, epochs=30, calibration="none")
    parts = split_samples(samples, config)
    result = train(*parts, config, ModelConfig(inputs=CHANNELS), progress=False)
    values = np.concatenate([input_channels(s.speeds, CHANNELS) for s in parts[0]]).astype(np.float64)
    assert result.normalization.mean == pytest.approx(tuple(values.mean(0)))
    assert result.normalization.std == pytest.approx(tuple(values.std(0)))
    assert result.test["accuracy"] > 0.75
