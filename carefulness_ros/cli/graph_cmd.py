"""`carefulness run`, `demo` and `echo`: the live node graph and what is printed from it."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from carefulness_ros.cli.args import LIST_RULE, comma_list, positive_float
from carefulness_ros.cli.front_end_args import add_front_end_arguments
from carefulness_ros.ros.graph import ALL_NODES
from carefulness_ros.synth.scene import SCENARIOS


def _graph_arguments(p: argparse.ArgumentParser) -> None:
    add_front_end_arguments(p, "the nodes' defaults (or --front-end's); the file is given to every node, checked "
                            "first, and its front end compared with the model's",
                            "the nodes run (default: default, the nodes' own parameter defaults)")
    p.add_argument("--namespace", default="", help="namespace of all nodes and topics, e.g. /robot1 (default: the "
                   "root namespace)")
    p.add_argument("--remap", action="append", default=[], metavar="FROM:=TO",
                   help="extra topic remapping; repeat the option for more (default: none)")
    p.add_argument("--single-process", action="store_true", help="compose all nodes in one process")
    p.add_argument("--model", type=Path, default=None,
                   help="model path prefix (default: the shipped model for the flow method)")


def add_parsers(sub: Any) -> None:
    p = sub.add_parser("run", help="start the node graph on a live camera topic",
                       description="Start carefulness_optical_flow, carefulness_velocity, carefulness_segmentation "
                       "and carefulness_classifier as separate processes (restarted if they die); labels appear on "
                       "carefulness/labels. launch_scripts/carefulness.launch.py starts the same graph.")
    p.add_argument("--image-topic", default="camera/image_raw",
                   help="the camera's base topic (sensor_msgs/Image; with --image-transport compressed, "
                   "<base>/compressed is read) (default: %(default)s)")
    p.add_argument("--image-transport", choices=("raw", "compressed"), default="raw",
                   help="which transport of the base topic to read (default: %(default)s)")
    p.add_argument("--camera-reliability", choices=("best_effort", "reliable"), default="best_effort",
                   help="QoS reliability of the camera subscription; reliable for a driver that publishes "
                   "reliable frames only (default: %(default)s)")
    p.add_argument("--source", choices=("none", "synthetic", "bag"), default="none",
                   help="also start a carefulness_camera_source node (default: none, use your camera)")
    p.add_argument("--bag", type=Path, default=None, help="bag for --source bag (default: none)")
    p.add_argument("--nodes", action="extend", type=comma_list(choices=ALL_NODES), default=None, metavar="NODE",
                   help="start only these nodes, e.g. carefulness_optical_flow on the robot and the others on a "
                   f"workstation (docs/two_hosts.md); {LIST_RULE} (default: the pipeline, and the camera source "
                   "with --source)")
    p.add_argument("--duration", type=positive_float, default=None,
                   help="stop after this many seconds (default: run until Ctrl-C)")
    _graph_arguments(p)
    p.set_defaults(func=run_live)

    p = sub.add_parser("demo", help="the synthetic iCub-eye stream through the whole graph, labels vs truth",
                       description="Starts carefulness_camera_source (synthetic) and the pipeline as separate "
                       "processes, "
                       "prints every label beside the ground truth, then a summary.")
    p.add_argument("--duration", type=positive_float, default=None, help="seconds to run (default: until Ctrl-C)")
    p.add_argument("--scenario", choices=SCENARIOS, default="shelves",
                   help="the paper's set-up the synthetic camera shows (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the synthetic subjects (default: %(default)s)")
    _graph_arguments(p)
    p.set_defaults(func=run_demo)

    p = sub.add_parser("echo", help="print labels as they arrive: final, provisional and cancelled ones",
                       description="Subscribes to carefulness/labels and carefulness/early_labels and prints one "
                       "line per label: its time, C or NC, p_careful, the movement's duration and the latency; "
                       "provisional labels while a movement is under way, and cancelled series.")
    p.add_argument("--namespace", default="", help="namespace of the graph (default: the root namespace)")
    p.add_argument("--duration", type=positive_float, default=None,
                   help="stop after this many seconds (default: run until Ctrl-C)")
    p.set_defaults(func=run_echo)


def _options(args: argparse.Namespace, nodes: tuple[str, ...], extra_remaps: list[tuple[str, str]],
             node_params: dict[str, list[tuple[str, str]]]) -> Any:
    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.cli.front_end_args import resolve
    from carefulness_ros.core.front_end import FrontEndConfig
    from carefulness_ros.core.front_end import node_parameters as front_end_parameters
    from carefulness_ros.io.params_file import node_parameters
    from carefulness_ros.ml.shipped import DEFAULT_MODEL, model_for
    from carefulness_ros.ros.graph import CLASSIFIER, OPTICAL_FLOW
    from carefulness_ros.ros.launcher import GraphOptions

    remaps = list(extra_remaps)
    for item in args.remap:
        if ":=" not in item:
            raise UserError(f"--remap {item!r} must look like FROM:=TO")
        src, dst = item.split(":=", 1)
        remaps.append((src, dst))
    ns = args.namespace
    if ns and not ns.startswith("/"):
        ns = "/" + ns
    config = resolve(args, FrontEndConfig(), ns)
    if args.front_end not in (None, "default"):  # the nodes start from their defaults: -p gives them the rest
        for node, items in front_end_parameters(config).items():
            node_params.setdefault(node, []).extend(items)
    from_file = node_parameters(args.params, ns) if args.params else {}
    model = args.model
    if model is None and "model" in from_file.get(CLASSIFIER, {}):
        model = Path(from_file[CLASSIFIER]["model"])
    if args.model is not None or args.flow_method or (model is None and config.flow.method != "farneback"):
        # DIS features need the model trained on them: the shipped one unless --model (or the file) says otherwise
        model = model_for(config.flow.method, model)
        node_params.setdefault(CLASSIFIER, []).append(("model", str(model)))
    if args.flow_method:
        node_params.setdefault(OPTICAL_FLOW, []).append(("flow.method", args.flow_method))
    _compare_with_model(args.command, model or DEFAULT_MODEL, config)
    return GraphOptions(nodes=nodes, namespace=ns, params_file=str(args.params) if args.params else None,
                        remaps=remaps, node_params=node_params)


def _compare_with_model(command: str, model: Path, config: Any) -> None:
    """Warn, before launching, when the nodes will compute other features than the model was trained on (read
    from its card without loading torch; a card that cannot be read is the classifier node's to report)."""
    import json

    from carefulness_ros.cli.front_end_args import warn_if_different
    from carefulness_ros.core.front_end import from_record

    card = model.with_suffix("") if model.suffix in (".safetensors", ".json") else model
    try:
        features = json.loads(card.with_name(card.name + ".json").read_text()).get("features", {})
        trained_on = from_record(features)
    except (OSError, ValueError, AttributeError, TypeError):
        return
    warn_if_different(command, card.name, trained_on, config)


def _default_isolation() -> None:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def run_live(args: argparse.Namespace) -> int:
    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.ros.launcher import live_graph, run_graph, run_single_process

    if args.source == "bag" and (args.bag is None or not args.bag.exists()):
        raise UserError("--source bag needs --bag PATH to an existing bag")
    base = live_graph(image_topic=args.image_topic, image_transport=args.image_transport,
                      camera_reliability=args.camera_reliability, source=args.source,
                      bag=str(args.bag) if args.bag else None)
    nodes = tuple(n for n in ALL_NODES if n in args.nodes) if args.nodes else tuple(base.nodes)
    options = _options(args, nodes, list(base.remaps), {k: list(v) for k, v in base.node_params.items()})
    if args.single_process:
        return run_single_process(options, args.duration)
    print(f"starting {', '.join(options.nodes)} (Ctrl-C to stop); labels on "
          f"{options.namespace or ''}/carefulness/labels", flush=True)
    return run_graph(options, args.duration)


def run_demo(args: argparse.Namespace) -> int:
    import signal
    import threading
    import time

    from carefulness_ros.ros.echo import DemoMonitor
    from carefulness_ros.ros.graph import ALL_NODES, CAMERA_SOURCE
    from carefulness_ros.ros.launcher import Launcher
    from carefulness_ros.ros.spin import spinning

    _default_isolation()
    node_params = {CAMERA_SOURCE: [("source", "synthetic"), ("scenario", args.scenario), ("seed", str(args.seed))]}
    options = _options(args, ALL_NODES, [], node_params)
    print(f"demo: synthetic {args.scenario} session through {len(ALL_NODES)} node processes "
          f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, "
          f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'].lower()} discovery)"
          + (f", {args.duration:.0f} s" if args.duration else ", Ctrl-C to stop"), flush=True)
    # the nodes' log lines and the launcher's own (a node that died and is restarted), not their debug output
    shown = ("INFO", "WARN", "ERROR", "[launcher]")
    launcher = Launcher(options, log=lambda line: print(line, flush=True) if any(s in line for s in shown) else None)
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    argv = ["demo", *(["--ros-args", "-r", f"__ns:={options.namespace}"] if options.namespace else [])]
    try:
        with spinning(lambda context: DemoMonitor(context=context), argv) as monitor:
            try:
                launcher.start()
                deadline = None if args.duration is None else time.monotonic() + args.duration
                while not stop.is_set() and not launcher.wait(0.1):
                    if deadline is not None and time.monotonic() >= deadline:
                        break
            finally:
                launcher.stop()
                summary = monitor.finish()  # type: ignore[attr-defined]
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    if launcher.failed:
        print(f"carefulness demo: {launcher.failed}", file=sys.stderr)
        return 1
    print("\nsummary")
    for line in summary.lines():
        print("  " + line)
    return 0


def run_echo(args: argparse.Namespace) -> int:
    import threading

    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from carefulness_ros.ros.echo import LabelEcho

    argv = ["echo", *(["--ros-args", "-r", f"__ns:={args.namespace}"] if args.namespace else [])]
    rclpy.init(args=argv)
    node = LabelEcho(printer=lambda s: print(s, flush=True))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    if args.duration:
        timer = threading.Timer(args.duration, rclpy.try_shutdown)
        timer.daemon = True
        timer.start()
    try:
        print("waiting for labels on carefulness/labels and provisional ones on carefulness/early_labels "
              "(Ctrl-C to stop)", flush=True)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
