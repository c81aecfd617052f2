"""Fixtures shared by the ROS tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import cli


@pytest.fixture(scope="session")
def offline_and_through_ros(short_bag: Path, random_model: Path,
                            tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], dict[str, Any]]:
    """The JSON results of `evaluate` on the short session offline and through the ROS graph, run once for the
    tests that compare them (the final labels and the provisional ones): the replay is the suite's longest step."""
    out = tmp_path_factory.mktemp("through_ros")
    offline, live = out / "offline.json", out / "live.json"
    r1 = cli("evaluate", str(short_bag), "--model", str(random_model), "--json", str(offline))
    assert r1.returncode == 0, r1.stderr
    r2 = cli("evaluate", str(short_bag), "--model", str(random_model), "--json", str(live), "--through-ros",
             "--rate", "0.5")  # half real time: a slow machine's graph still sees every frame (camera QoS keeps 1)
    assert r2.returncode == 0, r2.stderr
    return json.loads(offline.read_text()), json.loads(live.read_text())
