"""The paper's network: one 32-unit bidirectional LSTM over V(t), then 2 sigmoid units (C, NC).

An ensemble (`members` > 1) is that network trained several times, its members' logits averaged.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence

from carefulness_ros.ml.recipe import ModelConfig

LABELS = ("C", "NC")  # output unit order


@dataclass(frozen=True)
class Normalization:
    """z-scoring of each input channel, fitted on the training sequences (stored with the model)."""

    mean: tuple[float, ...]
    std: tuple[float, ...]

    def __post_init__(self) -> None:  # one channel may be given as plain numbers
        for name in ("mean", "std"):
            value = getattr(self, name)
            object.__setattr__(self, name, tuple(float(v) for v in value) if isinstance(value, (list, tuple))
                               else (float(value),))

    @classmethod
    def fit(cls, channels: list[np.ndarray]) -> Normalization:
        """Mean and std of each channel over all samples of these (T, C) sequences (std 0 read as 1)."""
        values = np.concatenate(channels).astype(np.float64)
        return cls(tuple(values.mean(0)), tuple(float(s) or 1.0 for s in values.std(0)))

    def to_dict(self) -> dict[str, object]:
        """As the card stores it: plain numbers for one channel (as cards always did), else lists."""
        if len(self.mean) == 1:
            return {"mean": self.mean[0], "std": self.std[0]}
        return {"mean": list(self.mean), "std": list(self.std)}

    def apply(self, x: torch.Tensor) -> torch.Tensor:
        return (x - torch.tensor(self.mean, dtype=x.dtype)) / torch.tensor(self.std, dtype=x.dtype)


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


class CarefulnessEnsemble(nn.Module):
    """`members` networks of the same shape; the logits are the mean of theirs."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        single = replace(config, members=1)
        self.members = nn.ModuleList(CarefulnessBiLSTM(single) for _ in range(config.members))

    def forward(self, x: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        return torch.stack([member(x, lengths) for member in self.members]).mean(0)


Network = CarefulnessBiLSTM | CarefulnessEnsemble


def build_network(config: ModelConfig) -> Network:
    """The single network, or an ensemble of `config.members` of them."""
    return CarefulnessEnsemble(config) if config.members > 1 else CarefulnessBiLSTM(config)


def ensemble_of(networks: list[Network]) -> Network:
    """One network holding the weights of all these networks' members (itself when it is just one)."""
    singles = [member for network in networks for member in members_of(network)]
    if len(singles) == 1:
        return singles[0]
    ensemble = CarefulnessEnsemble(replace(singles[0].config, members=len(singles)))
    for target, source in zip(ensemble.members, singles, strict=True):
        target.load_state_dict(source.state_dict())
    return ensemble.eval()


def members_of(network: Network) -> list[CarefulnessBiLSTM]:
    """The single networks an ensemble averages (a single network is its own only member)."""
    return list(network.members) if isinstance(network, CarefulnessEnsemble) else [network]  # type: ignore[arg-type]
