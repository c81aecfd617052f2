"""Annotation drafting: a bag's detected movements as CSV rows to label, with a contact sheet per movement.

The movements are the segments of the feature stages (the same code as the live nodes and `evaluate`);
a person then writes C or NC into each transport's label by looking at its sheet. The index also shows the
whole bag's V(t) in strips with every drafted movement shaded and numbered, so a movement the front end missed
shows as a bump with no row, and its row can be added by hand. The completed CSV is checked against its bag
before `evaluate` and `train` use it.
"""

from __future__ import annotations

import html
import os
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
from carefulness_ros.core.front_end import FrontEndConfig
from carefulness_ros.core.segmentation import Segment
from carefulness_ros.io.annotations import rows_outside, unlabelled_rows, write_csv
from carefulness_ros.io.bags import Frame, ReadReport, choose_image_topic, iter_frames, open_reader
from carefulness_ros.io.errors import AnnotationError, BagError, ImageError
from carefulness_ros.io.extract import BagFeatures, extract
from carefulness_ros.io.images import message_to_gray

FRAMES_PER_SHEET = 5
CONTEXT_S = 1.0  # V(t) shown before and after the movement on its sheet
RANGE_TOLERANCE_S = 1.0  # a row may overhang the recording by this much (rounding, a last frame dropped)
STRIP_S = 60.0  # seconds of V(t) per strip of the index's whole-bag view: a second is 18 px wide, readable to 0.1 s


@dataclass(frozen=True)
class Draft:
    """What `draft_annotations` wrote, and what it was computed from."""

    csv: Path
    index: Path
    sheets: list[Path]  # one per CSV row, in row order (row i is CSV line i + 2)
    features: BagFeatures
    strips: list[Path]  # the whole bag's V(t), STRIP_S seconds each, the rows' movements shaded


def sheets_dir(csv: Path) -> Path:
    """Where the contact sheets of a draft CSV live: beside it, named after it."""
    return csv.with_name(csv.stem + "_sheets")


def index_path(csv: Path) -> Path:
    return csv.with_suffix(".html")


def strips_dir(csv: Path) -> Path:
    """Where the whole-bag V(t) strips of a draft CSV live: beside it, named after it."""
    return csv.with_name(csv.stem + "_vt")


def draft_annotations(bag: Path, csv: Path, config: FrontEndConfig | None = None, topic: str | None = None,
                      frames_per_sheet: int = FRAMES_PER_SHEET, use_cache: bool = True,
                      progress: bool = True) -> Draft:
    """Write `csv` (one unlabelled transport row per detected movement), its contact sheets, the whole bag's V(t)
    in strips and an HTML index; the CSV comes last, so a draft that stopped part way leaves none."""
    config = config or FrontEndConfig()
    total = _frame_count(bag, topic)
    bar = tqdm(total=total, unit="frame", desc=f"movements in {bag.name}", disable=None if progress else True,
               leave=False)
    try:
        features = extract(bag, config, topic, None, use_cache, on_frame=bar.update)
    finally:
        bar.close()
    segments = features.segments
    csv.parent.mkdir(parents=True, exist_ok=True)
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
    strips = _write_strips(strips_dir(csv), csv, segments, features, config.segmentation.tau, progress)
    index = index_path(csv)
    _write_index(index, csv, bag, segments, sheets, features, strips)
    partial = csv.with_name(f".{csv.name}.partial")
    try:
        write_csv(partial, [Annotation(s.start_ns, s.end_ns, "transport", "") for s in segments], features.origin_ns)
        os.replace(partial, csv)
    finally:
        partial.unlink(missing_ok=True)
    return Draft(csv, index, sheets, features, strips)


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


def _strip_spans(duration_s: float) -> list[tuple[float, float]]:
    """(start, end) [s from the first frame] of each strip: STRIP_S each, the last one to the 5 s past the end."""
    count = max(1, int(np.ceil(duration_s / STRIP_S - 1e-9)))
    end = max(5.0, 5.0 * np.ceil(duration_s / 5.0))
    return [(k * STRIP_S, min((k + 1) * STRIP_S, end)) for k in range(count)]


def _write_strips(folder: Path, csv: Path, segments: Sequence[Segment], features: BagFeatures, tau: float,
                  progress: bool) -> list[Path]:
    """The whole bag's V(t), STRIP_S seconds a strip, each drafted movement shaded and numbered with its CSV line;
    V(t) over every moving blob beside it where the followed region kept only some."""
    folder.mkdir(exist_ok=True)
    for stale in folder.glob("vt_*.png"):  # from an earlier draft of a longer bag
        stale.unlink()
    if not len(features.stamps):
        return []
    origin = features.origin_ns
    t = (features.stamps - origin) / 1e9
    every_blob = features.speeds_all if len(features.speeds_all) == len(t) else None
    top = max(3.0 * tau, 1.15 * float(np.percentile(features.speeds, 99.5)))  # one scale for every strip
    spans = [((s.start_ns - origin) / 1e9, (s.end_ns - origin) / 1e9) for s in segments]
    strips = []
    for k, (lo, hi) in enumerate(tqdm(_strip_spans(features.duration_s), unit="strip", desc="V(t) strips",
                                      disable=None if progress else True, leave=False)):
        fig, ax = plt.subplots(figsize=(max(4.0, 14.0 * (hi - lo) / STRIP_S), 2.6), dpi=80)  # one time scale
        shown = (t >= lo - 0.5) & (t <= hi + 0.5)
        if every_blob is not None:
            ax.plot(t[shown], every_blob[shown], color="0.65", lw=0.9)
        ax.plot(t[shown], features.speeds[shown], color="tab:blue", lw=1.2)
        ax.axhline(tau, color="grey", ls="--", lw=0.8)
        for row, (start, end) in enumerate(spans):
            if end < lo or start > hi:
                continue
            ax.axvspan(start, end, color="tab:orange", alpha=0.25)
            ax.text(max(start, lo), 0.97 * top, f"line {row + 2}", fontsize=7, va="top", clip_on=True)
        ax.set_xlim(lo, hi)
        ax.set_ylim(0.0, top)
        ax.set_xticks(np.arange(lo, hi + 1e-9, 5.0))
        ax.set_xticks(np.arange(lo, hi + 1e-9, 1.0), minor=True)
        ax.grid(axis="x", which="both", alpha=0.3)
        ax.set_xlabel("time from the first frame [s]")
        ax.set_ylabel("V(t) [px/s]")
        ax.set_title(f"{csv.name}, {lo:.0f}-{hi:.0f} s (tau {tau:g} px/s dashed)", fontsize=8, loc="left")
        fig.tight_layout()
        strip = folder / f"vt_{k + 1:03d}.png"
        fig.savefig(strip, metadata={"Title": f"{csv.name} V(t) {lo:.0f}-{hi:.0f} s",
                                     "Description": f"V(t) of the bag with the movements of {csv.name} shaded, "
                                     f"listed in {index_path(csv).name}"})
        plt.close(fig)
        strips.append(strip)
    return strips


_HOW_TO = ("For each movement, look at its sheet and edit <code>{csv}</code>: for a transport of an object write "
           "<b>C</b> (careful) or <b>NC</b> (not careful) in the <code>label</code> column; for a movement that "
           "carries nothing (a reach, a return, anything else) write <b>other</b> in the <code>movement</code> "
           "column and leave <code>label</code> empty. Rows left with an empty label are skipped (and counted) by "
           "<code>carefulness evaluate</code> and <code>carefulness train</code>; give them the CSV with "
           "<code>--annotations {csv}</code>.")


_MISSED = ("The whole recording's V(t) (blue; grey where it differs: V(t) over every moving blob; dashed: tau), a "
           "minute a strip, every drafted movement shaded orange and marked with its CSV line. A bump with no shaded "
           "span is a movement the front end missed (too short, under tau, or seen only over every blob): if it is "
           "a transport, add its row to <code>{csv}</code>, <code>start_s,end_s,transport,C</code> (or "
           "<code>NC</code>), with the times read off its strip.")


def _write_index(index: Path, csv: Path, bag: Path, segments: Sequence[Segment], sheets: Sequence[Path],
                 features: BagFeatures, strips: Sequence[Path] = ()) -> None:
    origin = features.origin_ns
    esc = html.escape
    spans = _strip_spans(features.duration_s)
    rows = []
    for i, (segment, sheet) in enumerate(zip(segments, sheets, strict=True)):
        link = esc(f"{sheet.parent.name}/{sheet.name}")
        start_s = (segment.start_ns - origin) / 1e9
        k = min(max(0, int(start_s // STRIP_S)), len(strips) - 1)
        where = f' <a href="#vt-{k + 1}">V(t)</a>' if strips else ""
        rows.append(f'<tr id="line-{i + 2}"><td>{i + 2}{where}</td><td>{start_s:.2f}</td>'
                    f"<td>{(segment.end_ns - origin) / 1e9:.2f}</td><td>{segment.duration_s:.2f}</td>"
                    f'<td><a href="{link}"><img src="{link}" alt="movement {i + 1}" loading="lazy"></a></td></tr>')
    views = "\n".join(f'<p id="vt-{k + 1}">{lo:.0f}-{hi:.0f} s<br><img class="vt" '
                       f'src="{esc(f"{strip.parent.name}/{strip.name}")}" alt="V(t) from {lo:.0f} to {hi:.0f} s" '
                       'loading="lazy"></p>' for k, (strip, (lo, hi)) in enumerate(zip(strips, spans, strict=False)))
    whole = (f'<h2 id="whole">V(t) of the whole recording</h2>\n<p>{_MISSED.format(csv=esc(csv.name))}</p>\n'
             f"{views}\n" if strips else "")
    missed_link = ' A movement with no row: see <a href="#whole">V(t) of the whole recording</a>.' if strips else ""
    report = features.report
    read = esc(report.summary()) + (" &mdash; <b>partly read</b>: rows stop where the damage begins"
                                    if report.partial else "")
    body = "\n".join(rows) if rows else '<tr><td colspan="5">no movement was detected</td></tr>'
    index.write_text(f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Draft annotations: {esc(bag.name)}</title>
<style>body{{font-family:sans-serif;margin:1.5em}} td{{vertical-align:top;padding:0.3em 0.8em}}
img{{max-width:900px;width:100%}} img.vt{{max-width:1120px}} th{{text-align:left}}</style></head><body>
<h1>Draft annotations of {esc(str(bag))}</h1>
<p>{_HOW_TO.format(csv=esc(csv.name))}</p>
<p>{len(segments)} movements detected in {features.duration_s:.1f} s of video ({features.frames} frames; {read}).
Times are seconds from the first camera frame.{missed_link}</p>
<h2>Drafted movements</h2>
<table><tr><th>CSV line</th><th>start_s</th><th>end_s</th><th>duration [s]</th><th>contact sheet</th></tr>
{body}
</table>
{whole}</body></html>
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
