"""Subscribers that print labels as they arrive (echo) and compare them with ground truth (demo).

Both also listen to carefulness/early_labels: echo prints provisional and cancelled labels as they come;
the demo shows each movement's provisional series beside its final label and how long before the
movement's end the robot knew (the provisional label had settled on the final, correct one).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from carefulness_msgs.msg import CarefulnessLabel, MovementAnnotation
from rclpy.node import Node

from carefulness_ros.core.annotations import Annotation, kind_name, label_name
from carefulness_ros.core.matching import best_transport
from carefulness_ros.io.images import stamp_ns, time_ns
from carefulness_ros.ros import qos

STATUS = {CarefulnessLabel.FINAL: "final", CarefulnessLabel.PROVISIONAL: "provisional",
          CarefulnessLabel.CANCELLED: "cancelled"}


@dataclass(frozen=True)
class ReceivedLabel:
    start_ns: int
    end_ns: int  # provisional and cancelled: the newest sample seen
    label: str  # "C", "NC"; "" when cancelled
    p_careful: float
    duration_s: float
    latency_ms: float
    arrived_ns: int
    status: str = "final"  # final, provisional or cancelled
    elapsed_s: float = 0.0  # time from the movement's start to the label's stamp


def to_received(msg: CarefulnessLabel, now_ns: int) -> ReceivedLabel:
    status = STATUS.get(msg.status, "final")
    label = "" if status == "cancelled" else "C" if msg.label == CarefulnessLabel.CAREFUL else "NC"
    return ReceivedLabel(time_ns(msg.segment_start), time_ns(msg.segment_end), label, float(msg.p_careful),
                         float(msg.duration), (now_ns - stamp_ns(msg.header)) / 1e6, now_ns, status,
                         float(msg.elapsed))


def format_label(r: ReceivedLabel, origin_ns: int | None = None) -> str:
    t = (r.end_ns - (origin_ns if origin_ns is not None else 0)) / 1e9
    clock = f"t={t:8.2f} s" if origin_ns is not None else time.strftime("%H:%M:%S", time.localtime(r.end_ns / 1e9))
    if r.status == "cancelled":
        return f"{clock}  cancelled    (the movement under way for {r.elapsed_s:4.2f} s was aborted)"
    word = "CAREFUL    " if r.label == "C" else "NOT CAREFUL"
    if r.status == "provisional":
        return (f"{clock}  {word.lower()}  p(C)={r.p_careful:.2f}  provisional, {r.elapsed_s:4.2f} s into the "
                f"movement  latency {r.latency_ms:6.1f} ms")
    return f"{clock}  {word}  p(C)={r.p_careful:.2f}  duration {r.duration_s:4.2f} s  latency {r.latency_ms:6.1f} ms"


def known_before_end_s(final: ReceivedLabel, provisional: list[ReceivedLabel]) -> float:
    """How long before the movement's end the provisional labels had settled on the final label [s]."""
    settled = None
    for r in sorted(provisional, key=lambda x: x.end_ns):
        if r.label != final.label:
            settled = None
        elif settled is None:
            settled = r.end_ns
    return max(0.0, (final.end_ns - settled) / 1e9) if settled is not None else 0.0


class LabelEcho(Node):
    """Prints every label on carefulness/labels and early_labels (like `ros2 topic echo`, readable)."""

    def __init__(self, printer: Callable[[str], None] = print, early: bool = True, **kwargs: Any) -> None:
        super().__init__("carefulness_echo", **kwargs)
        self._printer = printer
        self.received: list[ReceivedLabel] = []
        self.create_subscription(CarefulnessLabel, "carefulness/labels", self._on_label, qos.LABELS)
        if early:
            self.create_subscription(CarefulnessLabel, "carefulness/early_labels", self._on_label, qos.LABELS)

    def _on_label(self, msg: CarefulnessLabel) -> None:
        r = to_received(msg, self.get_clock().now().nanoseconds)
        self.received.append(r)
        self._printer(format_label(r))


@dataclass
class DemoSummary:
    transports: int = 0
    other_movements: int = 0
    labels: int = 0
    detected: int = 0
    correct: int = 0
    other_labelled_nc: int = 0
    other_labelled: int = 0
    latencies_ms: list[float] = field(default_factory=list)
    provisional: int = 0
    cancelled: int = 0
    known_before_end_s: list[float] = field(default_factory=list)  # correctly labelled transports

    def lines(self) -> list[str]:
        acc = f"{self.correct / self.detected:.1%}" if self.detected else "n/a"
        lat = np.asarray(self.latencies_ms)
        latency = (f"median {np.median(lat):.1f} ms, p95 {np.percentile(lat, 95):.1f} ms" if lat.size else "n/a")
        nc = f"{self.other_labelled_nc / self.other_labelled:.1%}" if self.other_labelled else "n/a"
        return [f"transports shown: {self.transports}, detected and labelled: {self.detected}",
                f"accuracy on detected transports: {acc} ({self.correct}/{self.detected})",
                f"other movements labelled: {self.other_labelled}, labelled NC: {nc}",
                f"labels: {self.labels}; recognition latency {latency}",
                f"provisional labels: {self.provisional}, series cancelled: {self.cancelled}",
                f"known before the movement ended: {self._known()}"]

    def _known(self) -> str:
        lead = np.asarray(self.known_before_end_s)
        if not lead.size:
            return "n/a (no correctly labelled transport)"
        early = int((lead > 0).sum())
        return (f"{early}/{lead.size} correctly labelled transports, median {np.median(lead):.2f} s before the end "
                f"(min {lead.min():.2f} s, max {lead.max():.2f} s)")


class DemoMonitor(Node):
    """Labels beside ground truth, printed once the truth for a label is known (or after 3 s)."""

    def __init__(self, printer: Callable[[str], None] = print, **kwargs: Any) -> None:
        super().__init__("carefulness_demo", **kwargs)
        self._printer = printer
        self._pending: list[ReceivedLabel] = []
        self.truth: list[Annotation] = []
        self.summary = DemoSummary()
        self._origin: int | None = None
        self._used: set[int] = set()
        self._early: dict[int, list[ReceivedLabel]] = {}  # provisional labels by the movement's start
        self.create_subscription(CarefulnessLabel, "carefulness/labels", self._on_label, qos.LABELS)
        self.create_subscription(CarefulnessLabel, "carefulness/early_labels", self._on_early, qos.LABELS)
        self.create_subscription(MovementAnnotation, "ground_truth/movements", self._on_truth, qos.LABELS)
        self.create_timer(0.1, self._flush)

    def _on_early(self, msg: CarefulnessLabel) -> None:
        r = to_received(msg, self.get_clock().now().nanoseconds)
        if r.status == "cancelled":
            self.summary.cancelled += 1
            self._early.pop(r.start_ns, None)
            return
        self.summary.provisional += 1
        self._early.setdefault(r.start_ns, []).append(r)

    def _on_label(self, msg: CarefulnessLabel) -> None:
        r = to_received(msg, self.get_clock().now().nanoseconds)
        if self._origin is None:
            self._origin = r.start_ns
        self._pending.append(r)
        self.summary.labels += 1
        self.summary.latencies_ms.append(r.latency_ms)

    def _on_truth(self, msg: MovementAnnotation) -> None:
        a = Annotation(time_ns(msg.start), time_ns(msg.end), kind_name(msg.kind), label_name(msg.label),
                       msg.subject_id, msg.scenario)
        self.truth.append(a)
        if a.is_transport:
            self.summary.transports += 1
        else:
            self.summary.other_movements += 1

    def _flush(self, force: bool = False) -> None:
        now = self.get_clock().now().nanoseconds
        latest_truth = max((a.end_ns for a in self.truth), default=0)
        keep = []
        for r in self._pending:
            if force or latest_truth >= r.end_ns or now - r.arrived_ns > 3e9:
                self._report(r)
            else:
                keep.append(r)
        self._pending = keep

    def _report(self, r: ReceivedLabel) -> None:
        best = best_transport(r.start_ns, r.end_ns, self.truth, self._used)
        s = self.summary
        early = self._early.pop(r.start_ns, [])
        known = known_before_end_s(r, early)
        series = " ".join(x.label for x in sorted(early, key=lambda x: x.end_ns)) or "-"
        if best is not None:
            self._used.add(best)
            truth = self.truth[best].label
            s.detected += 1
            s.correct += truth == r.label
            if truth == r.label:
                s.known_before_end_s.append(known)
            verdict = f"truth: transport {truth:<2} {'ok' if truth == r.label else 'WRONG'}"
            if truth == r.label:
                verdict += f", known {known:.2f} s before the end"
        else:
            s.other_labelled += 1
            s.other_labelled_nc += r.label == "NC"
            verdict = "truth: reach/return (no object)"
        self._printer(f"{format_label(r, self._origin)}   early: {series}   {verdict}")

    def finish(self) -> DemoSummary:
        self._flush(force=True)
        return self.summary
