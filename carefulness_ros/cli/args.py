"""argparse helpers shared by the commands: `type=` converters (a bad value is a usage error naming it), list
options that cannot swallow a positional, and the registration of research tools."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

# How every list option reads, said once in `carefulness --help` and in each list option's help
LIST_RULE = "repeat the option for more, or give them comma-separated"
# Where a bag's ground truth comes from without --annotations (io.annotations.beside)
ANNOTATIONS_DEFAULT = "the bag's annotation topic, else BAG.csv beside the bag, else BAG/annotations.csv"


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text} must be positive")
    return value


def non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"{text} must not be negative")
    return value


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} must be at least 1")
    return value


def existing_path(text: str) -> Path:
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"{text}: no such file or directory")
    return path


def comma_list(item: Callable[[str], Any] = str, choices: Sequence[str] | None = None) -> Callable[[str], list[Any]]:
    """A `type=` for action="extend": one occurrence's value split at commas, each part converted by `item` (and
    checked against `choices`), so `--sizes 1,2 --sizes 4` gives [1, 2, 4]."""

    def convert(text: str) -> list[Any]:
        parts = [p.strip() for p in text.split(",")]
        if not all(parts):
            raise argparse.ArgumentTypeError(f"{text!r} has an empty item; separate the values by single commas")
        if choices is not None:
            wrong = [p for p in parts if p not in choices]
            if wrong:
                raise argparse.ArgumentTypeError(f"{wrong[0]!r} is not one of {', '.join(choices)}")
        return [item(p) for p in parts]

    return convert


def add_list_option(p: argparse._ActionsContainer, name: str, item: Callable[[str], Any] = str,
                    *, help: str, metavar: str, choices: Sequence[str] | None = None,
                    default: str | None = None) -> None:
    """A list option of names or numbers: one value per occurrence, or several comma-separated, never a variable
    number of words (which would swallow the positional after it). Its value is None unless given: the command
    supplies the default, which `default` spells out in the help."""
    shown = f" (default: {default})" if default is not None else ""
    p.add_argument(name, action="extend", type=comma_list(item, choices), default=None, metavar=metavar,
                   help=f"{help}; {LIST_RULE}{shown}")


def add_path_list_option(p: argparse.ArgumentParser, name: str, *, help: str, metavar: str,
                         default: str = "none") -> None:
    """A list option of files: one path per occurrence (paths may hold commas), e.g. `--annotations a.csv
    --annotations b.csv`; None unless given."""
    p.add_argument(name, action="append", type=Path, default=None, metavar=metavar,
                   help=f"{help}; repeat the option for each file (default: {default})")


def add_research_parser(sub: Any, name: str, summary: str, description: str) -> argparse.ArgumentParser:
    """A research or benchmark tool: listed apart from the user's commands in `carefulness --help` (the epilog
    lists it with `summary`), its own --help starting with "[research]"."""
    p: argparse.ArgumentParser = sub.add_parser(name, description=f"[research] {description}")  # no help=: unlisted
    p.set_defaults(research_summary=summary)
    return p


def refuse_csv_inputs(paths: Sequence[Path], option: str = "--annotations") -> None:
    """A CSV among the bags is an annotation file a shell glob spread after --annotations: say how to give it."""
    from carefulness_ros.cli.errors import UsageError

    csvs = [p for p in paths if p.suffix.lower() == ".csv"]
    if csvs:
        raise UsageError(f"{csvs[0]} is a CSV file, not a bag: give each annotation file with its own {option} "
                         f"(e.g. {option} a.csv {option} b.csv)")
