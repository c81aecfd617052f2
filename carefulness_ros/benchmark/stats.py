"""Summaries of measured series (empty series give None or NaN, shown as '-' in the table)."""

from __future__ import annotations

import statistics

import numpy as np


def median_or_none(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")
