"""Registers the commands that live in their own modules (each imports torch or rclpy only when run), in the order
`carefulness --help` lists them: making bags, labelling and training, evaluating, the live graph, research tools."""

from __future__ import annotations

from typing import Any


def add_parsers(sub: Any) -> None:
    from carefulness_ros.cli import (
        annotate_cmd,
        baginfo_cmd,
        bench_cmd,
        calibrate_cmd,
        eval_cmd,
        frontend_cmd,
        graph_cmd,
        import_cmd,
        train_cmd,
    )

    import_cmd.add_parsers(sub)
    annotate_cmd.add_parser(sub)
    train_cmd.add_parser(sub)
    calibrate_cmd.add_parser(sub)
    eval_cmd.add_parsers(sub)
    baginfo_cmd.add_parser(sub)
    graph_cmd.add_parsers(sub)
    # research and benchmark tools: left out of the main listing, listed apart in the epilog
    frontend_cmd.add_parser(sub)
    train_cmd.add_research_parsers(sub)
    calibrate_cmd.add_research_parsers(sub)
    bench_cmd.add_parser(sub)
