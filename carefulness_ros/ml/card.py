"""What a trained model's card records besides its weights: data, split, recipe, calibration, front end, metrics."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from carefulness_ros.core.front_end import FrontEndConfig, to_record

if TYPE_CHECKING:
    from carefulness_ros.ml.recipe import TrainConfig
    from carefulness_ros.ml.store import LoadedModel
    from carefulness_ros.ml.train import MatchStats, Sample, TrainResult


def split_counts(train_set: Sequence[Sample], val_set: Sequence[Sample],
                 test_set: Sequence[Sample]) -> dict[str, dict[str, int]]:
    """C and NC transports and other (reaching/returning) NC sequences in each part of the split."""
    return {name: {lab: sum(s.label == lab and s.is_transport for s in part) for lab in ("C", "NC")}
            | {"other_NC": sum(not s.is_transport for s in part)}
            for name, part in (("train", train_set), ("validation", val_set), ("test", test_set))}


def held_out_metrics(result: TrainResult, test_set: Sequence[Sample]) -> dict[str, Any]:
    """The training's test metrics with the early-recognition accuracy on the test transports' prefixes ({} when
    there is no test split)."""
    from carefulness_ros.ml.infer import CarefulnessClassifier
    from carefulness_ros.ml.prefixes import prefix_accuracy

    test: dict[str, Any] = dict(result.test)
    if test:
        transports = [s for s in test_set if s.is_transport]
        test["prefixes"] = prefix_accuracy(CarefulnessClassifier(result.loaded()), [s.speeds for s in transports],
                                           [s.label for s in transports],
                                           baselines=[s.baseline for s in transports])
    return test


def training_card(result: TrainResult, splits: tuple[Sequence[Sample], Sequence[Sample], Sequence[Sample]],
                  bags: Sequence[Path], stats: MatchStats, train_config: TrainConfig, front_end: FrontEndConfig,
                  params_file: Path | None, test: dict[str, Any], command: str,
                  init: LoadedModel | None = None, init_path: Path | None = None) -> dict[str, Any]:
    """The card fields of a model `train` produced (store.save_model adds format, config, normalisation, weights):
    `front_end` is the whole configuration its features came from, which run and evaluate compare against."""
    train_set, val_set, test_set = splits
    members = result.module.config.members
    return {
        "description": f"{'BiLSTM' if result.module.config.bidirectional else 'causal LSTM'} "
                       "(32 units per direction) over tangential velocity V(t) at 15 Hz"
                       + (f", an ensemble of {members} averaged" if members > 1 else ""),
        "training_data": {"bags": [b.name for b in bags], "sequences": split_counts(train_set, val_set, test_set),
                          "subjects": {"train": sorted({s.subject for s in train_set}),
                                       "validation": sorted({s.subject for s in val_set}),
                                       "test": sorted({s.subject for s in test_set})},
                          "matching": asdict(stats)},
        "training": {**asdict(train_config), "best_epoch": result.best_epoch, "member_epochs": result.member_epochs,
                     "epochs_run": len(result.history)},
        "init": None if init is None else {"name": init.name, "sha256": init.sha256, "path": str(init_path)},
        "calibration": result.calibration,
        **({"baseline": result.baseline.to_record()} if result.baseline is not None else {}),
        "features": {"front_end": to_record(front_end), "params_file": str(params_file) if params_file else None},
        "metrics": {"test": test, "final_epoch": result.history[-1] if result.history else {}},
        "command": command,
    }
