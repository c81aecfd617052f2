"""`carefulness`: the project's one console script; subcommands parse arguments and call plain functions."""

from __future__ import annotations

import argparse
import os
import sys
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path

from carefulness_ros.cli.args import positive_float, positive_int
from carefulness_ros.cli.errors import EXIT_FAILURE, UserError
from carefulness_ros.synth.scene import SCENARIOS

# The default `dataset` output, measured: the first training session (195 s of 30 Hz 320x240 video, MCAP) is 94 MB
# with JPEG frames and 1.35 GB raw; the 28 training sessions last 5834 s: 2.8 GB, or 40 GB raw
DATASET_SIZE = "about 3 GB (JPEG frames; --raw: about 40 GB)"

RULES = """conventions of every command:
  outputs      a command that turns one input into one output takes both as
               positionals: synth OUT, dataset OUT, import-* IN OUT, record OUT,
               annotate BAG OUT_CSV; one that reads many inputs takes its output
               as -o/--out: train BAG... -o MODEL, learning-curve BAG... -o FILE
  --json FILE  writes the command's results as JSON to FILE ('-': stdout)
  lists        one value per occurrence, repeated for more (--annotations a.csv
               --annotations b.csv); names and numbers also comma-separated
               (--topics a,b)
  front end    --front-end NAME, --params FILE and --flow-method wherever the
               front end runs"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="carefulness", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Online recognition of human carefulness from a robot's camera (ROS 2 Jazzy).")
    sub = parser.add_subparsers(title="commands", dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("synth", help="write a synthetic iCub-eye session bag (+ annotation CSV)",
                       description="Render synthetic paper-protocol sessions of N new subjects into one rosbag2, "
                       "with the annotation CSV OUT.csv and the hand's true image track OUT.truth.csv beside it.")
    p.add_argument("out", type=Path, metavar="OUT", help="bag directory to create")
    p.add_argument("--scenario", choices=SCENARIOS, default="shelves",
                   help="the paper's set-up to render (default: %(default)s)")
    p.add_argument("--subjects", type=positive_int, default=1,
                   help="number of subjects, one session each (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed of subjects and scenes (default: %(default)s)")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="rosbag2 storage format (default: %(default)s)")
    p.add_argument("--compressed", action="store_true",
                   help="JPEG CompressedImage on <topic>/compressed (default: raw Image frames)")
    p.add_argument("--fps", type=positive_float, default=30.0, help="camera rate [Hz] (default: %(default)s)")
    p.add_argument("--trials", type=positive_int, default=None,
                   help="only the first N trials of each session (default: the full protocol)")
    p.set_defaults(func=_synth)

    p = sub.add_parser("dataset", help="write the paper-like training and evaluation datasets",
                       description="Training set (14 subjects, 2 Shelves sessions each) and evaluation groups "
                       "G1 (5 subjects: Shelves, Simple Table) and G2 (6: Shelves, Advanced Table); one bag a session, "
                       f"in OUT/NAME/. The default, --which train, is {DATASET_SIZE}. Sessions already written are "
                       "kept, so an interrupted run continues where it stopped.")
    p.add_argument("out", type=Path, metavar="OUT", help="directory to write into (created)")
    p.add_argument("--which", choices=("train", "g1", "g2", "eval", "all", "vtune", "variation", "flat", "still"),
                   default="train", help="which dataset to write; eval is g1 and g2, all is train, g1 and g2; vtune "
                   "(training subjects, for choosing defaults), variation (held out) and still (held out, nobody "
                   "moving) vary camera, room and person as synth/variation.py lists; flat (held out) is drawn "
                   "by the independent flat 2D renderer (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed of subjects and scenes (default: %(default)s)")
    p.add_argument("--fps", type=positive_float, default=30.0, help="camera rate [Hz] (default: %(default)s)")
    frames = p.add_mutually_exclusive_group()
    frames.add_argument("--raw", dest="compressed", action="store_false", default=True,
                        help="raw Image frames, 14 times the size (default: JPEG CompressedImage frames)")
    frames.add_argument("--compressed", dest="compressed", action="store_true",
                        help="deprecated: JPEG frames are the default")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="rosbag2 storage format (default: %(default)s)")
    p.add_argument("--workers", type=positive_int, default=2,
                   help="sessions rendered in parallel (default: %(default)s)")
    p.set_defaults(func=_dataset)

    from carefulness_ros.cli import commands

    commands.add_parsers(sub)
    research = [(name, p.get_default("research_summary")) for name, p in sub.choices.items()
                if p.get_default("research_summary")]
    width = max(len(name) for name, _ in research) + 4
    listing = [textwrap.fill(summary, 79, initial_indent=f"  {name:<{width - 2}}", subsequent_indent=" " * width)
               for name, summary in research]
    parser.epilog = "\n".join(["research and benchmark tools:", *listing, "", RULES, "",
                                "Run 'carefulness COMMAND --help' for the options of a command."])
    return parser


def _synth(args: argparse.Namespace) -> int:
    from carefulness_ros.io.synthetic import WriteOptions, write_sessions
    from carefulness_ros.synth.session import scenario_sessions

    specs = scenario_sessions(args.scenario, args.subjects, args.seed, args.trials)
    ann = write_sessions(specs, args.out, WriteOptions(fps=args.fps, compressed=args.compressed,
                                                       storage=args.storage))
    transports = sum(a.is_transport for a in ann)
    print(f"wrote {args.out} ({args.scenario}, {args.subjects} subject(s), {transports} transports, "
          f"{len(ann)} movements) and {args.out.name}.csv")
    return 0


def _dataset(args: argparse.Namespace) -> int:
    from carefulness_ros.io.datasets import write_dataset

    names = {"all": ["train", "g1", "g2"], "eval": ["g1", "g2"]}.get(args.which, [args.which])
    for name in names:
        bags = write_dataset(name, args.out / name, seed=args.seed, fps=args.fps, compressed=args.compressed,
                             storage=args.storage, workers=args.workers)
        print(f"{name}: {len(bags)} session bags in {args.out / name}")
    return 0


def run(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # what parse_args says, and for a CSV the shell spread after --annotations, how to give it
        hint = any(e.lower().endswith(".csv") for e in extra)
        parser.error(f"unrecognized arguments: {' '.join(extra)}" + (
            "; give each annotation file with its own --annotations (--annotations a.csv --annotations b.csv)"
            if hint else ""))
    func: Callable[[argparse.Namespace], int] = args.func
    from carefulness_ros.core.errors import CoreError
    from carefulness_ros.io.errors import IoError

    known: tuple[type[BaseException], ...] = (UserError, CoreError, IoError)
    try:
        from carefulness_ros.ml.errors import ModelError
        known = (*known, ModelError)
    except ImportError:  # torch missing: commands that need it say so themselves
        pass
    try:
        return func(args)
    except known as err:
        print(f"carefulness {args.command}: {err}", file=sys.stderr)
        return getattr(err, "exit_status", EXIT_FAILURE)
    except KeyboardInterrupt:
        print(f"carefulness {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as err:  # a path the user gave cannot be read or written: say which and why
        if err.filename is None:
            raise
        print(f"carefulness {args.command}: {_path_problem(err)}", file=sys.stderr)
        return EXIT_FAILURE


def _path_problem(err: OSError) -> str:
    """One sentence for a file-system error, naming the dangling link behind a confusing 'File exists'."""
    path = Path(err.filename)
    for p in (path, *path.parents):
        if p.is_symlink() and not p.exists():
            return (f"{p} is a symbolic link to {os.readlink(p)}, which does not exist; create the target "
                    f"directory or remove the link")
    return f"{err.filename}: {err.strerror or err}; check the path and its permissions"


def main() -> None:
    status: int | str | None
    try:
        try:
            status = run()
        except SystemExit as done:  # --help and usage errors: argparse has printed, the flush below is still due
            status = done.code
        sys.stdout.flush()  # inside the try: a reader that went away is found here, not at interpreter exit
    except BrokenPipeError:  # `carefulness ... | head`: the reader has all it wanted
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so the exit's own flush is silent
        status = 141  # what a shell reports for a command ended by SIGPIPE
    sys.exit(status)
