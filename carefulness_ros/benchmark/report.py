"""`carefulness bench`'s measures run in order, their results (the JSON) and the table printed from them."""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from carefulness_ros.benchmark.graph import live_run, lost_samples
from carefulness_ros.benchmark.offline import inference_ms, offline_throughput
from carefulness_ros.benchmark.stats import median_or_none, percentile

if TYPE_CHECKING:
    from carefulness_ros.core.front_end import FrontEndConfig


def run_bench(runs: int, seconds: float, load_minutes: float, bags: list[Path], workers: int,
              model: Path | None, out_json: Path | None, log: Callable[[str], None] = print,
              params_file: Path | None = None, config: FrontEndConfig | None = None) -> dict[str, Any]:
    """`params_file` goes to the live graph's nodes; `config` (what the file makes of the defaults) is the
    offline stages' front end, measured with each flow method."""
    results: dict[str, Any] = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]}}
    method = config.flow.method if config is not None else "farneback"
    log(f"latency: {runs} runs of {seconds:.0f} s of the live 30 fps graph ...")
    live = [live_run(seconds, model, method, params_file=params_file) for _ in range(runs)]
    medians = [statistics.median(r.latencies_ms) for r in live if r.latencies_ms]
    p99s = [percentile(r.latencies_ms, 99) for r in live if r.latencies_ms]
    results["latency_ms"] = {"median_of_runs": median_or_none(medians),
                             "run_medians": medians, "p99_of_runs": median_or_none(p99s),
                             "run_p99": p99s, "labels": [len(r.latencies_ms) for r in live],
                             # where it goes: arrival of every V(t) sample and of every segment, same runs
                             "velocity_median": median_or_none([x for r in live for x in r.velocity_latency_ms]),
                             "segment_median": median_or_none([x for r in live for x in r.segment_latency_ms])}
    results["graph_ready_s"] = {"median": statistics.median([r.ready_s for r in live]),
                                "runs": [r.ready_s for r in live]}
    if load_minutes > 0:
        log(f"live load: {load_minutes:.0f} min at 30 fps ...")
        load = live_run(load_minutes * 60, model, method, params_file=params_file)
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
        results["offline"] = {"farneback": offline_throughput(bags, workers, "farneback", config),
                              "dis": offline_throughput(bags, workers, "dis", config)}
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
