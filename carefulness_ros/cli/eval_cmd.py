"""`carefulness evaluate`, `replay` and `record`."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from carefulness_ros.cli.args import (
    ANNOTATIONS_DEFAULT,
    add_list_option,
    add_path_list_option,
    positive_float,
    positive_int,
    refuse_csv_inputs,
)
from carefulness_ros.cli.front_end_args import add_front_end_arguments
from carefulness_ros.cli.output import add_json_option, write_json

RECORDED_TOPICS = ("carefulness/velocity", "carefulness/segments", "carefulness/labels", "carefulness/early_labels",
                   "ground_truth/movements")


def add_parsers(sub: Any) -> None:
    p = sub.add_parser(
        "evaluate", help="labels and the paper's metrics on bags (offline, or through the live graph)",
        description="By default runs the stage code directly on the bags' frames (no DDS, deterministic, "
        "parallel); --through-ros replays each bag through the live node graph. Ground truth comes from the "
        "bag's MovementAnnotation topic or --annotations CSV files (start_s,end_s,movement,label). Exit status 1 "
        "when a bag could not be read or was read only in part (the results say \"partial\": true), 130 on "
        "Ctrl-C (after printing what was computed).")
    p.add_argument("bags", nargs="+", type=Path, metavar="BAG", help="bags, or directories holding bags")
    add_path_list_option(p, "--annotations", metavar="CSV", help="a start_s,end_s,movement,label CSV per bag, in "
                         "the bags' order", default=ANNOTATIONS_DEFAULT)
    p.add_argument("--image-topic", default=None, help="image topic (default: the bag's only one)")
    p.add_argument("--model", type=Path, default=None,
                   help="model path prefix (default: the shipped model for --flow-method)")
    add_json_option(p, "results")
    p.add_argument("--report", type=Path, default=None, metavar="DIR",
                   help="write a Markdown report with figures into DIR (default: no report)")
    p.add_argument("--workers", type=positive_int, default=2,
                   help="processes for the offline run (default: %(default)s)")
    p.add_argument("--through-ros", action="store_true", help="replay through the multi-process node graph")
    p.add_argument("--rate", type=positive_float, default=1.0,
                   help="replay rate for --through-ros (default: %(default)s)")
    add_front_end_arguments(p, "the front end (the model's, or --front-end's); with --through-ros the file goes to "
                            "the nodes, as with 'run'", "to start from instead of the one the model was trained on "
                            "(default: the model's, from its card); offline only")
    p.add_argument("--no-cache", action="store_true", help="recompute optical flow even when cached")
    p.set_defaults(func=run_evaluate)

    p = sub.add_parser(
        "replay", help="publish a bag's messages on their topics (like ros2 bag play)",
        description="Publishes the bag's messages on their topics with the bag's timing (scaled by --rate); camera "
        "topics best effort, the others reliable. A damaged bag is played as far as it can be "
        "read; the summary says what was lost and the exit status is 1.")
    p.add_argument("bag", type=Path, metavar="BAG", help="bag directory (or file) to play")
    p.add_argument("--rate", type=positive_float, default=1.0,
                   help="playback speed, 2 = twice as fast (default: %(default)s)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    add_list_option(p, "--topics", metavar="TOPIC", help="only these topics", default="every topic of the bag")
    p.add_argument("--clock", action="store_true", help="also publish /clock with the bag's time")
    p.add_argument("--remap", action="append", default=[], metavar="FROM:=TO",
                   help="publish FROM on TO; repeat the option for more (default: none)")
    p.set_defaults(func=run_replay)

    p = sub.add_parser(
        "record", help="record the pipeline's topics into an MCAP bag (for Foxglove or re-evaluation)",
        description="Subscribes to the topics and writes every message into a new MCAP bag at OUT, until "
        "Ctrl-C or --duration; the bag can be opened in Foxglove, replayed, or evaluated.")
    p.add_argument("out", type=Path, metavar="OUT", help="bag directory to create")
    add_list_option(p, "--topics", metavar="TOPIC", help="topics to record, relative ones in the current namespace",
                    default=",".join(RECORDED_TOPICS))
    p.add_argument("--duration", type=positive_float, default=None,
                   help="stop after this many seconds (default: record until Ctrl-C)")
    p.set_defaults(func=run_record)


def run_evaluate(args: argparse.Namespace) -> int:
    from carefulness_ros.cli.annotate_cmd import report_unlabelled
    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.cli.front_end_args import resolve, warn_if_different
    from carefulness_ros.core.front_end import FrontEndConfig
    from carefulness_ros.eval.evaluate import BagRunner, evaluate_bags
    from carefulness_ros.eval.offline import BagOutcome
    from carefulness_ros.eval.table import format_table
    from carefulness_ros.io.extract import find_bags

    refuse_csv_inputs(args.bags)
    bags = find_bags(args.bags)
    if args.annotations and len(args.annotations) != len(bags):
        raise UserError(f"{len(args.annotations)} annotation files for {len(bags)} bags; give one per bag")
    for a in args.annotations or []:
        if not a.is_file():
            raise UserError(f"--annotations {a}: no such file")
    if args.through_ros and args.front_end not in (None, "default"):
        raise UserError("--through-ros runs the nodes with their own parameters (the default front end); evaluate "
                        f"--front-end {args.front_end} offline, or give the nodes a --params file")
    report_unlabelled("evaluate", args.annotations, bags)
    import torch

    from carefulness_ros.ml.infer import CarefulnessClassifier
    from carefulness_ros.ml.shipped import model_for

    torch.set_num_threads(1)
    # the file's flow method picks the shipped model as --flow-method does
    model = model_for(resolve(args, FrontEndConfig()).flow.method, args.model)
    classifier = CarefulnessClassifier(model)
    trained_on = classifier.model.front_end_config
    # offline: the model's configuration (or the named one), then the file; through ROS: the nodes' defaults, then
    # the file, as 'run' gives it to them
    config = resolve(args, FrontEndConfig() if args.through_ros else trained_on, "" if args.through_ros else None)
    warn_if_different("evaluate", classifier.name, trained_on, config)
    run_bag: BagRunner | None = None
    if args.through_ros:  # eval does not import ros: the live graph's runner is handed to it
        from carefulness_ros.ros.throughros import evaluate_through_ros

        def through_ros(bag: Path, csv: Path | None) -> BagOutcome:
            return evaluate_through_ros(bag, model, args.image_topic, csv, args.rate, flow_method=args.flow_method,
                                        params_file=args.params)

        run_bag = through_ros
    run = evaluate_bags(bags, classifier, config, args.image_topic, args.annotations, args.workers, run_bag,
                        args.params)
    if run.interrupted:
        print("carefulness evaluate: interrupted; reporting what was computed so far", file=sys.stderr)
    for o in run.outcomes:
        if o.error:
            print(f"carefulness evaluate: {o.error}", file=sys.stderr)
        elif o.partial:
            print(f"carefulness evaluate: partly read: {o.summary}", file=sys.stderr)
        elif o.notes:
            print(f"carefulness evaluate: {o.path}: {'; '.join(o.notes)}", file=sys.stderr)
    print(format_table(run.results))
    if args.json and (wrote := write_json(args.json, run.results)):
        print(wrote + (" (partial)" if run.incomplete else ""))
    if args.report:
        from carefulness_ros.eval.report import write_report

        print(f"wrote {write_report(run.results, run.done, args.report)}")
    if run.interrupted:
        return 130
    return 1 if run.incomplete else 0


def _spin_until(node: Any, executor: Any, done: Any, duration: float | None) -> None:
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        waited = 0.0
        while not stop.wait(0.1):
            waited += 0.1
            if (done is not None and done()) or (duration is not None and waited >= duration):
                break
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        executor.shutdown()
        spinner.join(timeout=2)


def run_replay(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.ros.replay import BagPlayer

    remap = {}
    for item in args.remap:
        if ":=" not in item:
            raise UserError(f"--remap {item!r} must look like FROM:=TO")
        src, dst = item.split(":=", 1)
        remap[src] = dst
    rclpy.init(args=["replay"])
    try:
        player = BagPlayer(args.bag, args.topics, args.rate, args.loop, args.clock, remap)
    except Exception:
        rclpy.try_shutdown()
        raise
    executor = SingleThreadedExecutor()
    executor.add_node(player)
    print(f"playing {args.bag} ({player.report.expected} messages on {player.report.topic}) at {args.rate}x"
          + (" in a loop" if args.loop else ""), flush=True)
    player.start()
    try:
        _spin_until(player, executor, player.finished.is_set, None)
    finally:
        player.close()
        player.destroy_node()
        rclpy.try_shutdown()
    print(player.report.summary())
    return 1 if player.report.partial else 0  # a damaged bag, as evaluate: what was played, and exit 1


def run_record(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from carefulness_ros.ros.replay import Recorder

    topics = args.topics or list(RECORDED_TOPICS)
    rclpy.init(args=["record"])
    try:
        recorder = Recorder(args.out, topics)
    except Exception:
        rclpy.try_shutdown()
        raise
    executor = SingleThreadedExecutor()
    executor.add_node(recorder)
    print(f"recording {', '.join(topics)} into {args.out} (Ctrl-C to stop)", flush=True)
    try:
        _spin_until(recorder, executor, None, args.duration)
    finally:
        recorder.close()
        recorder.destroy_node()
        rclpy.try_shutdown()
    print("recorded " + ", ".join(f"{k}: {v}" for k, v in recorder.counts.items()) if recorder.counts
          else "recorded nothing (no requested topic was published)")
    return 0
