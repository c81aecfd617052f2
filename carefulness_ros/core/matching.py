"""Matching segments to annotated movements: the one rule evaluation, front-end scoring, the demo and training use.

- a segment *detects* a transport when it covers at least half of the transport's annotated span; each transport
  goes to at most one segment and each segment detects at most one transport, the best-covering pairs first;
- a transport is *split* when two or more segments each cover at least a fifth of it;
- a detected transport's segment is *merged* when it also covers at least half of another annotated movement;
- a *false* segment overlaps no annotated movement at all;
- a segment that detects no transport is an *other* movement of the kind it covers at least half of (reach,
  return, other), unless more than a quarter of it lies inside transports (a transport cut in two).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.flow import NS_PER_S

DETECT_COVER = 0.5
SPLIT_COVER = 0.2
MERGE_COVER = 0.5
MAX_TRANSPORT_SHARE = 0.25


class Span(Protocol):
    """Anything with the bounds of a movement on the camera's clock (a Segment, a labelled segment)."""

    @property
    def start_ns(self) -> int: ...

    @property
    def end_ns(self) -> int: ...


S = TypeVar("S", bound=Span)


def overlap_ns(a0: int, a1: int, b0: int, b1: int) -> int:
    return max(0, min(a1, b1) - max(a0, b0))


def coverage(start_ns: int, end_ns: int, a: Annotation) -> float:
    """The fraction of annotated movement `a` that the span start_ns..end_ns covers."""
    return overlap_ns(start_ns, end_ns, a.start_ns, a.end_ns) / max(1, a.end_ns - a.start_ns)


@dataclass(frozen=True)
class TransportMatch(Generic[S]):
    """What the segments made of one annotated transport."""

    annotation: Annotation
    segment: S | None  # the segment that detects it
    pieces: int  # segments covering at least SPLIT_COVER of it
    merged: bool

    @property
    def detected(self) -> bool:
        return self.segment is not None

    @property
    def start_error_s(self) -> float:
        assert self.segment is not None
        return (self.segment.start_ns - self.annotation.start_ns) / NS_PER_S

    @property
    def end_error_s(self) -> float:
        assert self.segment is not None
        return (self.segment.end_ns - self.annotation.end_ns) / NS_PER_S


@dataclass(frozen=True)
class Matching(Generic[S]):
    """The pairing of a bag's segments with its annotated transports (see the module's rules)."""

    segment_to_transport: list[int | None]  # per segment: the index (into the annotations) of the transport it detects
    transport_to_segment: dict[int, int]
    transports: list[TransportMatch[S]]  # one per annotated transport, in annotation order


def match(segments: Sequence[S], annotations: Sequence[Annotation]) -> Matching[S]:
    """Pair each annotated transport with the segment that detects it, and say which are split and merged."""
    seg_to: list[int | None] = [None] * len(segments)
    tr_to: dict[int, int] = {}
    candidates = []
    for ti, a in enumerate(annotations):
        if a.is_transport:
            candidates += [(c, ti, si) for si, s in enumerate(segments)
                           if (c := coverage(s.start_ns, s.end_ns, a)) >= DETECT_COVER]
    for _, ti, si in sorted(candidates, reverse=True):
        if ti not in tr_to and seg_to[si] is None:
            tr_to[ti] = si
            seg_to[si] = ti
    transports = []
    for ti, a in enumerate(annotations):
        if not a.is_transport:
            continue
        pieces = sum(coverage(s.start_ns, s.end_ns, a) >= SPLIT_COVER for s in segments)
        segment = segments[tr_to[ti]] if ti in tr_to else None
        merged = segment is not None and any(
            other is not a and coverage(segment.start_ns, segment.end_ns, other) >= MERGE_COVER
            for other in annotations)
        transports.append(TransportMatch(a, segment, pieces, merged))
    return Matching(seg_to, tr_to, transports)


def best_transport(start_ns: int, end_ns: int, annotations: Sequence[Annotation],
                   taken: set[int] | frozenset[int] = frozenset()) -> int | None:
    """The rule applied to one segment as it arrives (a live stream): the index of the transport not yet `taken`
    that it covers most, when it covers at least DETECT_COVER of it."""
    best, best_cover = None, 0.0
    for i, a in enumerate(annotations):
        if a.is_transport and i not in taken and (c := coverage(start_ns, end_ns, a)) > best_cover:
            best, best_cover = i, c
    return best if best_cover >= DETECT_COVER else None


def other_kind(start_ns: int, end_ns: int, annotations: Sequence[Annotation]) -> str | None:
    """The kind of the non-transport movement a segment that detects no transport covers (>= DETECT_COVER of it),
    else None; None too when more than MAX_TRANSPORT_SHARE of the segment lies inside transports (its label would
    be wrong)."""
    length = max(1, end_ns - start_ns)
    inside = sum(overlap_ns(start_ns, end_ns, a.start_ns, a.end_ns) for a in annotations if a.is_transport)
    if inside > MAX_TRANSPORT_SHARE * length:
        return None
    best = max(((coverage(start_ns, end_ns, a), a.kind) for a in annotations if not a.is_transport),
               default=(0.0, ""))
    return best[1] if best[0] >= DETECT_COVER else None


def false_segments(segments: Sequence[Span], annotations: Sequence[Annotation]) -> int:
    """Segments that overlap no annotated movement."""
    return sum(not any(overlap_ns(a.start_ns, a.end_ns, s.start_ns, s.end_ns) > 0 for a in annotations)
               for s in segments)
