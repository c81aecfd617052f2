"""What a user relies on did not change: the default and paper front ends' segments and labels on two sessions.

tests/data/frontend_digest.json was written by tests/tools/frontend_digest.py with the code before the redesign
of the front end's configuration and the model shipped then (tests/data/digest_model, the tool's default); the
same sessions, rendered here and labelled by that model, must give the same digest (see
tests/data/README.md for the whole G1+G2 and variation sets, checked the same way by hand).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from carefulness_ros.io.synthetic import WriteOptions, write_sessions
from carefulness_ros.synth.session import scenario_sessions

ROOT = Path(__file__).resolve().parent
RECORDED = json.loads((ROOT / "data" / "frontend_digest.json").read_text())


@pytest.mark.slow
def test_the_front_ends_segments_and_labels_are_those_recorded_before(tmp_path: Path) -> None:
    bags = tmp_path / "small"
    for scenario, seed, name in (("shelves", 11, "shelves"), ("advanced_table", 12, "advanced")):
        write_sessions(scenario_sessions(scenario, 1, seed, 4), bags / name,
                       WriteOptions(fps=30.0, compressed=True, storage="mcap"), progress=False)
    out = tmp_path / "digest.json"
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "frontend_digest.py"), str(out), f"small={bags}"],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    now = json.loads(out.read_text())
    assert now == {k: v for k, v in RECORDED.items() if k.startswith("small/")}
    assert now["small/default"]["segments"] > 0 and now["small/paper"]["provisional"] > 0
