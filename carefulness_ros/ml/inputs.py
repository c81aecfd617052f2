"""What the network reads at each sample: V(t), and channels derived from it causally (no other message needed).

`speed` is V itself (the paper's only input). `elapsed` counts the samples since the movement's onset and
`path` sums V over them (px/s x samples; times the sample period it is the path length in px): at the last
sample of a movement they are its duration and path length, which the LSTM otherwise has to count itself.
Both depend on the samples so far only, so a prefix of a movement gets the prefix of its channels and
provisional labels read exactly what the final label reads up to that sample.

The `_rel` channels are the same three over the person's baseline (core.baseline, from the movements that
ended before this one started): V over the baseline's peak speed, elapsed samples over its duration, path so
far over its path. They say "slower or longer than this person's own reaching and returning", which carries
over to a scene whose paths are longer or a person who stands further away.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from carefulness_ros.core.baseline import Baseline

INPUTS = ("speed", "elapsed", "path", "speed_rel", "elapsed_rel", "path_rel")
RELATIVE = ("speed_rel", "elapsed_rel", "path_rel")


def needs_baseline(inputs: Sequence[str]) -> bool:
    return any(name in RELATIVE for name in inputs)


def input_channels(speeds: np.ndarray, inputs: Sequence[str], baseline: Baseline | None = None) -> np.ndarray:
    """(T, len(inputs)) float32 channels of one V(t) sequence (non-finite V read as 0)."""
    v = np.nan_to_num(np.asarray(speeds, np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    unknown = [name for name in inputs if name not in INPUTS]
    if unknown:
        raise ValueError(f"unknown network input {unknown[0]!r}; use {', '.join(INPUTS)}")
    if baseline is None and needs_baseline(inputs):
        raise ValueError(f"the inputs {', '.join(n for n in inputs if n in RELATIVE)} need the person's baseline")
    elapsed = np.arange(len(v), dtype=np.float32)
    path = np.cumsum(v, dtype=np.float32)
    channels = {"speed": v, "elapsed": elapsed, "path": path}
    if baseline is not None:
        channels |= {"speed_rel": v / np.float32(baseline.peak), "elapsed_rel": elapsed / np.float32(baseline.samples),
                     "path_rel": path / np.float32(baseline.path)}
    return np.stack([channels[name] for name in inputs], axis=1)
