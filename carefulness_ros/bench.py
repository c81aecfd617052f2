"""`carefulness bench`: measures the performance targets and prints one table (no timing in the tests)."""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

CLK_TCK = os.sysconf("SC_CLK_TCK")
PAGE = os.sysconf("SC_PAGE_SIZE")


class BenchError(Exception):
    """A measurement could not be taken (a node failed, the graph never got ready, a peer process failed)."""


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
             log: Callable[[str], None] = lambda s: None) -> LiveRun:
    """The multi-process graph on the live synthetic 30 fps stream; measured from this (separate) process."""
    from rclpy.node import Node

    from carefulness_ros.ros.spin import spinning

    params: dict[str, list[tuple[str, str]]] = {"optical_flow": [("flow.method", flow_method)],
                                                "camera_source": [("fps", "30.0")]}
    if model is not None:
        params["classifier"] = [("model", str(model))]
    run = LiveRun()
    with spinning(lambda context: Node("carefulness_bench", context=context), ["bench"]) as node:
        _live_run(node, run, seconds, params, log)
    return run


def _live_run(node: Any, run: LiveRun, seconds: float, params: dict[str, list[tuple[str, str]]],
              log: Callable[[str], None]) -> None:
    from carefulness_msgs.msg import CarefulnessLabel, MotionSegment, TangentialVelocity

    from carefulness_ros.io.images import stamp_ns
    from carefulness_ros.ros import qos
    from carefulness_ros.ros.launcher import ALL_NODES, PIPELINE, GraphOptions, Launcher

    def age_ms(msg: Any) -> float:
        return (node.get_clock().now().nanoseconds - stamp_ns(msg.header)) / 1e6

    label_sub = node.create_subscription(CarefulnessLabel, "carefulness/labels",
                                         lambda msg: run.latencies_ms.append(age_ms(msg)), qos.LABELS)
    node.create_subscription(MotionSegment, "carefulness/segments",
                             lambda msg: run.segment_latency_ms.append(age_ms(msg)), qos.STAGE)

    stamps: list[int] = []  # of every V(t) sample; copied to run.velocity_stamps when the window ends

    def on_velocity(msg: Any) -> None:
        run.velocity_latency_ms.append(age_ms(msg))
        stamps.append(stamp_ns(msg.header))

    node.create_subscription(TangentialVelocity, "carefulness/velocity", on_velocity, qos.STAGE)

    latest: dict[str, int] = {}  # totals since each node started, from its last /diagnostics message

    def on_diagnostics(msg: Any) -> None:
        for status in msg.status:
            for part in ("optical flow", "camera source"):
                if part in status.name:
                    counters = {kv.key: int(kv.value) for kv in status.values if kv.value.isdigit()}
                    latest.update({f"{part}:{k}": v for k, v in counters.items()})

    from diagnostic_msgs.msg import DiagnosticArray

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    launcher = Launcher(GraphOptions(nodes=ALL_NODES, node_params=params), log=log)
    t0 = time.monotonic()
    launcher.start()
    topics = ("camera/image_raw", "carefulness/flow", "carefulness/velocity", "carefulness/segments")
    try:
        while time.monotonic() - t0 < 60:
            if launcher.failed:
                raise BenchError(launcher.failed)
            if label_sub.get_publisher_count() >= 1 and all(node.count_subscribers(t) >= 1 and
                                                            node.count_publishers(t) >= 1 for t in topics):
                run.ready_s = time.monotonic() - t0
                break
            time.sleep(0.02)
        pids = {p.name: p.process.pid for p in launcher.processes if p.process is not None}
        warm = time.monotonic()
        time.sleep(min(10.0, seconds / 4))  # warm-up excluded from CPU accounting
        start = {n: _proc_times(pid) for n, pid in pids.items()}
        counters_at_start = dict(latest)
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
        counters_at_end = dict(latest)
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


def offline_throughput(bags: list[Path], workers: int, method: str = "farneback") -> dict[str, float]:
    """Real-time factor of the offline stages on `bags` and the share of time inside the flow call."""
    from concurrent.futures import ProcessPoolExecutor

    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        parts = list(pool.map(_profile_bag, bags, [method] * len(bags)))
    wall = time.perf_counter() - t0
    media = sum(p["media_s"] for p in parts)
    busy = sum(p["total_s"] for p in parts)
    flow = sum(p["flow_s"] for p in parts)
    return {"media_s": media, "wall_s": wall, "realtime_factor": media / wall, "flow_share": flow / busy,
            "decode_share": sum(p["decode_s"] for p in parts) / busy,
            "read_share": sum(p["read_s"] for p in parts) / busy}


def _profile_bag(bag: Path, method: str) -> dict[str, float]:
    import cv2

    from carefulness_ros.core import flow as flow_module
    from carefulness_ros.core.flow import FlowConfig
    from carefulness_ros.core.pipeline import FeaturePipeline, PipelineConfig
    from carefulness_ros.io.bags import ReadReport, choose_image_topic, iter_frames, open_reader
    from carefulness_ros.io.images import message_to_gray

    cv2.setNumThreads(1)
    spent = {"flow": 0.0, "decode": 0.0}
    original = cv2.calcOpticalFlowFarneback
    dis_calc = None

    def timed(*a: Any, **k: Any) -> Any:
        t = time.perf_counter()
        out = original(*a, **k)
        spent["flow"] += time.perf_counter() - t
        return out

    flow_module.cv2.calcOpticalFlowFarneback = timed
    try:
        t_total = time.perf_counter()
        pipeline = FeaturePipeline(PipelineConfig(flow=FlowConfig(method=method)))
        if method == "dis":
            dis_calc = pipeline.flow._dis.calc  # type: ignore[union-attr]

            class Timed:
                def calc(self, *a: Any) -> Any:
                    t = time.perf_counter()
                    out = dis_calc(*a)  # type: ignore[misc]
                    spent["flow"] += time.perf_counter() - t
                    return out

            pipeline.flow._dis = Timed()
        reader = open_reader(bag)
        topic, _ = choose_image_topic(reader, bag, None)
        first = last = None
        t_read = time.perf_counter()
        read_s = 0.0
        for frame in iter_frames(reader, topic, ReadReport(bag)):
            read_s += time.perf_counter() - t_read
            first = first or frame.stamp_ns
            last = frame.stamp_ns
            if pipeline.accepts(frame.stamp_ns):
                t = time.perf_counter()
                gray = message_to_gray(frame.msg)
                spent["decode"] += time.perf_counter() - t
                pipeline.update(frame.stamp_ns, gray)
            t_read = time.perf_counter()
        reader.close()
        total = time.perf_counter() - t_total
    finally:
        flow_module.cv2.calcOpticalFlowFarneback = original
    return {"media_s": ((last or 0) - (first or 0)) / 1e9, "total_s": total, "flow_s": spent["flow"],
            "decode_s": spent["decode"], "read_s": read_s}


def inference_ms(model: Path | None, n: int = 300) -> tuple[float, float]:
    import torch

    from carefulness_ros.ml.infer import CarefulnessClassifier

    torch.set_num_threads(1)
    clf = CarefulnessClassifier(model)
    rng = np.random.default_rng(0)
    seqs = [rng.uniform(5, 120, int(rng.integers(15, 60))).astype(np.float32) for _ in range(n)]
    clf.predict(seqs[0])
    times = []
    for s in seqs:
        t = time.perf_counter()
        clf.predict(s)
        times.append((time.perf_counter() - t) * 1e3)
    return float(np.median(times)), float(np.percentile(times, 99))


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def run_bench(runs: int, seconds: float, load_minutes: float, bags: list[Path], workers: int,
              model: Path | None, out_json: Path | None, log: Callable[[str], None] = print) -> dict[str, Any]:
    results: dict[str, Any] = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]}}
    log(f"latency: {runs} runs of {seconds:.0f} s of the live 30 fps graph ...")
    live = [live_run(seconds, model) for _ in range(runs)]
    medians = [statistics.median(r.latencies_ms) for r in live if r.latencies_ms]
    p99s = [_pct(r.latencies_ms, 99) for r in live if r.latencies_ms]
    results["latency_ms"] = {"median_of_runs": _median(medians),
                             "run_medians": medians, "p99_of_runs": _median(p99s),
                             "run_p99": p99s, "labels": [len(r.latencies_ms) for r in live],
                             # where it goes: arrival of every V(t) sample and of every segment, same runs
                             "velocity_median": _median([x for r in live for x in r.velocity_latency_ms]),
                             "segment_median": _median([x for r in live for x in r.segment_latency_ms])}
    results["graph_ready_s"] = {"median": statistics.median([r.ready_s for r in live]),
                                "runs": [r.ready_s for r in live]}
    if load_minutes > 0:
        log(f"live load: {load_minutes:.0f} min at 30 fps ...")
        load = live_run(load_minutes * 60, model)
        rss = {n: v for n, v in load.rss_mb.items()}
        growth = {n: (v[-1] - v[len(v) // 4]) for n, v in rss.items() if len(v) > 4}
        flow = load.flow_counters
        results["live_load"] = {"seconds": load.seconds, "cpu_of_one_core_pipeline": load.cpu_fraction,
                                "cpu_by_node": load.cpu_by_node,
                                "velocity_samples": len(load.velocity_stamps),
                                "lost_15hz_samples": lost_samples(load.velocity_stamps),
                                "camera_frames_published": flow.get("camera source:published"),
                                "camera_frames_expected": round(load.window_s * 30),
                                "flow_node_frames_received": flow.get("optical flow:frames"),
                                "flow_node_dropped_superseded": flow.get("optical flow:dropped_superseded"),
                                "rss_mb_last": {n: v[-1] for n, v in rss.items()},
                                "rss_growth_mb_after_warmup": growth,
                                "rss_mb_series": rss}  # per node, sampled every min(10 s, window / 20)
    if bags:
        log(f"offline: {len(bags)} bags on {workers} workers, Farneback and DIS ...")
        results["offline"] = {"farneback": offline_throughput(bags, workers, "farneback"),
                              "dis": offline_throughput(bags, workers, "dis")}
    med, p99 = inference_ms(model)
    results["inference_ms"] = {"median": med, "p99": p99}
    if out_json:
        out_json.write_text(json.dumps(results, indent=2) + "\n")
    return results


def format_bench(r: dict[str, Any]) -> str:
    from carefulness_ros.ros.launcher import PIPELINE

    def f(x: Any, spec: str = ".1f") -> str:
        return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)

    lat = r["latency_ms"]
    rows = [("recognition latency, median [ms]", f(lat["median_of_runs"]), "<= 35",
             "runs: " + ", ".join(f(x) for x in lat["run_medians"])),
            ("recognition latency, p99 [ms]", f(lat["p99_of_runs"]), "<= 70",
             "runs: " + ", ".join(f(x) for x in lat["run_p99"])),
            ("  of which: frame to V(t) sample [ms]", f(lat.get("velocity_median")), "",
             "median arrival of every V(t) sample: camera hop, decode, flow, flow hop, velocity stage, hop"),
            ("  of which: frame to segment [ms]", f(lat.get("segment_median")), "",
             "median arrival of every segment: + segmentation and its hop; the rest is the classifier"),
            ("graph ready after launch [s]", f(r["graph_ready_s"]["median"], ".2f"), "<= 5",
             "runs: " + ", ".join(f(x, ".2f") for x in r["graph_ready_s"]["runs"])),
            ("classifier inference, median [ms]", f(r["inference_ms"]["median"], ".2f"), "<= 2",
             f"p99 {f(r['inference_ms']['p99'], '.2f')}")]
    if "live_load" in r:
        load = r["live_load"]
        rows += [("live load: CPU of one core, pipeline", f(100 * load["cpu_of_one_core_pipeline"], ".0f") + "%",
                  "<= 60%", ", ".join(f"{k} {100 * v:.0f}%" for k, v in load["cpu_by_node"].items())),
                 ("live load: lost 15 Hz samples", str(load["lost_15hz_samples"]), "0",
                  f"of {load['velocity_samples']} in {load['seconds'] / 60:.1f} min; camera published "
                  f"{load.get('camera_frames_published')}/{load.get('camera_frames_expected')} frames, flow node "
                  f"received {load.get('flow_node_frames_received')}, dropped "
                  f"{load.get('flow_node_dropped_superseded')}"),
                 ("live load: RSS growth after warm-up [MB]",
                  f(max((v for k, v in load["rss_growth_mb_after_warmup"].items() if k in PIPELINE), default=0.0)),
                  "flat", "largest of the pipeline nodes; over the last 3/4 of the window: " + ", ".join(
                      f"{k} {v:+.1f}" for k, v in load["rss_growth_mb_after_warmup"].items()) + "; at the end " +
                  ", ".join(f"{k} {v:.0f}" for k, v in load["rss_mb_last"].items()) + " MB")]
    if "offline" in r:
        for method, o in r["offline"].items():
            rows += [(f"offline {method}: real-time factor", f(o["realtime_factor"]) + "x", ">= 4x" if method ==
                      "farneback" else "", f"{o['media_s']:.0f} s of video in {o['wall_s']:.0f} s"),
                     (f"offline {method}: time outside the flow call", f(100 * (1 - o["flow_share"]), ".0f") + "%",
                      "<= 15%" if method == "farneback" else "",
                      f"decode {100 * o['decode_share']:.0f}%, bag read {100 * o['read_share']:.0f}%")]
    width = max(len(a) for a, *_ in rows)
    lines = [f"{'measure':<{width}}  {'value':>9}  {'target':>7}  notes", "-" * (width + 40)]
    lines += [f"{a:<{width}}  {b:>9}  {c:>7}  {d}" for a, b, c, d in rows]
    return "\n".join(lines)


def soak(minutes: float, model: Path | None, seed: int = 0, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Live 30 fps input for `minutes` with injected faults; every segment must get exactly one label.

    Faults: 2 % of frames dropped at random, a 1.5 s camera gap, a backwards stamp jump of 5 s (a looping
    bag), a forward jump of 3 s, and kill -9 of optical_flow and of velocity (restarted by the launcher).
    """
    from rclpy.node import Node

    from carefulness_ros.ros.launcher import PIPELINE, GraphOptions, Launcher
    from carefulness_ros.ros.spin import spinning

    params = {"classifier": [("model", str(model))]} if model else {}
    launcher = Launcher(GraphOptions(nodes=PIPELINE, node_params=params), log=lambda s: None)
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

    from carefulness_ros.core.synth.session import SessionRenderer, plan_session, scenario_sessions
    from carefulness_ros.io.images import stamp_ns
    from carefulness_ros.ros import qos
    from carefulness_ros.ros.convert import to_time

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


LARGE_FRAMES_PROFILE = Path(__file__).resolve().parents[1] / "launch_scripts" / "fastdds_large_frames.xml"
TRANSPORT_SIZES = (230_400, 307_200, 614_400, 921_600)  # bgr8 320x240, half-float flow, float32 flow, bgr8 640x480


def transport(sizes: tuple[int, ...] = TRANSPORT_SIZES, count: int = 120, rate_hz: float = 15.0,
              log: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """One hop between two processes per message size, reliable and best effort, without and with the
    large-frames Fast DDS profile on the publishing side: delivered fraction and arrival − stamp."""
    rows = []
    for size in sizes:
        for reliable in (True, False):
            for profile in (None, LARGE_FRAMES_PROFILE):
                row = _hop(size, reliable, profile, count, rate_hz)
                log(f"{size:>8} B {'reliable' if reliable else 'best effort':<11} "
                    f"{'large-frames profile' if profile else 'Fast DDS defaults':<20} delivered "
                    f"{row['delivered']}/{count}, median {row['median_ms']:.2f} ms, p90 {row['p90_ms']:.2f} ms")
                rows.append(row)
    return rows


def _hop_qos(reliable: bool) -> Any:
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=30,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT)


def _hop(size: int, reliable: bool, profile: Path | None, count: int, rate_hz: float) -> dict[str, Any]:
    import subprocess

    from rclpy.node import Node
    from sensor_msgs.msg import Image

    from carefulness_ros.io.images import stamp_ns
    from carefulness_ros.ros.spin import spinning

    env = dict(os.environ)
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if profile is not None:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    ages: list[float] = []
    with spinning(lambda context: Node("carefulness_hop_sub", context=context), ["hop"]) as node:
        def on_msg(msg: Any) -> None:
            ages.append((node.get_clock().now().nanoseconds - stamp_ns(msg.header)) / 1e6)

        node.create_subscription(Image, "carefulness_bench/hop", on_msg, _hop_qos(reliable))
        try:
            peer = subprocess.run([sys.executable, "-m", "carefulness_ros.bench", "hop-publisher", str(size),
                                   "reliable" if reliable else "best_effort", str(count), str(rate_hz)],
                                  check=False, env=env, capture_output=True, text=True, timeout=120)
        except subprocess.TimeoutExpired:
            raise BenchError("the publishing process did not finish within 120 s") from None
        if peer.returncode != 0:
            last = (peer.stderr.strip().splitlines() or ["no message"])[-1]
            raise BenchError(f"the publishing process failed: {last}")
        time.sleep(0.5)  # the last messages in flight
    return {"bytes": size, "reliable": reliable, "profile": profile is not None, "sent": count,
            "delivered": len(ages), "median_ms": _pct(ages, 50), "p90_ms": _pct(ages, 90)}


def _hop_publisher(size: int, reliability: str, count: int, rate_hz: float) -> None:
    """The publishing side of one transport measurement (its own process, so it has its own DDS profile)."""
    from rclpy.node import Node
    from sensor_msgs.msg import Image

    from carefulness_ros.ros.convert import to_time
    from carefulness_ros.ros.spin import spinning

    with spinning(lambda context: Node("carefulness_hop_pub", context=context), ["hop"]) as node:
        pub = node.create_publisher(Image, "carefulness_bench/hop", _hop_qos(reliability == "reliable"))
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                raise SystemExit("no subscriber matched within 30 s")
            time.sleep(0.02)
        time.sleep(1.0)  # Fast DDS drops best-effort samples sent right after matching
        data = bytes(size)
        start = time.monotonic()
        for i in range(count):
            msg = Image(height=1, width=size, encoding="mono8", step=size)
            msg.data = data
            msg.header.stamp = to_time(node.get_clock().now().nanoseconds)
            pub.publish(msg)
            time.sleep(max(0.0, start + (i + 1) / rate_hz - time.monotonic()))
        time.sleep(0.5)


if __name__ == "__main__":  # the other end of `carefulness bench --transport`, started by _hop()
    if len(sys.argv) != 6 or sys.argv[1] != "hop-publisher" or sys.argv[3] not in ("reliable", "best_effort"):
        raise SystemExit("usage: python -m carefulness_ros.bench hop-publisher BYTES reliable|best_effort COUNT HZ")
    _hop_publisher(int(sys.argv[2]), sys.argv[3], int(sys.argv[4]), float(sys.argv[5]))
