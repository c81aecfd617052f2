"""`carefulness evaluate`, `replay` and `record`."""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from carefulness_ros.cli.front_end_args import add_params_argument


def add_parsers(sub: Any) -> None:
    from carefulness_ros.core.pipeline import FRONT_ENDS

    p = sub.add_parser(
        "evaluate", help="labels and the paper's metrics on bags (offline, or through the live graph)",
        description="By default runs the stage code directly on the bags' frames (no DDS, deterministic, "
        "parallel); --through-ros replays each bag through the live node graph. Ground truth comes from the "
        "bag's MovementAnnotation topic or --annotations CSV files (start_s,end_s,movement,label).")
    p.add_argument("bags", nargs="+", type=Path, metavar="BAG", help="bags, or directories holding bags")
    p.add_argument("--annotations", nargs="+", type=Path, default=None, metavar="CSV", help="one CSV per bag")
    p.add_argument("--image-topic", default=None, help="image topic (default: the bag's only one)")
    p.add_argument("--model", type=Path, default=None,
                   help="model path prefix (default: the shipped model for --flow-method)")
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the results as JSON")
    p.add_argument("--report", type=Path, default=None, metavar="DIR", help="write a Markdown report with figures")
    p.add_argument("--workers", type=int, default=2, help="processes for the offline run (default 2)")
    p.add_argument("--through-ros", action="store_true", help="replay through the multi-process node graph")
    p.add_argument("--rate", type=float, default=1.0, help="replay rate for --through-ros (default 1)")
    p.add_argument("--front-end", choices=FRONT_ENDS, default=None,
                   help="named front-end configuration to start from (default: the whole configuration the model "
                   "was trained on, from its card); --params overrides it; offline only, --through-ros runs the "
                   "nodes with their own parameters")
    add_params_argument(p, "override the front end (the model's, or --front-end's); with --through-ros the file "
                        "goes to the nodes, as with 'run'")
    p.add_argument("--flow-method", choices=("farneback", "dis"), default=None,
                   help="optical flow to compute (default: the model's, or the --params file's); it also picks the "
                   "shipped model when --model is not given")
    p.add_argument("--no-cache", action="store_true", help="recompute optical flow even when cached")
    p.set_defaults(func=run_evaluate)

    p = sub.add_parser("replay", help="publish a bag's messages on their topics (like ros2 bag play)")
    p.add_argument("bag", type=Path, help="bag directory (or file) to play")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed, 2 = twice as fast (default 1)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    p.add_argument("--topics", nargs="+", default=None, help="only these topics")
    p.add_argument("--clock", action="store_true", help="also publish /clock with the bag's time")
    p.add_argument("--remap", action="append", default=[], metavar="FROM:=TO", help="publish FROM on TO")
    p.set_defaults(func=run_replay)

    p = sub.add_parser("record", help="record the pipeline's topics into an MCAP bag (for Foxglove or re-evaluation)")
    p.add_argument("out", type=Path, help="bag directory to create")
    topics = ["carefulness/velocity", "carefulness/segments", "carefulness/labels", "carefulness/early_labels",
              "ground_truth/movements"]
    p.add_argument("--topics", nargs="+", metavar="TOPIC", default=topics,
                   help=f"topics to record, relative ones in the current namespace (default: {' '.join(topics)})")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.set_defaults(func=run_record)


def _finite(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj


def run_evaluate(args: argparse.Namespace) -> int:
    from carefulness_ros.cli.annotate_cmd import report_unlabelled
    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.cli.front_end_args import read_params, warn_if_different, with_flow_method
    from carefulness_ros.core.pipeline import PipelineConfig, front_end
    from carefulness_ros.eval.offline import BagOutcome, evaluate_offline, provisional_json
    from carefulness_ros.eval.results import build_results, score_bag
    from carefulness_ros.eval.table import format_table
    from carefulness_ros.io.errors import BagError
    from carefulness_ros.io.extract import find_bags
    from carefulness_ros.io.params_file import config_to_dict

    if args.workers < 1:
        raise UserError("--workers must be at least 1")
    if not args.rate > 0:
        raise UserError("--rate must be positive")
    bags = find_bags(args.bags)
    if args.annotations and len(args.annotations) != len(bags):
        raise UserError(f"{len(args.annotations)} annotation files for {len(bags)} bags; give one per bag")
    for a in args.annotations or []:
        if not a.is_file():
            raise UserError(f"--annotations {a}: no such file")
    report_unlabelled("evaluate", args.annotations, bags)
    import torch

    from carefulness_ros.ml.infer import CarefulnessClassifier
    from carefulness_ros.ml.shipped import model_for

    torch.set_num_threads(1)
    # the file's flow method picks the shipped model as --flow-method does
    method = args.flow_method or (read_params(args.params, PipelineConfig()).flow.method if args.params else None)
    model = model_for(method, args.model)
    classifier = CarefulnessClassifier(model)
    trained_on = classifier.model.front_end_config
    if args.through_ros and args.front_end not in (None, "default"):
        raise UserError("--through-ros runs the nodes with their own parameters (the default front end); evaluate "
                        f"--front-end {args.front_end} offline, or give the nodes a --params file")
    # offline: the model's configuration (or the named one), then the file; through ROS: the nodes' defaults, then
    # the file, as 'run' gives it to them
    if args.through_ros:
        base = PipelineConfig()
    else:
        base = front_end(args.front_end, trained_on.flow.method) if args.front_end else trained_on
    config = with_flow_method(read_params(args.params, base, "" if args.through_ros else None), args.flow_method)
    warn_if_different("evaluate", classifier.name, trained_on, config)
    interrupted = False
    outcomes: list[BagOutcome] = []
    try:
        if args.through_ros:
            from carefulness_ros.eval.throughros import evaluate_through_ros

            for i, bag in enumerate(bags):
                try:
                    outcomes.append(evaluate_through_ros(bag, model, args.image_topic,
                                                         args.annotations[i] if args.annotations else None,
                                                         args.rate, flow_method=args.flow_method,
                                                         params_file=args.params))
                except BagError as err:
                    outcomes.append(BagOutcome(bag, error=str(err), partial=True))
        else:
            outcomes = evaluate_offline(bags, classifier, config, args.image_topic, args.annotations, args.workers)
    except KeyboardInterrupt as stop:
        interrupted = True
        outcomes = list(getattr(stop, "partial", outcomes))
        print("carefulness evaluate: interrupted; reporting what was computed so far", file=sys.stderr)
    done = [o for o in outcomes if not o.error]
    annotated = any(o.annotations for o in done)
    per_bag = [score_bag(o.segments, o.annotations, o.origin_ns) for o in done]
    results = build_results(per_bag, annotated)
    results["provisional"] = provisional_json(done)  # what carefulness/early_labels carries (issue 17)
    results["model"] = {"name": classifier.name, "sha256": classifier.model.sha256}
    results["front_end"] = {"config": config_to_dict(config), "params_file": str(args.params) if args.params else None}
    results["mode"] = "through-ros" if args.through_ros else "offline"
    results["bags"] = [{"path": str(o.path), "error": o.error or None, "read": o.summary or None,
                        "partial": o.partial} for o in outcomes]
    results["partial"] = interrupted or any(o.partial for o in outcomes) or len(outcomes) < len(bags)
    for o in outcomes:
        if o.error:
            print(f"carefulness evaluate: {o.error}", file=sys.stderr)
        elif o.partial:
            print(f"carefulness evaluate: partly read: {o.summary}", file=sys.stderr)
        elif o.notes:
            print(f"carefulness evaluate: {o.path}: {'; '.join(o.notes)}", file=sys.stderr)
    print(format_table(results))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(_finite(results), indent=2) + "\n")
        print(f"wrote {args.json}" + (" (partial)" if results["partial"] else ""))
    if args.report:
        from carefulness_ros.eval.report import write_report

        print(f"wrote {write_report(results, done, args.report)}")
    if interrupted:
        return 130
    return 1 if any(o.error for o in outcomes) or any(o.partial for o in outcomes) else 0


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

    if not args.rate > 0:
        raise UserError("--rate must be positive")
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

    rclpy.init(args=["record"])
    try:
        recorder = Recorder(args.out, args.topics)
    except Exception:
        rclpy.try_shutdown()
        raise
    executor = SingleThreadedExecutor()
    executor.add_node(recorder)
    print(f"recording {', '.join(args.topics)} into {args.out} (Ctrl-C to stop)", flush=True)
    try:
        _spin_until(recorder, executor, None, args.duration)
    finally:
        recorder.close()
        recorder.destroy_node()
        rclpy.try_shutdown()
    print("recorded " + ", ".join(f"{k}: {v}" for k, v in recorder.counts.items()) if recorder.counts
          else "recorded nothing (no requested topic was published)")
    return 0
