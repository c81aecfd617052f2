"""`carefulness frontend`: score the front end (flow -> region -> V(t) -> segments) against ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from carefulness_ros.cli.args import add_research_parser, positive_int
from carefulness_ros.cli.front_end_args import add_front_end_arguments, resolve
from carefulness_ros.cli.output import add_json_option, write_json


def add_parser(sub: Any) -> None:
    p = add_research_parser(
        sub, "frontend", "score the front end against annotations and true hand speed",
        "Runs flow -> moving region -> V(t) -> segmentation over annotated bags and reports "
        "transports detected, split and merged, false segments per 10 minutes of rest, start and end errors, "
        "V(t) against the hand's true image speed, the careful/not-careful duration ratio and how separable "
        "C and NC stay, beside the ideal front end (the true image speed from NAME.truth.csv, written by "
        "carefulness synth/dataset, cut at the same tau). No model is involved.")
    p.add_argument("bags", nargs="+", type=Path, metavar="BAG", help="annotated bags, or directories holding bags")
    add_front_end_arguments(p, "the named front end's", "to score (default: default)")
    add_json_option(p, "figures")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG",
                   help="write V(t) beside the true image speed for a few transports (default: no plot)")
    p.add_argument("--workers", type=positive_int, default=2, help="processes (default: %(default)s)")
    p.add_argument("--no-cache", action="store_true", help="recompute optical flow even when cached")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.core.front_end import FrontEndConfig
    from carefulness_ros.eval.frontend import format_summary, plot_transports, score_bags, summarize
    from carefulness_ros.io.errors import BagError
    from carefulness_ros.io.extract import find_bags

    try:
        bags = find_bags(args.bags)
    except BagError as err:
        raise UserError(str(err)) from err
    config = resolve(args, FrontEndConfig())
    scores, problems = score_bags(bags, config, workers=args.workers)
    for line in problems:
        print(f"skipped: {line}")
    if not scores:
        raise UserError("no bag could be scored; see the lines above")
    if not any(s.annotated for s in scores):
        raise UserError("the bags carry no ground truth (a MovementAnnotation topic, or NAME.csv beside the bag; "
                        "an empty one for a recording in which nobody moves), so there is nothing to score against")
    summary = summarize(scores, config)
    name = args.front_end or "default"
    summary["front_end_name"] = name
    if args.params is not None:
        summary["params_file"] = str(args.params)
    # the table's column names what was scored: the named front end and, with --params, the file over it
    print(format_summary(summary, name + (f" + {args.params.name}" if args.params is not None else "")))
    if "speed_vs_truth" in summary:
        a = summary["speed_vs_truth"]
        print(f"V(t) vs true image speed: r = {_fmt(a['moving_r'])} while moving, median ratio "
              f"{_fmt(a['moving_ratio_median'])}; at rest median {_fmt(a['rest_median'])} px/s, above tau "
              f"{_fmt(a['rest_above_tau'], pct=True)} of samples")
    if args.json is not None and (wrote := write_json(args.json, summary)):
        print(wrote)
    if args.plot is not None and plot_transports(scores, args.plot) is not None:
        print(f"wrote {args.plot}")
    return 1 if problems else 0


def _fmt(value: float | None, pct: bool = False) -> str:
    if value is None:
        return "–"
    return f"{100 * value:.1f} %" if pct else f"{value:.2f}"
