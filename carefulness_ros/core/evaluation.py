"""Matching segments to annotated movements and the paper's metrics (NC is the positive class)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from carefulness_ros.core.annotations import Annotation

COVERAGE = 0.5  # a segment detects a transport when it covers at least half of the annotated span


def coverage(seg_start: int, seg_end: int, a: Annotation) -> float:
    overlap = min(seg_end, a.end_ns) - max(seg_start, a.start_ns)
    return max(0, overlap) / max(1, a.end_ns - a.start_ns)


@dataclass(frozen=True)
class Match:
    """For each segment, the transport it detects (index into the annotations) or None."""

    segment_to_transport: list[int | None]
    transport_to_segment: dict[int, int]


def match_segments(spans: Sequence[tuple[int, int]], annotations: Sequence[Annotation]) -> Match:
    """Each transport goes to the segment covering most of it (>= 50%); a segment detects at most one."""
    seg_to: list[int | None] = [None] * len(spans)
    tr_to: dict[int, int] = {}
    candidates = []
    for ti, a in enumerate(annotations):
        if not a.is_transport:
            continue
        for si, (s, e) in enumerate(spans):
            c = coverage(s, e, a)
            if c >= COVERAGE:
                candidates.append((c, ti, si))
    for _, ti, si in sorted(candidates, reverse=True):
        if ti not in tr_to and seg_to[si] is None:
            tr_to[ti] = si
            seg_to[si] = ti
    return Match(seg_to, tr_to)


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
