"""Image files into rosbag2: one file as a frame, folders of them, and the staging and summary every importer shares."""

from __future__ import annotations

import csv
import heapq
import re
import shutil
from collections import Counter
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from decimal import Decimal, InvalidOperation
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.io.bags import BagWriter
from carefulness_ros.io.errors import ImporterError
from carefulness_ros.io.synthetic import EPOCH_NS

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".ppm", ".pgm", ".bmp")
# files a CompressedImage carries as they are (format field of the message)
PASSTHROUGH = {".jpg": "jpeg", ".jpeg": "jpeg", ".png": "png"}
ENCODINGS = ("native", "raw", "compressed")
# --stamps values below this [s] (before 2001-09-09) are read as seconds from the recording's start
ABSOLUTE_STAMP_S = 1_000_000_000
NAMES_SHOWN = 3  # file names a summary lists per reason before "and N more"


def seconds_ns(text: str) -> int | None:
    """Seconds written as decimal text, exactly in nanoseconds; None when `text` is not a finite number."""
    try:
        seconds = Decimal(text.strip())
    except InvalidOperation:
        return None
    return int(seconds * 1_000_000_000) if seconds.is_finite() else None


def natural_key(name: str) -> tuple[tuple[int, int | str], ...]:
    """Sort key that orders frame_2 before frame_10 (digit runs compare as numbers)."""
    return tuple((0, int(part)) if part.isdigit() else (1, part) for part in re.split(r"(\d+)", name) if part)


def image_files(folder: Path) -> list[Path]:
    """The image files directly in `folder`, in natural name order."""
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
    return sorted(files, key=lambda p: natural_key(p.name))


def check_topic(name: str) -> str:
    """`name` if it is a valid (relative or absolute) ROS topic name; ImporterError otherwise."""
    tokens = name[1:].split("/") if name.startswith("/") else name.split("/")
    if not name or not all(re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", t) for t in tokens):
        raise ImporterError(f"{name!r} is not a ROS topic name; use letters, digits and _ between slashes, "
                            "each part starting with a letter (for example left/image_raw)")
    return name


@dataclass(frozen=True)
class LoadedImage:
    """One image file decoded: BGR or 2-D mono pixels (uint8, or uint16 for 16-bit mono), and its bytes."""

    pixels: np.ndarray
    data: bytes
    fmt: str  # 'jpeg' or 'png' when a CompressedImage can carry `data` as it is, else ''

    @property
    def encoding(self) -> str:
        if self.pixels.ndim == 2:
            return "mono16" if self.pixels.dtype == np.uint16 else "mono8"
        return "rgb8"


def load_image(path: Path) -> LoadedImage:
    """Read and decode an image file; ImporterError saying why it cannot be used."""
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ImporterError(f"{path}: cannot be read ({err.strerror})") from err
    pixels = None
    if data:
        try:
            pixels = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        except cv2.error:
            pixels = None
    if pixels is None or pixels.size == 0:
        raise ImporterError(f"{path}: does not decode as an image (empty, cut short or not {path.suffix[1:]})")
    if pixels.dtype not in (np.uint8, np.uint16):
        raise ImporterError(f"{path}: has {pixels.dtype} pixels; only 8-bit images and 16-bit mono are imported")
    if pixels.ndim == 3 and pixels.shape[2] == 1:
        pixels = pixels[:, :, 0]
    elif pixels.ndim == 3 and pixels.shape[2] == 4:
        pixels = cv2.cvtColor(pixels, cv2.COLOR_BGRA2BGR)
    if pixels.ndim == 3 and pixels.dtype == np.uint16:  # 16-bit colour: rgb8 keeps the high byte
        pixels = np.right_shift(pixels, 8).astype(np.uint8)
    fmt = PASSTHROUGH.get(path.suffix.lower(), "")
    return LoadedImage(pixels, data, fmt)


@dataclass
class FrameStream:
    """The image files of one topic with their stamps, in time order, and what its reader already left out."""

    topic: str
    source: str  # what the frames come from, for the summary
    frames: list[tuple[int, Path]]  # (stamp [ns], image file)
    skipped: dict[str, list[str]] = field(default_factory=dict)  # reason -> file names
    lost: int = 0  # frames the recording lost (counter jumps, time gaps), as its reader counted them
    lost_detail: str = ""  # one line saying how
    notes: list[str] = field(default_factory=list)

    def skip(self, reason: str, name: str) -> None:
        self.skipped.setdefault(reason, []).append(name)


@dataclass
class TopicSummary:
    """What was written on one topic."""

    topic: str
    source: str
    frames: int = 0
    first_ns: int = 0
    last_ns: int = 0
    sizes: Counter[tuple[int, int]] = field(default_factory=Counter)
    encodings: Counter[str] = field(default_factory=Counter)
    skipped: dict[str, list[str]] = field(default_factory=dict)
    lost: int = 0
    lost_detail: str = ""
    notes: list[str] = field(default_factory=list)

    @property
    def span_s(self) -> float:
        return (self.last_ns - self.first_ns) / 1e9 if self.frames else 0.0

    @property
    def skipped_count(self) -> int:
        return sum(len(names) for names in self.skipped.values())

    def add(self, ns: int, width: int, height: int, encoding: str) -> None:
        if not self.frames:
            self.first_ns = ns
        self.last_ns = ns
        self.frames += 1
        self.sizes[(width, height)] += 1
        self.encodings[encoding] += 1

    def sentence(self) -> str:
        sizes = ", ".join(f"{w}x{h}" + (f" ({n})" if len(self.sizes) > 1 else "")
                          for (w, h), n in self.sizes.most_common())
        encodings = "/".join(e for e, _ in self.encodings.most_common())
        text = f"{self.topic} from {self.source}: {self.frames} frames"
        if self.frames:
            start = datetime.fromtimestamp(self.first_ns / 1e9, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
            text += f" {sizes} {encodings}, {self.span_s:.2f} s from {start}"
        if self.lost_detail:
            text += f"; {self.lost_detail}"
        if self.skipped:
            parts = []
            for reason, names in self.skipped.items():
                shown = ", ".join(names[:NAMES_SHOWN]) + (f" and {len(names) - NAMES_SHOWN} more"
                                                          if len(names) > NAMES_SHOWN else "")
                parts.append(f"{len(names)} {reason}: {shown}")
            files = "image file" if self.skipped_count == 1 else "image files"
            text += f"; {self.skipped_count} {files} skipped ({'; '.join(parts)})"
        return text + "".join(f"; {note}" for note in self.notes)


@dataclass
class ImportSummary:
    """What an import wrote, for the one paragraph the command prints."""

    out: Path
    storage: str
    topics: list[TopicSummary]
    annotations: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def frames(self) -> int:
        return sum(t.frames for t in self.topics)

    def paragraph(self) -> str:
        text = f"wrote {self.out} ({self.storage}): " + "; ".join(t.sentence() for t in self.topics)
        if self.annotations:
            text += f"; {self.annotations} annotated movements on ground_truth/movements"
        return text + "".join(f"; {note}" for note in self.notes) + "."


@dataclass(frozen=True)
class BagOptions:
    """How frames are stored: native keeps JPEG/PNG files as CompressedImage bytes and decodes the others into
    raw Image frames; raw decodes every file; compressed stores every frame as a CompressedImage."""

    encoding: str = "native"
    storage: str = "mcap"
    jpeg_quality: int = 90

    def compressed(self, files: Sequence[Path]) -> bool:
        if self.encoding not in ENCODINGS:
            raise ImporterError(f"frame encoding {self.encoding!r} is not one of {', '.join(ENCODINGS)}")
        if self.encoding == "native":
            return bool(files) and all(p.suffix.lower() in PASSTHROUGH for p in files)
        return self.encoding == "compressed"


def write_streams(streams: Sequence[FrameStream], out: Path, options: BagOptions | None = None,
                  annotations: Sequence[Annotation] = (), progress: bool = True, desc: str = "import") -> ImportSummary:
    """Write the streams' frames (merged in time order) and `annotations` into the new bag `out`.

    A missing or undecodable image file, and a frame whose stamp is not after its topic's previous one, is counted
    in the summary and skipped.
    """
    options = options or BagOptions()
    packed = [options.compressed([p for _, p in s.frames]) for s in streams]
    summaries = [TopicSummary(f"{s.topic}/compressed" if c else s.topic, s.source,
                              skipped={k: list(v) for k, v in s.skipped.items()}, lost=s.lost,
                              lost_detail=s.lost_detail, notes=list(s.notes)) for s, c in zip(streams, packed,
                                                                                                 strict=True)]
    merged = heapq.merge(*[[(ns, i, path) for ns, path in s.frames] for i, s in enumerate(streams)])
    last = [0] * len(streams)
    bar = tqdm(total=sum(len(s.frames) for s in streams), unit="frame", desc=desc,
               disable=None if progress else True, leave=False)
    with BagWriter(out, image_topic=streams[0].topic, compressed=packed[0], storage=options.storage,
                   jpeg_quality=options.jpeg_quality) as writer:
        for s, c in zip(streams[1:], packed[1:], strict=True):
            writer.add_camera(s.topic, c)
        for ns, i, path in merged:
            bar.update()
            summary, camera = summaries[i], streams[i].topic
            name = _shown_name(path, streams[i].source)
            if ns <= last[i]:
                summary.skipped.setdefault("stamped no later than the frame before", []).append(name)
                continue
            if not path.is_file():
                summary.skipped.setdefault("missing", []).append(name)
                continue
            try:
                image = load_image(path)
            except ImporterError:
                summary.skipped.setdefault("unreadable", []).append(name)
                continue
            h, w = image.pixels.shape[:2]
            if packed[i] and image.fmt:
                writer.write_compressed(ns, image.data, image.fmt, camera)
                summary.add(ns, w, h, image.fmt)
            else:
                writer.write_frame(ns, image.pixels, camera)
                summary.add(ns, w, h, ("png" if image.pixels.dtype == np.uint16 else "jpeg") if packed[i]
                            else image.encoding)
            last[i] = ns
        for a in annotations:
            writer.write_annotation(a)
    bar.close()
    empty = [s for s in summaries if s.frames == 0]
    if empty:
        raise ImporterError(f"{empty[0].source}: none of its image files could be read ({empty[0].sentence()}); "
                            "check that the image files are there and are images")
    return ImportSummary(out, options.storage, summaries, len(annotations))


def _shown_name(path: Path, source: str) -> str:
    """The file's name as the summary shows it: relative to its source folder where it lies below it."""
    try:
        return path.relative_to(source).as_posix()
    except ValueError:
        return path.name


def _replaceable(out: Path, marker: str) -> bool:
    return out.is_dir() and not out.is_symlink() and ((out / marker).is_file() or not any(out.iterdir()))


def check_output(out: Path, force: bool, marker: str = "metadata.yaml") -> None:
    """Refuse an existing `out` unless `force` is given and `out` is what this importer writes (holds `marker`)."""
    if not (out.exists() or out.is_symlink()):
        return
    if not force:
        raise ImporterError(f"{out} already exists; give --force to replace it, or choose another output")
    if not _replaceable(out, marker):
        raise ImporterError(f"{out} exists and is not an output of this importer (no {marker} in it); --force "
                            "replaces only those, so remove it yourself or choose another output")


@contextmanager
def staged_output(out: Path, force: bool = False, marker: str = "metadata.yaml") -> Iterator[Path]:
    """The path to write `out` at: <out>.partial/<name>, renamed to `out` when the block succeeds and removed
    when it fails or is interrupted, so a partial output never stands where a complete one is expected."""
    check_output(out, force, marker)
    partial = out.with_name(out.name + ".partial")
    if partial.is_dir() and not partial.is_symlink():
        shutil.rmtree(partial)  # left by an interrupted run of this importer
    elif partial.exists() or partial.is_symlink():
        raise ImporterError(f"{partial} exists and is not a directory; remove it, the import writes there first")
    partial.mkdir(parents=True)
    target = partial / out.name
    try:
        yield target
        if not target.exists():
            raise ImporterError(f"{out}: nothing was written")
        if out.exists() or out.is_symlink():  # --force, checked above
            old = partial / (out.name + ".old")
            out.rename(old)
        target.rename(out)
    finally:
        shutil.rmtree(partial, ignore_errors=True)


def read_stamps(path: Path) -> dict[str, tuple[int, int]]:
    """A CSV of `file,stamp_s` rows: file name -> (line, stamp [ns]); ImporterError naming the line otherwise."""
    try:
        text = path.read_text()
    except OSError as err:
        raise ImporterError(f"cannot read the stamps file {path}: {err.strerror}") from err
    except UnicodeDecodeError as err:
        raise ImporterError(f"{path}: is not a text CSV file; give a CSV with the columns file,stamp_s") from err
    rows = list(csv.reader(text.splitlines()))
    if not rows or [c.strip() for c in rows[0][:2]] != ["file", "stamp_s"]:
        raise ImporterError(f"{path}: the first line must be the header file,stamp_s")
    out: dict[str, tuple[int, int]] = {}
    seen: dict[int, int] = {}
    for lineno, row in enumerate(rows[1:], start=2):
        if not "".join(row).strip():
            continue
        name = row[0].strip() if row else ""
        ns = seconds_ns(row[1]) if len(row) > 1 else None
        if not name or ns is None or ns < 0:
            raise ImporterError(f"{path}:{lineno}: expected a file name and a stamp in seconds (>= 0), "
                                f"found {','.join(row)!r}")
        if name in out:
            raise ImporterError(f"{path}:{lineno}: {name} is listed twice (first on line {out[name][0]})")
        if ns in seen:
            raise ImporterError(f"{path}:{lineno}: stamp {row[1].strip()} repeats line {seen[ns]}'s; each frame needs "
                                "its own time")
        out[name] = (lineno, ns)
        seen[ns] = lineno
    if not out:
        raise ImporterError(f"{path}: lists no file; add rows of file,stamp_s below the header")
    return out


def folder_stream(folder: Path, rate_hz: float | None = None, stamps: Path | None = None,
                  topic: str = "camera/image_raw") -> FrameStream:
    """The image files of `folder` (natural name order) timed at `rate_hz` or by the `stamps` CSV."""
    if not folder.is_dir():
        raise ImporterError(f"{folder}: no such folder; give the folder that holds the image files")
    if (rate_hz is None) == (stamps is None):
        raise ImporterError("give either a frame rate or a stamps file, not both and not neither")
    files = image_files(folder)
    others = sorted({p.suffix.lower() or p.name for p in folder.iterdir() if p.is_file() and p not in files})
    if not files:
        raise ImporterError(f"{folder}: holds no image files ({', '.join(IMAGE_SUFFIXES)})")
    stream = FrameStream(check_topic(topic), str(folder), [])
    if others:
        count = sum(1 for p in folder.iterdir() if p.is_file() and p not in files)
        stream.notes.append(f"{count} files that are not images ignored ({', '.join(others[:5])})")
    if rate_hz is not None:
        if not rate_hz > 0:
            raise ImporterError(f"the frame rate must be positive, not {rate_hz}")
        stream.frames = [(EPOCH_NS + round(i * 1e9 / rate_hz), p) for i, p in enumerate(files)]
        return stream
    assert stamps is not None
    listed = read_stamps(stamps)
    relative = min(ns for _, ns in listed.values()) < ABSOLUTE_STAMP_S * 1_000_000_000
    if relative:
        stream.notes.append(f"the stamps of {stamps.name} are below {ABSOLUTE_STAMP_S:.0e} s, so they are read as "
                            "seconds from the recording's start")
    origin = EPOCH_NS if relative else 0
    stream.frames = sorted((origin + ns, folder / name) for name, (_, ns) in listed.items())
    for p in files:
        if p.name not in listed:
            stream.skip("not in the stamps file", p.name)
    return stream


def import_images(folder: Path, out: Path, rate_hz: float | None = None, stamps: Path | None = None,
                  topic: str = "camera/image_raw", options: BagOptions | None = None, force: bool = False,
                  progress: bool = True) -> ImportSummary:
    """A folder of image files into the bag `out`, each frame at its native size."""
    stream = folder_stream(folder, rate_hz, stamps, topic)
    with staged_output(out, force) as target:
        summary = write_streams([stream], target, options, progress=progress, desc=f"import {folder.name}")
    summary.out = out
    return summary
