"""Synthetic bags round-trip in both storage formats; MCAP bags open with an independent reader."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from carefulness_ros.io.annotations import read_csv
from carefulness_ros.io.bags import ReadReport, choose_image_topic, iter_frames, open_reader, read_annotations
from carefulness_ros.io.images import message_to_gray
from carefulness_ros.io.synthetic import EPOCH_NS, WriteOptions, write_sessions
from carefulness_ros.synth.session import plan_session, scenario_sessions


@pytest.mark.parametrize(("storage", "compressed"), [("mcap", False), ("sqlite3", False), ("mcap", True),
                                                     ("sqlite3", True)])
def test_round_trip(tmp_path: Path, storage: str, compressed: bool) -> None:
    specs = scenario_sessions("simple_table", 1, seed=4, trials=1)
    plan = plan_session("simple_table", specs[0].subject, specs[0].seed, trials=1)
    out = tmp_path / "bag"
    written = write_sessions(specs, out, WriteOptions(storage=storage, compressed=compressed, fps=15.0),
                             progress=False)
    reader = open_reader(out)
    try:
        topic, kind = choose_image_topic(reader, out, None)
        assert topic == ("camera/image_raw/compressed" if compressed else "camera/image_raw")
        report = ReadReport(out)
        frames = list(iter_frames(reader, topic, report))
        assert len(frames) == int(plan.duration_s * 15) == report.read == report.expected
        assert frames[0].stamp_ns == EPOCH_NS
        assert all(b.stamp_ns - a.stamp_ns == pytest.approx(1e9 / 15, abs=1) for a, b in itertools.pairwise(frames))
        assert message_to_gray(frames[0].msg).shape == (240, 320)
        assert read_annotations(reader) == sorted(written, key=lambda a: a.start_ns)
        topics = {c.topic for c in reader.connections}
        assert {"camera/camera_info", "ground_truth/movements"} <= topics
    finally:
        reader.close()
    csv_rows = read_csv(out.with_name("bag.csv"), EPOCH_NS)
    assert [r.kind == "transport" for r in csv_rows] == [a.is_transport for a in written]
    assert [r.label for r in csv_rows if r.kind == "transport"] == [a.label for a in written if a.is_transport]


def test_mcap_bags_open_with_the_mcap_library(short_bag: Path) -> None:
    from mcap.reader import make_reader

    (mcap_file,) = short_bag.glob("*.mcap")
    with mcap_file.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.name for s in summary.schemas.values()}
        assert {"sensor_msgs/msg/Image", "carefulness_msgs/msg/MovementAnnotation"} <= schemas
        counts = {summary.channels[k].topic: v for k, v in summary.statistics.channel_message_counts.items()}
        assert counts["camera/image_raw"] > 500
        assert sum(1 for _ in reader.iter_messages(topics=["ground_truth/movements"])) == 12
