"""`carefulness bag-info`: what a bag holds and what damage was found in it."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from carefulness_ros.cli.output import add_json_option, write_json


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "bag-info", help="topics, types, counts, rates, duration, storage, compression and damage of a bag",
        description="Reads every message of the bag (without decoding it) to count and time it. A damaged bag "
        "(cut off, bytes overwritten, unreadable metadata.yaml) is read record by record: the damage line says "
        "how many messages were recovered, which were lost and where. Exit status 1 when damage was found.")
    p.add_argument("bag", type=Path, metavar="BAG", help="a rosbag2 directory, or a single .mcap or .db3 file")
    add_json_option(p, "information", "the text")
    p.set_defaults(func=run_bag_info)


def run_bag_info(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from carefulness_ros.io.baginfo import bag_info, format_info

    with tqdm(desc="bag-info", unit=" msgs", disable=None, file=sys.stderr, leave=False) as bar:
        info = bag_info(args.bag, on_message=bar.update)
    if args.json is None or str(args.json) != "-":
        print(format_info(info))
    if args.json is not None and (wrote := write_json(args.json, info.as_dict())):
        print(wrote)
    return 1 if info.damage else 0
