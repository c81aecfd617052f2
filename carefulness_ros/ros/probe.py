"""Watching a started node graph from outside: waiting until its links are matched, and reading its /diagnostics."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray


class GraphProbe:
    """Subscribes to /diagnostics on `node` and keeps each stage's latest counters (totals since it started)."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.counters: dict[str, dict[str, int]] = {}  # status name -> counter -> value
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            values = {kv.key: int(kv.value) for kv in status.values if kv.value.isdigit()}
            if values:
                self.counters.setdefault(status.name, {}).update(values)

    def counter(self, stage: str, key: str) -> int:
        """The latest `key` counter of every status whose name holds `stage` (the largest), 0 before any."""
        return max((v[key] for name, v in self.counters.items() if stage in name and key in v), default=0)

    def stage_counters(self, stages: Iterable[str]) -> dict[str, int]:
        """{'stage:counter': value} of the statuses whose names hold one of `stages`."""
        out: dict[str, int] = {}
        for stage in stages:
            for name, values in self.counters.items():
                if stage in name:
                    out.update({f"{stage}:{k}": v for k, v in values.items()})
        return out

    def wait_linked(self, topics: Iterable[str], ready: Callable[[], bool] = lambda: True,
                    failed: Callable[[], str | None] = lambda: None, timeout_s: float = 30.0) -> float:
        """Seconds until every topic has a publisher and a subscriber in the graph and `ready()` holds; raises
        TimeoutError naming the reason (`failed()`'s text, or the time-out) when the graph does not come up."""
        topics, start = list(topics), time.monotonic()
        while not (ready() and all(self.node.count_publishers(t) >= 1 and self.node.count_subscribers(t) >= 1
                                   for t in topics)):
            reason = failed()
            if reason or time.monotonic() - start > timeout_s:
                raise TimeoutError(reason or f"timeout after {timeout_s:.0f} s")
            time.sleep(0.02)  # graph discovery has no event to wait on in rclpy
        return time.monotonic() - start
