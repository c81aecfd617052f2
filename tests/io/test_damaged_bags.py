"""Damaged bags in both storage formats, through the CLI: what is intact is read, one line names the file, what
was lost and the damage, results are marked partial, the exit is non-zero, never a traceback."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import pytest

from carefulness_ros.io.synthetic import WriteOptions, write_sessions
from carefulness_ros.synth.session import scenario_sessions
from tests.conftest import cli

DATA = {"mcap": "*.mcap", "sqlite3": "*.db3"}


@pytest.fixture(scope="module", params=["mcap", "sqlite3"])
def pristine(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    out = tmp_path_factory.mktemp(f"pristine-{request.param}") / "bag"
    write_sessions(scenario_sessions("shelves", 1, seed=8, trials=2), out, WriteOptions(storage=request.param),
                   progress=False)
    return request.param, out


def damaged(pristine: tuple[str, Path], tmp_path: Path, how: str) -> Path:
    storage, src = pristine
    bag = tmp_path / f"{how}_{storage}"
    shutil.copytree(src, bag)
    (data,) = bag.glob(DATA[storage])
    size = data.stat().st_size
    if how == "truncated":
        with data.open("r+b") as fh:
            fh.truncate(size // 2)
    elif how == "overwritten":
        with data.open("r+b") as fh:
            fh.seek(size // 2)
            fh.write(os.urandom(4096))
    elif how == "overwritten_early":  # as in issue 16: 16 kB, 800 kB into the file
        with data.open("r+b") as fh:
            fh.seek(800_000)
            fh.write(os.urandom(16 * 1024))
    elif how == "no_metadata":
        (bag / "metadata.yaml").unlink()
    return bag


def assert_one_line_failure(result, bag: Path, words: str) -> None:
    assert result.returncode != 0
    assert "Traceback" not in result.stderr + result.stdout
    lines = [line for line in result.stderr.splitlines() if bag.name in line]
    assert lines, result.stderr
    assert words in lines[0], lines[0]


def frames_read(line: str) -> tuple[int, int]:
    """(read, expected) from the line 'BAG: read R of E messages on TOPIC...'."""
    match = re.search(r": read (\d+) of (\d+) messages on ", line)
    assert match, line
    return int(match[1]), int(match[2])


@pytest.mark.parametrize(("how", "words", "fraction"), [
    ("truncated", "is truncated", 0.45),
    ("overwritten_early", "does not match the SHA-256", 0.95),
    ("no_metadata", "metadata.yaml is missing", 1.0)])
def test_damaged_bags_are_read_and_the_loss_is_one_line(pristine, tmp_path: Path, random_model: Path, how: str,
                                                        words: str, fraction: float) -> None:
    bag = damaged(pristine, tmp_path, how)
    result = cli("evaluate", str(bag), "--model", str(random_model), "--json", str(tmp_path / "r.json"))
    assert_one_line_failure(result, bag, words)
    (line,) = [line for line in result.stderr.splitlines() if bag.name in line]
    assert "partly read" in line and "damaged bag: recovered" in line, line
    read, expected = frames_read(line)
    assert read >= fraction * expected, line
    if how == "truncated":
        assert " lost (in " in line, line
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["partial"] is True and report["bags"][0]["partial"] is True
    assert report["bags"][0]["error"] is None  # read, not refused


def test_overwritten_bytes_are_detected(pristine, tmp_path: Path, random_model: Path) -> None:
    storage, _ = pristine
    bag = damaged(pristine, tmp_path, "overwritten")
    result = cli("evaluate", str(bag), "--model", str(random_model), "--json", str(tmp_path / "r.json"))
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    assert "SHA-256 mismatch" in result.stderr or "read " in result.stderr
    assert json.loads((tmp_path / "r.json").read_text())["partial"] is True


def test_results_of_good_bags_are_still_written_next_to_a_damaged_one(pristine, tmp_path: Path,
                                                                       random_model: Path) -> None:
    _, good = pristine
    bad = damaged(pristine, tmp_path, "truncated")
    out = tmp_path / "r.json"
    result = cli("evaluate", str(good), str(bad), "--model", str(random_model), "--json", str(out))
    assert result.returncode != 0
    report = json.loads(out.read_text())
    assert report["partial"] is True
    assert report["transports"]["total"] == 2
    assert [b["error"] is None for b in report["bags"]] == [True, True]
    assert [b["partial"] for b in report["bags"]] == [False, True]


def test_train_and_replay_use_what_a_damaged_bag_holds(pristine, tmp_path: Path) -> None:
    bag = damaged(pristine, tmp_path, "truncated")
    result = cli("train", str(bag), "--out", str(tmp_path / "m"), "--epochs", "1")
    assert "Traceback" not in result.stderr + result.stdout
    assert "partly read" in result.stderr and "damaged bag: recovered" in result.stderr, result.stderr
    result = cli("replay", str(bag), timeout=60)
    assert "Traceback" not in result.stderr + result.stdout
    read, expected = frames_read(result.stdout.splitlines()[-1])
    assert 0.45 * expected <= read < expected
    assert result.returncode == 1  # what could be played was played; the damage is the exit status, as evaluate


def _strip_checksum(bag: Path) -> None:
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["custom_data"] = None
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))


def test_a_foreign_truncated_bag_is_recovered(pristine, tmp_path: Path, random_model: Path) -> None:
    bag = damaged(pristine, tmp_path, "truncated")
    _strip_checksum(bag)  # as written by another tool: rosbags cannot open it, the recovering reader can
    result = cli("evaluate", str(bag), "--model", str(random_model))
    assert_one_line_failure(result, bag, "rosbags cannot open it")
    (line,) = [line for line in result.stderr.splitlines() if bag.name in line]
    assert "cut off at" in line, line
    read, expected = frames_read(line)
    assert read >= 0.45 * expected, line


def test_a_foreign_bag_with_overwritten_bytes(pristine, tmp_path: Path, random_model: Path) -> None:
    storage, _ = pristine
    bag = damaged(pristine, tmp_path, "overwritten")
    _strip_checksum(bag)  # as written by another tool: nothing records what the bytes should be
    out = tmp_path / "r.json"
    result = cli("evaluate", str(bag), "--model", str(random_model), "--json", str(out))
    if storage == "mcap":
        # rosbags' MCAP has no CRCs: the damage cannot be seen, the bag is read as it is (a documented limit)
        assert "Traceback" not in result.stderr
        assert json.loads(out.read_text())["transports"]["total"] == 2
        return
    # sqlite3 detects its damaged pages: the part before them is processed and the line says how much
    assert result.returncode != 0 and "Traceback" not in result.stderr
    assert "partly read" in result.stderr and " of " in result.stderr
    report = json.loads(out.read_text())
    assert report["partial"] is True
    assert report["bags"][0]["read"].startswith(str(bag))


def test_bag_without_an_image_topic_and_empty_topic(tmp_path: Path, random_model: Path) -> None:
    from rosbags.rosbag2 import Writer

    from carefulness_ros.io.typestore import typestore

    bag = tmp_path / "no_images"
    with Writer(bag, version=9) as writer:
        writer.add_connection("camera/image_raw", "sensor_msgs/msg/Image", typestore=typestore())  # no messages
    result = cli("evaluate", str(bag), "--model", str(random_model))
    assert_one_line_failure(result, bag, "no image topic holds messages")


def test_unknown_message_types_are_reported(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import get_types_from_msg

    from carefulness_ros.io.typestore import typestore

    store = typestore()
    bag = tmp_path / "unknown"
    custom = get_types_from_msg("int32 x", "lab_msgs/msg/Secret")
    with Writer(bag, version=9) as writer:
        from rosbags.typesys import Stores, get_typestore

        other = get_typestore(Stores.ROS2_JAZZY)
        other.register(custom)
        conn = writer.add_connection("secret", "lab_msgs/msg/Secret", typestore=other)
        writer.write(conn, 1, other.serialize_cdr(other.types["lab_msgs/msg/Secret"](x=1), "lab_msgs/msg/Secret"))
    _ = store
    result = cli("evaluate", str(bag), "--model", "/nonexistent/model")
    assert result.returncode != 0 and "Traceback" not in result.stderr
    result = cli("replay", str(bag), timeout=60)
    assert result.returncode != 0 and "Traceback" not in result.stderr
    assert "lab_msgs/msg/Secret" in result.stderr + result.stdout


def _metadata_counts(bag: Path) -> dict[str, int]:
    import yaml

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}


def test_bag_info_of_an_intact_and_a_damaged_bag(pristine, tmp_path: Path) -> None:
    storage, good = pristine
    counts = _metadata_counts(good)  # as rosbags' writer recorded them
    result = cli("bag-info", str(good), "--json", "-")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["storage"] == storage and info["damage"] == ""
    assert {t["topic"]: t["messages"] for t in info["topics"]} == counts
    assert "matches" in info["checksum"]
    camera = next(t for t in info["topics"] if t["msgtype"] == "sensor_msgs/msg/Image")
    assert camera["rate_hz"] == pytest.approx((camera["messages"] - 1) / info["duration_s"], rel=0.01)

    bad = damaged(pristine, tmp_path, "truncated")
    result = cli("bag-info", str(bad))
    assert result.returncode == 1 and "Traceback" not in result.stderr
    damage_line = next(line for line in result.stdout.splitlines() if line.startswith("damage:"))
    assert "recovered" in damage_line and " lost (in " in damage_line, damage_line
    camera_line = next(line for line in result.stdout.splitlines() if camera["topic"] in line)
    read, expected = map(int, re.search(r"(\d+) of (\d+) msgs", camera_line).groups())  # type: ignore[union-attr]
    assert expected == counts[camera["topic"]] and 0.45 * expected <= read < expected
