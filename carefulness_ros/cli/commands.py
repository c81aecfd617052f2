"""Registers the commands that live in their own modules (each imports torch or rclpy only when run)."""

from __future__ import annotations

from typing import Any


def add_parsers(sub: Any) -> None:
    from carefulness_ros.cli import annotate_cmd, baginfo_cmd, bench_cmd, eval_cmd, frontend_cmd, graph_cmd, train_cmd

    train_cmd.add_parser(sub)
    eval_cmd.add_parsers(sub)
    annotate_cmd.add_parser(sub)
    bench_cmd.add_parser(sub)
    graph_cmd.add_parsers(sub)
    frontend_cmd.add_parser(sub)
    baginfo_cmd.add_parser(sub)
