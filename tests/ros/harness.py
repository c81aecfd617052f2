"""In-process rclpy harness: a private context and executor per test; waits on counts with deadlines."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


class Harness:
    def __init__(self, context: Any, executor: SingleThreadedExecutor) -> None:
        self.context = context
        self.executor = executor
        self.probe = Node("test_probe", context=context)
        executor.add_node(self.probe)

    def add(self, node: Node) -> Node:
        self.executor.add_node(node)
        return node

    def spin_until(self, condition: Callable[[], bool], timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return condition()

    def collect(self, msg_type: Any, topic: str, qos: Any, wait: bool = True) -> list[Any]:
        """Messages on `topic`, appended as they arrive; waits until a publisher is matched."""
        received: list[Any] = []
        sub = self.probe.create_subscription(msg_type, topic, received.append, qos)
        if wait:
            assert self.spin_until(lambda: sub.get_publisher_count() >= 1), f"nobody publishes {topic}"
        return received

    def publisher(self, msg_type: Any, topic: str, qos: Any, subscribers: int = 1) -> Any:
        """A publisher matched from both sides: its subscribers see it too (else first messages are lost)."""
        pub = self.probe.create_publisher(msg_type, topic, qos)
        name = pub.topic_name

        def matched() -> bool:
            if pub.get_subscription_count() < subscribers:
                return False
            subs = [s for n in self.executor.get_nodes() if n is not self.probe for s in n.subscriptions
                    if s.topic_name == name]
            return all(s.get_publisher_count() >= 1 for s in subs)

        assert self.spin_until(matched), f"no subscriber matched on {topic}"
        return pub

    def publish_speeds(self, pub: Any, speeds: list[float], rate_hz: int = 15,
                       speeds_all: list[float] | None = None) -> None:
        """One TangentialVelocity per value (speed_all from speeds_all, else the same), stamped i / rate_hz s,
        spinning between them."""
        from carefulness_msgs.msg import TangentialVelocity

        from carefulness_ros.ros.convert import to_time

        for i, (v, a) in enumerate(zip(speeds, speeds if speeds_all is None else speeds_all, strict=True)):
            msg = TangentialVelocity(speed=v, dt=1 / rate_hz, speed_all=a)
            msg.header.stamp = to_time(i * 1_000_000_000 // rate_hz)
            pub.publish(msg)
            self.executor.spin_once(timeout_sec=0.005)


@contextmanager
def ros(args: list[str] | None = None) -> Iterator[Harness]:
    context = rclpy.Context()
    rclpy.init(args=args, context=context)
    executor = SingleThreadedExecutor(context=context)
    harness = Harness(context, executor)
    try:
        yield harness
    finally:
        nodes = list(executor.get_nodes())
        executor.shutdown()
        for node in nodes:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown(context=context)
