"""Every command says what it does and every argument what it is for in --help, defaults shown; no list option
can swallow the positional after it."""

from __future__ import annotations

import argparse

from carefulness_ros.cli.main import build_parser

RESEARCH = {"frontend", "learning-curve", "ceiling", "bench", "calibration-curve"}


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {name: p for a in actions for name, p in a.choices.items()}


def _arguments(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [a for a in parser._actions if not isinstance(a, argparse._SubParsersAction | argparse._HelpAction)]


def _name(action: argparse.Action) -> str:
    return "/".join(action.option_strings) or action.dest


def _without_help(parser: argparse.ArgumentParser) -> list[str]:
    return [_name(a) for a in _arguments(parser) if not (a.help or "").strip() and a.help != argparse.SUPPRESS]


def _default_not_shown(parser: argparse.ArgumentParser) -> list[str]:
    """Options with a default other than None and False whose help does not mention it."""
    return [_name(a) for a in _arguments(parser) if a.option_strings and a.default not in (None, False)
            and a.default != argparse.SUPPRESS and "default" not in (a.help or "")]


def _swallowing(parser: argparse.ArgumentParser) -> list[str]:
    """Options taking a variable number of words: `--opt a b POSITIONAL` would eat the positional."""
    return [_name(a) for a in _arguments(parser) if a.option_strings and a.nargs in ("+", "*", "?",
                                                                                     argparse.REMAINDER)]


def test_the_walks_find_what_they_look_for() -> None:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    p = sub.add_parser("x")
    p.add_argument("out")
    p.add_argument("--topics", nargs="+", help="said")
    p.add_argument("--rate", type=float, default=1.0, help="said, not its value")
    p.add_argument("--fps", type=float, default=30.0, help="said (default: %(default)s)")
    assert _without_help(_subcommands(parser)["x"]) == ["out"]
    assert _default_not_shown(_subcommands(parser)["x"]) == ["--rate"]
    assert _swallowing(_subcommands(parser)["x"]) == ["--topics"]


def test_every_command_has_a_description_and_every_argument_help_with_its_default() -> None:
    parser = build_parser()
    commands = _subcommands(parser)
    assert {"synth", "train", "evaluate", "record", "replay", "echo", "bench", "run"} <= set(commands)
    assert not _without_help(parser)
    problems = {name: (p.description or "").strip() == "" for name, p in commands.items()}
    assert [name for name, missing in problems.items() if missing] == [], "commands without a description"
    missing = {name: args for name, p in commands.items() if (args := _without_help(p))}
    assert missing == {}, "arguments without help: " + "; ".join(f"{n}: {', '.join(a)}" for n, a in missing.items())
    unshown = {name: args for name, p in commands.items() if (args := _default_not_shown(p))}
    assert unshown == {}, "defaults not shown: " + "; ".join(f"{n}: {', '.join(a)}" for n, a in unshown.items())


def test_no_option_takes_a_variable_number_of_words() -> None:
    swallowing = {name: args for name, p in _subcommands(build_parser()).items() if (args := _swallowing(p))}
    assert swallowing == {}


def test_research_tools_are_listed_apart() -> None:
    parser = build_parser()
    text = parser.format_help()
    commands, research = text.split("research and benchmark tools:")
    for name in RESEARCH:
        assert f"  {name} " in research and f"    {name} " not in commands
        assert _subcommands(parser)[name].description.startswith("[research] ")
    for name in set(_subcommands(parser)) - RESEARCH:
        assert f"    {name}" in commands
    assert "--json FILE" in research and "-o/--out" in research  # the rules of every command, in the epilog


def test_every_front_end_command_takes_the_front_end_options() -> None:
    commands = _subcommands(build_parser())
    for name in ("evaluate", "train", "learning-curve", "ceiling", "frontend", "annotate", "run", "demo"):
        options = {o for a in _arguments(commands[name]) for o in a.option_strings}
        assert {"--front-end", "--params", "--flow-method"} <= options, name
    bench = {o for a in _arguments(commands["bench"]) for o in a.option_strings}
    assert {"--params", "--compare-front-ends"} <= bench


def test_json_is_a_file_and_out_has_its_short_form_on_every_command() -> None:
    for name, p in _subcommands(build_parser()).items():
        for a in _arguments(p):
            if "--json" in a.option_strings:
                assert a.metavar == "FILE" and a.nargs is None and a.const is None, name
            if "--out" in a.option_strings and "deprecated" not in (a.help or ""):
                assert "-o" in a.option_strings, name
