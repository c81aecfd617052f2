"""What the network reads at each sample: V(t), and channels derived from it causally (no other message needed).

`speed` is V itself (the paper's only input). `elapsed` counts the samples since the movement's onset and
`path` sums V over them (px/s x samples; times the sample period it is the path length in px): at the last
sample of a movement they are its duration and path length, which the LSTM otherwise has to count itself.
Both depend on the samples so far only, so a prefix of a movement gets the prefix of its channels and
provisional labels read exactly what the final label reads up to that sample.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

INPUTS = ("speed", "elapsed", "path")


def input_channels(speeds: np.ndarray, inputs: Sequence[str]) -> np.ndarray:
    """(T, len(inputs)) float32 channels of one V(t) sequence (non-finite V read as 0)."""
    v = np.nan_to_num(np.asarray(speeds, np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    channels = {"speed": lambda: v, "elapsed": lambda: np.arange(len(v), dtype=np.float32),
                "path": lambda: np.cumsum(v, dtype=np.float32)}
    unknown = [name for name in inputs if name not in channels]
    if unknown:
        raise ValueError(f"unknown network input {unknown[0]!r}; use {', '.join(INPUTS)}")
    return np.stack([channels[name]() for name in inputs], axis=1)
