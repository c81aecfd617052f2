"""Temperature (and bias) scaling of the two output units and the calibration error of p_careful (numpy only)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

BINS = 10
MIN_TEMPERATURE, MAX_TEMPERATURE = 0.05, 20.0  # a fitted value outside this range means something is broken
MAX_BIAS = 6.0  # |log-odds shift|; beyond it p_careful would ignore the network (odds moved 400-fold)
_EPS = 1e-7


def careful_log_odds(logits: np.ndarray, temperature: float = 1.0) -> np.ndarray:
    """(N, 2) logits of the C and NC units → log σ(c/T) − log σ(nc/T), the log-odds of careful before the bias."""
    z = np.asarray(logits, np.float64).reshape(-1, 2) / temperature
    return np.logaddexp(0.0, -z[:, 1]) - np.logaddexp(0.0, -z[:, 0])  # log σ, stable when saturated


def careful_probability(logits: np.ndarray, temperature: float = 1.0, bias: float = 0.0) -> np.ndarray:
    """(N, 2) logits of the C and NC units → p_careful = σ(b + log σ(c/T) − log σ(nc/T)).

    With b = 0 this is σ(c/T) / (σ(c/T) + σ(nc/T)): dividing both logits by the same T > 0 keeps the label
    (c > nc ⇔ p_careful > 0.5) and only sharpens (T < 1) or softens (T > 1) the probability; when both units
    saturate, p_careful tends to 0.5. A bias b moves the log-odds of every movement by the same amount: for a
    model whose p_careful is shifted (too high or too low on a lab's people), not only over-confident.
    """
    return 1.0 / (1.0 + np.exp(-(careful_log_odds(logits, temperature) + bias)))


def negative_log_likelihood(p_careful: np.ndarray, careful: np.ndarray) -> float:
    p = np.clip(np.asarray(p_careful, np.float64), _EPS, 1 - _EPS)
    y = np.asarray(careful, bool)
    return float(-np.mean(np.where(y, np.log(p), np.log(1 - p))))


def _minimise_log_temperature(nll: Callable[[float], float]) -> float:
    """The T in [MIN_TEMPERATURE, MAX_TEMPERATURE] minimising nll(log T): a grid in log T, then golden section."""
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


def fit_temperature(logits: np.ndarray, careful: Sequence[bool] | np.ndarray) -> float:
    """The T minimising the negative log-likelihood of p_careful."""
    y = np.asarray(careful, bool)
    if len(y) == 0:
        return 1.0

    def nll(log_t: float) -> float:
        return negative_log_likelihood(careful_probability(logits, float(np.exp(log_t))), y)

    return _minimise_log_temperature(nll)


def _log_loss_sum(log_odds: np.ndarray, y: np.ndarray) -> float:
    """Σ −log p of the true labels for p_careful = σ(log_odds), exact where p saturates."""
    return float(np.sum(np.where(y, np.logaddexp(0.0, -log_odds), np.logaddexp(0.0, log_odds))))


def _best_bias(log_odds: np.ndarray, careful: np.ndarray, centre: float = 0.0, sd: float = math.inf) -> float:
    """The b in [-MAX_BIAS, MAX_BIAS] minimising Σ −log p(σ(log_odds + b)) + (b − centre)² / 2 sd² (Newton; the loss
    is convex)."""
    y = careful.astype(np.float64)
    b = centre
    for _ in range(50):
        p = 1.0 / (1.0 + np.exp(-(log_odds + b)))
        gradient = float(np.sum(p - y)) + (b - centre) / sd**2
        curvature = float(np.sum(p * (1 - p))) + 1.0 / sd**2
        step = gradient / max(curvature, 1e-9)
        b = float(np.clip(b - np.clip(step, -1.0, 1.0), -MAX_BIAS, MAX_BIAS))  # damped: one class only diverges
        if abs(step) < 1e-9:
            break
    return b


def fit_temperature_and_bias(logits: np.ndarray, careful: Sequence[bool] | np.ndarray, *,
                             around: tuple[float, float] = (1.0, 0.0),
                             spread: tuple[float, float] = (math.inf, math.inf)) -> tuple[float, float]:
    """(T, b) of p_careful = σ(b + log-odds at T) by maximum likelihood, or, with a finite `spread`, by maximum a
    posteriori under the prior log T ~ N(log T₀, spread[0]²), b ~ N(b₀, spread[1]²) with (T₀, b₀) = `around`: for
    each T its best b, then the T of the lowest of those minima.

    The prior pulls a fit on few movements toward the calibration it starts from; with many movements the data
    decide. A spread of 0 for the bias holds it at b₀ (a temperature only).
    """
    y = np.asarray(careful, bool)
    centre_t, centre_b = around
    sd_t, sd_b = spread
    if len(y) == 0:
        return centre_t, centre_b

    def bias_at(log_odds: np.ndarray) -> float:
        return centre_b if sd_b == 0 else _best_bias(log_odds, y, centre_b, sd_b)

    def objective(log_t: float) -> float:
        log_odds = careful_log_odds(logits, float(np.exp(log_t)))
        b = bias_at(log_odds)
        return (_log_loss_sum(log_odds + b, y) + (log_t - math.log(centre_t)) ** 2 / (2 * sd_t**2)
                + (0.0 if sd_b == 0 else (b - centre_b) ** 2 / (2 * sd_b**2)))

    temperature = _minimise_log_temperature(objective)
    return temperature, round(bias_at(careful_log_odds(logits, temperature)), 6)


def calibration_error(p_careful: np.ndarray, careful: np.ndarray, bins: int = BINS) -> np.ndarray:
    """ECE (as `reliability` computes it, unrounded) of each row of (D, N) probabilities against (D, N) labels."""
    p = np.atleast_2d(np.asarray(p_careful, np.float64))
    y = np.atleast_2d(np.asarray(careful, np.float64))
    index = np.minimum((p * bins).astype(int), bins - 1) + bins * np.arange(len(p))[:, None]  # bins of each row
    gap = np.bincount(index.ravel(), (p - y).ravel(), minlength=bins * len(p)).reshape(len(p), bins)
    return np.abs(gap).sum(axis=1) / p.shape[1]  # per bin n_b / N * |mean p - mean y| = |sum of p - y| / N


def ece_floor(p_careful: Sequence[float] | np.ndarray, draws: int = 2000, seed: int = 0,
              bins: int = BINS) -> float:
    """The ECE a perfectly calibrated p_careful with these values scores on this many movements, on average.

    Labels drawn as Bernoulli(p) are what p_careful promises; their ECE is not 0 because each bin holds few
    movements. An ECE near this floor cannot be told from a perfect one with so few movements.
    """
    p = np.asarray(p_careful, np.float64)
    if len(p) == 0:
        return 0.0
    rng = np.random.default_rng(seed)
    return float(np.mean(calibration_error(np.broadcast_to(p, (draws, len(p))),
                                           rng.random((draws, len(p))) < p, bins)))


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
