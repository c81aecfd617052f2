"""The BiLSTM: exact masking, learning, safe model files that are validated on load."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from carefulness_ros.ml.errors import ModelError
from carefulness_ros.ml.infer import CarefulnessClassifier, pad
from carefulness_ros.ml.model import CarefulnessBiLSTM, Normalization
from carefulness_ros.ml.recipe import ModelConfig, TrainConfig
from carefulness_ros.ml.store import load_model, save_model
from carefulness_ros.ml.train import Sample, split_samples, train
from carefulness_ros.synth.session import plan_session, scenario_sessions


def test_output_does_not_depend_on_padding() -> None:
    torch.manual_seed(0)
    model = CarefulnessBiLSTM(ModelConfig()).eval()
    seq = np.linspace(5, 60, 23).astype(np.float32)
    outputs = []
    for extra in (0, 5, 40):
        x, lengths = pad([seq, np.ones(len(seq) + extra, np.float32)])
        x[0, len(seq):, 0] = 1234.0  # garbage in the padding must not matter
        with torch.no_grad():
            outputs.append(model(x, lengths)[0])
    for other in outputs[1:]:
        assert torch.allclose(outputs[0], other, atol=1e-6)


def test_batch_and_single_predictions_agree(random_model: Path) -> None:
    clf = CarefulnessClassifier(random_model)
    seqs = [np.random.default_rng(i).uniform(5, 80, 15 + 3 * i).astype(np.float32) for i in range(6)]
    batch = clf.predict_batch(seqs)
    for s, b in zip(seqs, batch, strict=True):
        single = clf.predict(s)
        assert single.label == b.label
        assert single.p_careful == pytest.approx(b.p_careful, abs=1e-6)


def _kinematic_samples(scenario: str, subjects: int, seed: int) -> list[Sample]:
    """Ground-truth hand speed profiles as px/s sequences (what segmentation would hand the classifier)."""
    rng = np.random.default_rng(seed)
    out = []
    for spec in scenario_sessions(scenario, subjects, seed):
        for m in plan_session(scenario, spec.subject, spec.seed).transports:
            px = m.speed_profile() * 290.0  # ~290 px per metre at the hand's depth
            px = px[px > 20.0] + rng.normal(0, 3, int((px > 20.0).sum()))
            if len(px) >= 8:
                out.append(Sample(px.astype(np.float32), m.label, spec.subject.subject_id, scenario, "synthetic"))
    return out


def test_a_short_training_run_learns() -> None:
    samples = _kinematic_samples("shelves", 6, seed=5)
    config = TrainConfig(seed=0, split="subject", epochs=60)
    train_set, val_set, test_set = split_samples(samples, config)
    assert {s.subject for s in test_set}.isdisjoint({s.subject for s in train_set})
    result = train(train_set, val_set, test_set, config, progress=False)
    assert result.test["accuracy"] > 0.75  # chance is 0.5
    again = train(train_set, val_set, test_set, config, progress=False)
    assert again.test == result.test  # reproducible from the seed


def test_random_split_preserves_class_balance() -> None:
    samples = _kinematic_samples("shelves", 2, seed=1)
    train_set, val_set, test_set = split_samples(samples, TrainConfig(split="random"))
    for part in (train_set, test_set):
        c = sum(s.label == "C" for s in part)
        assert abs(c - (len(part) - c)) <= 2
    assert len(train_set) == pytest.approx(0.72 * len(samples), abs=2)


def test_save_load_round_trip(tmp_path: Path) -> None:
    torch.manual_seed(3)
    module = CarefulnessBiLSTM(ModelConfig())
    card = save_model(tmp_path / "m", module, Normalization(12.5, 7.0), {"description": "test"})
    loaded = load_model(tmp_path / "m")
    assert loaded.normalization == Normalization(12.5, 7.0)
    assert loaded.sha256 == json.loads(card.read_text())["sha256"]
    x, lengths = pad([np.arange(20, dtype=np.float32)])
    with torch.no_grad():
        assert torch.equal(module.eval()(x, lengths), loaded.module(x, lengths))
    for given in (tmp_path / "m", tmp_path / "m.json", tmp_path / "m.safetensors"):
        assert load_model(given).sha256 == loaded.sha256


@pytest.fixture
def saved(tmp_path: Path) -> Path:
    save_model(tmp_path / "m", CarefulnessBiLSTM(ModelConfig()), Normalization(1.0, 2.0), {})
    return tmp_path / "m"


def _edit_card(path: Path, **changes: object) -> None:
    card_path = path.with_name(path.name + ".json")
    card = json.loads(card_path.read_text())
    card.update(changes)
    card_path.write_text(json.dumps(card))


@pytest.mark.parametrize(("damage", "words"), [
    (lambda p: p.with_name("m.json").unlink(), "m.json is missing"),
    (lambda p: p.with_name("m.safetensors").unlink(), "m.safetensors is missing"),
    (lambda p: p.with_name("m.json").write_text("{not json"), "not valid JSON"),
    (lambda p: _edit_card(p, format="something/else"), "is not a carefulness_ros.bilstm/1"),
    (lambda p: _edit_card(p, labels=["NC", "C"]), "labels"),
    (lambda p: _edit_card(p, config={"hidden_size": 64, "bidirectional": True, "num_outputs": 2,
                                     "input_size": 1}), "do not belong|has shape"),
    (lambda p: _edit_card(p, normalization={"mean": 0.0, "std": 0.0}), "normalization"),
    (lambda p: p.with_name("m.safetensors").write_bytes(b"\x00" * 64), "sha256"),
])
def test_damaged_or_mismatched_models_are_rejected(saved: Path, damage, words: str) -> None:
    damage(saved)
    with pytest.raises(ModelError, match=words):
        load_model(saved)


def test_a_pickle_disguised_as_a_model_is_never_executed(tmp_path: Path) -> None:
    import pickle

    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (Path.touch, (marker,))

    save_model(tmp_path / "m", CarefulnessBiLSTM(ModelConfig()), Normalization(1.0, 2.0), {})
    weights = tmp_path / "m.safetensors"
    weights.write_bytes(pickle.dumps(Evil()))
    import hashlib

    _edit_card(tmp_path / "m", sha256=hashlib.sha256(weights.read_bytes()).hexdigest())  # even with a fixed hash
    with pytest.raises(ModelError, match="safetensors"):
        load_model(tmp_path / "m")
    assert not marker.exists()


@pytest.mark.parametrize("method", ["farneback", "dis"])
def test_each_shipped_model_loads_and_records_the_flow_it_was_trained_on(method: str) -> None:
    from carefulness_ros.ml.shipped import SHIPPED_MODELS, model_for

    assert model_for(method, None) == SHIPPED_MODELS[method]
    clf = CarefulnessClassifier(SHIPPED_MODELS[method])
    assert clf.model.flow_method == method
    assert clf.model.card["training"]["seed"] == 0 and clf.model.card["metrics"]["test"]["sequences"] > 100
    p = clf.predict(np.linspace(5.0, 80.0, 30, dtype=np.float32))
    assert p.label in ("C", "NC") and 0.0 <= p.p_careful <= 1.0
