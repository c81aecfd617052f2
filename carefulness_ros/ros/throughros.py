"""`evaluate --through-ros`: replay a bag through the live multi-process graph and record its labels."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from carefulness_msgs.msg import CarefulnessLabel, MotionSegment

from carefulness_ros.core.early import EarlyLabel
from carefulness_ros.eval.offline import BagOutcome
from carefulness_ros.eval.results import LabelledSegment
from carefulness_ros.io.annotations import read_csv
from carefulness_ros.io.bags import (
    COMPRESSED,
    ReadReport,
    choose_image_topic,
    first_frame,
    open_reader,
    read_annotations,
)
from carefulness_ros.io.errors import BagError, ImageError
from carefulness_ros.io.images import message_to_gray, stamp_ns, time_ns
from carefulness_ros.io.typestore import typestore
from carefulness_ros.ros import qos
from carefulness_ros.ros.graph import CLASSIFIER, OPTICAL_FLOW, PIPELINE
from carefulness_ros.ros.launcher import GraphOptions, Launcher
from carefulness_ros.ros.probe import GraphProbe
from carefulness_ros.ros.replay import BagPlayer
from carefulness_ros.ros.spin import spinning

GRAPH_TOPICS = ("carefulness/flow", "carefulness/velocity", "carefulness/segments", "carefulness/open_segment")
READY_TIMEOUT_S = 30.0
SETTLE_S = 3.0
# camera frames the optical flow node's subscription holds here (live: 1); a recorded bag's frames are all wanted
CAMERA_QUEUE_DEPTH = 10
# how long the flow node's diagnostics (1 Hz) may take to report the last frames it received
FRAMES_REPORT_S = 3.0
# how long the reported count of priming frames must stay the same before playback starts
FRAMES_SETTLE_S = 1.5


@dataclass
class _Recording:
    """What the evaluating process sees of the graph."""

    published: dict[int, float] = field(default_factory=dict)  # frame header stamp -> publication time
    labels: list[tuple[Any, float]] = field(default_factory=list)  # (label, arrival time)
    segments: dict[int, np.ndarray] = field(default_factory=dict)  # segment header stamp -> V(t)
    early: list[Any] = field(default_factory=list)  # carefulness/early_labels, in arrival order


def evaluate_through_ros(bag: Path, model: Path | None, topic: str | None = None, annotations: Path | None = None,
                         rate: float = 1.0, log: Callable[[str], None] | None = None,
                         flow_method: str | None = None, params_file: Path | None = None) -> BagOutcome:
    """Labels of the live graph on this bag; recognition time = label arrival - publication of the frame at the
    movement's end (the segment's end stamp; the frame that released it when the end is not a frame's).
    `params_file` goes to the nodes (before `flow_method`, which overrides its flow.method)."""
    reader = open_reader(bag)
    try:
        image_topic, image_type = choose_image_topic(reader, bag, topic)
        truth = read_annotations(reader)
        opening = first_frame(reader, bag, image_topic)
    finally:
        reader.close()
    try:  # the nodes would drop (and count) every frame; say why here, once
        message_to_gray(opening.msg)
    except ImageError as err:
        raise BagError(f"{bag}: the frames on {image_topic} cannot be converted to an image: {err}") from err
    first = opening.stamp_ns
    compressed = image_type == COMPRESSED
    params: dict[str, list[tuple[str, str]]] = {
        OPTICAL_FLOW: [("image_transport", "compressed" if compressed else "raw"),
                       ("camera_queue_depth", str(CAMERA_QUEUE_DEPTH))]}
    if model is not None:
        params[CLASSIFIER] = [("model", str(model))]
    if flow_method:
        params[OPTICAL_FLOW].append(("flow.method", flow_method))
    launcher = Launcher(GraphOptions(nodes=PIPELINE, node_params=params,
                                     params_file=str(params_file) if params_file else None), restart=False,
                        log=log or (lambda line: None))
    rec = _Recording()
    store = typestore()

    def on_published(msgtype: str, raw: bytes, wall: float) -> None:
        rec.published[stamp_ns(store.deserialize_cdr(raw, msgtype).header)] = wall

    def make_player(context: Any) -> BagPlayer:
        target = "camera/image_raw/compressed" if compressed else "camera/image_raw"
        return BagPlayer(bag, topics=[image_topic], rate=rate, remap={image_topic: target},
                         on_published=on_published, context=context)

    with spinning(make_player, ["evaluate"]) as player:
        report = _play(player, launcher, image_topic, rec)  # type: ignore[arg-type]
    if annotations is not None:
        truth = read_csv(annotations, first)
    return BagOutcome(bag, _labelled(rec, bag), truth, first, None, summary=report.summary(),
                      partial=report.partial, notes=report.notes, provisional=[_early(m) for m in rec.early])


def _play(player: BagPlayer, launcher: Launcher, image_topic: str, rec: _Recording) -> ReadReport:
    """Start the graph, wait until every link is matched, play the bag, wait for the last labels."""

    def on_label(msg: Any) -> None:
        rec.labels.append((msg, time.monotonic()))

    def on_segment(msg: Any) -> None:
        rec.segments[stamp_ns(msg.header)] = np.asarray(msg.speed, np.float32)

    probe = GraphProbe(player)

    def flow_frames() -> int:
        return probe.counter("optical flow", "frames")

    label_sub = player.create_subscription(CarefulnessLabel, "carefulness/labels", on_label, qos.LABELS)
    early_sub = player.create_subscription(CarefulnessLabel, "carefulness/early_labels", rec.early.append,
                                           qos.LABELS)
    player.create_subscription(MotionSegment, "carefulness/segments", on_segment, qos.STAGE)
    try:
        launcher.start()
        deadline = time.monotonic() + READY_TIMEOUT_S
        pub = player.publisher_for(image_topic)
        try:
            probe.wait_linked(GRAPH_TOPICS, lambda: pub.get_subscription_count() >= 1 and
                              label_sub.get_publisher_count() >= 1 and early_sub.get_publisher_count() >= 1,
                              lambda: launcher.failed, READY_TIMEOUT_S)
        except TimeoutError as err:
            raise BagError(f"the node graph did not come up ({err})") from None
        # Best-effort DDS loses the first samples after matching. Losing frame 0 would shift the 15 Hz grid by a
        # camera frame, so the first frame is sent until the flow node has it; when playback starts with the
        # same frame, the stage drops it as a duplicate stamp and the grid is the offline one.
        while flow_frames() < 1:
            if launcher.failed or time.monotonic() > deadline:
                raise BagError(f"the {OPTICAL_FLOW} node never received a frame ({launcher.failed or 'timeout'})")
            player.publish_first()
            time.sleep(0.2)
        primed = _settled(flow_frames)  # the priming frames that arrived (DDS loses some of them, by design)
        player.start()
        player.finished.wait()
        count, quiet_since = len(rec.labels), time.monotonic()
        while time.monotonic() - quiet_since < SETTLE_S:
            time.sleep(0.1)
            if len(rec.labels) != count:
                count, quiet_since = len(rec.labels), time.monotonic()
        sent = player.report.read  # only the image topic is played
        reported_by = time.monotonic() + FRAMES_REPORT_S
        while flow_frames() - primed < sent and time.monotonic() < reported_by and not launcher.failed:
            time.sleep(0.1)
        if flow_frames() - primed < sent:
            player.report.note(f"{sent - flow_frames() + primed} of {sent} camera frames did not reach the "
                               f"{OPTICAL_FLOW} node (best-effort link under load), so labels may differ from "
                               "offline evaluation; replay slower with --rate")
        return player.report
    finally:
        launcher.stop()


def _settled(count: Callable[[], int]) -> int:
    """count() once the flow node's diagnostics (1 Hz) have reported the same value for FRAMES_SETTLE_S."""
    value, since = count(), time.monotonic()
    while time.monotonic() - since < FRAMES_SETTLE_S:
        time.sleep(0.1)
        if count() != value:
            value, since = count(), time.monotonic()
    return value


def _early(msg: Any) -> EarlyLabel:
    cancelled = msg.status == CarefulnessLabel.CANCELLED
    label = None if cancelled else "C" if msg.label == CarefulnessLabel.CAREFUL else "NC"
    return EarlyLabel(time_ns(msg.segment_start), stamp_ns(msg.header), label, float(msg.p_careful),
                      float(msg.asymmetry))


def _labelled(rec: _Recording, bag: Path) -> list[LabelledSegment]:
    out = []
    for msg, arrived in rec.labels:
        key = stamp_ns(msg.header)  # the frame that released the segment
        ended = rec.published.get(time_ns(msg.segment_end), rec.published.get(key))
        out.append(LabelledSegment(str(bag), time_ns(msg.segment_start), time_ns(msg.segment_end),
                                   "C" if msg.label == CarefulnessLabel.CAREFUL else "NC", float(msg.p_careful),
                                   (arrived - ended) * 1e3 if ended is not None else float("nan"),
                                   rec.segments.get(key, np.zeros(1, np.float32))))
    return out
