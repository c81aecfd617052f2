"""`carefulness frontend`: the front end scored against a synthetic bag's ground truth, beside the ideal one."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from carefulness_ros.io.truth import read_truth, truth_path
from tests.conftest import cli


def test_synthetic_bags_carry_the_hands_true_image_track(short_bag: Path) -> None:
    track = read_truth(truth_path(short_bag), 0)
    assert len(track) > 500  # one row per camera frame
    assert ((track.position_px >= -50) & (track.position_px <= 370)).all()
    assert ((track.depth_m > 0.3) & (track.depth_m < 1.5)).all()
    _, speed = track.image_speed(15.0)
    assert speed.max() > 100.0 and np.median(speed) < 20.0  # fast transports, mostly rest


def test_frontend_scores_a_bag_against_its_annotations_and_the_ideal_front_end(short_bag: Path,
                                                                               tmp_path: Path) -> None:
    out, plot = tmp_path / "fe.json", tmp_path / "fe.png"
    result = cli("frontend", str(short_bag), "--json", str(out), "--plot", str(plot), "--workers", "1")
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    fe, ideal = data["front_end"], data["ideal"]
    assert fe["transports"] == ideal["transports"] == 4
    assert ideal["detected"] == 4 and fe["detected"] >= 3
    assert fe["start_error_ms"]["median_abs"] is not None
    assert 0.5 < data["speed_vs_truth"]["moving_ratio_median"] < 1.5
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "ideal (true image speed)" in result.stdout


def test_without_a_truth_file_only_the_annotation_figures_are_given(short_bag: Path, tmp_path: Path) -> None:
    bag = tmp_path / short_bag.name
    shutil.copytree(short_bag, bag)
    shutil.copy(short_bag.with_name(short_bag.name + ".csv"), bag.with_name(bag.name + ".csv"))
    out = tmp_path / "fe.json"
    result = cli("frontend", str(bag), "--json", str(out), "--workers", "1", "--front-end", "paper")
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert "ideal" not in data and data["front_end"]["transports"] == 4
    assert data["front_end_name"] == "paper"


def test_the_table_names_the_params_file_it_scored(short_bag: Path, tmp_path: Path) -> None:
    params = tmp_path / "follow.yaml"
    params.write_text("/**:\n  ros__parameters:\n    region.follow_radius: 30.0\n")
    out = tmp_path / "fe.json"
    result = cli("frontend", str(short_bag), "--json", str(out), "--workers", "1", "--params", str(params))
    assert result.returncode == 0, result.stderr
    assert "front end (default + follow.yaml)" in result.stdout
    data = json.loads(out.read_text())
    assert data["front_end_name"] == "default" and data["params_file"] == str(params)


def test_a_bag_without_annotations_is_one_clear_line(tmp_path: Path) -> None:
    from tests.io.foreign_bags import camera_stream, moving_pattern, write_rosbags

    # a bag as a robot records it: one camera topic, written by rosbags, no annotations anywhere
    bag = write_rosbags(tmp_path / "robot", [camera_stream("/robot/camera/image_raw", moving_pattern(320, 240, 15.0),
                                                           15.0)])
    result = cli("frontend", str(bag), "--workers", "1")
    assert result.returncode == 1
    assert "no ground truth" in result.stderr
    assert "Traceback" not in result.stderr


def test_frontend_takes_the_parameter_file_the_nodes_take(short_bag: Path, tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("segmentation:\n  ros__parameters:\n    segmentation.tau: 400.0\n")
    out = tmp_path / "fe.json"
    result = cli("frontend", str(short_bag), "--params", str(params), "--json", str(out), "--workers", "1")
    assert result.returncode == 0, result.stderr
    assert json.loads(out.read_text())["front_end"]["detected"] == 0  # no hand is faster than 400 px/s
    params.write_text("segmentation:\n  ros__parameters:\n    segmentation.tau: fast\n")
    result = cli("frontend", str(short_bag), "--params", str(params), "--workers", "1")
    assert result.returncode == 2 and "segmentation.tau" in result.stderr and "Traceback" not in result.stderr
