"""Training the BiLSTM as the paper did: Adam, BCE, exponential LR decay, batch 30, early stopping (5).

Beyond the paper (each an option recorded in the card): reaching and returning segments as NC examples,
random prefixes of each sequence for early recognition, a start from an existing model, an ensemble of
networks each stopped early on its own validation draw, and a temperature that calibrates p_careful, fitted on
the validation split or cross-fitted over the training subjects.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from carefulness_ros.core.baseline import Baseline, BaselineConfig, baselines_of, prior_of
from carefulness_ros.core.evaluation import Confusion
from carefulness_ros.core.matching import match, other_kind
from carefulness_ros.io.extract import BagFeatures
from carefulness_ros.ml.calibration import careful_probability, fit_temperature, negative_log_likelihood, reliability
from carefulness_ros.ml.infer import CarefulnessClassifier, network_input
from carefulness_ros.ml.inputs import input_channels, needs_baseline
from carefulness_ros.ml.model import (
    LABELS,
    CarefulnessBiLSTM,
    Network,
    Normalization,
    ensemble_of,
    members_of,
)
from carefulness_ros.ml.recipe import CALIBRATIONS, ModelConfig, TrainConfig
from carefulness_ros.ml.store import BaselineModel, LoadedModel


@dataclass(frozen=True)
class Sample:
    speeds: np.ndarray
    label: str  # C or NC
    subject: str
    scenario: str
    bag: str
    kind: str = "transport"  # or the kind of the annotated movement it covers (reach, return, other): an NC example
    is_prefix: bool = False  # the first part of a movement, labelled as the whole (prefix augmentation)
    baseline: Baseline | None = None  # the person's baseline when the movement started (models that read it)

    @property
    def is_transport(self) -> bool:
        return self.kind == "transport"


@dataclass
class MatchStats:
    transports: int = 0
    matched: int = 0
    unmatched: int = 0
    segments: int = 0
    other_segments: int = 0
    other_used: int = 0  # other segments taken as NC examples (others_as_nc)



def collect_samples(features: Sequence[BagFeatures], others_as_nc: bool = False,
                    baseline: BaselineModel | None = None) -> tuple[list[Sample], MatchStats]:
    """Segments that detect an annotated transport (core.matching) become labelled training sequences.

    With `others_as_nc`, segments matching no transport that detect an annotated reaching, returning or
    other movement are added as NC examples (the paper's network labels those NC). With `baseline`, each
    sample carries the person's baseline when it started: the bag's earlier segments, every one, as the
    classifier node sees them (core.baseline).
    """
    samples: list[Sample] = []
    stats = MatchStats()
    for f in features:
        bases: list[Baseline | None] = [None] * len(f.segments)
        if baseline is not None:
            bases = list(baselines_of([(g.start_ns, g.end_ns, g.speeds) for g in f.segments], baseline.prior,
                                      baseline.config))
        matching = match(f.segments, f.annotations)
        transports = [i for i, a in enumerate(f.annotations) if a.is_transport]
        stats.transports += len(transports)
        stats.segments += len(f.segments)
        stats.matched += len(matching.transport_to_segment)
        stats.unmatched += len(transports) - len(matching.transport_to_segment)
        stats.other_segments += sum(m is None for m in matching.segment_to_transport)
        for ti, si in sorted(matching.transport_to_segment.items()):
            a = f.annotations[ti]
            samples.append(Sample(f.segments[si].speeds, a.label, a.subject or f.path.name, a.scenario, str(f.path),
                                  baseline=bases[si]))
        if not others_as_nc:
            continue
        for si, matched in enumerate(matching.segment_to_transport):
            seg = f.segments[si]
            kind = other_kind(seg.start_ns, seg.end_ns, f.annotations) if matched is None else None
            if kind is None:
                continue
            near = min(f.annotations, key=lambda a: abs((a.start_ns + a.end_ns) - (seg.start_ns + seg.end_ns)))
            samples.append(Sample(seg.speeds, "NC", near.subject or f.path.name, near.scenario, str(f.path), kind,
                                  baseline=bases[si]))
            stats.other_used += 1
    return samples, stats


def training_baseline(train_set: Sequence[Sample], model_config: ModelConfig,
                      config: BaselineConfig | None = None) -> BaselineModel | None:
    """The baseline a model reading it is trained with: `config`, and as prior the estimate over the training
    split's movements (transports and others). None for a model that reads no baseline."""
    if not needs_baseline(model_config.inputs):
        return None
    config = config or BaselineConfig()
    return BaselineModel(config, prior_of([s.speeds for s in train_set], config))


def collect_split(features: Sequence[BagFeatures], config: TrainConfig, model_config: ModelConfig,
                  init: LoadedModel | None = None,
                  collected: tuple[list[Sample], MatchStats] | None = None
                  ) -> tuple[list[Sample], MatchStats, tuple[list[Sample], list[Sample], list[Sample]],
                             BaselineModel | None]:
    """Samples, match counts, the split and the baseline of a training run (`collected`: the features' samples
    without baselines, when the caller has them already). For a model reading the person's baseline, the prior
    is the training split's (a fine-tuned model keeps its own unless refit_normalization) and every sample
    carries its stream's baseline."""
    samples, stats = collected or collect_samples(features, others_as_nc=config.others_as_nc)
    splits = split_samples(samples, config)
    if init is not None and init.baseline is not None and not config.refit_normalization:
        baseline: BaselineModel | None = init.baseline
    else:
        baseline = training_baseline(splits[0], model_config, init.baseline.config if init and init.baseline else None)
    if baseline is not None:
        samples, stats = collect_samples(features, others_as_nc=config.others_as_nc, baseline=baseline)
        splits = split_samples(samples, config)
    return samples, stats, splits, baseline


def split_samples(samples: Sequence[Sample], config: TrainConfig) -> tuple[list[Sample], list[Sample], list[Sample]]:
    """Train / validation / test, preserving class balance (random) or holding out whole subjects."""
    rng = random.Random(config.seed)
    if config.split == "subject":
        subjects = sorted({s.subject for s in samples})
        if len(subjects) < 3:
            raise ValueError(f"a subject split needs at least 3 subjects, the data has {len(subjects)}; "
                             "use --split random")
        rng.shuffle(subjects)
        n_test = max(1, round(len(subjects) * (1 - config.train_fraction - config.val_fraction)))
        n_val = max(1, round(len(subjects) * config.val_fraction))
        test_s, val_s = set(subjects[:n_test]), set(subjects[n_test:n_test + n_val])
        parts: tuple[list[Sample], list[Sample], list[Sample]] = ([], [], [])
        for s in samples:
            parts[2 if s.subject in test_s else 1 if s.subject in val_s else 0].append(s)
        return parts
    train, val, test = [], [], []
    groups = [[s for s in samples if s.label == label and s.is_transport] for label in LABELS]
    groups += [[s for s in samples if not s.is_transport]]  # reaching/returning examples, split alike
    for group in groups:
        rng.shuffle(group)
        n_train = round(len(group) * config.train_fraction)
        n_val = round(len(group) * config.val_fraction)
        if n_val == 0 and config.val_fraction > 0 and len(group) >= 2:
            n_train, n_val = min(n_train, len(group) - 1), 1  # a few sessions of a new lab still validate
        train += group[:n_train]
        val += group[n_train:n_train + n_val]
        test += group[n_train + n_val:]
    return train, val, test


def _targets(batch: Sequence[Sample]) -> torch.Tensor:
    return torch.tensor([[1.0, 0.0] if s.label == "C" else [0.0, 1.0] for s in batch])


def _inputs(batch: Sequence[Sample], config: ModelConfig, norm: Normalization) -> tuple[torch.Tensor, torch.Tensor]:
    return network_input([s.speeds for s in batch], config, norm, [s.baseline for s in batch])


def _weights(batch: Sequence[Sample], config: TrainConfig) -> torch.Tensor | None:
    """Per-example loss weights, or None when all are 1 (then the loss is the paper's plain mean)."""
    weights = [(1.0 if s.is_transport else config.other_weight) * (config.prefix_weight if s.is_prefix else 1.0)
               for s in batch]
    return None if all(w == 1.0 for w in weights) else torch.tensor(weights)


def stretch(sample: Sample, factor: float) -> Sample:
    """The sequence resampled to `factor` times its length (at least 2 samples) by linear interpolation, its
    speeds unchanged: the same speed profile over a path `factor` times as long."""
    n = len(sample.speeds)
    m = max(2, round(n * factor))
    if m == n or n < 2:
        return sample
    speeds = np.interp(np.linspace(0.0, n - 1.0, m), np.arange(n), sample.speeds.astype(np.float64))
    return replace(sample, speeds=speeds.astype(np.float32))


def prefix(sample: Sample, fraction: float) -> Sample:
    """The first `fraction` of a sequence (at least 2 samples), labelled as the whole movement."""
    n = len(sample.speeds)
    return replace(sample, speeds=sample.speeds[:min(n, max(2, math.ceil(fraction * n)))], is_prefix=True)


@dataclass
class TrainResult:
    module: Network
    normalization: Normalization
    history: list[dict[str, float]] = field(default_factory=list)  # of the first member
    best_epoch: int = 0  # of the first member
    member_epochs: list[int] = field(default_factory=list)  # best epoch of each member
    test: dict[str, object] = field(default_factory=dict)
    calibration: dict[str, object] = field(default_factory=lambda: {"temperature": 1.0})
    baseline: BaselineModel | None = None  # what the samples' baselines were estimated with

    @property
    def temperature(self) -> float:
        return float(self.calibration["temperature"])  # type: ignore[arg-type]

    def loaded(self, name: str = "in-training") -> LoadedModel:
        return LoadedModel(self.module, self.normalization, name, "", {}, self.temperature, baseline=self.baseline)


def train(train_set: Sequence[Sample], val_set: Sequence[Sample], test_set: Sequence[Sample],
          config: TrainConfig | None = None, model_config: ModelConfig | None = None,
          progress: bool = True, init: LoadedModel | None = None,
          baseline: BaselineModel | None = None) -> TrainResult:
    """Fit the network; the weights of the epoch with the lowest validation loss are kept.

    With `model_config.members` > 1, an ensemble: the first member is trained on `train_set` and stopped on
    `val_set`, each further one on its own draw of validation subjects (sequences with a random split) from
    both sets (the first member's split when they hold fewer than 3 subjects), with its own seed
    (MEMBERS_SEED_STEP); all share the first member's input normalisation.
    With `init`, training starts from that model's weights and normalisation (its architecture is kept, the
    number of members may differ: member k starts from the init model's member k modulo its members;
    `refit_normalization` z-scores with the new training data instead;
    epoch 0, the unchanged model, competes in early stopping, so fine-tuning never ends worse on validation).
    `config.calibration` then chooses the temperature stored with the model (CALIBRATIONS).
    A model whose inputs read the person's baseline needs `baseline` (training_baseline) and samples collected
    with it (collect_samples).
    """
    config = config or TrainConfig()
    if config.calibration not in CALIBRATIONS:
        raise ValueError(f"calibration {config.calibration!r} is not one of {', '.join(CALIBRATIONS)}")
    if not config.stretch_augment >= 1.0:
        raise ValueError(f"stretch_augment {config.stretch_augment} must be at least 1 (1 is off)")
    if init is not None:
        architecture = replace(init.module.config, members=1)
        if model_config is not None and replace(model_config, members=1) != architecture:
            raise ValueError(f"the init model {init.name} is a {init.module.config}, not the requested "
                             f"{model_config}; drop the architecture options to fine-tune it")
        model_config = model_config or init.module.config
    model_config = model_config or ModelConfig()
    if not train_set or not val_set:
        raise ValueError("training needs non-empty training and validation sets")
    if needs_baseline(model_config.inputs) and (baseline is None or any(
            s.baseline is None for s in (*train_set, *val_set, *test_set))):
        raise ValueError(f"the inputs {', '.join(model_config.inputs)} read the person's baseline: collect the "
                         "samples with one (ml.train.training_baseline)")
    folds = crossfit_folds(list(train_set) + list(val_set), config) if config.calibration == "crossfit" else []
    result = _fit_members(train_set, val_set, config, model_config, progress, init)
    result.baseline = baseline if needs_baseline(model_config.inputs) else None
    if config.calibration == "validation":
        result.calibration = calibrate(result.module, result.normalization, val_set)
    elif config.calibration == "crossfit":
        result.calibration = crossfit_calibration(folds, config, model_config, progress, init)
    if test_set:
        result.test = evaluate_samples(result.module, result.normalization, test_set, result.temperature)
    return result


MEMBERS_SEED_STEP = 100_003  # member k of an ensemble trains with seed + k * this


def _fit_members(train_set: Sequence[Sample], val_set: Sequence[Sample], config: TrainConfig,
                 model_config: ModelConfig, progress: bool, init: LoadedModel | None) -> TrainResult:
    """The network, or an ensemble of `model_config.members` networks (see train); no calibration, no test."""
    if init is None or config.refit_normalization:
        norm = Normalization.fit([input_channels(s.speeds, model_config.inputs, s.baseline) for s in train_set])
    else:
        norm = init.normalization
    starts = members_of(init.module) if init is not None else [None]
    single = replace(model_config, members=1)
    pool = list(train_set) + list(val_set)
    redraws = config.split != "subject" or len({s.subject for s in pool}) >= 3  # else: the same split, new seeds
    fits = []
    for k in tqdm(range(model_config.members), unit="member", desc="ensemble",
                  disable=None if progress and model_config.members > 1 else True):
        member_config = replace(config, seed=config.seed + k * MEMBERS_SEED_STEP)
        fit_set, stop_set = (list(train_set), list(val_set)) if k == 0 or not redraws else _redraw(pool, member_config)
        fits.append(_fit(fit_set, stop_set, member_config, single, progress and model_config.members == 1,
                         starts[k % len(starts)], norm))
    first = fits[0]
    return TrainResult(ensemble_of([f.module for f in fits]), norm, first.history, first.best_epoch,
                       [f.best_epoch for f in fits])


def _redraw(pool: Sequence[Sample], config: TrainConfig) -> tuple[list[Sample], list[Sample]]:
    """A new (training, validation) split of `pool` with the config's split kind, seed and validation share."""
    share = config.val_fraction / (config.train_fraction + config.val_fraction)
    fit_set, stop_set, spare = split_samples(pool, replace(config, train_fraction=1 - share, val_fraction=share))
    return fit_set + spare, stop_set  # spare: what the draw would have held out for testing


def _fit(train_set: Sequence[Sample], val_set: Sequence[Sample], config: TrainConfig, model_config: ModelConfig,
         progress: bool, initial: CarefulnessBiLSTM | None, norm: Normalization) -> TrainResult:
    """The training loop of one network with early stopping on `val_set`; no calibration, no test."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    prefix_rng = np.random.default_rng([config.seed, 1])  # its own stream: the epoch order stays the paper's
    stretch_rng = np.random.default_rng([config.seed, 2])
    log_stretch = math.log(config.stretch_augment)
    module = CarefulnessBiLSTM(model_config)
    if initial is not None:
        module.load_state_dict(initial.state_dict())
    optimizer = torch.optim.Adam(module.parameters(), lr=config.learning_rate)
    schedule = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=config.lr_decay)
    loss_fn = nn.BCEWithLogitsLoss()  # sigmoid outputs + binary cross-entropy, numerically stable
    weighted_fn = nn.BCEWithLogitsLoss(reduction="none")

    def loss_of(logits: torch.Tensor, y: torch.Tensor, w: torch.Tensor | None) -> torch.Tensor:
        return loss_fn(logits, y) if w is None else (weighted_fn(logits, y).mean(1) * w).sum() / w.sum()

    val_examples = list(val_set) + ([prefix(s, 0.5) for s in val_set] if config.prefix_augment else [])
    val_x, val_len = _inputs(val_examples, model_config, norm)
    val_y = _targets(val_examples)
    val_w = _weights(val_examples, config)
    best_loss, best_state, best_epoch, waited = float("inf"), None, 0, 0
    if initial is not None:
        module.eval()
        with torch.no_grad():
            best_loss = float(loss_of(module(val_x, val_len), val_y, val_w))
        best_state = {k: v.detach().clone() for k, v in module.state_dict().items()}
    result = TrainResult(module, norm)
    bar = tqdm(range(1, config.epochs + 1), unit="epoch", desc="train", disable=None if progress else True)
    for epoch in bar:
        module.train()
        epoch_set = list(train_set)
        if log_stretch > 0:
            epoch_set = [stretch(s, math.exp(float(stretch_rng.uniform(-log_stretch, log_stretch))))
                         for s in epoch_set]
        if config.prefix_augment:
            epoch_set += [prefix(s, float(prefix_rng.uniform(config.prefix_min_fraction, 1.0)))
                          for s in epoch_set[:len(train_set)]]
        order = rng.permutation(len(epoch_set))
        total, correct, seen = 0.0, 0, 0
        for start in range(0, len(order), config.batch_size):
            batch = [epoch_set[i] for i in order[start:start + config.batch_size]]
            x, lengths = _inputs(batch, model_config, norm)
            y = _targets(batch)
            optimizer.zero_grad()
            logits = module(x, lengths)
            loss = loss_of(logits, y, _weights(batch, config))
            loss.backward()
            optimizer.step()
            total += loss.item() * len(batch)
            correct += int((logits.argmax(1) == y.argmax(1)).sum())
            seen += len(batch)
        schedule.step()
        module.eval()
        with torch.no_grad():
            val_logits = module(val_x, val_len)
            val_loss = float(loss_of(val_logits, val_y, val_w))
            val_acc = float((val_logits.argmax(1) == val_y.argmax(1)).float().mean())
        row = {"epoch": epoch, "loss": total / seen, "accuracy": correct / seen, "val_loss": val_loss,
               "val_accuracy": val_acc, "lr": float(schedule.get_last_lr()[0])}
        result.history.append(row)
        bar.set_postfix(loss=f"{row['loss']:.3f}", acc=f"{row['accuracy']:.3f}", val_loss=f"{val_loss:.3f}",
                        val_acc=f"{val_acc:.3f}")
        if val_loss < best_loss - 1e-6:
            best_loss, best_epoch, waited = val_loss, epoch, 0
            best_state = {k: v.detach().clone() for k, v in module.state_dict().items()}
        else:
            waited += 1
            if waited >= config.patience:
                break
    bar.close()
    assert best_state is not None
    module.load_state_dict(best_state)
    module.eval()
    result.best_epoch = best_epoch
    return result


def sample_logits(module: Network, norm: Normalization, samples: Sequence[Sample]) -> np.ndarray:
    """(N, 2) raw logits of the C and NC units for the samples' sequences."""
    if not samples:
        return np.zeros((0, 2), np.float32)
    return CarefulnessClassifier(LoadedModel(module, norm, "in-training", "", {})).logits(
        [s.speeds for s in samples], [s.baseline for s in samples])


def calibrate(module: Network, norm: Normalization, val_set: Sequence[Sample]) -> dict[str, object]:
    """Temperature scaling fitted on the validation transports (what the card stores as `calibration`)."""
    transports = [s for s in val_set if s.is_transport]
    logits = sample_logits(module, norm, transports)
    careful = np.array([s.label == "C" for s in transports])
    temperature = fit_temperature(logits, careful)
    return {"temperature": temperature, "method": "temperature scaling of both output logits",
            "fitted_on": f"{len(transports)} validation transports",
            "validation_nll": {"before": round(negative_log_likelihood(careful_probability(logits), careful), 4),
                               "after": round(negative_log_likelihood(careful_probability(logits, temperature),
                                                                      careful), 4)}}


def crossfit_folds(pool: Sequence[Sample], config: TrainConfig) -> list[tuple[list[Sample], list[Sample]]]:
    """(held-out, rest) per fold: subjects dealt into `calibration_folds` folds (whole sequences if random).

    Every fold leaves enough subjects in the rest for its own training and validation split.
    """
    k = config.calibration_folds
    if k < 2:
        raise ValueError(f"cross-fitted calibration needs at least 2 folds, not {k}")
    rng = random.Random(config.seed + 7919)  # not the split's stream: the folds must not mirror the split
    if config.split == "subject":
        subjects = sorted({s.subject for s in pool})
        if len(subjects) < k or len(subjects) - math.ceil(len(subjects) / k) < 3:
            raise ValueError(f"{k} folds over {len(subjects)} training and validation subjects leave too few to "
                             "train each fold's model (3 subjects); use fewer --calibration-folds or "
                             "--calibration validation")
        rng.shuffle(subjects)
        fold_of = {subject: i % k for i, subject in enumerate(subjects)}
        index = [fold_of[s.subject] for s in pool]
    else:
        if sum(s.is_transport for s in pool) < 2 * k:
            raise ValueError(f"{k} folds need at least {2 * k} training and validation transports")
        order = list(range(len(pool)))
        rng.shuffle(order)
        index = [0] * len(pool)
        for i, j in enumerate(order):
            index[j] = i % k
    return [([s for s, f in zip(pool, index, strict=True) if f == fold],
             [s for s, f in zip(pool, index, strict=True) if f != fold]) for fold in range(k)]


def crossfit_calibration(folds: Sequence[tuple[list[Sample], list[Sample]]], config: TrainConfig,
                         model_config: ModelConfig, progress: bool = True,
                         init: LoadedModel | None = None) -> dict[str, object]:
    """Temperature scaling fitted on out-of-fold logits: each fold predicted by a model trained without it.

    A fold's model is trained as the final one (same options, its own validation split of the rest for early
    stopping), so its out-of-fold logits are as over- or underconfident as the final model's on new subjects;
    one validation subject is too few to tell (measured: it chose T < 1 where held-out subjects needed T > 1).
    """
    logits, careful, per_fold = [], [], []
    for k, (held_out, rest) in enumerate(tqdm(folds, unit="fold", desc="crossfit", disable=None if progress else True)):
        fold_config = replace(config, seed=config.seed + 1000 * (k + 1), calibration="none")
        fold = _fit_members(*_redraw(rest, fold_config), fold_config, model_config, False, init)
        transports = [s for s in held_out if s.is_transport]
        fold_logits = sample_logits(fold.module, fold.normalization, transports)
        fold_careful = np.array([s.label == "C" for s in transports])
        logits.append(fold_logits)
        careful.append(fold_careful)
        per_fold.append({"held_out": sorted({s.subject for s in held_out}) if config.split == "subject" else None,
                         "transports": len(transports), "best_epoch": fold.best_epoch,
                         **({"member_epochs": fold.member_epochs} if len(fold.member_epochs) > 1 else {}),
                         "temperature": fit_temperature(fold_logits, fold_careful)})
    all_logits, all_careful = np.concatenate(logits), np.concatenate(careful)
    temperature = fit_temperature(all_logits, all_careful)
    before, after = careful_probability(all_logits), careful_probability(all_logits, temperature)
    return {"temperature": temperature, "method": "temperature scaling of both output logits",
            "fitted_on": f"{len(all_careful)} out-of-fold transports ({len(folds)} folds)",
            "folds": per_fold,
            "out_of_fold_nll": {"before": round(negative_log_likelihood(before, all_careful), 4),
                                "after": round(negative_log_likelihood(after, all_careful), 4)},
            "out_of_fold_ece": {"before": reliability(before, all_careful)["ece"],
                                "after": reliability(after, all_careful)["ece"]}}


def evaluate_samples(module: Network, norm: Normalization, samples: Sequence[Sample],
                     temperature: float = 1.0) -> dict[str, object]:
    """Accuracy, confusion, NC-positive scores and calibration on the transports; NC share of the others."""
    transports = [s for s in samples if s.is_transport]
    others = [s for s in samples if not s.is_transport]
    logits = sample_logits(module, norm, transports)
    predicted = ["C" if c >= nc else "NC" for c, nc in logits]
    confusion = Confusion.from_pairs([s.label for s in transports], predicted)
    careful = [s.label == "C" for s in transports]
    out: dict[str, object] = {
        "sequences": len(transports), "confusion": confusion.as_dict(), **confusion.scores("NC"),
        "per_class": {"C": confusion.scores("C"), "NC": confusion.scores("NC")},
        "calibration": {"temperature": temperature,
                        "uncalibrated": reliability(careful_probability(logits), careful),
                        "calibrated": reliability(careful_probability(logits, temperature), careful)}}
    if others:
        other_logits = sample_logits(module, norm, others)
        out["other_movements"] = {"sequences": len(others),
                                  "nc_fraction": round(float(np.mean(other_logits[:, 0] < other_logits[:, 1])), 4)}
    return out
