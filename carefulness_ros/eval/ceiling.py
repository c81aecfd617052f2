"""`carefulness ceiling`: the network against what its input can carry, on the same held-out subjects.

For each seed's subject split the training recipe runs twice with the same settings: on the pipeline's V(t)
segments and on the ideal front end's (the hand's true image speed cut at the same tau, eval.frontend). On the
same training subjects a logistic regression on each transport's duration, path length and speed-peak time is
fitted to both. Where the network on the pipeline's V(t) is as good as on the ideal V(t), the front end is not
what limits it; where neither model reaches a target even on the ideal V(t), the image speed does not carry
what the target asks.
Per scenario, the accuracies are pooled over the splits' held-out transports of that scenario. A model whose
inputs read the person's baseline gets, per split, the prior of its training subjects' movements and each
sample its stream's baseline (ml.train.collect_samples), as `train` does.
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
from carefulness_ros.io.extract import BagFeatures
from carefulness_ros.ml.calibration import careful_probability, fit_temperature, reliability
from carefulness_ros.ml.recipe import ModelConfig, TrainConfig
from carefulness_ros.ml.train import Sample, collect_samples, sample_logits, split_samples, train, training_baseline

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
    scenarios: dict[str, np.ndarray] = field(default_factory=dict)  # input -> (N,) scenario of those transports
    logistic_right: dict[str, np.ndarray] = field(default_factory=dict)  # input -> (N,) the regression was right


def _kinematics(samples: Sequence[Sample], period_s: float) -> np.ndarray:
    """Duration, path length and peak time per sample, as `carefulness frontend` separability reads a segment."""
    return np.stack([kinematic_features(Segment(0, round(len(s.speeds) * period_s * 1e9), s.speeds, period_s, 0))
                     for s in samples])


def _logistic_right(train_set: Sequence[Sample], test_set: Sequence[Sample], period_s: float) -> np.ndarray:
    """Per test transport: whether the logistic regression fitted on the training transports labels it right."""
    train_t = [s for s in train_set if s.is_transport]
    test_t = [s for s in test_set if s.is_transport]
    y = np.array([s.label == "C" for s in train_t])
    if not test_t:
        raise ValueError("a split's held-out subjects have no transport that matched a segment; check their "
                         "annotations, or choose other --seeds")
    if y.min() == y.max():
        raise ValueError("a split's training subjects hold transports of one class only; record both classes")
    predicted = logistic_predict(_kinematics(train_t, period_s), y, _kinematics(test_t, period_s))
    return predicted == np.array([s.label == "C" for s in test_t])


def ceiling(inputs: dict[str, Sequence[BagFeatures]], seeds: Sequence[int], train_config: TrainConfig,
            model_config: ModelConfig, period_s: float = SAMPLE_PERIOD_S, progress: bool = True) -> list[Split]:
    """Each seed's subject split of the first input's samples, applied by subject to every input, trained and
    fitted."""
    plain = {name: collect_samples(f, others_as_nc=train_config.others_as_nc)[0] for name, f in inputs.items()}
    first = next(iter(plain.values()))
    splits = []
    runs = tqdm(total=len(seeds) * len(inputs), unit="training", desc="ceiling", disable=None if progress else True)
    with runs:
        for seed in seeds:
            config = replace(train_config, seed=seed, split="subject")
            _, val, test = split_samples(first, config)
            test_s, val_s = {s.subject for s in test}, {s.subject for s in val}
            split = Split(seed, sorted(test_s), sorted(val_s))
            for name, collected in plain.items():
                baseline = training_baseline([s for s in collected if s.subject not in test_s | val_s], model_config)
                samples = collected if baseline is None else collect_samples(
                    inputs[name], others_as_nc=config.others_as_nc, baseline=baseline)[0]
                tr = [s for s in samples if s.subject not in test_s | val_s]
                va = [s for s in samples if s.subject in val_s]
                te = [s for s in samples if s.subject in test_s]
                right = _logistic_right(tr + va, te, period_s)  # checks the split first
                split.logistic[name] = float(np.mean(right))
                split.logistic_right[name] = right
                result = train(tr, va, te, config, model_config, progress=False, baseline=baseline)
                transports = [s for s in te if s.is_transport]
                split.network[name] = float(result.test["accuracy"])  # type: ignore[arg-type]
                split.confusion[name] = result.test["confusion"]
                split.transports[name] = len(transports)
                split.logits[name] = sample_logits(result.module, result.normalization, transports)
                split.careful[name] = np.array([s.label == "C" for s in transports])
                split.scenarios[name] = np.array([s.scenario or "unknown" for s in transports], dtype=str)
                runs.update()
            splits.append(split)
    return splits


def _per_scenario(splits: Sequence[Split], name: str) -> dict[str, dict[str, float | int]]:
    """Network and logistic accuracy on each scenario's held-out transports, pooled over the splits."""
    scenarios = np.concatenate([s.scenarios[name] for s in splits])
    logits = np.concatenate([s.logits[name] for s in splits])
    careful = np.concatenate([s.careful[name] for s in splits])
    network_right = (logits[:, 0] >= logits[:, 1]) == careful
    logistic_right = np.concatenate([s.logistic_right[name] for s in splits])
    return {scenario: {"transports": int((scenarios == scenario).sum()),
                       "network_accuracy": round(float(network_right[scenarios == scenario].mean()), 4),
                       "logistic_accuracy": round(float(logistic_right[scenarios == scenario].mean()), 4)}
            for scenario in sorted(set(scenarios.tolist()))}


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
            "per_scenario": _per_scenario(splits, name),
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
    rows = summary["inputs"].values()
    scenarios = sorted({sc for row in rows for sc in row["per_scenario"]})
    if len(scenarios) > 1:  # per scenario, the held-out transports of every split pooled
        lines += ["", "| input | " + " | ".join(f"{sc}: network / logistic (n)" for sc in scenarios) + " |",
                  "|---|" + "---|" * len(scenarios)]
        for row in rows:
            cells = []
            for sc in scenarios:
                r = row["per_scenario"].get(sc)
                cells.append(f"{100 * r['network_accuracy']:.1f} / {100 * r['logistic_accuracy']:.1f} % "
                             f"({r['transports']})" if r else "-")
            lines.append(f"| {row['label']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
