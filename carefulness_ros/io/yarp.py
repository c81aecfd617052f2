"""yarpdatadumper image dumps: reading data.log and info.log, accounting for lost frames, and import into rosbag2.

A dump folder holds `data.log`, one line per stored item, `counter time [time] file [pixel code]` (the sender's
envelope counter, the sender's and/or the receiver's time in seconds, the image file `00000000.ppm` and since
2012 its YARP pixel code such as `[rgb]`), and the image files (.ppm/.pgm by default, .jpg or .png with
--type image_jpg/image_png). Dumps since November 2012 describe themselves in `info.log` beside it
(`Type: Image;`, `Stamp: tx+rx;`, `[time] /port [connected]`); older ones start data.log with `Type: Image:ppm;`
and note their sources as `Source: /port [connected]` lines. Every form is read here (robotology/yarp,
src/yarpdatadumper/main.cpp).
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from carefulness_ros.io.errors import YarpDumpError
from carefulness_ros.io.image_folder import (
    IMAGE_SUFFIXES,
    BagOptions,
    FrameStream,
    ImportSummary,
    check_topic,
    seconds_ns,
    staged_output,
    write_streams,
)

GAP_PERIODS = 1.5  # a time step longer than this many median frame periods is a gap with frames lost
# header and source lines of data.log and info.log, in every form the dumper has written
_HEADER = re.compile(r"^(Type:|Stamp:|Source:|Acquiring from Source:|\[)")


@dataclass(frozen=True)
class LogEntry:
    """One data.log line."""

    line: int
    counter: int  # the sender's envelope counter
    times_ns: tuple[int, ...]  # as logged: (tx,), (rx,) or (tx, rx), exactly [ns]; 0 where not a valid time
    file: str
    pixel: str = ""  # the YARP pixel code after the file name (rgb, mono, ...), '' when absent


@dataclass
class YarpDump:
    """A dump folder as its logs describe it."""

    path: Path
    data_type: str  # Image, Image:jpg, Image:png, Image:ppm ('' when the dump does not say)
    stamp_kinds: tuple[str, ...]  # whose times each line holds: ('tx',), ('rx',), ('tx', 'rx'); () unknown
    port: str  # the port it was recorded from ('' when not logged)
    entries: list[LogEntry]
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class LostFrames:
    """Frames a recording lost, by the sender's counter and by gaps in time."""

    counter_lost: int = 0  # frames skipped by the counter's jumps
    jumps: int = 0
    largest_jump: int = 0
    counter_step: int = 1  # the counter's usual step (yarpdatadumper --downsample n steps by n)
    restarts: int = 0  # the counter went back or repeated (the sender was restarted)
    counter_usable: bool = True  # False when the counter does not count (constant or mostly not increasing)
    time_lost: int = 0  # frames that fit into the gaps in time
    gaps: int = 0
    longest_gap_s: float = 0.0
    longest_gap_at_s: float = 0.0  # seconds after the first frame
    period_s: float = 0.0

    @property
    def count(self) -> int:
        """The frames lost: by the counter where it counts, else by the gaps in time."""
        return self.counter_lost if self.counter_usable else self.time_lost

    def sentence(self) -> str:
        if self.count == 0 and self.gaps == 0 and self.restarts == 0:
            return "no frame lost (counter and times continuous)"
        parts = []
        if self.counter_usable and self.jumps:
            step = f", its usual step being {self.counter_step}" if self.counter_step > 1 else ""
            parts.append(f"the counter jumps {_times(self.jumps)} (by up to {self.largest_jump}{step})")
        elif not self.counter_usable:
            parts.append("the counter does not count, so they are counted from the gaps in time")
        if self.restarts:
            parts.append(f"the counter restarts {_times(self.restarts)}")
        if self.gaps:
            parts.append(f"the time between frames exceeds {GAP_PERIODS} periods of {self.period_s * 1e3:.1f} ms "
                         f"{_times(self.gaps)} (longest {self.longest_gap_s:.2f} s, {self.longest_gap_at_s:.2f} s in)")
        return f"{self.count} {'frame' if self.count == 1 else 'frames'} lost: " + ", ".join(parts)


def _times(n: int) -> str:
    return "once" if n == 1 else "twice" if n == 2 else f"{n} times"


def lost_frames(counters: Sequence[int], stamps_ns: Sequence[int]) -> LostFrames:
    """Counter jumps and time gaps of a dump's frames (in log order)."""
    if len(counters) < 2:
        return LostFrames()
    steps = np.diff(np.asarray(counters, np.int64))
    rising = steps[steps > 0]
    lost = LostFrames(counter_usable=len(rising) > len(steps) // 2)
    if lost.counter_usable:
        step = max(1, round(float(np.median(rising.astype(np.float64)))))
        over = rising[rising > step]
        lost_each = np.rint(over / step).astype(np.int64) - 1
        lost = dataclasses.replace(lost, counter_lost=int(lost_each.sum()), jumps=int((lost_each > 0).sum()),
                                   largest_jump=int(over.max()) if len(over) else 0, counter_step=step,
                                   restarts=int((steps <= 0).sum()))
    times = np.asarray(stamps_ns, np.int64)
    dts = np.diff(times)
    positive = dts[dts > 0]
    period = float(np.median(positive)) if len(positive) else 0.0
    long = np.flatnonzero(dts > GAP_PERIODS * period) if period > 0 else np.zeros(0, np.int64)
    if len(long):
        worst = int(long[int(np.argmax(dts[long]))])
        lost = dataclasses.replace(lost, time_lost=int((np.rint(dts[long] / period) - 1).sum()), gaps=len(long),
                                   longest_gap_s=float(dts[worst]) / 1e9,
                                   longest_gap_at_s=float(times[worst] - times[0]) / 1e9)
    return dataclasses.replace(lost, period_s=period / 1e9)


def _header_line(text: str, dump: YarpDump) -> None:
    """Take what a header or source line says into `dump`."""
    if text.startswith("Type:"):
        dump.data_type = text[len("Type:"):].split(";", maxsplit=1)[0].strip()
    elif text.startswith("Stamp:"):
        kinds = text[len("Stamp:"):].split(";", maxsplit=1)[0].strip()
        dump.stamp_kinds = tuple(k for k in ("tx", "rx") if k in kinds.split("+"))
    elif not dump.port:
        port = re.search(r"(/\S+)", text)
        dump.port = port.group(1) if port else ""


def _time_ns(token: str) -> int | None:
    """The logged seconds as exact nanoseconds (0 for nan, inf or <= 0), None when `token` is not a number."""
    if token.strip().lower().lstrip("+-") in ("nan", "inf", "infinity"):
        return 0
    ns = seconds_ns(token)
    return None if ns is None else max(ns, 0)


def _entry(tokens: list[str], lineno: int) -> LogEntry | None:
    """A data line's fields, or None when the line is not one."""
    if len(tokens) < 3 or not re.fullmatch(r"-?\d+", tokens[0]):
        return None
    i, times = 1, list[int]()
    while i < len(tokens) and len(times) < 2 and (ns := _time_ns(tokens[i])) is not None:
        times.append(ns)
        i += 1
    if not times or i >= len(tokens):
        return None
    rest = tokens[i + 1:]
    if not all(t.startswith("[") and t.endswith("]") for t in rest):
        return None
    return LogEntry(lineno, int(tokens[0]), tuple(times), tokens[i], rest[0][1:-1] if rest else "")


def read_dump(path: Path) -> YarpDump:
    """Parse a dump folder's logs; YarpDumpError naming the file and line of the first malformed line."""
    if not path.is_dir():
        raise YarpDumpError(f"{path}: no such folder; give the folder yarpdatadumper wrote (it holds data.log)")
    log = path / "data.log"
    if not log.is_file():
        inner = sorted(p.parent.name for p in path.glob("*/data.log"))
        if inner:
            raise YarpDumpError(f"{path} has no data.log but holds the dumps {', '.join(inner)}; import them as "
                                "topics with --topic NAME=DIR, one for each")
        raise YarpDumpError(f"{path} has no data.log, so it is not a yarpdatadumper folder")
    dump = YarpDump(path, "", (), "", [])
    info = path / "info.log"
    if info.is_file():
        for line in info.read_text(errors="replace").splitlines():
            if _HEADER.match(line.strip()):
                _header_line(line.strip(), dump)
    try:
        raw = log.read_bytes().decode("utf-8", errors="replace")
    except OSError as err:
        raise YarpDumpError(f"cannot read {log}: {err.strerror}") from err
    lines = raw.splitlines()
    for lineno, line in enumerate(lines, start=1):
        text = line.strip()
        if not text:
            continue
        if _HEADER.match(text):
            _header_line(text, dump)
            continue
        entry = _entry(text.split(), lineno)
        if entry is not None and dump.entries and len(entry.times_ns) != len(dump.entries[0].times_ns):
            raise YarpDumpError(f"{log}:{lineno}: has {len(entry.times_ns)} times where line {dump.entries[0].line} "
                                f"has {len(dump.entries[0].times_ns)}; a dump logs the same times on every line")
        if entry is None:
            if lineno == len(lines) and not raw.endswith("\n"):  # the dumper stopped while writing it
                dump.notes.append(f"the last line of data.log ({lineno}) is cut off and was left out")
                break
            raise YarpDumpError(f"{log}:{lineno}: expected 'counter time [time] file [code]', found {text[:80]!r}; "
                                "correct or delete this line")
        if Path(entry.file).suffix.lower() not in IMAGE_SUFFIXES:
            raise YarpDumpError(f"{log}:{lineno}: names {entry.file!r}, not an image file "
                                f"({', '.join(IMAGE_SUFFIXES)}); only image dumps can be imported")
        dump.entries.append(entry)
    kind = dump.data_type.split(":")[0].lower()
    if kind and kind != "image":
        raise YarpDumpError(f"{path}: holds {dump.data_type} data (Type: {dump.data_type}), not images; only image "
                            "dumps (yarpdatadumper --type image, image_jpg or image_png) can be imported")
    if not dump.entries:
        raise YarpDumpError(f"{log}: lists no frames; the dumper stored nothing in {path}")
    if len(dump.entries[0].times_ns) == 2:
        dump.stamp_kinds = ("tx", "rx")  # the dumper writes the sender's time first
    elif len(dump.stamp_kinds) != 1:
        dump.stamp_kinds = ()
    return dump


def time_index(dump: YarpDump, rx_time: bool) -> tuple[int, str]:
    """Which logged time stamps the frames (the sender's unless `rx_time`), and a note when not the one asked."""
    wanted = "rx" if rx_time else "tx"
    kinds = dump.stamp_kinds
    if wanted in kinds:
        return kinds.index(wanted), ""
    if not kinds:
        return 0, "its log does not say whose clock its times are (no 'Stamp:' line), so they are used as they are"
    if rx_time:
        raise YarpDumpError(f"--rx-time: {dump.path} logs only the sender's times (Stamp: tx); leave out --rx-time")
    return 0, "it logs only the receiver's times (recorded with --rxTime), so those are used"


def dump_stream(dump: YarpDump, topic: str, rx_time: bool = False) -> FrameStream:
    """The dump's frames stamped by the chosen time, its lost frames counted."""
    index, note = time_index(dump, rx_time)
    stream = FrameStream(check_topic(topic), str(dump.path), [], notes=list(dump.notes))
    if note:
        stream.notes.append(note)
    counters, stamps = [], []
    for entry in dump.entries:
        ns = entry.times_ns[index]
        if ns <= 0:
            stream.skip("without a time in data.log", entry.file)
            continue
        stream.frames.append((ns, dump.path / entry.file))
        counters.append(entry.counter)
        stamps.append(ns)
    lost = lost_frames(counters, stamps)
    stream.lost, stream.lost_detail = lost.count, lost.sentence()
    stream.frames.sort(key=lambda item: item[0])  # log order where stamps tie; rosbag2 wants time order
    return stream


def import_yarp(dumps: Sequence[tuple[str, Path]], out: Path, rx_time: bool = False,
                options: BagOptions | None = None, force: bool = False, progress: bool = True) -> ImportSummary:
    """Dump folders, each on its topic ((topic, folder) pairs), into the bag `out`; all logs are read (and any
    malformed line refused) before anything is written."""
    if not dumps:
        raise YarpDumpError("no dump folder given")
    topics = [check_topic(t) for t, _ in dumps]
    for name in set(topics):
        if topics.count(name) > 1:
            raise YarpDumpError(f"two dumps are given the topic {name}; give each dump its own topic")
    folders = [p.resolve() for _, p in dumps]
    for i, p in enumerate(folders):
        if p in folders[:i]:
            raise YarpDumpError(f"the dump {dumps[i][1]} is given twice; import each dump once")
    streams = [dump_stream(read_dump(path), topic, rx_time) for topic, path in dumps]
    with staged_output(out, force) as target:
        summary = write_streams(streams, target, options, progress=progress, desc=f"import {out.name}")
    summary.out = out
    return summary
