"""Annotation CSV files: `start_s,end_s,movement,label`, seconds from the first camera frame.

Where a bag's annotations come from, in this order: the CSV given for it (`--annotations`), else the bag's own
MovementAnnotation topic, else a CSV found by name beside it: `BAG.csv` next to the bag directory `BAG` (what
`synth` writes, and a natural name for `annotate BAG BAG.csv`), else `BAG/annotations.csv` inside it. A bag
given as one file `NAME.mcap` or `NAME.db3` looks for `NAME.csv` beside it.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Iterator
from pathlib import Path

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.io.errors import AnnotationError

HEADER = ("start_s", "end_s", "movement", "label")
OPTIONAL = ("subject", "scenario")
INSIDE_NAME = "annotations.csv"  # the CSV inside a bag directory (the second place beside() looks)


def beside(bag: Path) -> Path | None:
    """The annotation CSV found by name for a bag that has no annotation topic and was given no CSV (the module's
    rule): BAG.csv beside it, else BAG/annotations.csv; None when neither is a file."""
    candidates = [bag.with_name(bag.name + ".csv"), bag / INSIDE_NAME] if bag.is_dir() else [bag.with_suffix(".csv")]
    return next((c for c in candidates if c.is_file()), None)


def write_csv(path: Path, annotations: Iterable[Annotation], origin_ns: int) -> None:
    """Write annotations relative to `origin_ns` (the first camera frame); reach/return become 'other'."""
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(HEADER)
        for a in annotations:
            writer.writerow([f"{(a.start_ns - origin_ns) / 1e9:.4f}", f"{(a.end_ns - origin_ns) / 1e9:.4f}",
                             "transport" if a.is_transport else "other", a.label if a.is_transport else ""])


def _records(path: Path) -> Iterator[tuple[int, dict[str, str]]]:
    """(line number, column -> value) of every non-blank row after the header."""
    try:
        text = path.read_text()
    except OSError as err:
        raise AnnotationError(f"cannot read annotations {path}: {err.strerror}") from err
    rows = list(csv.reader(text.splitlines()))
    if not rows or tuple(c.strip() for c in rows[0][:4]) != HEADER:
        raise AnnotationError(f"{path}: the first line must be the header {','.join(HEADER)}")
    names = [c.strip() for c in rows[0]]
    for lineno, row in enumerate(rows[1:], start=2):
        if row and "".join(row).strip():
            yield lineno, dict(zip(names, (c.strip() for c in row), strict=False))


def unlabelled_rows(path: Path) -> list[int]:
    """Line numbers of transports whose label is still empty (draft rows); read_csv skips them."""
    return [lineno for lineno, record in _records(path)
            if record.get("movement", "") == "transport" and not record.get("label", "")]


def rows_outside(path: Path, duration_s: float, tolerance_s: float = 1.0) -> list[tuple[int, float, float]]:
    """(line, start_s, end_s) of rows not within [0, duration_s] (give or take `tolerance_s`) of a recording."""
    outside = []
    for lineno, record in _records(path):
        try:
            start, end = float(record["start_s"]), float(record["end_s"])
        except (KeyError, ValueError):
            continue  # read_csv names this problem
        if start < -tolerance_s or end > duration_s + tolerance_s:
            outside.append((lineno, start, end))
    return outside


def read_csv(path: Path, origin_ns: int) -> list[Annotation]:
    """Read an annotation CSV; raises AnnotationError naming the file, line and problem.

    A transport with an empty label is a draft row nobody has labelled yet: it is skipped (callers report
    how many with unlabelled_rows()).
    """
    out: list[Annotation] = []
    for lineno, record in _records(path):
        try:
            start, end = float(record["start_s"]), float(record["end_s"])
        except (KeyError, ValueError) as err:
            raise AnnotationError(f"{path}:{lineno}: start_s and end_s must be numbers") from err
        movement, label = record.get("movement", ""), record.get("label", "")
        if movement not in ("transport", "other", "reach", "return"):
            raise AnnotationError(f"{path}:{lineno}: movement {movement!r} must be transport or other")
        if label not in ("C", "NC", ""):
            raise AnnotationError(f"{path}:{lineno}: label {label!r} must be C, NC or empty")
        if not end > start:
            raise AnnotationError(f"{path}:{lineno}: end_s {end} is not after start_s {start}")
        if movement == "transport" and not label:
            continue
        out.append(Annotation(origin_ns + round(start * 1e9), origin_ns + round(end * 1e9), movement, label,
                              record.get("subject", ""), record.get("scenario", "")))
    return out
