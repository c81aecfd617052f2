"""Every argument of every command says what it is for in --help."""

from __future__ import annotations

import argparse

from carefulness_ros.cli.main import build_parser


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {name: p for a in actions for name, p in a.choices.items()}


def _without_help(parser: argparse.ArgumentParser) -> list[str]:
    return [a.dest if not a.option_strings else "/".join(a.option_strings) for a in parser._actions
            if not isinstance(a, argparse._SubParsersAction) and not (a.help or "").strip()
            and a.help != argparse.SUPPRESS]


def test_the_walk_finds_an_argument_without_help() -> None:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    p = sub.add_parser("x")
    p.add_argument("out")
    p.add_argument("--topics", help="said")
    assert _without_help(_subcommands(parser)["x"]) == ["out"]


def test_every_argument_of_every_command_has_help() -> None:
    parser = build_parser()
    commands = _subcommands(parser)
    assert {"synth", "train", "evaluate", "record", "bench", "run"} <= set(commands)
    missing = {name: _without_help(p) for name, p in commands.items()}
    missing = {name: args for name, args in missing.items() if args}
    assert not _without_help(parser)
    assert missing == {}, "arguments without help: " + "; ".join(
        f"{name}: {', '.join(args)}" for name, args in missing.items())
