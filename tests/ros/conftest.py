"""Fixtures shared by the ROS tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import cli


@pytest.fixture(scope="session")
def offline_and_through_ros(random_baseline_model: Path,
                            tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], dict[str, Any]]:
    """The JSON results of `evaluate` on a 20 s Shelves session (2 trials: 4 segments, 36 provisional labels)
    offline and through the ROS graph, run once for the tests that compare them (the final labels and the
    provisional ones): the replay, at half real time, is the suite's longest step."""
    from carefulness_ros.io.synthetic import WriteOptions, write_sessions
    from carefulness_ros.synth.session import scenario_sessions

    out = tmp_path_factory.mktemp("through_ros")
    bag = out / "two_trials"
    write_sessions(scenario_sessions("shelves", 1, seed=11, trials=2), bag, WriteOptions(), progress=False)
    offline, live = out / "offline.json", out / "live.json"
    r1 = cli("evaluate", str(bag), "--model", str(random_baseline_model), "--json", str(offline))
    assert r1.returncode == 0, r1.stderr
    r2 = cli("evaluate", str(bag), "--model", str(random_baseline_model), "--json", str(live), "--through-ros",
             "--rate", "0.5")  # half real time, and the camera link holds 10 frames: a loaded machine loses none
    assert r2.returncode == 0, r2.stderr
    # else the comparisons cannot hold
    assert "did not reach the carefulness_optical_flow node" not in r2.stderr, r2.stderr
    return json.loads(offline.read_text()), json.loads(live.read_text())
