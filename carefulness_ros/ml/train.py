"""Training the BiLSTM as the paper did: Adam, BCE, exponential LR decay, batch 30, early stopping (5)."""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from carefulness_ros.core.evaluation import Confusion, match_segments
from carefulness_ros.io.extract import BagFeatures
from carefulness_ros.ml.infer import CarefulnessClassifier, pad
from carefulness_ros.ml.model import LABELS, CarefulnessBiLSTM, ModelConfig, Normalization
from carefulness_ros.ml.store import LoadedModel


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 200  # upper bound; early stopping ends training
    batch_size: int = 30
    learning_rate: float = 5e-3
    lr_decay: float = 0.97  # per epoch (exponential decay)
    patience: int = 5
    seed: int = 0
    split: str = "subject"  # subject: held-out people; random: stratified 72/8/20 over sequences
    train_fraction: float = 0.72
    val_fraction: float = 0.08


@dataclass(frozen=True)
class Sample:
    speeds: np.ndarray
    label: str  # C or NC
    subject: str
    scenario: str
    bag: str


@dataclass
class MatchStats:
    transports: int = 0
    matched: int = 0
    unmatched: int = 0
    segments: int = 0
    other_segments: int = 0


def collect_samples(features: Sequence[BagFeatures]) -> tuple[list[Sample], MatchStats]:
    """Segments matched to annotated transports (>= 50% coverage) become labelled training sequences."""
    samples: list[Sample] = []
    stats = MatchStats()
    for f in features:
        spans = [(s.start_ns, s.end_ns) for s in f.segments]
        match = match_segments(spans, f.annotations)
        transports = [i for i, a in enumerate(f.annotations) if a.is_transport]
        stats.transports += len(transports)
        stats.segments += len(spans)
        stats.matched += len(match.transport_to_segment)
        stats.unmatched += len(transports) - len(match.transport_to_segment)
        stats.other_segments += sum(m is None for m in match.segment_to_transport)
        for ti, si in sorted(match.transport_to_segment.items()):
            a = f.annotations[ti]
            samples.append(Sample(f.segments[si].speeds, a.label, a.subject or f.path.name, a.scenario, str(f.path)))
    return samples, stats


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
    for label in LABELS:
        group = [s for s in samples if s.label == label]
        rng.shuffle(group)
        n_train = round(len(group) * config.train_fraction)
        n_val = round(len(group) * config.val_fraction)
        train += group[:n_train]
        val += group[n_train:n_train + n_val]
        test += group[n_train + n_val:]
    return train, val, test


def _targets(batch: Sequence[Sample]) -> torch.Tensor:
    return torch.tensor([[1.0, 0.0] if s.label == "C" else [0.0, 1.0] for s in batch])


def _inputs(batch: Sequence[Sample], norm: Normalization) -> tuple[torch.Tensor, torch.Tensor]:
    x, lengths = pad([s.speeds for s in batch])
    mask = torch.arange(x.shape[1])[None, :, None] < lengths[:, None, None]
    return norm.apply(x) * mask, lengths


@dataclass
class TrainResult:
    module: CarefulnessBiLSTM
    normalization: Normalization
    history: list[dict[str, float]] = field(default_factory=list)
    best_epoch: int = 0
    test: dict[str, object] = field(default_factory=dict)


def train(train_set: Sequence[Sample], val_set: Sequence[Sample], test_set: Sequence[Sample],
          config: TrainConfig | None = None, model_config: ModelConfig | None = None,
          progress: bool = True) -> TrainResult:
    """Fit the network; the weights of the epoch with the lowest validation loss are kept."""
    config = config or TrainConfig()
    model_config = model_config or ModelConfig()
    if not train_set or not val_set:
        raise ValueError("training needs non-empty training and validation sets")
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    values = np.concatenate([s.speeds for s in train_set]).astype(np.float64)
    norm = Normalization(float(values.mean()), float(values.std()) or 1.0)
    module = CarefulnessBiLSTM(model_config)
    optimizer = torch.optim.Adam(module.parameters(), lr=config.learning_rate)
    schedule = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=config.lr_decay)
    loss_fn = nn.BCEWithLogitsLoss()  # sigmoid outputs + binary cross-entropy, numerically stable
    val_x, val_len = _inputs(val_set, norm)
    val_y = _targets(val_set)
    best_loss, best_state, best_epoch, waited = float("inf"), None, 0, 0
    result = TrainResult(module, norm)
    bar = tqdm(range(1, config.epochs + 1), unit="epoch", desc="train", disable=None if progress else True)
    for epoch in bar:
        module.train()
        order = rng.permutation(len(train_set))
        total, correct, seen = 0.0, 0, 0
        for start in range(0, len(order), config.batch_size):
            batch = [train_set[i] for i in order[start:start + config.batch_size]]
            x, lengths = _inputs(batch, norm)
            y = _targets(batch)
            optimizer.zero_grad()
            logits = module(x, lengths)
            loss = loss_fn(logits, y)
            loss.backward()
            optimizer.step()
            total += loss.item() * len(batch)
            correct += int((logits.argmax(1) == y.argmax(1)).sum())
            seen += len(batch)
        schedule.step()
        module.eval()
        with torch.no_grad():
            val_logits = module(val_x, val_len)
            val_loss = float(loss_fn(val_logits, val_y))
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
    if test_set:
        result.test = evaluate_samples(module, norm, test_set)
    return result


def evaluate_samples(module: CarefulnessBiLSTM, norm: Normalization, samples: Sequence[Sample]) -> dict[str, object]:
    """Accuracy, confusion and NC-positive scores of the module on labelled sequences."""
    classifier = CarefulnessClassifier(LoadedModel(module, norm, "in-training", "", {}))
    predictions = classifier.predict_batch([s.speeds for s in samples])
    confusion = Confusion.from_pairs([s.label for s in samples], [p.label for p in predictions])
    return {"sequences": len(samples), "confusion": confusion.as_dict(), **confusion.scores("NC"),
            "per_class": {"C": confusion.scores("C"), "NC": confusion.scores("NC")}}

