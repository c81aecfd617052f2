"""Learning curve: held-out accuracy against the number of training subjects, from scratch and from a model."""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import replace

from tqdm import tqdm

from carefulness_ros.ml.recipe import ModelConfig, TrainConfig
from carefulness_ros.ml.store import BaselineModel, LoadedModel
from carefulness_ros.ml.train import Sample, evaluate_samples, split_samples, train

SIZES = (1, 2, 4)
VALIDATION_FRACTION = 0.2  # of the chosen subjects' sequences (stratified), for early stopping and calibration


def learning_curve(pool: Sequence[Sample], test: Sequence[Sample], sizes: Sequence[int] = SIZES,
                   init: LoadedModel | None = None, config: TrainConfig | None = None, draws: int = 1,
                   progress: bool = True, model_config: ModelConfig | None = None,
                   baseline: BaselineModel | None = None) -> dict[str, object]:
    """Train on 1, 2, 4, ... subjects drawn from `pool`, test on `test` (other subjects); mean over draws.

    Each draw shuffles the pool's subjects with its own seed and takes the first n of them, so the larger
    sets contain the smaller ones. Validation is a stratified 20 % of the chosen subjects' sequences. With
    `init`, a point at 0 subjects is the init model as it is. A model reading the person's baseline needs the
    samples collected with `baseline` (ml.train.training_baseline).
    """
    config = config or TrainConfig()
    subjects = sorted({s.subject for s in pool})
    if not test:
        raise ValueError("the learning curve needs test sequences of subjects not in the training pool")
    if set(subjects) & {s.subject for s in test}:
        raise ValueError("a subject is both in the training pool and in the test set")
    too_many = [n for n in sizes if n > len(subjects) or n < 1]
    if too_many:
        raise ValueError(f"cannot train on {too_many} subjects: the pool has {len(subjects)}")
    starts = [("scratch", None)] + ([("init", init)] if init is not None else [])
    rows: list[dict[str, object]] = []
    if init is not None:  # 0 subjects: the init model as it is
        rows.append(_row(0, 0, "init", [], 0, 0, 0,
                         evaluate_samples(init.module, init.normalization, test, init.temperature)))
    jobs = [(d, n, name, model) for d in range(draws) for n in sizes for name, model in starts]
    for d, n, name, model in tqdm(jobs, unit="run", desc="learning curve", disable=None if progress else True):
        order = list(subjects)
        random.Random(config.seed + d).shuffle(order)
        chosen = set(order[:n])
        mine = [s for s in pool if s.subject in chosen]
        split = replace(config, split="random", train_fraction=1 - VALIDATION_FRACTION,
                        val_fraction=VALIDATION_FRACTION)
        train_set, val_set, rest = split_samples(mine, split)
        result = train(train_set + rest, val_set, test, replace(config, seed=config.seed + d), model_config,
                       progress=False, init=model, baseline=baseline)
        rows.append(_row(n, d, name, sorted(chosen), len(train_set) + len(rest), len(val_set), result.best_epoch,
                         result.test))
    summary = []
    points = ([(0, "init")] if init is not None else []) + [(n, name) for n in sizes for name, _ in starts]
    for n, name in points:
        accs = [float(r["accuracy"]) for r in rows  # type: ignore[arg-type]
                if r["subjects"] == n and r["start"] == name and r["accuracy"] is not None]
        summary.append({"subjects": n, "start": name, "draws": len(accs),
                        "mean_accuracy": round(sum(accs) / len(accs), 4) if accs else None,
                        "min_accuracy": round(min(accs), 4) if accs else None,
                        "max_accuracy": round(max(accs), 4) if accs else None})
    return {"test_subjects": sorted({s.subject for s in test}), "test_transports": sum(s.is_transport for s in test),
            "pool_subjects": subjects, "init": None if init is None else {"name": init.name, "sha256": init.sha256},
            "summary": summary, "runs": rows}


def _row(n: int, draw: int, start: str, subjects: list[str], train_sequences: int, validation_sequences: int,
         best_epoch: int, test: dict[str, object]) -> dict[str, object]:
    calibration = test["calibration"]["calibrated"]  # type: ignore[index]
    return {"subjects": n, "draw": draw, "start": start, "train_subjects": subjects,
            "train_sequences": train_sequences, "validation_sequences": validation_sequences,
            "best_epoch": best_epoch, "accuracy": test["accuracy"], "f1_nc": test["f1"], "ece": calibration["ece"],
            "other_nc_fraction": test.get("other_movements", {}).get("nc_fraction")}  # type: ignore[attr-defined]
