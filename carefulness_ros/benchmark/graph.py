"""The live multi-process graph measured from a separate process: latency, readiness, load, soak with faults."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from carefulness_ros.benchmark.errors import BenchError
from carefulness_ros.ros.graph import CAMERA_SOURCE, CLASSIFIER, OPTICAL_FLOW

CLK_TCK = os.sysconf("SC_CLK_TCK")
PAGE = os.sysconf("SC_PAGE_SIZE")


def _proc_times(pid: int) -> tuple[float, int]:
    """(cpu seconds, rss bytes) of a process from /proc."""
    with open(f"/proc/{pid}/stat") as fh:
        parts = fh.read().rsplit(")", 1)[1].split()
    cpu = (int(parts[11]) + int(parts[12])) / CLK_TCK
    rss = int(parts[21]) * PAGE
    return cpu, rss


@dataclass
class LiveRun:
    latencies_ms: list[float] = field(default_factory=list)
    # arrival of each label minus the stamp of its movement's end: latencies_ms plus the stamp time the
    # segmentation waited after the end before it released the movement (end_hold_samples, follow_span_s)
    end_latencies_ms: list[float] = field(default_factory=list)
    # where the time goes: arrival here minus the frame stamp, for every V(t) sample and every segment
    velocity_latency_ms: list[float] = field(default_factory=list)
    segment_latency_ms: list[float] = field(default_factory=list)
    velocity_stamps: list[int] = field(default_factory=list)
    ready_s: float = float("nan")
    cpu_fraction: float = float("nan")  # of one core, pipeline nodes together
    cpu_by_node: dict[str, float] = field(default_factory=dict)
    rss_mb: dict[str, list[float]] = field(default_factory=dict)
    seconds: float = 0.0
    window_s: float = 0.0  # the measured window, after warm-up
    flow_counters: dict[str, int] = field(default_factory=dict)  # optical_flow's /diagnostics counters


def live_run(seconds: float, model: Path | None, flow_method: str = "farneback",
             log: Callable[[str], None] = lambda s: None,
             node_params: dict[str, list[tuple[str, str]]] | None = None,
             params_file: Path | None = None) -> LiveRun:
    """The multi-process graph on the live synthetic 30 fps stream; measured from this (separate) process.

    `params_file` goes to every node, as `carefulness run --params` gives it; `node_params` (e.g. a named front
    end's, from front_end_params) and `flow_method` override it."""
    from rclpy.node import Node

    from carefulness_ros.ros.spin import spinning

    params: dict[str, list[tuple[str, str]]] = {OPTICAL_FLOW: [("flow.method", flow_method)],
                                                CAMERA_SOURCE: [("fps", "30.0")]}
    for node_name, values in (node_params or {}).items():
        params.setdefault(node_name, []).extend(values)
    if model is not None:
        params[CLASSIFIER] = [("model", str(model))]
    run = LiveRun()
    with spinning(lambda context: Node("carefulness_bench", context=context), ["bench"]) as node:
        _live_run(node, run, seconds, params, log, params_file)
    return run


def _live_run(node: Any, run: LiveRun, seconds: float, params: dict[str, list[tuple[str, str]]],
              log: Callable[[str], None], params_file: Path | None = None) -> None:
    from carefulness_msgs.msg import CarefulnessLabel, MotionSegment, TangentialVelocity

    from carefulness_ros.io.images import stamp_ns, time_ns
    from carefulness_ros.ros import qos
    from carefulness_ros.ros.launcher import ALL_NODES, PIPELINE, GraphOptions, Launcher
    from carefulness_ros.ros.probe import GraphProbe

    def age_ms(msg: Any) -> float:
        return (node.get_clock().now().nanoseconds - stamp_ns(msg.header)) / 1e6

    def on_label(msg: Any) -> None:
        now = node.get_clock().now().nanoseconds
        run.latencies_ms.append((now - stamp_ns(msg.header)) / 1e6)
        run.end_latencies_ms.append((now - time_ns(msg.segment_end)) / 1e6)

    label_sub = node.create_subscription(CarefulnessLabel, "carefulness/labels", on_label, qos.LABELS)
    node.create_subscription(MotionSegment, "carefulness/segments",
                             lambda msg: run.segment_latency_ms.append(age_ms(msg)), qos.STAGE)

    stamps: list[int] = []  # of every V(t) sample; copied to run.velocity_stamps when the window ends

    def on_velocity(msg: Any) -> None:
        run.velocity_latency_ms.append(age_ms(msg))
        stamps.append(stamp_ns(msg.header))

    node.create_subscription(TangentialVelocity, "carefulness/velocity", on_velocity, qos.STAGE)

    probe = GraphProbe(node)  # totals since each node started, from its last /diagnostics message
    stages = ("optical flow", "camera source")
    launcher = Launcher(GraphOptions(nodes=ALL_NODES, node_params=params,
                                     params_file=str(params_file) if params_file else None), log=log)
    launcher.start()
    topics = ("camera/image_raw", "carefulness/flow", "carefulness/velocity", "carefulness/segments")
    try:
        try:
            run.ready_s = probe.wait_linked(topics, lambda: label_sub.get_publisher_count() >= 1,
                                            lambda: launcher.failed, 60.0)
        except TimeoutError as err:
            raise BenchError(f"the node graph did not come up ({err})") from None
        pids = {p.name: p.process.pid for p in launcher.processes if p.process is not None}
        warm = time.monotonic()
        time.sleep(min(10.0, seconds / 4))  # warm-up excluded from CPU accounting
        start = {n: _proc_times(pid) for n, pid in pids.items()}
        counters_at_start = probe.stage_counters(stages)
        stamps.clear()
        run.velocity_latency_ms.clear()
        begin = time.monotonic()
        samples = 0
        while time.monotonic() - begin < seconds:
            time.sleep(min(10.0, seconds / 20))
            samples += 1
            for n, pid in pids.items():
                run.rss_mb.setdefault(n, []).append(_proc_times(pid)[1] / 1e6)
        elapsed = time.monotonic() - begin
        end = {n: _proc_times(pid) for n, pid in pids.items()}
        # the window ends here: what arrives while the graph shuts down is not part of it
        counters_at_end = probe.stage_counters(stages)
        run.velocity_stamps = list(stamps)
        run.cpu_by_node = {n: (end[n][0] - start[n][0]) / elapsed for n in pids}
        run.cpu_fraction = sum(v for n, v in run.cpu_by_node.items() if n in PIPELINE)
        # counters over the measured window only (diagnostics carry totals since start)
        run.flow_counters = {k: v - counters_at_start.get(k, 0) for k, v in counters_at_end.items()}
        run.seconds = elapsed + (begin - warm)
        run.window_s = elapsed
    finally:
        launcher.stop()


def lost_samples(stamps: list[int], rate_hz: float = 15.0) -> int:
    """Feature samples missing from a 15 Hz series (gaps longer than 1.5 periods)."""
    if len(stamps) < 2:
        return 0
    d = np.diff(np.asarray(stamps, np.int64)) / 1e9
    return int(sum(max(0, round(x * rate_hz) - 1) for x in d if x > 1.5 / rate_hz))


def soak(minutes: float, model: Path | None, seed: int = 0, log: Callable[[str], None] = print,
         params_file: Path | None = None) -> dict[str, Any]:
    """Live 30 fps input for `minutes` with injected faults; every segment must get exactly one label.

    Faults: 2 % of frames dropped at random, a 1.5 s camera gap, a backwards stamp jump of 5 s (a looping
    bag), a forward jump of 3 s, and kill -9 of optical_flow and of velocity (restarted by the launcher).
    """
    from rclpy.node import Node

    from carefulness_ros.ros.launcher import PIPELINE, GraphOptions, Launcher
    from carefulness_ros.ros.spin import spinning

    params = {CLASSIFIER: [("model", str(model))]} if model else {}
    launcher = Launcher(GraphOptions(nodes=PIPELINE, node_params=params,
                                     params_file=str(params_file) if params_file else None), log=lambda s: None)
    with spinning(lambda context: Node("carefulness_soak", context=context), ["soak"]) as node:
        counts = _soak(node, launcher, minutes, seed)
    restarts = {p.name: p.restarts for p in launcher.processes}
    result = {"minutes": minutes, "restarts": restarts, **counts}
    log(json.dumps(result, indent=2))
    return result


def _soak(node: Any, launcher: Any, minutes: float, seed: int) -> dict[str, Any]:
    import signal

    from carefulness_msgs.msg import CarefulnessLabel, MotionSegment
    from sensor_msgs.msg import Image

    from carefulness_ros.io.images import stamp_ns
    from carefulness_ros.ros import qos
    from carefulness_ros.ros.convert import to_time
    from carefulness_ros.synth.session import SessionRenderer, plan_session, scenario_sessions

    segments: list[int] = []
    labels: list[int] = []
    def keep(into: list[int]) -> Callable[[Any], None]:
        return lambda msg: into.append(stamp_ns(msg.header))

    node.create_subscription(MotionSegment, "carefulness/segments", keep(segments), qos.STAGE)
    node.create_subscription(CarefulnessLabel, "carefulness/labels", keep(labels), qos.LABELS)
    pub = node.create_publisher(Image, "camera/image_raw", qos.CAMERA_OUT)
    rng = np.random.default_rng(seed)
    events: list[str] = []
    frames = dropped = 0
    try:
        launcher.start()
        deadline = time.monotonic() + 60
        while pub.get_subscription_count() < 1 or node.count_publishers("carefulness/labels") < 1:
            if launcher.failed or time.monotonic() > deadline:
                raise BenchError(launcher.failed or "graph not ready")
            time.sleep(0.05)
        time.sleep(3.0)  # the classifier imports torch after its topic appears
        total = minutes * 60.0
        schedule = {0.25: "kill optical_flow", 0.40: "camera gap 1.5 s", 0.50: "stamp jump -5 s",
                    0.60: "stamp jump +3 s", 0.75: "kill velocity"}
        done: set[float] = set()
        session, renderer, t_session = 0, None, 0.0
        offset_ns, gap_until = 0, 0.0
        start = time.monotonic()
        next_frame = start
        while (now := time.monotonic()) - start < total:
            if now < next_frame:
                time.sleep(next_frame - now)
                continue
            next_frame += 1 / 30
            progress = (now - start) / total
            for at, what in schedule.items():
                if progress >= at and at not in done:
                    done.add(at)
                    events.append(f"{now - start:.0f} s: {what}")
                    if what.startswith("kill"):
                        victim = next(p for p in launcher.processes if p.name == what.split()[1])
                        os.kill(victim.process.pid, signal.SIGKILL)
                    elif what.startswith("camera gap"):
                        gap_until = now + 1.5
                    elif "-5" in what:
                        offset_ns -= 5_000_000_000
                    else:
                        offset_ns += 3_000_000_000
            if renderer is None or now - t_session >= renderer.plan.duration_s:
                spec = scenario_sessions("shelves", session + 1, seed)[session]
                renderer = SessionRenderer(plan_session("shelves", spec.subject, spec.seed))
                session, t_session = session + 1, now
            frame = renderer.frame(now - t_session)
            frames += 1
            if now < gap_until or rng.random() < 0.02:
                dropped += 1
                continue
            gray = frame[..., 1].copy()
            msg = Image(height=240, width=320, encoding="mono8", step=320)
            msg.header.stamp = to_time(node.get_clock().now().nanoseconds + offset_ns)
            msg.data = gray.tobytes()
            pub.publish(msg)
        time.sleep(3.0)  # let the last labels arrive
    finally:
        launcher.stop()
    seg_set, lab_counts = set(segments), {s: labels.count(s) for s in set(labels)}
    return {"frames": frames, "dropped_frames": dropped, "events": events, "segments": len(segments),
            "labels": len(labels), "segments_without_label": len([s for s in seg_set if s not in lab_counts]),
            "labels_without_segment": len([s for s in lab_counts if s not in seg_set]),
            "segments_with_several_labels": len([s for s, n in lab_counts.items() if n > 1])}
