"""`carefulness ceiling`: the network against what its input can carry, on the same held-out subjects.

For each seed's subject split the training recipe runs twice with the same settings: on the pipeline's V(t)
segments and on the ideal front end's (the hand's true image speed cut at the same tau, eval.frontend). On the
same training subjects a logistic regression on each transport's duration, path length and speed-peak time is
fitted to both. Where the network on the pipeline's V(t) is as good as on the ideal V(t), the front end is not
what limits it; where neither model reaches a target even on the ideal V(t), the image speed does not carry
what the target asks.
Calibration is pooled over the splits: the ECE of p_careful without a temperature, and with the temperature
fitted (by likelihood) to the pooled test transports themselves, which a temperature fitted on other subjects
can hardly beat: what remains there is miscalibration that differs from subject to subject.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from tqdm import tqdm

from carefulness_ros.core.frontend_score import kinematic_features, logistic_predict
from carefulness_ros.core.segmentation import Segment
from carefulness_ros.ml.calibration import careful_probability, fit_temperature, reliability
from carefulness_ros.ml.recipe import ModelConfig, TrainConfig
from carefulness_ros.ml.train import Sample, sample_logits, split_samples, train

INPUTS = {"pipeline": "pipeline V(t)", "ideal": "ideal V(t) (true image speed)"}
SAMPLE_PERIOD_S = 1.0 / 15.0


@dataclass
class Split:
    """One seed's held-out subjects and what each input gave on them."""

    seed: int
    test_subjects: list[str]
    validation_subjects: list[str]
    network: dict[str, float] = field(default_factory=dict)  # input -> accuracy on the test transports
    logistic: dict[str, float] = field(default_factory=dict)
    transports: dict[str, int] = field(default_factory=dict)
    logits: dict[str, np.ndarray] = field(default_factory=dict)  # input -> (N, 2) network logits
    careful: dict[str, np.ndarray] = field(default_factory=dict)  # input -> (N,) truth of those transports
    confusion: dict[str, Any] = field(default_factory=dict)  # input -> the network's confusion (rows truth)


def _kinematics(samples: Sequence[Sample], period_s: float) -> np.ndarray:
    """Duration, path length and peak time per sample, as `carefulness frontend` separability reads a segment."""
    return np.stack([kinematic_features(Segment(0, round(len(s.speeds) * period_s * 1e9), s.speeds, period_s, 0))
                     for s in samples])


def _logistic_accuracy(train_set: Sequence[Sample], test_set: Sequence[Sample], period_s: float) -> float:
    train_t = [s for s in train_set if s.is_transport]
    test_t = [s for s in test_set if s.is_transport]
    y = np.array([s.label == "C" for s in train_t])
    if not test_t:
        raise ValueError("a split's held-out subjects have no transport that matched a segment; check their "
                         "annotations, or choose other --seeds")
    if y.min() == y.max():
        raise ValueError("a split's training subjects hold transports of one class only; record both classes")
    predicted = logistic_predict(_kinematics(train_t, period_s), y, _kinematics(test_t, period_s))
    return float(np.mean(predicted == np.array([s.label == "C" for s in test_t])))


def ceiling(inputs: dict[str, Sequence[Sample]], seeds: Sequence[int], train_config: TrainConfig,
            model_config: ModelConfig, period_s: float = SAMPLE_PERIOD_S, progress: bool = True) -> list[Split]:
    """Each seed's subject split of the first input, applied by subject to every input, trained and fitted."""
    first = next(iter(inputs.values()))
    splits = []
    runs = tqdm(total=len(seeds) * len(inputs), unit="training", desc="ceiling", disable=None if progress else True)
    with runs:
        for seed in seeds:
            config = replace(train_config, seed=seed, split="subject")
            _, val, test = split_samples(first, config)
            test_s, val_s = {s.subject for s in test}, {s.subject for s in val}
            split = Split(seed, sorted(test_s), sorted(val_s))
            for name, samples in inputs.items():
                tr = [s for s in samples if s.subject not in test_s | val_s]
                va = [s for s in samples if s.subject in val_s]
                te = [s for s in samples if s.subject in test_s]
                split.logistic[name] = _logistic_accuracy(tr + va, te, period_s)  # checks the split first
                result = train(tr, va, te, config, model_config, progress=False)
                transports = [s for s in te if s.is_transport]
                split.network[name] = float(result.test["accuracy"])  # type: ignore[arg-type]
                split.confusion[name] = result.test["confusion"]
                split.transports[name] = len(transports)
                split.logits[name] = sample_logits(result.module, result.normalization, transports)
                split.careful[name] = np.array([s.label == "C" for s in transports])
                runs.update()
            splits.append(split)
    return splits


def summarize(splits: Sequence[Split]) -> dict[str, Any]:
    """Per input: accuracies per split and their mean, and the pooled calibration of the network."""
    out: dict[str, Any] = {"splits": [{"seed": s.seed, "test_subjects": s.test_subjects,
                                       "validation_subjects": s.validation_subjects} for s in splits],
                           "inputs": {}}
    for name in splits[0].network if splits else []:
        logits = np.concatenate([s.logits[name] for s in splits])
        careful = np.concatenate([s.careful[name] for s in splits])
        floor = fit_temperature(logits, careful)
        per_split_floor = [reliability(careful_probability(s.logits[name], floor), s.careful[name])["ece"]
                           for s in splits]
        out["inputs"][name] = {
            "label": INPUTS.get(name, name),
            "transports": [s.transports[name] for s in splits],
            "network_accuracy": [round(s.network[name], 4) for s in splits],
            "network_mean": round(float(np.mean([s.network[name] for s in splits])), 4),
            "network_confusion": [s.confusion.get(name) for s in splits],
            "logistic_accuracy": [round(s.logistic[name], 4) for s in splits],
            "logistic_mean": round(float(np.mean([s.logistic[name] for s in splits])), 4),
            "ece_pooled": reliability(careful_probability(logits, 1.0), careful)["ece"],
            "ece_test_temperature": {"temperature": round(floor, 4),
                          "pooled": reliability(careful_probability(logits, floor), careful)["ece"],
                          "per_split": per_split_floor}}
    return out


def format_summary(summary: dict[str, Any]) -> str:
    """A Markdown table: network and logistic regression on each input, per split and mean."""
    seeds = " / ".join(str(s["seed"]) for s in summary["splits"])
    lines = [f"| input | network, seeds {seeds} | mean | logistic regression | mean | ECE pooled "
             "| ECE at the test-fitted T |", "|---|---|---|---|---|---|---|"]

    def pct(values: Sequence[float]) -> str:
        return " / ".join(f"{100 * v:.1f}" for v in values) + " %"

    for row in summary["inputs"].values():
        floor = row["ece_test_temperature"]
        lines.append(f"| {row['label']} | {pct(row['network_accuracy'])} | {100 * row['network_mean']:.1f} % | "
                     f"{pct(row['logistic_accuracy'])} | {100 * row['logistic_mean']:.1f} % | "
                     f"{row['ece_pooled']:.3f} | {floor['pooled']:.3f} (T {floor['temperature']:.2f}; per split "
                     f"{' / '.join(f'{e:.3f}' for e in floor['per_split'])}) |")
    return "\n".join(lines)
