"""`carefulness train DIR -o MODEL` is the recipe the shipped models were trained with, defined once."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from carefulness_ros.cli.main import build_parser
from carefulness_ros.cli.train_cmd import _configs, _pipeline_config
from carefulness_ros.core.baseline import BaselineConfig
from carefulness_ros.core.front_end import from_record
from carefulness_ros.ml.inputs import needs_baseline

MODELS = Path(__file__).resolve().parents[2] / "models"
# what the card records of a run rather than of the recipe
RUN_FIELDS = {"best_epoch", "member_epochs", "epochs_run", "seed", "split"}


@pytest.mark.parametrize(("name", "flow"), [("carefulness_bilstm", []), ("carefulness_bilstm_dis", ["--flow-method",
                                                                                                    "dis"])])
def test_the_default_command_resolves_to_the_shipped_models_recipe(name: str, flow: list[str]) -> None:
    card = json.loads((MODELS / f"{name}.json").read_text())
    args = build_parser().parse_args(["train", "bags/paper/train", "-o", "models/x", *flow])
    train_config, model_config = _configs(args, args.split, None)
    recorded = {k: v for k, v in card["training"].items() if k not in RUN_FIELDS}
    assert {k: v for k, v in dataclasses.asdict(train_config).items() if k in recorded} == recorded
    assert set(recorded) <= set(dataclasses.asdict(train_config))  # every recorded field is a recipe field
    assert model_config.to_dict() == card["config"]
    assert _pipeline_config(args) == from_record(card["features"])
    assert (args.seed, args.split) == (card["training"]["seed"], card["training"]["split"])
    assert needs_baseline(model_config.inputs)  # the shipped models read the person's baseline, as trained
    assert BaselineConfig.from_record(card["baseline"]) == BaselineConfig()
