"""`carefulness bench`: the performance measurements of the README's BENCHMARKS section."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from carefulness_ros.cli.errors import UserError
from carefulness_ros.cli.front_end_args import add_params_argument


def add_parser(sub: Any) -> None:
    p = sub.add_parser("bench", help="measure latency, live load, offline throughput, readiness and inference",
                       description="Runs the performance measurements of the README's BENCHMARKS section and "
                       "prints one table. Runs DDS on localhost in the current ROS_DOMAIN_ID.")
    p.add_argument("--runs", type=int, default=3, help="latency runs (default 3)")
    p.add_argument("--seconds", type=float, default=90.0, help="length of each latency run (default 90)")
    p.add_argument("--load-minutes", type=float, default=10.0, help="live-load run length; 0 skips it")
    p.add_argument("--bags", nargs="*", type=Path, default=[], help="bags for the offline throughput measure")
    p.add_argument("--workers", type=int, default=2, help="processes for the offline throughput measure (default 2)")
    p.add_argument("--model", type=Path, default=None,
                   help="model path prefix for the classifier (default: the shipped Farneback model)")
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="also write the results as JSON")
    add_params_argument(p, "are given to the graph's nodes as 'run' gives them (with --compare-front-ends: over "
                        "each named front end), and are the offline throughput's front end")
    p.add_argument("--soak-minutes", type=float, default=0.0,
                   help="instead of the measures: a soak run with injected faults (dropped frames, a camera gap, "
                   "stamp jumps, two killed nodes), checking that every segment gets exactly one label")
    p.add_argument("--compare-front-ends", nargs="+", default=None, metavar="NAME[:FILE]",
                   help="instead of the measures: latency (--runs x --seconds) and CPU (--load-minutes) of these "
                   "named front ends (e.g. paper default), interleaved in one run, with the ratio to the first; "
                   "NAME:FILE puts that parameter file over the named front end instead of --params (e.g. "
                   "default:before.yaml default, to measure a parameter change)")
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


def _bench(args: argparse.Namespace) -> int:
    from carefulness_ros.benchmark.report import format_bench, run_bench
    from carefulness_ros.cli.front_end_args import read_params
    from carefulness_ros.core.pipeline import PipelineConfig
    from carefulness_ros.io.extract import find_bags

    if args.runs < 1 or args.seconds <= 0:
        raise UserError("--runs must be at least 1 and --seconds positive")
    config = read_params(args.params, PipelineConfig(), "")  # a file the nodes would refuse: exit 2, before any run
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if args.soak_minutes > 0:
        from carefulness_ros.benchmark.graph import soak

        result = soak(args.soak_minutes, args.model, log=lambda s: print(s, flush=True), params_file=args.params)
        if args.json:
            args.json.write_text(json.dumps(result, indent=2) + "\n")
        ok = result["segments_without_label"] == result["labels_without_segment"] == 0 and \
            result["segments_with_several_labels"] == 0
        return 0 if ok else 1
    if args.compare_front_ends:
        from carefulness_ros.benchmark.front_ends import compare_front_ends, format_comparison, split_entry
        from carefulness_ros.core.pipeline import FRONT_ENDS

        for name, file in (split_entry(e) for e in args.compare_front_ends):
            if name not in FRONT_ENDS:
                raise UserError(f"unknown front end {name!r}; use {', '.join(FRONT_ENDS)}")
            if file is not None:  # a file the nodes would refuse: exit 2, before any run
                read_params(file, PipelineConfig(), "")
        result = compare_front_ends(args.compare_front_ends, args.runs, args.seconds, args.load_minutes,
                                    args.model, log=lambda s: print(s, file=sys.stderr, flush=True),
                                    params_file=args.params)
        if args.json:
            args.json.write_text(json.dumps(result, indent=2) + "\n")
        print(format_comparison(result))
        return 0
    if args.transport:
        from carefulness_ros.benchmark.transport import measure_transport

        rows = measure_transport(log=lambda s: print(s, flush=True))
        if args.json:
            args.json.write_text(json.dumps(rows, indent=2) + "\n")
        return 0
    bags = find_bags(args.bags) if args.bags else []
    results = run_bench(args.runs, args.seconds, args.load_minutes, bags, args.workers, args.model, args.json,
                        log=lambda s: print(s, file=sys.stderr, flush=True), params_file=args.params, config=config)
    print(format_bench(results))
    return 0
