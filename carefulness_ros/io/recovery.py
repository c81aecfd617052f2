"""Reading what is intact in a damaged rosbag2 bag: MCAP record by record, sqlite3 row by row."""

from __future__ import annotations

import bisect
import mmap
import re
import sqlite3
import struct
import sys
from collections import Counter
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from zlib import crc32

import yaml
from rosbags.interfaces import Connection, ConnectionExtRosbag2, MessageDefinition, MessageDefinitionFormat
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from carefulness_ros.io.errors import BagError
from carefulness_ros.io.typestore import typestore

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_STATISTICS, OP_DATA_END = 0x0B, 0x0F
CHUNK_OPS = frozenset((OP_SCHEMA, OP_CHANNEL, OP_MESSAGE))  # all a chunk may hold (MCAP spec)
CANDIDATE = re.compile(rb"[\x01-\x0f]")  # any opcode: where a resynchronisation may start
INFLATE_STEP = 1 << 16  # compressed bytes fed at a time, so output before a damaged block is kept

_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_MESSAGE = struct.Struct("<HIQQ")
_CHUNK = struct.Struct("<QQQI")


@dataclass
class Loss:
    """A stretch of a data file that could not be read; positions are (record offset, offset inside it)."""

    file: str
    start: tuple[int, int]
    end: tuple[int, int]
    what: str
    before_ns: int | None = None  # log time of the last message recovered before it
    after_ns: int | None = None  # and of the first after it (None: nothing after it, e.g. a cut)


@dataclass
class Damage:
    """What the recovering reader found wrong with a bag, and how much of it it recovered."""

    path: Path
    losses: list[Loss] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    expected: int | None = None  # messages the bag says it holds
    recovered: int = 0
    start_ns: int = 0  # of the recording, for times in the summary
    end_ns: int | None = None  # of the recording, when the bag says

    @property
    def lost(self) -> int | None:
        return None if self.expected is None else max(0, self.expected - self.recovered)

    def lost_ranges(self) -> list[tuple[float, float | None]]:
        """Log-time ranges [s from the start of the recording] in which messages are missing, merged."""
        spans: list[tuple[float, float | None]] = []
        for loss in self.losses:
            first = self.start_ns if loss.before_ns is None else loss.before_ns
            last = loss.after_ns if loss.after_ns is not None else self.end_ns
            spans.append(((first - self.start_ns) / 1e9, None if last is None else (last - self.start_ns) / 1e9))
        spans.sort(key=lambda s: s[0])
        merged: list[tuple[float, float | None]] = []
        for lo, hi in spans:
            if merged and (merged[-1][1] is None or lo <= merged[-1][1]):
                top = merged[-1][1]
                merged[-1] = (merged[-1][0], None if top is None or hi is None else max(top, hi))
            else:
                merged.append((lo, hi))
        return merged

    def summary(self) -> str:
        """One line: recovered and lost messages, the time ranges, the damage found, and checksum warnings."""
        count = (f"recovered {self.recovered} of {self.expected} messages" if self.expected is not None
                 else f"recovered {self.recovered} messages (how many the bag held is unknown)")
        ranges = ", ".join(f"{lo:.1f}-{'end' if hi is None else f'{hi:.1f}'} s" for lo, hi in self.lost_ranges())
        text = f"damaged bag: {count}"
        if self.lost:
            text += f", {self.lost} lost"
        if ranges and self.lost != 0:
            text += f" (in {ranges})"
        found = [f"{loss.file} {loss.what}" for loss in self.losses[:3]]
        if len(self.losses) > 3:
            found.append(f"{len(self.losses) - 3} more damaged stretches")
        if found or self.notes:
            text += "; " + "; ".join([*self.notes, *found])
        if self.warnings:
            text += "; warning: " + "; ".join(self.warnings)
        return text


def _mb(n: int) -> str:
    """A file offset or size as a reader takes it in: kB below a megabyte (a chunk at 0.0 MB says nothing)."""
    return f"{n / 1e6:.1f} MB" if n >= 1e6 else f"{n / 1e3:.1f} kB"


# ---- MCAP --------------------------------------------------------------------------------------------------


def _string_end(buf: Any, off: int, end: int) -> int:
    """Offset after a u32-length-prefixed string or byte array at `off`, or -1 if it does not fit."""
    if off + 4 > end:
        return -1
    after = off + 4 + _U32.unpack_from(buf, off)[0]
    return after if after <= end else -1


def _string(buf: Any, off: int) -> str:
    n = _U32.unpack_from(buf, off)[0]
    return bytes(buf[off + 4:off + 4 + n]).decode("utf-8", "replace")


def _strings_then(buf: Any, off: int, end: int, count: int) -> int:
    for _ in range(count):
        off = _string_end(buf, off, end)
        if off < 0:
            return -1
    return off


def _fits(op: int, buf: Any, start: int, end: int) -> bool:
    """Whether the record body buf[start:end] has the exact structure the MCAP spec gives opcode `op`."""
    n = end - start
    if op == OP_HEADER:
        return _strings_then(buf, start, end, 2) == end
    if op == OP_FOOTER:
        return n == 20
    if op == OP_SCHEMA:
        return n >= 14 and _strings_then(buf, start + 2, end, 3) == end
    if op == OP_CHANNEL:
        return n >= 16 and _strings_then(buf, start + 4, end, 3) == end
    if op == OP_MESSAGE:
        return n >= 22
    if op == OP_CHUNK:
        if n < 40:
            return False
        off = _string_end(buf, start + 28, end)
        if off < 0 or off + 8 > end or bytes(buf[start + 32:off]) not in (b"", b"zstd", b"lz4"):
            return False
        return off + 8 + _U64.unpack_from(buf, off)[0] == end
    if op == 0x07:  # message index
        return n >= 6 and 6 + _U32.unpack_from(buf, start + 2)[0] == n and (n - 6) % 16 == 0
    if op == 0x08:  # chunk index
        off = _string_end(buf, start + 32, end)
        return off >= 0 and _string_end(buf, off + 8, end) + 16 == end
    if op == 0x09:  # attachment
        off = _strings_then(buf, start + 16, end, 2)
        return off >= 0 and off + 8 <= end and off + 8 + _U64.unpack_from(buf, off)[0] + 4 == end
    if op == 0x0A:  # attachment index
        return n >= 48 and _strings_then(buf, start + 40, end, 2) == end
    if op == OP_STATISTICS:
        return n >= 46 and 46 + _U32.unpack_from(buf, start + 42)[0] == n
    if op == 0x0C:  # metadata
        return _strings_then(buf, start, end, 2) == end
    if op == 0x0D:  # metadata index
        return n >= 20 and _string_end(buf, start + 16, end) == end
    if op == 0x0E:  # summary offset
        return n == 17
    if op == OP_DATA_END:
        return n == 4
    return False


def _inflate(compression: str, data: Any, size: int) -> tuple[bytes, str]:
    """Decompressed chunk records (as far as they decode) and why decoding stopped early ('' if it did not)."""
    if compression == "":
        return bytes(data), ""
    if compression == "zstd":
        if sys.version_info >= (3, 14):
            from compression import zstd
        else:
            from backports import zstd
        decoder: Any = zstd.ZstdDecompressor()
    else:
        import lz4.frame

        decoder = lz4.frame.LZ4FrameDecompressor()
    out = bytearray()
    view = memoryview(data)
    try:
        for off in range(0, len(view), INFLATE_STEP):
            out += decoder.decompress(bytes(view[off:off + INFLATE_STEP]))
            if len(out) >= size:
                break
    except Exception as err:  # zstd/lz4 raise their own error types on corrupt input
        return bytes(out), f"{compression} data corrupt ({type(err).__name__})"
    if len(out) < size:
        return bytes(out), f"{compression} data ends early"
    return bytes(out[:size]), ""


@dataclass
class _Chunk:
    data_offset: int  # of the compressed records in the file
    data_length: int
    compression: str
    size: int


@dataclass
class _Entry:
    log_time: int
    channel: int
    chunk: int  # -1: the bytes are in the file at `offset`
    offset: int
    length: int
    position: tuple[int, int]


class McapScan:
    """Every intact Schema, Channel and Message record of one MCAP file, found record by record."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.name = path.name
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.channels: dict[int, tuple[str, int, str]] = {}  # id -> topic, schema id, message encoding
        self.entries: list[_Entry] = []
        self.chunks: list[_Chunk] = []
        self.losses: list[Loss] = []
        self.statistics: dict[int, int] = {}
        self.time_range: tuple[int, int] | None = None  # from the summary's Statistics
        self.library = ""
        self.compressions: Counter[str] = Counter()  # of the chunks read
        self.index_compressions: Counter[str] = Counter()  # of the chunks the summary lists
        self.complete = False  # the file ends with a footer and magic
        self._fh = path.open("rb")
        self.size = path.stat().st_size
        self.buf: Any = mmap.mmap(self._fh.fileno(), 0, access=mmap.ACCESS_READ) if self.size else b""

    def close(self) -> None:
        if isinstance(self.buf, mmap.mmap):
            self.buf.close()
        self._fh.close()

    def summary_compressions(self) -> Counter[str]:
        """Chunk compressions named by the summary's chunk indexes (empty without a readable summary)."""
        size = self.size
        if size >= 2 * len(MAGIC) + 29 and self.buf[size - 8:size] == MAGIC and self.buf[size - 37] == OP_FOOTER:
            summary_start = _U64.unpack_from(self.buf, size - 28)[0]
            if len(MAGIC) < summary_start < size - 37:
                self._summary(summary_start, size - 37)
        return self.index_compressions

    def scan(self) -> McapScan:
        buf, size = self.buf, self.size
        data_end = size
        if size >= 2 * len(MAGIC) + 29 and buf[size - 8:size] == MAGIC and buf[size - 37] == OP_FOOTER:
            self.complete = True
            data_end = size - 8
            summary_start = _U64.unpack_from(buf, size - 28)[0]
            if len(MAGIC) < summary_start < size - 37:
                self._summary(summary_start, size - 37)
                data_end = summary_start
        pos = len(MAGIC)
        if bytes(buf[:len(MAGIC)]) != MAGIC:
            pos = self._resync(buf, 0, data_end, None)
            self._lose((0, 0), (pos, 0), "has no MCAP magic at its start")
        self._records(buf, pos, data_end, None, top=True)
        if not self.complete and not any(loss.what.startswith("cut off") for loss in self.losses):
            self._lose((self.size, 0), (sys.maxsize, 0),
                       f"ends at {_mb(self.size)} without a footer (cut off, or its end overwritten)")
        return self

    def _lose(self, start: tuple[int, int], end: tuple[int, int], what: str) -> None:
        self.losses.append(Loss(self.name, start, end, what))

    def _summary(self, start: int, end: int) -> None:
        """Schemas, channels and statistics of the summary section, so damage to the first chunk loses no topic."""
        pos = start
        while pos + 9 <= end:
            op, length = self.buf[pos], _U64.unpack_from(self.buf, pos + 1)[0]
            body, after = pos + 9, pos + 9 + length
            if after > end or not _fits(op, self.buf, body, after):
                return  # a damaged summary is only a convenience lost
            if op in (OP_SCHEMA, OP_CHANNEL):
                self._definition(op, self.buf, body)
            elif op == 0x08:  # chunk index
                name = _string(self.buf, _string_end(self.buf, body + 32, after) + 8)
                self.index_compressions[name or "none"] += 1
            elif op == OP_STATISTICS:
                lo, hi = struct.unpack_from("<QQ", self.buf, body + 26)
                self.time_range = (lo, hi)
                counts = _U32.unpack_from(self.buf, body + 42)[0]
                for off in range(body + 46, body + 46 + counts - 9, 10):
                    cid, n = struct.unpack_from("<HQ", self.buf, off)
                    self.statistics[cid] = n
            pos = after

    def _definition(self, op: int, buf: Any, body: int) -> None:
        if op == OP_SCHEMA:
            sid = _U16.unpack_from(buf, body)[0]
            name_end = _string_end(buf, body + 2, len(buf))
            enc_end = _string_end(buf, name_end, len(buf))
            data = bytes(buf[enc_end + 4:_string_end(buf, enc_end, len(buf))])
            self.schemas[sid] = (_string(buf, body + 2), _string(buf, name_end), data)
        else:
            cid, sid = struct.unpack_from("<HH", buf, body)
            topic_end = _string_end(buf, body + 4, len(buf))
            self.channels[cid] = (_string(buf, body + 4), sid, _string(buf, topic_end))

    def _plausible_message(self, buf: Any, body: int, window: tuple[int, int] | None) -> bool:
        cid, _, log_time, _ = _MESSAGE.unpack_from(buf, body)
        if self.channels and cid not in self.channels:
            return False
        window = window or self.time_range
        return window is None or window[0] <= log_time <= window[1]

    def _acceptable(self, buf: Any, pos: int, limit: int, window: tuple[int, int] | None, top: bool,
                    strict: bool) -> int:
        """End of a structurally valid record at `pos` (-1 if none); `strict` also checks what follows it."""
        if pos + 9 > limit:
            return -1
        op = buf[pos]
        if not top and op not in CHUNK_OPS:
            return -1
        after = pos + 9 + _U64.unpack_from(buf, pos + 1)[0]
        if after > limit or not _fits(op, buf, pos + 9, after):
            return -1
        if op == OP_MESSAGE and strict and not self._plausible_message(buf, pos + 9, window):
            return -1
        if op == OP_CHUNK:
            start, stop = struct.unpack_from("<QQ", buf, pos + 9)
            if start > stop:
                return -1
        if strict and after != limit and not (top and bytes(buf[after:after + 8]) == MAGIC):
            if after + 9 > limit:
                return -1
            nxt = buf[after]
            nxt_after = after + 9 + _U64.unpack_from(buf, after + 1)[0]
            if (not top and nxt not in CHUNK_OPS) or nxt_after > limit or not _fits(nxt, buf, after + 9, nxt_after):
                return -1
        return after

    def _resync(self, buf: Any, pos: int, limit: int, window: tuple[int, int] | None, top: bool = True) -> int:
        """The next offset at or after `pos` where a plausible record starts (followed by another), or `limit`."""
        for match in CANDIDATE.finditer(buf, pos, limit):
            p = match.start()
            if self._acceptable(buf, p, limit, window, top, strict=True) >= 0:
                return p
            if top and not self.complete and buf[p] == OP_CHUNK and self._truncated_chunk(buf, p, limit):
                return p
        return limit

    def _truncated_chunk(self, buf: Any, pos: int, limit: int) -> tuple[int, int, int, str, int, int] | None:
        """Header fields of a chunk that runs past the end of the file (a cut recording), if it is one."""
        body = pos + 9
        length = _U64.unpack_from(buf, pos + 1)[0] if pos + 9 <= limit else 0
        if body + 40 > limit or body + length <= limit:
            return None
        start, stop, size, crc = _CHUNK.unpack_from(buf, body)
        comp_end = _string_end(buf, body + 28, limit)
        if comp_end < 0 or comp_end + 8 > limit or start > stop or size > 1 << 34:
            return None
        compression = bytes(buf[body + 32:comp_end])
        if compression not in (b"", b"zstd", b"lz4"):
            return None
        if comp_end + 8 + _U64.unpack_from(buf, comp_end)[0] != body + length:
            return None
        return start, stop, size, compression.decode(), crc, comp_end + 8

    def _records(self, buf: Any, pos: int, limit: int, chunk: tuple[int, int, int, tuple[int, int]] | None,
                 top: bool, cut: bool = False) -> None:
        """Read the records of buf[pos:limit]; `chunk` is (chunk number, file base, record offset, time window).

        `cut`: buf ends inside the last chunk of a cut recording, so a partial record at its end is expected.
        """
        window = chunk[3] if chunk else None
        while pos < limit:
            after = self._acceptable(buf, pos, limit, window, top, strict=False)
            if after >= 0:
                self._record(buf, pos, after, chunk)
                pos = after
                continue
            if top and not self.complete and buf[pos] == OP_CHUNK and (head := self._truncated_chunk(buf, pos, limit)):
                self._last_chunk(pos, head)
                return
            runs_past = pos + 9 > limit or pos + 9 + _U64.unpack_from(buf, pos + 1)[0] > limit
            if cut and runs_past:
                return  # the cut itself, reported by the caller
            nxt = self._resync(buf, pos + 1, limit, window, top)
            if nxt == limit and runs_past and top and not self.complete:
                self._lose((pos, 0), (sys.maxsize, 0), f"cut off at {_mb(self.size)} (or its end overwritten)")
                return
            if chunk:
                self._lose((chunk[2], pos), (chunk[2], nxt), f"records in the chunk at {_mb(chunk[2])} unreadable")
            else:
                self._lose((pos, 0), (nxt, 0), f"bytes {pos}-{nxt} unreadable")
            pos = nxt

    def _record(self, buf: Any, pos: int, after: int, chunk: tuple[int, int, int, tuple[int, int]] | None) -> None:
        op, body = buf[pos], pos + 9
        if op in (OP_SCHEMA, OP_CHANNEL):
            self._definition(op, buf, body)
        elif op == OP_MESSAGE:
            cid, _, log_time, _ = _MESSAGE.unpack_from(buf, body)
            if chunk is None:
                self.entries.append(_Entry(log_time, cid, -1, body + 22, after - body - 22, (pos, 0)))
            elif chunk[0] < 0:  # uncompressed chunk: the message bytes are in the file
                self.entries.append(_Entry(log_time, cid, -1, chunk[1] + body + 22, after - body - 22,
                                           (chunk[2], pos)))
            else:
                self.entries.append(_Entry(log_time, cid, chunk[0], body + 22, after - body - 22, (chunk[2], pos)))
        elif op == OP_CHUNK:
            start, stop, size, crc = _CHUNK.unpack_from(buf, body)
            comp_end = _string_end(buf, body + 28, after)
            self._chunk(pos, (start, stop), size, bytes(buf[body + 32:comp_end]).decode(), crc, comp_end + 8, after,
                        complete=True)
        elif op == OP_HEADER:
            self.library = _string(buf, _string_end(buf, body, after))

    def _last_chunk(self, pos: int, head: tuple[int, int, int, str, int, int]) -> None:
        start, stop, size, compression, crc, data = head
        self._chunk(pos, (start, stop), size, compression, crc, data, self.size, complete=False)
        self._lose((pos, sys.maxsize), (sys.maxsize, 0), f"cut off at {_mb(self.size)} inside a chunk")

    def _chunk(self, pos: int, window: tuple[int, int], size: int, compression: str, crc: int, data: int,
               after: int, complete: bool) -> None:
        self.compressions[compression or "none"] += 1
        if compression == "" and complete and not crc:
            records, problem = b"", ""  # nothing to check: the records are read in place
        else:
            records, problem = _inflate(compression, self.buf[data:after], size)
        if complete and crc and not problem and crc32(records) != crc:
            self._lose((pos, 0), (pos, sys.maxsize), f"chunk at {_mb(pos)} fails its CRC")
            return
        if compression == "":
            self._records(self.buf, data, after, (-1, 0, pos, window), top=False, cut=not complete)
            return
        self.chunks.append(_Chunk(data, after - data, compression, size))
        self._records(records, 0, len(records), (len(self.chunks) - 1, 0, pos, window), top=False,
                      cut=not complete)
        if problem and complete:
            self._lose((pos, len(records)), (pos, sys.maxsize), f"chunk at {_mb(pos)}: {problem}")


# ---- sqlite3 -----------------------------------------------------------------------------------------------


class SqliteScan:
    """Every readable row of a rosbag2 sqlite3 file, read by rowid around damaged pages."""

    def __init__(self, path: Path, expected_rows: int) -> None:
        self.path, self.name = path, path.name
        self.topics: dict[int, tuple[str, str, str]] = {}  # id -> name, type, serialization format
        self.definitions: dict[str, tuple[str, str]] = {}  # type -> encoding, text
        self.entries: list[_Entry] = []
        self.losses: list[Loss] = []
        self.notes: list[str] = []
        self.expected_rows = expected_rows
        self.counts: dict[int, int] = {}  # topic id -> rows, as the database counts them (if it can)
        # read-only and used by one reader at a time, but possibly from a player's thread
        self.con = sqlite3.connect(f"file:{path}?mode=ro&immutable=1", uri=True, check_same_thread=False)
        # a cut file is shorter than its header says, which sqlite refuses unless told to read what is there
        self.con.execute("PRAGMA writable_schema=ON")

    def close(self) -> None:
        self.con.close()

    def _rows(self, sql: str, *args: Any) -> list[Any]:
        try:
            return self.con.execute(sql, args).fetchall()
        except sqlite3.Error:
            return []

    def scan(self) -> SqliteScan:
        for tid, name, kind, fmt in self._rows("SELECT id, name, type, serialization_format FROM topics"):
            self.topics[tid] = (name, kind, fmt)
        for kind, encoding, text in self._rows(
                "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"):
            self.definitions[kind] = (encoding, text)
        header = self.path.open("rb").read(100)
        pages, page_size = int.from_bytes(header[28:32], "big"), int.from_bytes(header[16:18], "big") or 65536
        cut = self.path.stat().st_size < pages * page_size
        self.counts = dict(self._rows("SELECT topic_id, count(*) FROM messages GROUP BY topic_id"))
        top = self._rows("SELECT max(id) FROM messages")
        upper = max(self.expected_rows, int(top[0][0] or 0) if top else 0)
        last = 0
        while True:
            upper = max(upper, last + 1000)  # without a known end, probe this far past the damage
            try:
                # reading `data` too checks its overflow pages, where most of an image's bytes are
                for rid, tid, stamp, data in self.con.execute(
                        "SELECT id, topic_id, timestamp, data FROM messages WHERE id > ? ORDER BY id", (last,)):
                    self.entries.append(_Entry(stamp, tid, -1, rid, len(data), (rid, 0)))
                    last = rid
                return self
            except sqlite3.Error:
                last = self._skip(last, upper)
                if last >= upper:
                    if cut and self.losses:
                        self.losses[-1].what = (f"cut off at {_mb(self.path.stat().st_size)} "
                                                f"({_mb(pages * page_size)} when written)")
                    return self

    def _skip(self, last: int, upper: int) -> int:
        """Probe rowids one by one after a failure; the unreadable ones become one loss. Returns the last read."""
        rid = last + 1
        while rid <= upper:
            try:
                row = self.con.execute("SELECT id, topic_id, timestamp, data FROM messages WHERE id = ?",
                                       (rid,)).fetchone()
            except sqlite3.Error:
                rid += 1
                continue
            if row is not None:
                break
            rid += 1
        if rid > upper:
            self.losses.append(Loss(self.name, (last + 1, 0), (sys.maxsize, 0),
                                    f"rows from {last + 1} on unreadable (damaged pages)"))
        elif rid > last + 1:
            self.losses.append(Loss(self.name, (last + 1, 0), (rid, 0),
                                    f"rows {last + 1}-{rid - 1} unreadable (damaged pages)"))
        if rid <= upper:
            self.entries.append(_Entry(row[2], row[1], -1, row[0], len(row[3]), (row[0], 0)))
        return rid

    def data(self, rowid: int) -> bytes | None:
        try:
            row = self.con.execute("SELECT data FROM messages WHERE id = ?", (rowid,)).fetchone()
        except sqlite3.ProgrammingError:
            raise  # misuse, not damage: to be seen
        except sqlite3.DatabaseError:  # a damaged page
            return None
        return None if row is None else bytes(row[0])


# ---- the reader --------------------------------------------------------------------------------------------


def _metadata(path: Path, notes: list[str]) -> dict[str, Any]:
    """rosbag2_bagfile_information as far as metadata.yaml can be read ({} and a note otherwise)."""
    meta_path = path / "metadata.yaml"
    if not meta_path.is_file():
        notes.append("metadata.yaml is missing")
        return {}
    try:
        info = yaml.safe_load(meta_path.read_text())["rosbag2_bagfile_information"]
        _ = info["relative_file_paths"], info["topics_with_message_count"]
        return dict(info)
    except (OSError, yaml.YAMLError, KeyError, TypeError) as err:
        notes.append(f"metadata.yaml is damaged ({type(err).__name__})")
        return {}


def _data_files(path: Path, info: dict[str, Any]) -> list[Path]:
    if path.is_file():
        return [path]
    named = [path / name for name in info.get("relative_file_paths") or []]
    if named and all(p.is_file() for p in named):
        return named
    return sorted(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))


def _types(definitions: list[tuple[str, str, str]]) -> Any:
    """A typestore from the bag's own definitions (name, encoding, text), completed by the project's types."""
    store = get_typestore(Stores.EMPTY)
    found: dict[str, Any] = {}
    for name, encoding, text in definitions:
        try:
            if encoding in ("ros2msg", "msg") and text:
                found.update(get_types_from_msg(text, name))
            elif encoding in ("ros2idl", "idl") and text:
                sep = "=" * 80 + "\n"
                for part in text.split(sep)[1:] if text.startswith(f"{sep}IDL: ") else [text]:
                    found.update(get_types_from_idl(part.split("\n", 1)[1] if part.startswith("IDL: ") else part))
        except Exception:  # a damaged definition: the project's types may still cover the topic
            continue
    try:
        store.register(found)
    except Exception:  # inconsistent definitions in the bag: use the project's alone
        store = get_typestore(Stores.EMPTY)
    store.register({k: v for k, v in typestore().fielddefs.items() if k not in store.fielddefs})
    return store


class RecoveringReader:
    """Reads every intact message of a damaged bag; the reader interface of rosbags' AnyReader used here."""

    def __init__(self, path: Path, warnings: Collection[str] = (), notes: Collection[str] = ()) -> None:
        self.path = path
        self.connections: list[Connection] = []
        self.damage = Damage(path, notes=list(notes), warnings=list(warnings))
        self.storage = ""
        self.compression: dict[str, int] = {}
        self.recovered_counts: dict[str, int] = {}
        self._scans: list[McapScan | SqliteScan] = []
        self._order: list[tuple[int, int, int]] = []  # (log time, scan, entry)
        self._conn_of: dict[tuple[int, int], Connection] = {}
        self._store: Any = None
        self._cache: dict[tuple[int, int], bytes] = {}

    def __enter__(self) -> RecoveringReader:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for scan in self._scans:
            scan.close()
        self._scans.clear()
        self._cache.clear()

    def open(self) -> None:
        info = _metadata(self.path, self.damage.notes) if self.path.is_dir() else {}
        files = _data_files(self.path, info)
        if not files:
            raise BagError(f"{self.path}: holds no .mcap or .db3 data file to recover messages from")
        expected_by_topic = {t["topic_metadata"]["name"]: int(t["message_count"])
                             for t in info.get("topics_with_message_count") or []}
        types_by_topic = {t["topic_metadata"]["name"]: t["topic_metadata"]["type"]
                          for t in info.get("topics_with_message_count") or []}
        self.storage = "mcap" if files[0].suffix == ".mcap" else "sqlite3"
        for data in files:
            if data.suffix == ".mcap":
                self._scans.append(McapScan(data).scan())
            else:
                self._scans.append(SqliteScan(data, int(info.get("message_count") or 0)).scan())
        self._connect(expected_by_topic, types_by_topic)
        self._finish(info)

    def _connect(self, expected_by_topic: dict[str, int], types_by_topic: dict[str, str]) -> None:
        """One connection per (topic, type) across the data files; channel ids resolved per file."""
        by_key: dict[tuple[str, str], Connection] = {}
        definitions: list[tuple[str, str, str]] = []
        channel_counts: Counter[str] = Counter()
        unknown = 0
        for i, scan in enumerate(self._scans):
            chans: dict[int, tuple[str, str, str, str]] = {}  # id -> topic, type, serialization, msgdef text
            if isinstance(scan, McapScan):
                for cid, (topic, sid, enc) in scan.channels.items():
                    name, sencoding, sdata = scan.schemas.get(sid, (types_by_topic.get(topic, ""), "", b""))
                    chans[cid] = (topic, name, enc, sdata.decode("utf-8", "replace"))
                    definitions.append((name, sencoding, chans[cid][3]))
                for cid, n in scan.statistics.items():
                    if cid in scan.channels:
                        channel_counts[scan.channels[cid][0]] += n
                for kind, n in scan.compressions.items():
                    self.compression[kind] = self.compression.get(kind, 0) + n
            else:
                for tid, (topic, kind, fmt) in scan.topics.items():
                    channel_counts[topic] += scan.counts.get(tid, 0)
                    encoding, text = scan.definitions.get(kind, ("", ""))
                    chans[tid] = (topic, kind, fmt, text)
                    definitions.append((kind, encoding, text))
            for cid, (topic, kind, fmt, text) in chans.items():
                if not kind:
                    continue
                key = (topic, kind)
                if key not in by_key:
                    fmt_enum = MessageDefinitionFormat.MSG if text else MessageDefinitionFormat.NONE
                    by_key[key] = Connection(len(by_key) + 1, topic, kind, MessageDefinition(fmt_enum, text), "", 0,
                                             ConnectionExtRosbag2(fmt or "cdr", []), self)
                self._conn_of[(i, cid)] = by_key[key]
            for j, entry in enumerate(scan.entries):
                if (i, entry.channel) in self._conn_of:
                    self._order.append((entry.log_time, i, j))
                else:
                    unknown += 1
        if unknown:
            self.damage.notes.append(f"{unknown} messages of channels whose definition was lost are skipped")
        self._order.sort()
        self._store = _types(definitions)
        counts = Counter(self._conn_of[(i, self._scans[i].entries[j].channel)].topic for _, i, j in self._order)
        self.recovered_counts = dict(counts)
        for key, c in list(by_key.items()):
            expected = expected_by_topic.get(c.topic, channel_counts.get(c.topic, counts.get(c.topic, 0)))
            by_key[key] = c._replace(msgcount=max(expected, counts.get(c.topic, 0)))
        self._conn_of = {k: by_key[(c.topic, c.msgtype)] for k, c in self._conn_of.items()}
        self.connections = list(by_key.values())

    def _finish(self, info: dict[str, Any]) -> None:
        """Totals, the bag's time span, and the log-time bounds of every loss."""
        damage = self.damage
        damage.recovered = len(self._order)
        known = sum(c.msgcount for c in self.connections)
        stats = [s for s in self._scans if (s.statistics if isinstance(s, McapScan) else s.counts)]
        if info.get("message_count") is not None:
            damage.expected = max(int(info["message_count"]), damage.recovered)
        elif stats and len(stats) == len(self._scans):
            damage.expected = max(known, damage.recovered)
        start = info.get("starting_time", {}).get("nanoseconds_since_epoch") if info else None
        duration = info.get("duration", {}).get("nanoseconds") if info else None
        times = [t for t, _, _ in self._order]
        damage.start_ns = int(start) if start is not None else (times[0] if times else 0)
        if start is not None and duration is not None:
            damage.end_ns = int(start) + int(duration)
        for scan in self._scans:
            positions = [e.position for e in scan.entries]
            for loss in scan.losses:  # bounded by the messages read just before and just after it
                k = bisect.bisect_left(positions, loss.start)
                loss.before_ns = scan.entries[k - 1].log_time if k > 0 else None
                k = bisect.bisect_left(positions, loss.end)
                loss.after_ns = scan.entries[k].log_time if k < len(scan.entries) else None
                if None not in (loss.before_ns, loss.after_ns) and loss.before_ns > loss.after_ns:  # type: ignore[operator]
                    loss.before_ns, loss.after_ns = loss.after_ns, loss.before_ns
            damage.losses += scan.losses
            if isinstance(scan, SqliteScan):
                damage.notes += scan.notes

    def deserialize(self, rawdata: bytes, typ: str) -> object:
        return self._store.deserialize_cdr(rawdata, typ)

    @property
    def message_count(self) -> int:
        return len(self._order)

    @property
    def start_time(self) -> int:
        """Log time of the first recovered message [ns] (AnyReader's meaning)."""
        return self._order[0][0] if self._order else 0

    @property
    def end_time(self) -> int:
        """One past the log time of the last recovered message [ns] (AnyReader's meaning)."""
        return self._order[-1][0] + 1 if self._order else 0

    @property
    def duration(self) -> int:
        return self.end_time - self.start_time

    def _raw(self, i: int, entry: _Entry) -> bytes | None:
        scan = self._scans[i]
        if isinstance(scan, SqliteScan):
            return scan.data(entry.offset)
        if entry.chunk < 0:
            return bytes(scan.buf[entry.offset:entry.offset + entry.length])
        key = (i, entry.chunk)
        if key not in self._cache:
            chunk = scan.chunks[entry.chunk]
            if len(self._cache) >= 2:  # messages come chunk after chunk: two chunks decompressed are enough
                self._cache.pop(next(iter(self._cache)))
            data = scan.buf[chunk.data_offset:chunk.data_offset + chunk.data_length]
            self._cache[key] = _inflate(chunk.compression, data, chunk.size)[0]
        return self._cache[key][entry.offset:entry.offset + entry.length]

    def messages(self, connections: Collection[Connection] = (), start: int | None = None,
                 stop: int | None = None) -> Iterator[tuple[Connection, int, bytes]]:
        """(connection, log time [ns], serialized message) in log-time order; no filter when none are given."""
        wanted = {c.id for c in connections} if connections else None
        for log_time, i, j in self._order:
            if (start is not None and log_time < start) or (stop is not None and log_time >= stop):
                continue
            entry = self._scans[i].entries[j]
            conn = self._conn_of[(i, entry.channel)]
            if wanted is not None and conn.id not in wanted:
                continue
            raw = self._raw(i, entry)
            if raw is None:  # a sqlite row whose data became unreadable since the scan
                self.damage.recovered -= 1
                self.damage.losses.append(Loss(self._scans[i].name, entry.position, entry.position,
                                               f"row {entry.offset} unreadable", log_time, log_time))
                continue
            yield conn, log_time, raw


class GuardedReader:
    """rosbags' AnyReader, switching to the RecoveringReader if the bag turns out damaged while it is read."""

    def __init__(self, path: Path, reader: Any) -> None:
        self.path = path
        self._reader = reader
        self.connections: list[Connection] = reader.connections
        self.damage: Damage | None = None
        self._recovering: RecoveringReader | None = None

    def __enter__(self) -> GuardedReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._reader.close()
        if self._recovering is not None:
            self._recovering.close()

    def deserialize(self, rawdata: bytes, typ: str) -> object:
        return self._reader.deserialize(rawdata, typ)

    def __getattr__(self, name: str) -> Any:  # duration, topics, typestore, ...: as AnyReader has them
        return getattr(self._reader, name)

    def messages(self, connections: Collection[Connection] = (), start: int | None = None,
                 stop: int | None = None) -> Iterator[tuple[Connection, int, bytes]]:
        last: int | None = None
        at_last: Counter[str] = Counter()  # messages already yielded at time `last`, per topic
        try:
            for conn, log_time, raw in self._reader.messages(connections=connections, start=start, stop=stop):
                if log_time != last:
                    last, at_last = log_time, Counter()
                at_last[conn.topic] += 1
                yield conn, log_time, raw
            return
        except Exception as err:  # rosbags, apsw and struct errors all mean: damaged from here on
            failure = f"the normal reader failed ({type(err).__name__})"
        if self._recovering is None:
            self._recovering = RecoveringReader(self.path, notes=[failure])
            self._recovering.open()
            self.damage = self._recovering.damage
        mine = {c.topic: c for c in (connections or self.connections)}
        theirs = [c for c in self._recovering.connections if c.topic in mine]
        for conn, log_time, raw in self._recovering.messages(connections=theirs, start=start, stop=stop):
            if last is not None and log_time < last:
                continue
            if log_time == last and at_last[conn.topic] > 0:
                at_last[conn.topic] -= 1
                continue
            yield mine[conn.topic], log_time, raw
