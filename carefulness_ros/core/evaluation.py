"""The paper's metrics of a classification: the confusion matrix and its scores (NC is the positive class)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Confusion:
    """Rows: truth; columns: prediction."""

    c_c: int = 0
    c_nc: int = 0
    nc_c: int = 0
    nc_nc: int = 0

    @classmethod
    def from_pairs(cls, truth: Sequence[str], predicted: Sequence[str]) -> Confusion:
        counts = {(t, p): 0 for t in ("C", "NC") for p in ("C", "NC")}
        for t, p in zip(truth, predicted, strict=True):
            counts[(t, p)] += 1
        return cls(counts[("C", "C")], counts[("C", "NC")], counts[("NC", "C")], counts[("NC", "NC")])

    @property
    def total(self) -> int:
        return self.c_c + self.c_nc + self.nc_c + self.nc_nc

    def as_dict(self) -> dict[str, dict[str, int]]:
        return {"C": {"C": self.c_c, "NC": self.c_nc}, "NC": {"C": self.nc_c, "NC": self.nc_nc}}

    def scores(self, positive: str = "NC") -> dict[str, float | None]:
        """accuracy, precision, recall, f1 with `positive` as the positive class (the paper uses NC)."""
        tp, fp, fn = (self.nc_nc, self.c_nc, self.nc_c) if positive == "NC" else (self.c_c, self.nc_c, self.c_nc)
        precision = tp / (tp + fp) if tp + fp else None
        recall = tp / (tp + fn) if tp + fn else None
        f1 = (2 * precision * recall / (precision + recall)
              if precision is not None and recall is not None and precision + recall > 0 else None)
        accuracy = (self.c_c + self.nc_nc) / self.total if self.total else None
        return {"accuracy": accuracy, "precision": precision, "recall": recall, "f1": f1}


def median_mad(values: Sequence[float]) -> tuple[float | None, float | None]:
    """Median and median absolute deviation (the paper's recognition-time statistic)."""
    if not values:
        return None, None
    x = np.asarray(values, float)
    med = float(np.median(x))
    return med, float(np.median(np.abs(x - med)))
