"""`carefulness annotate`: draft annotation rows and contact sheets for a bag; the check of a completed CSV."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from carefulness_ros.cli.args import positive_int
from carefulness_ros.cli.errors import UsageError, UserError
from carefulness_ros.cli.front_end_args import add_front_end_arguments, resolve


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "annotate", help="draft an annotation CSV from a bag's detected movements, with a contact sheet each",
        description="Runs the feature stages (the live nodes' code) over the bag and writes one row per detected "
        "movement (start_s,end_s,movement,label; movement 'transport', label empty; seconds from the first camera "
        "frame), a PNG contact sheet per movement (frames across it, V(t) beneath) in NAME_sheets/ and an index "
        "NAME.html linking them, beside NAME.csv (OUT_CSV). Label the rows by looking, then give the CSV to evaluate "
        "or train with --annotations; rows left unlabelled are skipped.")
    p.add_argument("bag", type=Path, metavar="BAG", help="bag directory (or file) to draft annotations for")
    # SUPPRESS (and no type=, which would convert it): an absent positional leaves `out` to the deprecated --out
    p.add_argument("out", nargs="?", default=argparse.SUPPRESS, metavar="OUT_CSV",
                   help="draft CSV to write, e.g. labels/s1.csv (required)")
    p.add_argument("--out", type=Path, default=None, metavar="CSV", help="deprecated: give OUT_CSV after BAG")
    p.add_argument("--image-topic", default=None, help="image topic (default: the bag's only one)")
    add_front_end_arguments(p, "the front end (--front-end's)", "the movements are detected with (default: "
                            "default; draft with the front end your model was trained on)")
    p.add_argument("--frames", type=positive_int, default=5,
                   help="frames on each contact sheet (default: %(default)s)")
    p.add_argument("--force", action="store_true",
                   help="overwrite an existing CSV (labels already typed into it are lost)")
    p.add_argument("--no-cache", action="store_true", help="recompute optical flow even when cached")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from carefulness_ros.core.front_end import FrontEndConfig
    from carefulness_ros.eval.annotate import draft_annotations, strips_dir

    if args.out is None:
        raise UsageError("give the draft CSV to write after the bag: carefulness annotate BAG OUT_CSV")
    args.out = Path(args.out)
    if args.out.suffix.lower() != ".csv":
        raise UsageError(f"{args.out}: give a file name ending in .csv")
    if args.out.exists() and not args.force:
        raise UserError(f"{args.out} already exists (labels typed into it would be lost); choose another OUT_CSV "
                        "or pass --force")
    config = resolve(args, FrontEndConfig())
    draft = draft_annotations(args.bag, args.out, config, args.image_topic, args.frames,
                              use_cache=not args.no_cache)
    if draft.features.report.partial:
        print(f"carefulness annotate: partly read: {draft.features.report.summary()}", file=sys.stderr)
    print(f"wrote {draft.csv} ({len(draft.sheets)} movements to label), {draft.index}, "
          f"{len(draft.sheets)} contact sheets in {draft.index.with_name(args.out.stem + '_sheets')} and "
          f"{len(draft.strips)} V(t) strips in {strips_dir(args.out)}")
    return 0


def report_unlabelled(command: str, csvs: Sequence[Path] | None, bags: Sequence[Path]) -> None:
    """Before a run: one line per CSV with rows nobody labelled yet; a row outside its bag stops the run."""
    from carefulness_ros.eval.annotate import check_annotations

    for csv, bag in zip(csvs or [], bags, strict=False):
        say_unlabelled(command, csv, check_annotations(csv, bag))


def say_unlabelled(command: str, csv: Path, lines: Sequence[int]) -> None:
    """One line naming how many rows of `csv` are skipped for want of a label, and which."""
    if lines:
        shown = ", ".join(map(str, lines[:5])) + (", ..." if len(lines) > 5 else "")
        rows, where = ("row", "line") if len(lines) == 1 else ("rows", "lines")
        print(f"carefulness {command}: {csv}: skipping {len(lines)} unlabelled {rows} ({where} {shown}); "
              "write C or NC in the label, or other as the movement", file=sys.stderr)
