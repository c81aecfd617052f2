"""What a bag holds (topics, types, counts, rates, duration, storage, compression) and what damage was found."""

from __future__ import annotations

import datetime
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from carefulness_ros.io.bags import CHECKSUM_KEY, damage_of, open_reader, verify
from carefulness_ros.io.recovery import McapScan


@dataclass
class TopicInfo:
    topic: str
    msgtype: str
    messages: int  # read
    expected: int  # as the bag says (metadata.yaml or the MCAP summary)
    rate_hz: float | None  # from the log times; None with fewer than two messages


@dataclass
class BagInfo:
    path: str
    storage: str
    files: list[dict[str, Any]]  # name, bytes
    compression: str
    start: str | None  # ISO 8601 UTC of the first message read
    duration_s: float
    messages: int
    topics: list[TopicInfo] = field(default_factory=list)
    checksum: str = ""
    damage: str = ""  # the recovering reader's one line; '' for an intact bag

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _metadata(path: Path) -> dict[str, Any]:
    try:
        return dict(yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return {}


def _data_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    return sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))


def _compression(path: Path, files: list[Path], info: dict[str, Any], reader: Any) -> str:
    """Chunk compression of MCAP files (from their summaries) and rosbag2's file/message compression."""
    parts = []
    mode, fmt = info.get("compression_mode") or "", info.get("compression_format") or ""
    if mode and fmt:
        parts.append(f"rosbag2 {mode} compression: {fmt}")
    chunks: Counter[str] = Counter(getattr(reader, "compression", None) or {})
    if not chunks:
        for data in files:
            if data.suffix == ".mcap":
                scan = McapScan(data)
                try:
                    chunks.update(scan.summary_compressions())
                finally:
                    scan.close()
    if chunks:
        parts.append("MCAP chunks: " + ", ".join(f"{n} {kind}" for kind, n in sorted(chunks.items())))
    return "; ".join(parts) or "none"


def _checksum(path: Path, info: dict[str, Any]) -> str:
    if not path.is_dir() or not (info.get("custom_data") or {}).get(CHECKSUM_KEY):
        return "none recorded (not written by carefulness)"
    problems = verify(path)
    return "; ".join(problems) if problems else "SHA-256 of every data file matches"


def bag_info(path: Path, on_message: Callable[[], None] | None = None) -> BagInfo:
    """Read every message of the bag (not deserialized) to count it, time it and find damage."""
    reader = open_reader(path)  # first: it names what is wrong with a path that is no bag
    info = _metadata(path) if path.is_dir() else {}
    files = _data_files(path)
    try:
        counts: Counter[str] = Counter()
        first: dict[str, int] = {}
        last: dict[str, int] = {}
        for connection, log_ns, _ in reader.messages(connections=reader.connections):
            counts[connection.topic] += 1
            first.setdefault(connection.topic, log_ns)
            last[connection.topic] = log_ns
            if on_message is not None:
                on_message()
        topics = []
        for c in sorted(reader.connections, key=lambda c: c.topic):
            n = counts.get(c.topic, 0)
            span = (last[c.topic] - first[c.topic]) / 1e9 if n > 1 else 0.0
            topics.append(TopicInfo(c.topic, c.msgtype, n, max(c.msgcount, n), (n - 1) / span if span > 0 else None))
        damage = damage_of(reader)
        compression = _compression(path, files, info, reader)
        storage = getattr(reader, "storage", "") or info.get("storage_identifier") or files[0].suffix.lstrip(".")
    finally:
        reader.close()
    start = min(first.values()) if first else None
    end = max(last.values()) if last else None
    return BagInfo(
        str(path), "sqlite3" if storage in ("db3", "sqlite3") else storage,
        [{"name": f.name, "bytes": f.stat().st_size} for f in files], compression,
        None if start is None else datetime.datetime.fromtimestamp(start / 1e9, datetime.timezone.utc).isoformat(),
        0.0 if start is None or end is None else (end - start) / 1e9, sum(counts.values()), topics,
        _checksum(path, info), damage)


def format_info(bag: BagInfo) -> str:
    """The readable form: a few labelled lines and a topic table."""
    size = sum(f["bytes"] for f in bag.files)
    lines = [f"bag:         {bag.path}",
             f"storage:     {bag.storage} ({len(bag.files)} file{'s' if len(bag.files) != 1 else ''}, "
             f"{size / 1e6:.1f} MB)",
             f"compression: {bag.compression}",
             f"start:       {bag.start or '-'}",
             f"duration:    {bag.duration_s:.2f} s",
             f"messages:    {bag.messages}",
             f"checksum:    {bag.checksum}",
             f"damage:      {bag.damage or 'none found'}",
             "topics:"]
    width = max((len(t.topic) for t in bag.topics), default=5)
    kinds = max((len(t.msgtype) for t in bag.topics), default=4)
    for t in bag.topics:
        count = f"{t.messages}" if t.messages == t.expected else f"{t.messages} of {t.expected}"
        rate = f"{t.rate_hz:.2f} Hz" if t.rate_hz is not None else "-"
        lines.append(f"  {t.topic:<{width}}  {t.msgtype:<{kinds}}  {count:>11} msgs  {rate:>10}")
    if not bag.topics:
        lines.append("  (none)")
    return "\n".join(lines)
