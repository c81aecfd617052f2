"""Two named front ends measured in the same run, interleaved, so the machine's hour affects both alike."""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from carefulness_ros.benchmark.graph import live_run
from carefulness_ros.benchmark.stats import median_or_none
from carefulness_ros.core.front_end import node_parameters, preset
from carefulness_ros.ros.graph import OPTICAL_FLOW


def front_end_params(name: str, params_file: Path | None = None) -> dict[str, list[tuple[str, str]]]:
    """The node parameters that turn the default graph into the named front end (with `params_file` over it, the
    file's parameters winning; the file itself goes to the nodes too)."""
    from carefulness_ros.io.params_file import resolve_front_end

    return node_parameters(resolve_front_end(preset(name), params_file, None, ""))


def split_entry(entry: str, params_file: Path | None = None) -> tuple[str, Path | None]:
    """An entry of --compare-front-ends: NAME (with `params_file`) or NAME:FILE (with FILE instead)."""
    name, _, own = entry.partition(":")
    return name, Path(own) if own else params_file


def compare_front_ends(names: Sequence[str], runs: int, seconds: float, load_minutes: float, model: Path | None,
                       log: Callable[[str], None] = print, params_file: Path | None = None) -> dict[str, Any]:
    """Latency runs and one load run per front end, alternating between them (each with `params_file` over it,
    or with its own: an entry NAME:FILE)."""
    entries = {name: split_entry(name, params_file) for name in names}
    files = {name: file for name, (_, file) in entries.items()}
    params = {name: front_end_params(front_end, files[name]) for name, (front_end, _) in entries.items()}
    method = {name: dict(params[name].get(OPTICAL_FLOW, [])).get("flow.method", "farneback") for name in names}
    out: dict[str, Any] = {name: {"run_medians": [], "end_run_medians": [], "cpu_of_one_core_pipeline": None,
                                  "cpu_by_node": {}} for name in names}
    for i in range(runs):
        for name in names:
            log(f"latency run {i + 1}/{runs}, front end {name}: {seconds:.0f} s ...")
            r = live_run(seconds, model, method[name], node_params=params[name], params_file=files[name])
            if r.latencies_ms:
                out[name]["run_medians"].append(statistics.median(r.latencies_ms))
                out[name]["end_run_medians"].append(statistics.median(r.end_latencies_ms))
            if load_minutes <= 0:
                _keep_cpu(out[name], r, seconds)
    if load_minutes > 0:
        for name in names:
            log(f"load run, front end {name}: {load_minutes:.1f} min ...")
            _keep_cpu(out[name], live_run(load_minutes * 60, model, method[name], node_params=params[name],
                                          params_file=files[name]), load_minutes * 60)
    for name in names:
        out[name]["latency_median_ms"] = median_or_none(out[name]["run_medians"])
        out[name]["end_latency_median_ms"] = median_or_none(out[name]["end_run_medians"])
    return out


def _keep_cpu(into: dict[str, Any], run: Any, seconds: float) -> None:
    into["cpu_of_one_core_pipeline"] = run.cpu_fraction
    into["cpu_by_node"] = run.cpu_by_node
    into["seconds"] = seconds


def format_comparison(result: dict[str, Any]) -> str:
    """One line per front end: latency from the releasing frame, from the movement's end, and CPU."""
    names = list(result)
    base = result[names[0]]
    lines = ["front end   latency median [ms] (runs)   from the movement's end [ms]   CPU of one core, pipeline "
             "(by node)"]
    for name in names:
        r = result[name]
        lat, cpu = r["latency_median_ms"], r["cpu_of_one_core_pipeline"]
        end = r.get("end_latency_median_ms")
        ratio = ""
        if name != names[0] and lat and base["latency_median_ms"]:
            ratio = f"  x{lat / base['latency_median_ms']:.2f}, {lat - base['latency_median_ms']:+.1f} ms"
        end_text = "-" if end is None else f"{end:.1f}"
        if name != names[0] and end and base.get("end_latency_median_ms"):
            end_text += f" ({end - base['end_latency_median_ms']:+.1f} ms)"
        runs = ", ".join(f"{x:.1f}" for x in r["run_medians"])
        cpu_text = "-" if cpu is None else f"{100 * cpu:.0f}%"
        if cpu is not None and name != names[0] and base["cpu_of_one_core_pipeline"]:
            cpu_text += f" (x{cpu / base['cpu_of_one_core_pipeline']:.2f})"
        nodes = ", ".join(f"{k} {100 * v:.0f}%" for k, v in r["cpu_by_node"].items())
        lines.append(f"{name:<10}  {('-' if lat is None else f'{lat:.1f}')} ({runs}){ratio}   {end_text}   "
                     f"{cpu_text} ({nodes})")
    return "\n".join(lines)
