"""Cross-fitted calibration: folds over subjects, and a temperature that fixes an overconfident model."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from carefulness_ros.ml.model import CarefulnessBiLSTM
from carefulness_ros.ml.recipe import TrainConfig
from carefulness_ros.ml.store import LoadedModel
from carefulness_ros.ml.train import Sample, crossfit_folds, split_samples, train


def _subjects(n: int, per_subject: int, seed: int, flip: float = 0.0) -> list[Sample]:
    """V(t) plateaus, NC faster than C; each subject has its own speed offset and a share `flip` of wrong labels.

    Within one subject the labels are nearly separable; across subjects the offsets blur the rule, so a model
    that fits its training subjects is too sure on new ones.
    """
    rng = np.random.default_rng(seed)
    out = []
    for subject in range(n):
        offset = rng.normal(0.0, 6.0)
        for i in range(per_subject):
            careful = i % 2 == 0
            level = 30.0 + offset + (0.0 if careful else 8.0)
            speeds = level + rng.normal(0.0, 1.5, int(rng.integers(10, 18)))
            label = "C" if careful != (rng.random() < flip) else "NC"
            out.append(Sample(speeds.astype(np.float32), label, f"s{subject:02d}", "shelves", "synthetic"))
    return out


def test_folds_hold_out_every_subject_exactly_once() -> None:
    pool = _subjects(9, 4, seed=0)
    folds = crossfit_folds(pool, TrainConfig(calibration="crossfit", calibration_folds=4))
    held = [{s.subject for s in held_out} for held_out, _ in folds]
    assert len(folds) == 4 and sorted(len(h) for h in held) == [2, 2, 2, 3]
    assert set().union(*held) == {s.subject for s in pool} and sum(map(len, held)) == 9  # a partition
    for (held_out, rest), subjects in zip(folds, held, strict=True):
        assert not subjects & {s.subject for s in rest}
        assert len(held_out) + len(rest) == len(pool)
    random_folds = crossfit_folds(pool, TrainConfig(split="random", calibration_folds=3))
    assert sorted(id(s) for held_out, _ in random_folds for s in held_out) == sorted(id(s) for s in pool)


@pytest.mark.parametrize(("subjects", "folds"), [(3, 3), (5, 6), (8, 1)])
def test_too_few_subjects_for_the_folds_is_a_clear_error(subjects: int, folds: int) -> None:
    with pytest.raises(ValueError, match="folds"):
        crossfit_folds(_subjects(subjects, 4, seed=0), TrainConfig(calibration_folds=folds))


def test_an_unknown_calibration_is_rejected() -> None:
    samples = _subjects(5, 4, seed=0)
    config = TrainConfig(calibration="isotonic")
    with pytest.raises(ValueError, match="isotonic"):
        train(*split_samples(samples, config), config, progress=False)


def test_crossfit_finds_the_overconfidence_of_a_model_and_its_temperature_removes_it_on_new_subjects() -> None:
    samples = _subjects(12, 24, seed=3, flip=0.15)
    base = TrainConfig(seed=0, epochs=30, train_fraction=0.67, val_fraction=0.08)
    parts = split_samples(samples, base)
    fitted = train(*parts, base, progress=False)
    sure = CarefulnessBiLSTM(fitted.module.config)
    sure.load_state_dict(fitted.module.state_dict())
    with torch.no_grad():  # both logits x4: the same labels, far too sure
        sure.head.weight.mul_(4.0)
        sure.head.bias.mul_(4.0)
    init = LoadedModel(sure.eval(), fitted.normalization, "overconfident", "", {})
    # a learning rate of ~0 keeps the final model and every fold's model the overconfident one
    frozen = replace(base, epochs=1, learning_rate=1e-12, calibration="crossfit", calibration_folds=4)
    result = train(*parts, frozen, progress=False, init=init)
    assert result.calibration["fitted_on"].endswith("(4 folds)")  # type: ignore[attr-defined]
    folds = result.calibration["folds"]
    assert sorted(s for f in folds for s in f["held_out"]) == sorted({s.subject for s in parts[0] + parts[1]})  # type: ignore[attr-defined]
    assert result.temperature > 2.5  # it sees the x4 (a calibrated model would give T near 1)
    cal = result.test["calibration"]
    assert cal["calibrated"]["ece"] < cal["uncalibrated"]["ece"] - 0.05  # type: ignore[index]  # subjects no fold saw
    plain = train(*parts, replace(frozen, calibration="none"), progress=False, init=init)
    assert plain.temperature == 1.0 and plain.test["accuracy"] == result.test["accuracy"]
