"""Ensembles: member networks each stopped early on their own validation draw, logits averaged, one model file."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from carefulness_ros.ml.infer import CarefulnessClassifier, pad
from carefulness_ros.ml.model import CarefulnessBiLSTM, CarefulnessEnsemble, Normalization, members_of
from carefulness_ros.ml.recipe import ModelConfig, TrainConfig
from carefulness_ros.ml.store import MAX_MEMBERS, load_model, save_model
from carefulness_ros.ml.train import split_samples, train
from tests.ml.test_training_options import _kinematic


def test_the_ensemble_logit_is_the_mean_of_its_members_and_survives_a_round_trip(tmp_path: Path) -> None:
    torch.manual_seed(0)
    ensemble = CarefulnessEnsemble(ModelConfig(members=3)).eval()
    x, lengths = pad([np.linspace(5, 60, 20, dtype=np.float32), np.full(9, 30.0, np.float32)])
    with torch.no_grad():
        mean = torch.stack([m(x, lengths) for m in ensemble.members]).mean(0)
        assert torch.allclose(ensemble(x, lengths), mean)
        assert not torch.allclose(ensemble.members[0](x, lengths), ensemble.members[1](x, lengths))
    save_model(tmp_path / "e", ensemble, Normalization(0.0, 1.0), {})
    loaded = load_model(tmp_path / "e")
    assert loaded.module.config.members == 3 and len(members_of(loaded.module)) == 3
    with torch.no_grad():
        assert torch.equal(loaded.module(x, lengths), ensemble(x, lengths))
    assert CarefulnessClassifier(loaded).logits([np.full(9, 30.0, np.float32)]) == pytest.approx(mean[1:].numpy())


@pytest.mark.parametrize("members", [0, MAX_MEMBERS + 1])
def test_a_card_with_an_impossible_number_of_members_is_refused(tmp_path: Path, members: int) -> None:
    from carefulness_ros.ml.errors import ModelError

    save_model(tmp_path / "m", CarefulnessBiLSTM(ModelConfig()), Normalization(0.0, 1.0), {})
    card = json.loads((tmp_path / "m.json").read_text())
    card["config"]["members"] = members
    (tmp_path / "m.json").write_text(json.dumps(card))
    with pytest.raises(ModelError, match="members"):
        load_model(tmp_path / "m")


def test_old_cards_without_members_load_as_one_network(tmp_path: Path) -> None:
    save_model(tmp_path / "m", CarefulnessBiLSTM(ModelConfig()), Normalization(0.0, 1.0), {})
    card = json.loads((tmp_path / "m.json").read_text())
    del card["config"]["members"]
    (tmp_path / "m.json").write_text(json.dumps(card))
    assert isinstance(load_model(tmp_path / "m").module, CarefulnessBiLSTM)


def test_the_first_member_is_the_single_network_and_the_others_stop_on_other_subjects() -> None:
    samples = _kinematic(6, seed=5)
    config = TrainConfig(seed=0, epochs=25, calibration="none")
    parts = split_samples(samples, config)
    single = train(*parts, config, ModelConfig(), progress=False)
    ensemble = train(*parts, config, ModelConfig(members=3), progress=False)
    first = members_of(ensemble.module)[0]
    for key, value in single.module.state_dict().items():
        assert torch.equal(first.state_dict()[key], value)
    assert ensemble.normalization == single.normalization and len(ensemble.member_epochs) == 3
    assert ensemble.member_epochs[0] == single.best_epoch
    members = members_of(ensemble.module)
    assert not torch.equal(members[1].head.weight, members[2].head.weight)
    assert ensemble.test["sequences"] == single.test["sequences"]


def test_fine_tuning_an_ensemble_starts_each_member_from_one_of_the_init_models(tmp_path: Path) -> None:
    base_parts = split_samples(_kinematic(6, seed=5), TrainConfig(seed=0))
    base = train(*base_parts, TrainConfig(seed=0, epochs=10, calibration="none"), ModelConfig(members=2),
                 progress=False)
    save_model(tmp_path / "base", base.module, base.normalization, {})
    init = load_model(tmp_path / "base")
    parts = split_samples(_kinematic(3, seed=9), TrainConfig(split="random", seed=2))
    still = TrainConfig(split="random", seed=2, epochs=1, learning_rate=1e-9, patience=1, calibration="none")
    kept = train(*parts, still, progress=False, init=init)  # the init's own two members, unchanged
    three = train(*parts, still, replace(init.module.config, members=3), progress=False, init=init)
    starts = members_of(init.module)
    for result, count in ((kept, 2), (three, 3)):
        assert result.module.config.members == count
        for k, member in enumerate(members_of(result.module)):
            for key, value in starts[k % 2].state_dict().items():
                assert torch.equal(member.state_dict()[key], value)
    with pytest.raises(ValueError, match="init model"):
        train(*parts, still, ModelConfig(bidirectional=False, members=2), progress=False, init=init)
