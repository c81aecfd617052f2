"""`carefulness bench`: the performance measurements of docs/benchmarks.md."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from carefulness_ros.cli.args import (
    add_list_option,
    add_path_list_option,
    add_research_parser,
    non_negative_float,
    positive_float,
    positive_int,
)
from carefulness_ros.cli.errors import UserError
from carefulness_ros.cli.front_end_args import PARAMS_HELP
from carefulness_ros.cli.output import add_json_option, write_json

if TYPE_CHECKING:
    from carefulness_ros.core.front_end import FrontEndConfig


def add_parser(sub: Any) -> None:
    p = add_research_parser(
        sub, "bench", "latency, load, throughput, readiness, inference of the graph",
        "Runs the performance measurements of docs/benchmarks.md and prints one table. Runs DDS on localhost in "
        "the current ROS_DOMAIN_ID.")
    p.add_argument("--runs", type=positive_int, default=3, help="latency runs (default: %(default)s)")
    p.add_argument("--seconds", type=positive_float, default=90.0,
                   help="length of each latency run (default: %(default)s)")
    p.add_argument("--load-minutes", type=non_negative_float, default=10.0,
                   help="live-load run length; 0 skips it (default: %(default)s)")
    add_path_list_option(p, "--bags", metavar="BAG", help="a bag (or directory of bags) for the offline throughput "
                         "measure", default="none, no offline measure")
    p.add_argument("--workers", type=positive_int, default=2,
                   help="processes for the offline throughput measure (default: %(default)s)")
    p.add_argument("--model", type=Path, default=None,
                   help="model path prefix for the classifier (default: the shipped Farneback model)")
    add_json_option(p, "results")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help=PARAMS_HELP.format(base="the nodes' defaults") + "; the file goes to the graph's nodes as "
                   "'run' gives it (with --compare-front-ends: over each named front end) and is the offline "
                   "throughput's front end")
    p.add_argument("--soak-minutes", type=non_negative_float, default=0.0,
                   help="instead of the measures: a soak run with injected faults (dropped frames, a camera gap, "
                   "stamp jumps, two killed nodes), checking that every segment gets exactly one label; 0 is no "
                   "soak run (default: %(default)s)")
    add_list_option(p, "--compare-front-ends", metavar="NAME[:FILE]",
                    help="instead of the measures: latency (--runs x --seconds) and CPU (--load-minutes) of these "
                    "named front ends (e.g. paper,default), interleaved in one run, with the ratio to the first; "
                    "NAME:FILE puts that parameter file over the named front end instead of --params (e.g. "
                    "default:before.yaml,default, to measure a parameter change)", default="none")
    p.add_argument("--transport", action="store_true",
                   help="instead of the measures: one DDS hop per message size (camera frames, flow fields), "
                   "reliable and best effort, with Fast DDS defaults and with launch_scripts/"
                   "fastdds_large_frames.xml on the publishing side")
    p.set_defaults(func=run_bench_cmd)


def run_bench_cmd(args: argparse.Namespace) -> int:
    from carefulness_ros.benchmark.errors import BenchError

    try:
        return _bench(args)
    except BenchError as err:
        raise UserError(f"the benchmark could not measure: {err}") from None


def _read_params(path: Path | None) -> FrontEndConfig:
    """The nodes' defaults with the file over them, as the graph's nodes read it; a file they would refuse is a
    usage error (exit 2), found before any run."""
    from carefulness_ros.cli.errors import UsageError
    from carefulness_ros.core.front_end import FrontEndConfig
    from carefulness_ros.io.params_file import ParamsFileError, resolve_front_end

    try:
        return resolve_front_end(FrontEndConfig(), path, None, "")
    except ParamsFileError as err:
        raise UsageError(f"--params {err}") from None


def _bench(args: argparse.Namespace) -> int:
    from carefulness_ros.benchmark.report import format_bench, run_bench
    from carefulness_ros.io.extract import find_bags

    config = _read_params(args.params)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if args.soak_minutes > 0:
        from carefulness_ros.benchmark.graph import soak

        result = soak(args.soak_minutes, args.model, log=lambda s: print(s, flush=True), params_file=args.params)
        _write(args.json, result)
        ok = result["segments_without_label"] == result["labels_without_segment"] == 0 and \
            result["segments_with_several_labels"] == 0
        return 0 if ok else 1
    if args.compare_front_ends:
        from carefulness_ros.benchmark.front_ends import compare_front_ends, format_comparison, split_entry
        from carefulness_ros.core.front_end import PRESETS

        for name, file in (split_entry(e) for e in args.compare_front_ends):
            if name not in PRESETS:
                raise UserError(f"unknown front end {name!r}; use {', '.join(PRESETS)}")
            if file is not None:
                _read_params(file)
        result = compare_front_ends(args.compare_front_ends, args.runs, args.seconds, args.load_minutes,
                                    args.model, log=lambda s: print(s, file=sys.stderr, flush=True),
                                    params_file=args.params)
        print(format_comparison(result))
        _write(args.json, result)
        return 0
    if args.transport:
        from carefulness_ros.benchmark.transport import measure_transport

        rows = measure_transport(log=lambda s: print(s, flush=True))
        _write(args.json, rows)
        return 0
    bags = find_bags(args.bags) if args.bags else []
    results = run_bench(args.runs, args.seconds, args.load_minutes, bags, args.workers, args.model, None,
                        log=lambda s: print(s, file=sys.stderr, flush=True), params_file=args.params, config=config)
    print(format_bench(results))
    _write(args.json, results)
    return 0


def _write(path: Path | None, data: Any) -> None:
    if path is not None and (wrote := write_json(path, data)):
        print(wrote)
