"""Starts the node graph as one process per node: prefixed logs, restart on death, clean shutdown.

`ros2 launch` is not available from pip, so this is the project's launcher; launch_scripts/carefulness.launch.py
starts the same graph (live_graph) under `ros2 launch`. User strings (topics, paths, namespaces) are passed as argv
items, never through a shell.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from carefulness_ros.io.params_file import former_names_warning, with_current_names
from carefulness_ros.ros.errors import EXIT_CANNOT_START
from carefulness_ros.ros.graph import (
    ALL_NODES,
    CAMERA_SOURCE,
    CAMERA_TOPIC,
    CLASSIFIER,
    NODES,
    OPTICAL_FLOW,
    PIPELINE,
    RELIABILITIES,
    SOURCES,
    TRANSPORTS,
    current_name,
    module,
)

# PIPELINE and ALL_NODES (graph.py's) stay importable from here, where the launcher's callers look for them
__all__ = ["ALL_NODES", "PIPELINE", "GraphOptions", "Launcher", "live_graph", "run_graph", "run_single_process"]

# A node that exits EXIT_CANNOT_START stops the graph instead of being restarted, however long its start took.
# Status 1 (an uncaught exception, a broken install) within STARTUP_WINDOW_S of the start is taken the same way.
STARTUP_WINDOW_S = 3.0
STOP_TIMEOUT_S = 2.5


def _die_with_parent() -> None:  # runs in the child between fork and exec
    with contextlib.suppress(OSError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


@dataclass
class NodeProcess:
    name: str
    argv: list[str]
    process: subprocess.Popen[bytes] | None = None
    started: float = 0.0
    restarts: int = 0
    reader: threading.Thread | None = None


@dataclass
class GraphOptions:
    """Which nodes to start and what to give them; nodes are named as in graph.NODES (former names are read as
    the current ones)."""

    nodes: Sequence[str] = PIPELINE
    namespace: str = ""
    params_file: str | None = None
    remaps: Sequence[tuple[str, str]] = ()
    node_params: dict[str, list[tuple[str, str]]] = field(default_factory=dict)  # node -> [(name, value)]
    log_level: str | None = None
    use_sim_time: bool = False

    def __post_init__(self) -> None:
        self.nodes = tuple(current_name(n) for n in self.nodes)
        params: dict[str, list[tuple[str, str]]] = {}
        for node, items in self.node_params.items():
            params.setdefault(current_name(node), []).extend(items)
        self.node_params = params
        unknown = [n for n in (*self.nodes, *self.node_params) if n not in NODES]
        if unknown:
            raise ValueError(f"{unknown[0]!r} is not a node of the graph ({', '.join(NODES)})")


def live_graph(*, image_topic: str = CAMERA_TOPIC, image_transport: str = "raw",
               camera_reliability: str = "best_effort", source: str = "none", bag: str | None = None,
               model: str | None = None, namespace: str = "", params_file: str | None = None,
               use_sim_time: bool = False, log_level: str | None = None) -> GraphOptions:
    """The graph `carefulness run` and the launch file start: the pipeline on the camera's base topic (with
    `image_transport`, raw or compressed, on `<image_topic>/compressed`), and a camera source if `source` is
    synthetic or a bag. ValueError naming the option on a value outside its choices."""
    for name, value, choices in (("image_transport", image_transport, TRANSPORTS),
                                 ("camera_reliability", camera_reliability, RELIABILITIES),
                                 ("source", source, SOURCES)):
        if value not in choices:
            raise ValueError(f"{name} {value!r} is not one of {', '.join(choices)}")
    if source == "bag" and not bag:
        raise ValueError("source bag needs a bag to play")
    params: dict[str, list[tuple[str, str]]] = {
        OPTICAL_FLOW: [("image_transport", image_transport), ("camera_reliability", camera_reliability)]}
    if source != "none":
        params[CAMERA_SOURCE] = [("source", source), *([("bag", str(bag))] if source == "bag" else [])]
    if model:
        params[CLASSIFIER] = [("model", str(model))]
    return GraphOptions(nodes=PIPELINE if source == "none" else ALL_NODES, namespace=namespace,
                        params_file=params_file, node_params=params, log_level=log_level, use_sim_time=use_sim_time,
                        remaps=[(CAMERA_TOPIC, image_topic)] if image_topic != CAMERA_TOPIC else [])


def ros_args(options: GraphOptions, node: str) -> list[str]:
    args = ["--ros-args"]
    if options.namespace:
        args += ["-r", f"__ns:={options.namespace}"]
    if options.params_file:
        args += ["--params-file", options.params_file]
    for src, dst in options.remaps:
        args += ["-r", f"{src}:={dst}"]
    if options.use_sim_time:
        args += ["-p", "use_sim_time:=true"]
    for name, value in options.node_params.get(node, []):
        args += ["-p", f"{name}:={value}"]
    if options.log_level:
        args += ["--log-level", options.log_level]
    return args


class Launcher:
    """Supervises the node processes; `stop()` ends them all (SIGTERM, then SIGKILL after a timeout)."""

    def __init__(self, options: GraphOptions, log: Callable[[str], None] | None = None,
                 restart: bool = True, env: dict[str, str] | None = None) -> None:
        self._log = log or (lambda line: print(line, flush=True))
        self._restart = restart
        self._env = {**os.environ, "PYTHONUNBUFFERED": "1", "RCUTILS_COLORIZED_OUTPUT": "0", **(env or {})}
        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self.failed: str | None = None
        # every node would read a file with former node names under the current ones and say so; said once here
        self._scratch: tempfile.TemporaryDirectory[str] | None = None
        if options.params_file:
            self._scratch = tempfile.TemporaryDirectory(prefix="carefulness-params-")
            copy, former = with_current_names(Path(options.params_file), Path(self._scratch.name))
            if former:
                self._log(f"[launcher] warning: {former_names_warning(Path(options.params_file), former)}")
                options = dataclasses.replace(options, params_file=str(copy))
        self.options = options
        width = max(len(n) for n in options.nodes)
        self._procs = [NodeProcess(n, [sys.executable, "-m", module(n), *ros_args(options, n)]) for n in options.nodes]
        self._width = width

    @property
    def processes(self) -> list[NodeProcess]:
        return self._procs

    def start(self) -> None:
        for p in self._procs:
            self._spawn(p)
        threading.Thread(target=self._supervise, name="launcher", daemon=True).start()

    def _spawn(self, p: NodeProcess) -> None:
        p.process = subprocess.Popen(p.argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, env=self._env, start_new_session=True,
                                     preexec_fn=_die_with_parent)  # noqa: PLW1509 - only prctl, async-signal-safe
        p.started = time.monotonic()
        p.reader = threading.Thread(target=self._pump, args=(p, p.process), daemon=True)
        p.reader.start()

    def _pump(self, p: NodeProcess, process: subprocess.Popen[bytes]) -> None:
        assert process.stdout is not None
        prefix = f"[{p.name:<{self._width}}] "
        for raw in process.stdout:
            line = raw.decode(errors="replace").rstrip()
            if line:
                self._log(prefix + line)

    def _supervise(self) -> None:
        while not self._stopping.wait(0.1):
            for p in self._procs:
                proc = p.process
                if proc is None or proc.poll() is None:
                    continue
                code = proc.returncode
                if self._stopping.is_set():
                    return
                if code == EXIT_CANNOT_START or (code == 1 and time.monotonic() - p.started < STARTUP_WINDOW_S):
                    self.failed = f"{p.name} could not start (exit status {code}; its message is above)"
                    self._log(f"[launcher] {self.failed}; stopping the graph")
                    self._stopping.set()
                    threading.Thread(target=self.stop, daemon=True).start()
                    return
                if not self._restart:
                    continue
                p.restarts += 1
                why = f"signal {-code}" if code < 0 else f"status {code}"
                self._log(f"[launcher] {p.name} exited ({why}); restarting (restart {p.restarts})")
                self._spawn(p)

    def wait(self, timeout: float | None = None) -> bool:
        """Block until stop() (or a fatal start failure); True if stopped within `timeout`."""
        return self._stopping.wait(timeout)

    def stop(self) -> None:
        with self._lock:
            self._stopping.set()
            live = [p.process for p in self._procs if p.process is not None and p.process.poll() is None]
            for proc in live:
                # SIGTERM, not SIGINT: a node started from a script's background job inherits SIGINT ignored,
                # and rclpy shuts down just as cleanly on SIGTERM
                with contextlib.suppress(ProcessLookupError):
                    proc.send_signal(signal.SIGTERM)
            deadline = time.monotonic() + STOP_TIMEOUT_S
            for proc in live:
                try:
                    proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            for p in self._procs:
                if p.reader is not None:
                    p.reader.join(timeout=1.0)
            if self._scratch is not None:
                self._scratch.cleanup()


def run_single_process(options: GraphOptions, duration: float | None = None) -> int:
    """All nodes of `options.nodes` in this process, on one executor, until Ctrl-C, SIGTERM or `duration` seconds."""
    import importlib

    from carefulness_ros.ros.spin import run_nodes

    factories = []
    for name in options.nodes:
        node_module = importlib.import_module(module(name))
        cls = next(v for k, v in vars(node_module).items() if k.endswith("Node") and isinstance(v, type)
                   and v.__module__ == node_module.__name__)
        factories.append(cls)
    args = [sys.argv[0], *ros_args(options, "")]
    for name in options.nodes:  # per-node parameters become node-scoped in one process
        for pname, value in options.node_params.get(name, []):
            args += ["-p", f"{name}:{pname}:={value}"]
    code = run_nodes(factories, args, duration)
    return 1 if code == EXIT_CANNOT_START else code  # the command's status for a problem the user can fix


def run_graph(options: GraphOptions, duration: float | None = None) -> int:
    """Run the multi-process graph until Ctrl-C, SIGTERM or `duration` seconds; exit status 0 when clean."""
    launcher = Launcher(options)
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        launcher.start()
        deadline = None if duration is None else time.monotonic() + duration
        while not stop.is_set() and not launcher.wait(0.1):
            if deadline is not None and time.monotonic() >= deadline:
                break
    finally:
        launcher.stop()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return 1 if launcher.failed else 0
