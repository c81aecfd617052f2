"""The spin/shutdown boilerplate, written once: init, build nodes, spin, clean exit on Ctrl-C or SIGTERM."""

from __future__ import annotations

import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future

from carefulness_ros.core.errors import CoreError
from carefulness_ros.io.errors import IoError
from carefulness_ros.io.params_file import former_names_warning, with_current_names
from carefulness_ros.ros.errors import EXIT_CANNOT_START, StartupError


def run_nodes(factories: Sequence[Callable[[], Node]], args: Sequence[str] | None = None,
              duration: float | None = None) -> int:
    """Create the nodes in one context and spin them on one executor until shutdown (or for `duration` seconds).

    A parameter file (--params-file) that names nodes by their former names is read under the current ones, with
    one warning: rcl matches entries by node name, so it is given a copy that uses the current names.
    """
    with tempfile.TemporaryDirectory(prefix="carefulness-params-") as scratch:
        try:
            argv, renamed = current_params_files(list(args) if args is not None else sys.argv, Path(scratch))
        except IoError as err:
            print(f"carefulness: {err}", file=sys.stderr)
            return EXIT_CANNOT_START
        return _spin(factories, argv, renamed, duration)


def current_params_files(argv: list[str], scratch: Path) -> tuple[list[str], list[str]]:
    """`argv` with every --params-file that uses former node names replaced by a copy (in `scratch`) that uses the
    current ones; and a warning for each file replaced."""
    out = list(argv)
    warnings: list[str] = []
    in_ros_args = False
    for i, arg in enumerate(argv):
        if arg == "--ros-args":
            in_ros_args = True
        elif arg == "--":
            in_ros_args = False
        elif in_ros_args and arg == "--params-file" and i + 1 < len(argv):
            path = Path(argv[i + 1])
            copy, former = with_current_names(path, scratch / str(i))
            if former:
                out[i + 1] = str(copy)
                warnings.append(former_names_warning(path, former))
    return out, warnings


def _spin(factories: Sequence[Callable[[], Node]], argv: list[str], warnings: list[str],
          duration: float | None) -> int:
    rclpy.init(args=argv)
    nodes: list[Node] = []
    executor = SingleThreadedExecutor()
    started = False
    try:
        for factory in factories:
            node = factory()
            nodes.append(node)
            executor.add_node(node)
        for warning in warnings:
            nodes[0].get_logger().warning(warning)
        started = True
        if duration is None:
            executor.spin()
        else:  # wall time, as the multi-process launcher's --duration
            executor.spin_until_future_complete(Future(), timeout_sec=duration)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (StartupError, CoreError, ValueError) as err:
        if not rclpy.ok():
            return 0  # a callback cut short by shutdown, not a startup problem
        print(f"carefulness: {err}", file=sys.stderr)
        return 1 if started else EXIT_CANNOT_START
    except Exception:
        # SIGTERM/SIGINT shut the context down from the signal handler; a callback that was publishing at
        # that moment fails with "context invalid". That is the shutdown, not an error; anything else is.
        if rclpy.ok():
            raise
    finally:
        executor.shutdown()
        for node in reversed(nodes):
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main_for(factory: Callable[[], Node]) -> Callable[[], None]:
    """A console-script main() for one node class."""

    def main() -> None:
        sys.exit(run_nodes([factory]))

    return main


@contextmanager
def spinning(node_factory: Callable[[Context], Node], args: Sequence[str] = ("carefulness",)) -> Iterator[Node]:
    """A node in a private context, spun by a background thread; torn down in the order rclpy needs.

    For commands that watch the graph from their own process (demo, bench, evaluate --through-ros).
    """
    context = Context()
    rclpy.init(args=list(args), context=context)
    executor = SingleThreadedExecutor(context=context)
    node = node_factory(context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, name=f"spin {node.get_name()}", daemon=True)
    thread.start()
    try:
        yield node
    finally:
        executor.shutdown()
        thread.join(timeout=2.0)  # joined before shutdown, or the process aborts at exit
        close = getattr(node, "close", None)
        if close is not None:
            close()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
