"""Damaged bags give back every intact message: MCAP record by record (none, zstd, lz4 chunks), sqlite3 row by row."""

from __future__ import annotations

import os
import random
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from carefulness_ros.io.bags import ReadReport, choose_image_topic, iter_frames, open_reader

STORE = get_typestore(Stores.ROS2_JAZZY)  # not the project's typestore: these bags come from elsewhere
IMAGE = "sensor_msgs/msg/Image"
FRAMES, WIDTH, HEIGHT = 240, 160, 120
START_NS = 1_700_000_000 * 10**9
PERIOD_NS = 10**9 // 25
DAMAGE = 16 * 1024


def _noise(i: int) -> np.ndarray:
    """A frame no codec can shrink much (so chunks hold few frames, like a real camera's raw images)."""
    return np.random.default_rng(i).integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)


def _image(i: int) -> object:
    t = START_NS + i * PERIOD_NS
    stamp = STORE.types["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9)
    header = STORE.types["std_msgs/msg/Header"](stamp=stamp, frame_id="camera")
    return STORE.types[IMAGE](header=header, height=HEIGHT, width=WIDTH, encoding="bgr8", is_bigendian=0,
                              step=WIDTH * 3, data=_noise(i).reshape(-1))


def write_rosbags(path: Path, storage: str, zstd: bool = False) -> Path:
    """A one-camera bag written by rosbags' Writer (MCAP chunks in zstd when asked)."""
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3)
    if zstd:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        conn = writer.add_connection("camera/image_raw", IMAGE, typestore=STORE)
        for i in range(FRAMES):
            writer.write(conn, START_NS + i * PERIOD_NS, STORE.serialize_cdr(_image(i), IMAGE))
    return path


def rewrite_with_mcap_library(bag: Path, compression: str) -> Path:
    """Replace the bag's MCAP file by the mcap library's encoding of it: 256 kB chunks with CRCs."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType
    from mcap.writer import Writer as McapWriter

    (data,) = bag.glob("*.mcap")
    original = data.read_bytes()
    data.unlink()
    import io

    reader = make_reader(io.BytesIO(original))
    with data.open("wb") as fh:
        writer = McapWriter(fh, chunk_size=256 * 1024, compression=CompressionType[compression.upper()])
        writer.start(profile="ros2", library="mcap-python")
        summary = reader.get_summary()
        assert summary is not None
        schema_ids = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channel_ids = {cid: writer.register_channel(c.topic, c.message_encoding, schema_ids[c.schema_id], c.metadata)
                       for cid, c in summary.channels.items()}
        for _, channel, message in reader.iter_messages():
            writer.add_message(channel_ids[channel.id], message.log_time, message.data, message.publish_time,
                               message.sequence)
        writer.finish()
    return bag


def write_project_bag(path: Path, storage: str) -> Path:
    """The same frames through the project's BagWriter (which seals the bag with a SHA-256 per data file)."""
    from carefulness_ros.io.bags import BagWriter

    with BagWriter(path, storage=storage) as writer:
        for i in range(FRAMES):
            writer.write_frame(START_NS + i * PERIOD_NS, _noise(i))
    return path


MAKERS = {
    "rosbags-mcap": lambda p: write_rosbags(p, "mcap"),
    "rosbags-mcap-zstd": lambda p: write_rosbags(p, "mcap", zstd=True),
    "mcap-lib-lz4": lambda p: rewrite_with_mcap_library(write_rosbags(p, "mcap"), "lz4"),
    "mcap-lib-zstd": lambda p: rewrite_with_mcap_library(write_rosbags(p, "mcap"), "zstd"),
    "rosbags-sqlite3": lambda p: write_rosbags(p, "sqlite3"),
    "project-mcap": lambda p: write_project_bag(p, "mcap"),
    "project-sqlite3": lambda p: write_project_bag(p, "sqlite3"),
}


@pytest.fixture(scope="module", params=list(MAKERS))
def pristine(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    return request.param, MAKERS[request.param](tmp_path_factory.mktemp(request.param) / "bag")


def data_file(bag: Path) -> Path:
    (data,) = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
    return data


def damage(src: Path, tmp_path: Path, how: str) -> Path:
    bag = tmp_path / how
    shutil.copytree(src, bag)
    data = data_file(bag)
    size = data.stat().st_size
    noise = random.Random(how).randbytes(DAMAGE)
    with data.open("r+b") as fh:
        if how == "truncated":
            fh.truncate(size // 2)
        elif how == "overwritten":
            fh.seek(size // 2)
            fh.write(noise)
        elif how == "overwritten_early":  # where the first chunk (and rosbags' only topic definitions) lie
            fh.seek(200_000)
            fh.write(noise)
        elif how == "footer":  # the summary section and footer of an MCAP, the last pages of a sqlite3 file
            fh.seek(size - DAMAGE)
            fh.write(noise)
    if how == "metadata_cut":
        meta = bag / "metadata.yaml"
        meta.write_text(meta.read_text()[:200])
    return bag


def read_frames(bag: Path) -> tuple[list[tuple[int, bytes]], ReadReport]:
    reader = open_reader(bag)
    try:
        topic, _ = choose_image_topic(reader, bag, None)
        report = ReadReport(bag)
        frames = [(f.log_ns, bytes(f.msg.data)) for f in iter_frames(reader, topic, report)]
    finally:
        reader.close()
    return frames, report


def genuine(frames: list[tuple[int, bytes]]) -> int:
    """How many frames carry exactly the pixels written at their log time (bgr8, or rgb8 from BagWriter)."""
    ok = 0
    for log_ns, data in frames:
        i, rest = divmod(log_ns - START_NS, PERIOD_NS)
        if rest == 0 and 0 <= i < FRAMES:
            bgr = _noise(i)
            ok += data in (bgr.tobytes(), bgr[..., ::-1].tobytes())
    return ok


def test_an_intact_bag_reads_whole(pristine: tuple[str, Path]) -> None:
    frames, report = read_frames(pristine[1])
    assert len(frames) == FRAMES == report.expected
    assert genuine(frames) == FRAMES
    assert not report.partial and not report.damage


@pytest.mark.parametrize(("how", "fraction"), [("truncated", 0.45), ("overwritten", 0.95),
                                               ("overwritten_early", 0.95), ("footer", 0.95),
                                               ("metadata_cut", 0.95)])
def test_a_damaged_bag_yields_its_intact_frames(pristine: tuple[str, Path], tmp_path: Path, how: str,
                                                fraction: float) -> None:
    name, src = pristine
    bag = damage(src, tmp_path, how)
    frames, report = read_frames(bag)
    stamps = [t for t, _ in frames]
    assert stamps == sorted(stamps), "messages out of log-time order"
    assert len(set(stamps)) == len(stamps), "a message yielded twice"
    assert len(frames) >= fraction * FRAMES, report.summary()
    # what is given back is what was written, but for the frames the noise itself landed in
    hit = DAMAGE // (WIDTH * HEIGHT * 3) + 2
    assert genuine(frames) >= len(frames) - (hit if how != "metadata_cut" else 0), report.summary()
    if name.startswith("rosbags-mcap") and how.startswith("overwritten"):
        # rosbags writes MCAP without CRCs and its zstd keeps noise as raw blocks: noise landing in pixels is
        # invisible to any reader (a documented limit; the project's own bags carry a SHA-256 for this)
        assert len(frames) == FRAMES
        return
    assert report.partial
    assert "damaged bag: recovered" in report.damage
    if len(frames) < FRAMES:
        assert " lost (in " in report.damage, report.damage
    if how == "truncated":
        end_s = (FRAMES - 1) * PERIOD_NS / 1e9  # the recording's end, as metadata.yaml gives it
        assert f"-{end_s:.1f} s)" in report.damage, report.damage
        assert "cut off" in report.damage or "truncated" in report.damage, report.damage
        assert len(frames) <= 0.55 * FRAMES  # the cut half is not invented
    if name.startswith("project") and how != "metadata_cut":  # sealed: the checksum mismatch is a warning
        assert "warning:" in report.damage and ("SHA-256" in report.damage or "truncated" in report.damage)


def test_the_lost_time_range_is_where_the_cut_is(tmp_path_factory: pytest.TempPathFactory, tmp_path: Path) -> None:
    src = write_rosbags(tmp_path_factory.mktemp("cut") / "bag", "mcap")
    bag = damage(src, tmp_path, "truncated")
    frames, report = read_frames(bag)
    last_s = (frames[-1][0] - START_NS) / 1e9
    assert f"(in {last_s:.1f}-{(FRAMES - 1) * PERIOD_NS / 1e9:.1f} s)" in report.damage, report.damage
    (bag / "metadata.yaml").unlink()  # the end of the recording unknown: the range runs to its end
    frames, report = read_frames(bag)
    assert f"(in {last_s:.1f}-end s)" in report.damage or "how many the bag held is unknown" in report.damage


def test_overwritten_compressed_chunks_lose_only_the_chunks_touched(tmp_path: Path) -> None:
    """16 kB of noise in a 256 kB lz4 chunk: the frames of at most the two chunks it touches are lost."""
    bag = rewrite_with_mcap_library(write_rosbags(tmp_path / "bag", "mcap"), "lz4")
    data = data_file(bag)
    size = data.stat().st_size
    with data.open("r+b") as fh:
        fh.seek(size // 3)
        fh.write(os.urandom(DAMAGE))
    frames, report = read_frames(bag)
    per_chunk = 256 * 1024 // (WIDTH * HEIGHT * 3) + 1
    assert FRAMES - 2 * per_chunk <= len(frames) < FRAMES, report.summary()
    assert genuine(frames) == len(frames)  # the CRC keeps damaged chunks out
    assert "fails its CRC" in report.damage or "unreadable" in report.damage, report.damage


def test_a_foreign_bag_that_fails_while_read_switches_to_recovery(tmp_path: Path) -> None:
    """No checksum to compare, rosbags opens it, the damage shows only while reading: the rest is still read."""
    bag = write_rosbags(tmp_path / "bag", "sqlite3")
    data = data_file(bag)
    with data.open("r+b") as fh:  # the b-tree pages near the start, where rosbags' sqlite reader trips
        fh.seek(40 * 4096)
        fh.write(random.Random(3).randbytes(DAMAGE))
    frames, report = read_frames(bag)
    assert len(frames) >= 0.95 * FRAMES, report.summary()
    assert report.partial
    assert "the normal reader failed" in report.damage, report.damage


def test_a_file_with_no_intact_record_is_one_clear_error(tmp_path: Path) -> None:
    from carefulness_ros.io.errors import BagError

    bag = write_rosbags(tmp_path / "bag", "mcap")
    data = data_file(bag)
    data.write_bytes(random.Random(5).randbytes(data.stat().st_size // 50))
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    assert meta["rosbag2_bagfile_information"]["message_count"] == FRAMES
    with pytest.raises(BagError, match="cannot be opened as a bag"):
        open_reader(bag)


def test_a_split_bag_with_one_damaged_file(tmp_path: Path) -> None:
    """Two data files, the first cut in half: its first half and all of the second are read, in log-time order."""
    parts = []
    for k, indices in enumerate((range(FRAMES // 2), range(FRAMES // 2, FRAMES))):
        part = tmp_path / f"part{k}"
        with Writer(part, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            conn = writer.add_connection("camera/image_raw", IMAGE, typestore=STORE)
            for i in indices:
                writer.write(conn, START_NS + i * PERIOD_NS, STORE.serialize_cdr(_image(i), IMAGE))
        parts.append(part)
    bag = tmp_path / "split"
    bag.mkdir()
    names = []
    for k, part in enumerate(parts):
        names.append(f"split_{k}.mcap")
        data_file(part).rename(bag / names[-1])
    meta = yaml.safe_load((parts[0] / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]  # as rosbag2 writes a split recording: one list of files
    info["relative_file_paths"] = names
    info["message_count"] = FRAMES
    info["topics_with_message_count"][0]["message_count"] = FRAMES
    info["duration"]["nanoseconds"] = (FRAMES - 1) * PERIOD_NS
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    assert len(read_frames(bag)[0]) == FRAMES  # rosbags reads the intact split bag
    first = bag / names[0]
    os.truncate(first, first.stat().st_size // 2)
    frames, report = read_frames(bag)
    stamps = [t for t, _ in frames]
    assert stamps == sorted(stamps)
    assert 0.7 * FRAMES <= len(frames) < FRAMES, report.summary()
    assert genuine(frames) == len(frames)
    assert all(START_NS + i * PERIOD_NS in stamps for i in range(FRAMES // 2, FRAMES))  # the second file whole
    assert f"{names[0]} cut off" in report.damage, report.damage
