"""The person's and scene's own pace: a running estimate over the movements the robot has already seen.

Careful is relative. A person far from the camera, or a scene whose paths are long, makes every movement
slower or longer in the image, reaching and returning (never careful) included. `MovementBaseline` keeps the
last `window` finished movements of the stream and estimates, per statistic, their `quantile` (a low one, so
that the reaches and returns among them weigh more than the transports), blended on a log scale with the
prior a model was trained with (its training movements' own estimate) by `prior_weight` movements:

    log b = (prior_weight * log prior + n * quantile(log x_1..x_n)) / (prior_weight + n)

so it starts at the prior and moves towards the person's pace within a few movements. It is causal: the
baseline a movement is classified with comes from movements that ended before it started. A gap of more than
`reset_gap_s` of stamp time without a movement (somebody else may be there now) or a stamp that goes
backwards (a bag replayed again) starts it over from the prior; so does `reset()`.

Statistics of one movement, all from its V(t) samples: `samples` (its duration in samples), `path` (ΣV,
px/s x samples) and `peak` (max V, px/s).
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass

import numpy as np

from carefulness_ros.core.config import field, validate
from carefulness_ros.core.flow import NS_PER_S

STATISTICS = ("samples", "path", "peak")


@dataclass(frozen=True)
class BaselineConfig:
    """How the running baseline of a person's movements is estimated (recorded in a model's card)."""

    window: int = field(9, "Finished movements the baseline is estimated from (the most recent) [movements]", 1, 100)
    quantile: float = field(0.33, "Quantile of the window's movements taken per statistic (low: reaching and "
                                  "returning weigh more than transports) [0-1]", 0.0, 1.0)
    prior_weight: float = field(2.0, "Weight of the model's prior against the observed movements, in movements "
                                     "[movements]", 0.0, 100.0)
    reset_gap_s: float = field(30.0, "Stamp time without a movement after which the baseline starts over from "
                                     "the prior [s]", 0.0, 3600.0)

    def __post_init__(self) -> None:
        validate(self)

    def to_record(self) -> dict[str, float | int]:
        return asdict(self)

    @classmethod
    def from_record(cls, record: dict[str, object]) -> BaselineConfig:
        names = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in record.items() if k in names})  # type: ignore[arg-type]


@dataclass(frozen=True)
class Baseline:
    """A person's typical movement: duration [samples], path (ΣV) [px/s x samples], peak speed [px/s]."""

    samples: float
    path: float
    peak: float
    observed: int = 0  # movements behind it (0: the prior alone)

    @classmethod
    def of(cls, values: np.ndarray, observed: int = 0) -> Baseline:
        """From (samples, path, peak)."""
        samples, path, peak = (float(x) for x in values)
        return cls(samples, path, peak, observed)

    def as_array(self) -> np.ndarray:
        return np.array([self.samples, self.path, self.peak], np.float64)

    def to_record(self) -> dict[str, float]:
        return {"samples": round(self.samples, 6), "path": round(self.path, 6), "peak": round(self.peak, 6)}

    @classmethod
    def from_record(cls, record: dict[str, object]) -> Baseline:
        values = np.array([float(record[name]) for name in STATISTICS])  # type: ignore[arg-type]
        if not (np.isfinite(values).all() and (values > 0).all()):
            raise ValueError(f"a baseline prior needs three positive numbers ({', '.join(STATISTICS)}), not {record}")
        return cls.of(values)


def movement_statistics(speeds: np.ndarray) -> np.ndarray:
    """(samples, path, peak) of one movement's V(t) samples, each at least 1e-3 (logs stay finite)."""
    v = np.nan_to_num(np.asarray(speeds, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    stats = np.array([len(v), v.sum(), v.max() if len(v) else 0.0])
    return np.maximum(stats, 1e-3)


def estimate(prior: Baseline, observed: np.ndarray, config: BaselineConfig) -> Baseline:
    """The blend of the prior with the quantile of `observed` ((n, 3) statistics), on a log scale."""
    n = len(observed)
    if n == 0:
        return Baseline(prior.samples, prior.path, prior.peak, 0)
    logs = np.quantile(np.log(observed), config.quantile, axis=0)
    w = config.prior_weight
    return Baseline.of(np.exp((w * np.log(prior.as_array()) + n * logs) / (w + n)), observed=n)


def prior_of(movements: list[np.ndarray], config: BaselineConfig) -> Baseline:
    """A model's prior: the estimate over its training streams' movements (each stream's window alike)."""
    if not movements:
        raise ValueError("a baseline prior needs at least one movement")
    stats = np.log(np.stack([movement_statistics(m) for m in movements]))
    return Baseline.of(np.exp(np.quantile(stats, config.quantile, axis=0)))


class MovementBaseline:
    """Finished movements in (in stamp order); the baseline the next movement is classified with out."""

    def __init__(self, prior: Baseline, config: BaselineConfig | None = None) -> None:
        self.config = config or BaselineConfig()
        self.prior = prior
        self._window: deque[tuple[int, np.ndarray]] = deque(maxlen=self.config.window)  # (end_ns, statistics)
        self._last_start_ns: int | None = None
        self._last_end_ns: int | None = None
        self.resets = 0  # starts over after a gap or a backwards stamp (reset() not counted)

    @property
    def window_size(self) -> int:
        """Movements in the window now."""
        return len(self._window)

    def at(self, start_ns: int) -> Baseline:
        """The baseline for a movement that started at start_ns: the movements that ended before it."""
        self._maybe_reset(start_ns)
        observed = [stats for end_ns, stats in self._window if end_ns <= start_ns]
        return estimate(self.prior, np.array(observed).reshape(-1, len(STATISTICS)), self.config)

    def observe(self, start_ns: int, end_ns: int, speeds: np.ndarray) -> None:
        """A movement finished: it joins the window (after a gap or a backwards stamp, a fresh one)."""
        self._maybe_reset(start_ns)
        self._window.append((end_ns, movement_statistics(speeds)))
        self._last_start_ns, self._last_end_ns = start_ns, end_ns

    def reset(self) -> None:
        self._window.clear()
        self._last_start_ns = self._last_end_ns = None

    def _maybe_reset(self, start_ns: int) -> None:
        if self._last_start_ns is None or self._last_end_ns is None:
            return
        backwards = start_ns < self._last_start_ns
        if backwards or (start_ns - self._last_end_ns) / NS_PER_S > self.config.reset_gap_s:
            self.reset()
            self.resets += 1


def baselines_of(segments: list[tuple[int, int, np.ndarray]], prior: Baseline,
                 config: BaselineConfig | None = None) -> list[Baseline]:
    """The baseline each of a stream's finished movements (start_ns, end_ns, speeds; in order) is classified with."""
    stage = MovementBaseline(prior, config)
    out = []
    for start_ns, end_ns, speeds in segments:
        out.append(stage.at(start_ns))
        stage.observe(start_ns, end_ns, speeds)
    return out
