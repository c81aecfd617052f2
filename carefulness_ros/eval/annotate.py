"""Annotation drafting: a bag's detected movements as CSV rows to label, with a contact sheet per movement.

The movements are the segments of the feature stages (the same code as the live nodes and `evaluate`);
a person then writes C or NC into each transport's label by looking at its sheet. The completed CSV is
checked against its bag before `evaluate` and `train` use it.
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import yaml
from tqdm import tqdm

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.pipeline import PipelineConfig
from carefulness_ros.core.segmentation import Segment
from carefulness_ros.io.annotations import rows_outside, unlabelled_rows, write_csv
from carefulness_ros.io.bags import Frame, ReadReport, choose_image_topic, iter_frames, open_reader
from carefulness_ros.io.errors import AnnotationError, BagError, ImageError
from carefulness_ros.io.extract import BagFeatures, extract
from carefulness_ros.io.images import message_to_gray

FRAMES_PER_SHEET = 5
CONTEXT_S = 1.0  # V(t) shown before and after the movement on its sheet
RANGE_TOLERANCE_S = 1.0  # a row may overhang the recording by this much (rounding, a last frame dropped)


@dataclass(frozen=True)
class Draft:
    """What `draft_annotations` wrote, and what it was computed from."""

    csv: Path
    index: Path
    sheets: list[Path]  # one per CSV row, in row order (row i is CSV line i + 2)
    features: BagFeatures


def sheets_dir(csv: Path) -> Path:
    """Where the contact sheets of a draft CSV live: beside it, named after it."""
    return csv.with_name(csv.stem + "_sheets")


def index_path(csv: Path) -> Path:
    return csv.with_suffix(".html")


def draft_annotations(bag: Path, csv: Path, config: PipelineConfig | None = None, topic: str | None = None,
                      frames_per_sheet: int = FRAMES_PER_SHEET, use_cache: bool = True,
                      progress: bool = True) -> Draft:
    """Write `csv` (one unlabelled transport row per detected movement), its contact sheets and an HTML index."""
    config = config or PipelineConfig()
    total = _frame_count(bag, topic)
    bar = tqdm(total=total, unit="frame", desc=f"movements in {bag.name}", disable=None if progress else True,
               leave=False)
    try:
        features = extract(bag, config, topic, None, use_cache, on_frame=bar.update)
    finally:
        bar.close()
    segments = features.segments
    csv.parent.mkdir(parents=True, exist_ok=True)
    write_csv(csv, [Annotation(s.start_ns, s.end_ns, "transport", "") for s in segments], features.origin_ns)
    folder = sheets_dir(csv)
    folder.mkdir(exist_ok=True)
    for stale in folder.glob("movement_*.png"):  # from an earlier draft with more movements
        stale.unlink()
    times = [_sheet_times(s, frames_per_sheet) for s in segments]
    images = _pick_frames(bag, features.report.topic, [t for ts in times for t in ts], progress)
    sheets = []
    for i, (segment, stamps) in enumerate(tqdm(list(zip(segments, times, strict=True)), unit="sheet",
                                                desc="contact sheets", disable=None if progress else True,
                                                leave=False)):
        sheet = folder / f"movement_{i + 1:03d}.png"
        _contact_sheet(sheet, csv, i, segment, [(t, images.get(t)) for t in stamps], features,
                       config.segmentation.tau)
        sheets.append(sheet)
    index = index_path(csv)
    _write_index(index, csv, bag, segments, sheets, features)
    return Draft(csv, index, sheets, features)


def _frame_count(bag: Path, topic: str | None) -> int | None:
    """Frames on the image topic, for the progress bar (None when the bag cannot be opened: extract says why)."""
    try:
        reader = open_reader(bag)
    except BagError:
        return None
    try:
        name, _ = choose_image_topic(reader, bag, topic)
        return sum(c.msgcount for c in reader.connections if c.topic == name) or None
    except BagError:
        return None
    finally:
        reader.close()


def _sheet_times(segment: Segment, n: int) -> list[int]:
    """`n` stamps spread evenly from the movement's start to its end."""
    return [int(t) for t in np.linspace(segment.start_ns, segment.end_ns, max(1, n)).round()]


def _pick_frames(bag: Path, topic: str, targets: Sequence[int], progress: bool) -> dict[int, np.ndarray]:
    """The frame nearest to each target stamp, decoded to grayscale (frames in log order, one pass)."""
    order = sorted(set(targets))
    chosen: dict[int, Frame] = {}
    reader = open_reader(bag)
    try:
        previous: Frame | None = None
        i = 0
        frames = iter_frames(reader, topic, ReadReport(bag))
        for frame in tqdm(frames, unit="frame", desc="frames for the sheets", disable=None if progress else True,
                          leave=False):
            while i < len(order) and order[i] <= frame.stamp_ns:
                t = order[i]
                near_previous = previous is not None and t - previous.stamp_ns < frame.stamp_ns - t
                chosen[t] = previous if near_previous and previous is not None else frame
                i += 1
            if i == len(order):
                break
            previous = frame
        if previous is not None:  # targets after the last frame read (a partly read bag)
            for t in order[i:]:
                chosen[t] = previous
    finally:
        reader.close()
    decoded: dict[int, np.ndarray] = {}
    images: dict[int, np.ndarray] = {}
    for t, frame in chosen.items():
        key = id(frame)
        if key not in decoded:
            try:
                decoded[key] = message_to_gray(frame.msg)
            except ImageError:
                continue  # shown as a blank panel; the feature run already counted it
        images[t] = decoded[key]
    return images


def _contact_sheet(path: Path, csv: Path, row: int, segment: Segment, frames: list[tuple[int, np.ndarray | None]],
                   features: BagFeatures, tau: float) -> None:
    """A few frames across the movement, V(t) beneath with the movement shaded and the frames' times marked."""
    origin = features.origin_ns
    start_s, end_s = (segment.start_ns - origin) / 1e9, (segment.end_ns - origin) / 1e9
    fig = plt.figure(figsize=(2.2 * len(frames), 4.6), dpi=80)
    grid = fig.add_gridspec(2, len(frames), height_ratios=(1.25, 1.0))
    for j, (stamp, image) in enumerate(frames):
        ax = fig.add_subplot(grid[0, j])
        if image is not None:
            ax.imshow(image, cmap="gray")
        else:
            ax.text(0.5, 0.5, "frame not\ndecodable", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        ax.set_title(f"{(stamp - origin) / 1e9:.2f} s", fontsize=9)
    ax = fig.add_subplot(grid[1, :])
    t = (features.stamps - origin) / 1e9
    shown = (t >= start_s - CONTEXT_S) & (t <= end_s + CONTEXT_S)
    ax.plot(t[shown], features.speeds[shown], color="tab:blue", lw=1.5, label="V(t)")
    ax.axvspan(start_s, end_s, color="tab:orange", alpha=0.2, label="movement")
    ax.axhline(tau, color="grey", ls="--", lw=1, label=f"tau = {tau:g} px/s")
    for stamp, _ in frames:
        ax.axvline((stamp - origin) / 1e9, color="black", lw=0.6, alpha=0.6)
    ax.set_xlim(start_s - CONTEXT_S, end_s + CONTEXT_S)
    ax.set_xlabel("time from the first frame [s]")
    ax.set_ylabel("V(t) [px/s]")
    ax.legend(loc="upper right", fontsize=8)
    line = row + 2
    peak = float(np.max(segment.speeds)) if len(segment.speeds) else 0.0
    fig.suptitle(f"{csv.name} line {line}: movement {row + 1}, {start_s:.2f}-{end_s:.2f} s "
                 f"({segment.duration_s:.2f} s), peak V {peak:.0f} px/s", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, metadata={"Title": f"{csv.name} line {line}",
                                "Description": f"contact sheet of movement {row + 1} of {csv.name}, "
                                f"listed in {index_path(csv).name}"})
    plt.close(fig)


_HOW_TO = ("For each movement, look at its sheet and edit <code>{csv}</code>: for a transport of an object write "
           "<b>C</b> (careful) or <b>NC</b> (not careful) in the <code>label</code> column; for a movement that "
           "carries nothing (a reach, a return, anything else) write <b>other</b> in the <code>movement</code> "
           "column and leave <code>label</code> empty. Rows left with an empty label are skipped (and counted) by "
           "<code>carefulness evaluate</code> and <code>carefulness train</code>; give them the CSV with "
           "<code>--annotations {csv}</code>.")


def _write_index(index: Path, csv: Path, bag: Path, segments: Sequence[Segment], sheets: Sequence[Path],
                 features: BagFeatures) -> None:
    origin = features.origin_ns
    esc = html.escape
    rows = []
    for i, (segment, sheet) in enumerate(zip(segments, sheets, strict=True)):
        link = esc(f"{sheet.parent.name}/{sheet.name}")
        rows.append(f'<tr id="line-{i + 2}"><td>{i + 2}</td><td>{(segment.start_ns - origin) / 1e9:.2f}</td>'
                    f"<td>{(segment.end_ns - origin) / 1e9:.2f}</td><td>{segment.duration_s:.2f}</td>"
                    f'<td><a href="{link}"><img src="{link}" alt="movement {i + 1}" loading="lazy"></a></td></tr>')
    report = features.report
    read = esc(report.summary()) + (" &mdash; <b>partly read</b>: rows stop where the damage begins"
                                    if report.partial else "")
    body = "\n".join(rows) if rows else '<tr><td colspan="5">no movement was detected</td></tr>'
    index.write_text(f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Draft annotations: {esc(bag.name)}</title>
<style>body{{font-family:sans-serif;margin:1.5em}} td{{vertical-align:top;padding:0.3em 0.8em}}
img{{max-width:900px;width:100%}} th{{text-align:left}}</style></head><body>
<h1>Draft annotations of {esc(str(bag))}</h1>
<p>{_HOW_TO.format(csv=esc(csv.name))}</p>
<p>{len(segments)} movements detected in {features.duration_s:.1f} s of video ({features.frames} frames; {read}).
Times are seconds from the first camera frame.</p>
<table><tr><th>CSV line</th><th>start_s</th><th>end_s</th><th>duration [s]</th><th>contact sheet</th></tr>
{body}
</table></body></html>
""")


def check_annotations(csv: Path, bag: Path) -> list[int]:
    """Lines of `csv` still unlabelled; AnnotationError when a row lies outside the bag's recording.

    The recording's length is the bag's as its metadata gives it (all topics, by log time), so a CSV of another,
    longer bag is caught, and a damaged bag is measured by what it was meant to hold.
    """
    unlabelled = unlabelled_rows(csv)
    duration_s = recorded_duration_s(bag)
    if duration_s is None:
        return unlabelled  # the run that reads the bag says what is wrong with it
    outside = rows_outside(csv, duration_s, RANGE_TOLERANCE_S)
    if outside:
        line, start, end = outside[0]
        more = f" (and {len(outside) - 1} more rows)" if len(outside) > 1 else ""
        raise AnnotationError(f"{csv}:{line}: the row {start:.2f}-{end:.2f} s lies outside the bag {bag} "
                              f"(0.00-{duration_s:.2f} s from its first frame){more}; is it the CSV of another bag?")
    return unlabelled


def recorded_duration_s(bag: Path) -> float | None:
    """The bag's duration from metadata.yaml (or its reader for a bare file); None when it cannot be told."""
    meta = bag / "metadata.yaml"
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            return float(info["duration"]["nanoseconds"]) / 1e9
        except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
            return None
    try:
        reader = open_reader(bag)
    except BagError:
        return None
    try:
        duration = getattr(reader, "duration", None)
        return duration / 1e9 if isinstance(duration, int) else None
    finally:
        reader.close()
