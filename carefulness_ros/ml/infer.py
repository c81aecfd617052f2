"""Inference: one V(t) sequence or a batch → (label, probability of careful), deterministic."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from carefulness_ros.ml.calibration import careful_probability
from carefulness_ros.ml.model import LABELS
from carefulness_ros.ml.shipped import DEFAULT_MODEL
from carefulness_ros.ml.store import LoadedModel, load_model


@dataclass(frozen=True)
class Prediction:
    label: str  # "C" or "NC"
    p_careful: float  # calibrated: σ(c/T) / (σ(c/T) + σ(nc/T)) with the model's temperature T
    scores: tuple[float, float]  # raw sigmoid activations (C, NC), before temperature scaling

    @property
    def careful(self) -> bool:
        return self.label == "C"


def pad(sequences: Sequence[np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
    """Zero-pad 1-D sequences into (B, T, 1) with their lengths."""
    lengths = torch.tensor([len(s) for s in sequences], dtype=torch.int64)
    batch = torch.zeros(len(sequences), int(lengths.max()), 1)
    for i, s in enumerate(sequences):
        batch[i, : len(s), 0] = torch.from_numpy(np.asarray(s, dtype=np.float32))
    return batch, lengths


class CarefulnessClassifier:
    """A loaded model ready to label segments."""

    def __init__(self, model: LoadedModel | Path | str | None = None) -> None:
        self.model = model if isinstance(model, LoadedModel) else load_model(Path(model or DEFAULT_MODEL))
        self.model.module.eval()

    @property
    def name(self) -> str:
        return self.model.name

    @property
    def short_hash(self) -> str:
        return self.model.short_hash

    @torch.inference_mode()
    def logits(self, sequences: Sequence[np.ndarray]) -> np.ndarray:
        """(N, 2) raw logits of the C and NC units (no temperature)."""
        if any(len(s) == 0 for s in sequences):
            raise ValueError("cannot classify an empty sequence")
        x, lengths = pad([np.nan_to_num(np.asarray(s, np.float32), nan=0.0, posinf=0.0) for s in sequences])
        x = self.model.normalization.apply(x)
        x = x * (torch.arange(x.shape[1])[None, :, None] < lengths[:, None, None])  # keep padding at zero
        return self.model.module(x, lengths).numpy()

    def predict_batch(self, sequences: Sequence[np.ndarray]) -> list[Prediction]:
        if not sequences:
            return []
        logits = self.logits(sequences)
        scores = 1.0 / (1.0 + np.exp(-logits.astype(np.float64)))
        p_careful = careful_probability(logits, self.model.temperature)
        return [Prediction(LABELS[0] if c >= nc else LABELS[1], float(p), (float(c), float(nc)))
                for (c, nc), p in zip(scores, p_careful, strict=True)]

    def predict(self, speeds: np.ndarray) -> Prediction:
        return self.predict_batch([speeds])[0]
