"""Temperature scaling of the two output units and the calibration error of p_careful (numpy only, no torch)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

BINS = 10
MIN_TEMPERATURE, MAX_TEMPERATURE = 0.05, 20.0  # a fitted value outside this range means something is broken
_EPS = 1e-7


def careful_probability(logits: np.ndarray, temperature: float = 1.0) -> np.ndarray:
    """(N, 2) logits of the C and NC units → p_careful = σ(c/T) / (σ(c/T) + σ(nc/T)).

    Dividing both logits by the same T > 0 keeps the label (c > nc ⇔ p_careful > 0.5) and only sharpens
    (T < 1) or softens (T > 1) the probability. When both units saturate, p_careful tends to 0.5.
    """
    z = np.asarray(logits, np.float64).reshape(-1, 2) / temperature
    log_c, log_nc = -np.logaddexp(0.0, -z[:, 0]), -np.logaddexp(0.0, -z[:, 1])  # log σ, stable when saturated
    return 1.0 / (1.0 + np.exp(log_nc - log_c))


def negative_log_likelihood(p_careful: np.ndarray, careful: np.ndarray) -> float:
    p = np.clip(np.asarray(p_careful, np.float64), _EPS, 1 - _EPS)
    y = np.asarray(careful, bool)
    return float(-np.mean(np.where(y, np.log(p), np.log(1 - p))))


def fit_temperature(logits: np.ndarray, careful: Sequence[bool] | np.ndarray) -> float:
    """The T minimising the negative log-likelihood of p_careful (a grid in log T, then golden section)."""
    y = np.asarray(careful, bool)
    if len(y) == 0:
        return 1.0

    def nll(log_t: float) -> float:
        return negative_log_likelihood(careful_probability(logits, float(np.exp(log_t))), y)

    lo, hi = np.log(MIN_TEMPERATURE), np.log(MAX_TEMPERATURE)
    grid = np.linspace(lo, hi, 61)
    best = int(np.argmin([nll(g) for g in grid]))
    a, b = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
    ratio = (np.sqrt(5) - 1) / 2
    for _ in range(40):  # golden-section search inside the bracket around the grid minimum
        c, d = b - ratio * (b - a), a + ratio * (b - a)
        if nll(c) <= nll(d):
            b = d
        else:
            a = c
    return round(float(np.exp((a + b) / 2)), 6)


def reliability(p_careful: Sequence[float] | np.ndarray, careful: Sequence[bool] | np.ndarray,
                bins: int = BINS) -> dict[str, object]:
    """Expected calibration error of p_careful and the per-bin numbers of its reliability diagram.

    p_careful is binned into `bins` equal bins over [0, 1]; per bin: its mean p_careful ("confidence"), the
    fraction of those movements that truly were careful ("accuracy" of the statement "careful with
    probability p"), and the count. ECE = sum over bins of count / N * |confidence - accuracy|. A robot that
    acts on p_careful >= 0.6 needs exactly this to be small.
    """
    p = np.asarray(p_careful, np.float64)
    y = np.asarray(careful, bool)
    if len(p) != len(y):
        raise ValueError(f"{len(p)} probabilities for {len(y)} labels")
    index = np.minimum((p * bins).astype(int), bins - 1)
    rows = []
    ece = 0.0
    for b in range(bins):
        inside = index == b
        n = int(inside.sum())
        confidence = float(p[inside].mean()) if n else None
        accuracy = float(y[inside].mean()) if n else None
        if n:
            ece += n / len(p) * abs(confidence - accuracy)  # type: ignore[operator]
        rows.append({"lo": round(b / bins, 4), "hi": round((b + 1) / bins, 4), "count": n,
                     "confidence": None if confidence is None else round(confidence, 4),
                     "accuracy": None if accuracy is None else round(accuracy, 4)})
    return {"ece": round(ece, 4) if len(p) else None, "n": len(p), "bins": rows,
            "binning": f"{bins} equal bins of p_careful over [0, 1]; accuracy = fraction truly careful"}
