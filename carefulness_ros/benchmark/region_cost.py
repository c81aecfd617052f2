"""What region.reversal_test costs the velocity stage, on a bag's own flow fields.

    python -m carefulness_ros.benchmark.region_cost BAG [--samples 450] [--rounds 5]

Computes the bag's first flow fields once with the default front end, then times VelocityStage.update over
the same fields with the test off and on, the two interleaved round by round in one process (so the machine's
load affects both alike), and prints the medians and their ratio.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from carefulness_ros.core.pipeline import FeaturePipeline, PipelineConfig
from carefulness_ros.core.velocity import RegionConfig, VelocityStage
from carefulness_ros.io.bags import ReadReport, choose_image_topic, iter_frames, open_reader
from carefulness_ros.io.errors import ImageError, IoError
from carefulness_ros.io.images import message_to_gray


def flow_fields(bag: Path, count: int) -> list[tuple[int, np.ndarray, float]]:
    """(stamp, flow, dt) of the bag's first `count` flow samples."""
    reader = open_reader(bag)
    topic, _ = choose_image_topic(reader, bag, None)
    pipeline = FeaturePipeline(PipelineConfig())
    out: list[tuple[int, np.ndarray, float]] = []
    for frame in iter_frames(reader, topic, ReadReport(bag)):
        if not pipeline.accepts(frame.stamp_ns):
            pipeline.flow.skip()
            continue
        try:
            gray = message_to_gray(frame.msg)
        except ImageError:
            continue  # a frame that does not decode is skipped, as the extraction skips it
        sample = pipeline.flow.update(frame.stamp_ns, gray)
        if sample is not None:
            out.append((sample.stamp_ns, sample.flow, sample.dt_s))
        if len(out) >= count:
            break
    return out


def time_updates(fields: list[tuple[int, np.ndarray, float]], reversal_test: bool) -> tuple[float, float]:
    """Median time of one update [ms] and the fraction of samples with a moving region."""
    stage = VelocityStage(RegionConfig(reversal_test=reversal_test))
    times, moving = [], 0
    for stamp, flow, dt in fields:
        t0 = time.perf_counter()
        sample = stage.update(stamp, flow, dt)
        times.append(time.perf_counter() - t0)
        moving += sample.moving_fraction > 0
    return float(np.median(times)) * 1e3, moving / len(fields)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m carefulness_ros.benchmark.region_cost", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bag", type=Path, help="a bag with a camera topic (a session with movements in it)")
    p.add_argument("--samples", type=int, default=450, help="flow fields to time (default 450: 30 s at 15 Hz)")
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds of each variant (default 5)")
    args = p.parse_args(argv)
    if args.samples < 1 or args.rounds < 1:
        print("region_cost: --samples and --rounds must be at least 1", file=sys.stderr)
        return 2
    cv2.setNumThreads(1)
    try:
        fields = flow_fields(args.bag, args.samples)
    except IoError as err:
        print(f"region_cost: {err}", file=sys.stderr)
        return 1
    if not fields:
        print(f"region_cost: {args.bag} gave no flow fields (fewer than two frames?)", file=sys.stderr)
        return 1
    medians: dict[bool, list[float]] = {False: [], True: []}
    moving = 0.0
    for _ in range(args.rounds):
        for test in (False, True):
            ms, moving = time_updates(fields, test)
            medians[test].append(ms)
    off_ms, on_ms = (float(np.median(medians[k])) for k in (False, True))
    print(f"{args.bag.name}: {len(fields)} flow fields, a moving region in {moving:.0%} of them, {args.rounds} rounds")
    print(f"VelocityStage.update, median: reversal_test off {off_ms:.3f} ms, on {on_ms:.3f} ms "
          f"(+{on_ms - off_ms:.3f} ms, x{on_ms / off_ms:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
