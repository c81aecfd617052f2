"""Annotations found by name: --annotations, else the bag's topic, else BAG.csv, else BAG/annotations.csv."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.io.annotations import beside
from carefulness_ros.io.bags import BagWriter
from carefulness_ros.io.errors import AnnotationError
from carefulness_ros.io.extract import extract, extract_many
from tests.io.foreign_bags import camera_stream, moving_pattern, write_rosbags

HEADER = "start_s,end_s,movement,label\n"


@pytest.fixture()
def tiny_bag(tmp_path: Path) -> Path:
    """One 1.5 s movement of a bright rectangle, 2.5 s at 15 fps, and no annotation topic."""
    return write_rosbags(tmp_path / "tiny", [camera_stream("/camera/image_raw", moving_pattern(320, 240, 15.0),
                                                           15.0)])


def _spans(annotations: list[Annotation], origin_ns: int) -> list[tuple[float, float, str, str]]:
    return [(round((a.start_ns - origin_ns) / 1e9, 3), round((a.end_ns - origin_ns) / 1e9, 3), a.kind, a.label)
            for a in annotations]


def test_the_rule_prefers_bag_csv_then_annotations_csv_inside(tmp_path: Path) -> None:
    bag = tmp_path / "session.v2"  # a dot in the name is no suffix to replace
    bag.mkdir()
    assert beside(bag) is None
    (bag / "annotations.csv").write_text(HEADER)
    assert beside(bag) == bag / "annotations.csv"
    (tmp_path / "session.v2.csv").write_text(HEADER)
    assert beside(bag) == tmp_path / "session.v2.csv"
    (tmp_path / "session.v2.truth.csv").write_text(HEADER)  # what synth writes beside: not annotations
    assert beside(bag) == tmp_path / "session.v2.csv"
    single = tmp_path / "take.mcap"  # a bag given as one file: NAME.csv beside it
    single.write_bytes(b"")
    assert beside(single) is None
    (tmp_path / "take.csv").write_text(HEADER)
    assert beside(single) == tmp_path / "take.csv"


def test_a_bag_without_a_topic_reads_the_csv_found_by_name(tiny_bag: Path) -> None:
    assert extract(tiny_bag).annotations == []
    (tiny_bag / "annotations.csv").write_text(HEADER + "0.4,2.1,transport,C\n")
    inside = extract(tiny_bag)  # the cache key sees the new file
    assert _spans(inside.annotations, inside.origin_ns) == [(0.4, 2.1, "transport", "C")]
    assert inside.report.notes == [f"annotations from {tiny_bag / 'annotations.csv'} (the bag has no annotation "
                                   "topic)"]
    named = tiny_bag.with_name("tiny.csv")
    named.write_text(HEADER + "0.5,2.0,transport,NC\n2.1,2.4,other,\n")
    first = extract(tiny_bag)
    assert _spans(first.annotations, first.origin_ns) == [(0.5, 2.0, "transport", "NC"), (2.1, 2.4, "other", "")]
    assert str(named) in first.report.summary()
    named.write_text(HEADER + "0.5,2.0,transport,C\n1.0,1.5,transport,\n")  # a label typed in, a draft row added
    os.utime(named, ns=(1, 1))  # an old mtime: the cache key reads the content
    edited = extract(tiny_bag)
    assert _spans(edited.annotations, edited.origin_ns) == [(0.5, 2.0, "transport", "C")]
    assert edited.report.notes == [f"annotations from {named} (the bag has no annotation topic; 1 unlabelled "
                                   "transport rows skipped)"]


def test_a_given_csv_wins_over_the_one_beside(tiny_bag: Path, tmp_path: Path) -> None:
    tiny_bag.with_name("tiny.csv").write_text(HEADER + "0.5,2.0,transport,NC\n")
    given = tmp_path / "mine.csv"
    given.write_text(HEADER + "0.6,1.9,transport,C\n")
    (outcome,) = extract_many([tiny_bag], annotations=[given], workers=1, progress=False)
    assert outcome.features is not None
    assert _spans(outcome.features.annotations, outcome.features.origin_ns) == [(0.6, 1.9, "transport", "C")]
    assert outcome.features.report.notes == []


def test_the_bags_topic_wins_over_a_csv_beside(tmp_path: Path) -> None:
    bag = tmp_path / "topic"
    start = 10**9
    with BagWriter(bag) as writer:
        for i, frame in enumerate(moving_pattern(320, 240, 15.0)):
            writer.write_frame(start + round(i * 1e9 / 15), frame)
        writer.write_annotation(Annotation(start + 500_000_000, start + 2_000_000_000, "transport", "C", "s1", ""))
    bag.with_name("topic.csv").write_text(HEADER + "0.1,0.3,transport,NC\n")
    features = extract(bag)
    assert _spans(features.annotations, features.origin_ns) == [(0.5, 2.0, "transport", "C")]
    assert features.report.notes == []


def test_a_csv_beside_that_belongs_to_another_bag_is_one_sentence(tiny_bag: Path) -> None:
    tiny_bag.with_name("tiny.csv").write_text(HEADER + "0.5,2.0,transport,NC\n120.0,122.5,transport,C\n")
    with pytest.raises(AnnotationError, match=r"tiny\.csv:3: the row 120\.00-122\.50 s lies outside the bag .*"
                       r"took this CSV by its name; rename the CSV .* or give the right one with --annotations"):
        extract(tiny_bag)
    (outcome,) = extract_many([tiny_bag], workers=1, progress=False)  # what evaluate and train print, per bag
    assert outcome.features is None and "tiny.csv:3" in outcome.error and "\n" not in outcome.error


def test_a_malformed_csv_beside_names_its_line(tiny_bag: Path) -> None:
    tiny_bag.with_name("tiny.csv").write_text(HEADER + "0.5,2.0,transport,maybe\n")
    with pytest.raises(AnnotationError, match=r"tiny\.csv:2: label 'maybe' must be C, NC or empty"):
        extract(tiny_bag)
