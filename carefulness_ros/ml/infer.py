"""Inference: one V(t) sequence or a batch → (label, probability of careful), deterministic."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from carefulness_ros.core.baseline import Baseline
from carefulness_ros.ml.calibration import careful_probability
from carefulness_ros.ml.inputs import input_channels
from carefulness_ros.ml.model import LABELS, Normalization
from carefulness_ros.ml.recipe import ModelConfig
from carefulness_ros.ml.shipped import shipped_model
from carefulness_ros.ml.store import BaselineModel, LoadedModel, load_model


@dataclass(frozen=True)
class Prediction:
    label: str  # "C" or "NC": the larger output unit; a calibration (temperature, bias) moves p_careful, never this
    p_careful: float  # calibrated: σ(b + log σ(c/T) − log σ(nc/T)) with the model's temperature T and bias b
    scores: tuple[float, float]  # raw sigmoid activations (C, NC), before temperature scaling

    @property
    def careful(self) -> bool:
        return self.label == "C"


def pad(sequences: Sequence[np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
    """Zero-pad sequences of samples (T,) or of channels (T, C) into (B, T, C) with their lengths."""
    arrays = [np.asarray(s, dtype=np.float32) for s in sequences]
    arrays = [a[:, None] if a.ndim == 1 else a for a in arrays]
    lengths = torch.tensor([len(a) for a in arrays], dtype=torch.int64)
    batch = torch.zeros(len(arrays), int(lengths.max()), arrays[0].shape[1])
    for i, a in enumerate(arrays):
        batch[i, : len(a)] = torch.from_numpy(a)
    return batch, lengths


def network_input(sequences: Sequence[np.ndarray], config: ModelConfig, norm: Normalization,
                  baselines: Sequence[Baseline | None] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """V(t) sequences (with the person's baseline each, for a model reading it) → the z-scored, zero-padded
    channels the network reads, with their lengths."""
    bases = baselines if baselines is not None else [None] * len(sequences)
    x, lengths = pad([input_channels(s, config.inputs, b) for s, b in zip(sequences, bases, strict=True)])
    mask = torch.arange(x.shape[1])[None, :, None] < lengths[:, None, None]
    return norm.apply(x) * mask, lengths  # padding stays zero


class CarefulnessClassifier:
    """A loaded model ready to label segments."""

    def __init__(self, model: LoadedModel | Path | str | None = None) -> None:
        self.model = model if isinstance(model, LoadedModel) else load_model(Path(model) if model else shipped_model())
        self.model.module.eval()

    @property
    def name(self) -> str:
        return self.model.name

    @property
    def short_hash(self) -> str:
        return self.model.short_hash

    @property
    def baseline(self) -> BaselineModel | None:
        """The person's baseline the model reads (its configuration and prior), None for one that reads none."""
        return self.model.baseline

    @torch.inference_mode()
    def logits(self, sequences: Sequence[np.ndarray],
               baselines: Sequence[Baseline | None] | None = None) -> np.ndarray:
        """(N, 2) raw logits of the C and NC units (no temperature). A model that reads the person's baseline
        gets its prior where no baseline is given."""
        if any(len(s) == 0 for s in sequences):
            raise ValueError("cannot classify an empty sequence")
        if self.model.baseline is not None:
            prior = self.model.baseline.prior
            baselines = [b or prior for b in (baselines or [None] * len(sequences))]
        x, lengths = network_input(sequences, self.model.module.config, self.model.normalization, baselines)
        return self.model.module(x, lengths).numpy()

    def predict_batch(self, sequences: Sequence[np.ndarray],
                      baselines: Sequence[Baseline | None] | None = None) -> list[Prediction]:
        if not sequences:
            return []
        logits = self.logits(sequences, baselines)
        scores = 1.0 / (1.0 + np.exp(-logits.astype(np.float64)))
        p_careful = careful_probability(logits, self.model.temperature, self.model.bias)
        return [Prediction(LABELS[0] if c >= nc else LABELS[1], float(p), (float(c), float(nc)))
                for (c, nc), p in zip(scores, p_careful, strict=True)]

    def predict(self, speeds: np.ndarray, baseline: Baseline | None = None) -> Prediction:
        return self.predict_batch([speeds], [baseline])[0]
