"""The spin/shutdown boilerplate, written once: init, build nodes, spin, clean exit on Ctrl-C or SIGTERM."""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from carefulness_ros.core.errors import CoreError
from carefulness_ros.ros.errors import EXIT_CANNOT_START, StartupError


def run_nodes(factories: Sequence[Callable[[], Node]], args: Sequence[str] | None = None) -> int:
    """Create the nodes in one context and spin them on one executor until shutdown."""
    rclpy.init(args=list(args) if args is not None else sys.argv)
    nodes: list[Node] = []
    executor = SingleThreadedExecutor()
    started = False
    try:
        for factory in factories:
            node = factory()
            nodes.append(node)
            executor.add_node(node)
        started = True
        executor.spin()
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
