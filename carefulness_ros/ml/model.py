"""The paper's network: one 32-unit bidirectional LSTM over V(t), then 2 sigmoid units (C, NC)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence

LABELS = ("C", "NC")  # output unit order


@dataclass(frozen=True)
class ModelConfig:
    hidden_size: int = 32  # units per direction
    bidirectional: bool = True
    num_outputs: int = 2  # sigmoid units: careful, not careful
    input_size: int = 1  # V(t)

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


@dataclass(frozen=True)
class Normalization:
    """z-scoring of the network input, fitted on the training sequences (stored with the model)."""

    mean: float
    std: float

    def apply(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


class CarefulnessBiLSTM(nn.Module):
    """(B, T, 1) zero-padded V(t) plus lengths → (B, 2) logits; padding never reaches the LSTM."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.lstm = nn.LSTM(config.input_size, config.hidden_size, batch_first=True,
                            bidirectional=config.bidirectional)
        directions = 2 if config.bidirectional else 1
        self.head = nn.Linear(directions * config.hidden_size, config.num_outputs)

    def forward(self, x: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        if bool((lengths == x.shape[1]).all()):  # nothing padded (e.g. one live segment): packing is a no-op
            _, (h, _) = self.lstm(x)  # and costs more than the LSTM itself at batch 1
        else:  # packing is the exact mask: each direction reads only the first `lengths[i]` steps
            packed = pack_padded_sequence(x, lengths.cpu(), batch_first=True, enforce_sorted=False)
            _, (h, _) = self.lstm(packed)  # h: (directions, B, H), the last valid step of each direction
        features = torch.cat(list(h), dim=1)  # (B, directions * H)
        return self.head(features)  # (B, 2) logits; sigmoid gives the two unit activations
