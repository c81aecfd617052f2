"""Test isolation: a private ROS domain per test process, DDS on localhost only; shared fixtures."""

from __future__ import annotations

import os
import socket
import subprocess
from pathlib import Path

import pytest


def _free_domain() -> int:
    """A domain id no other process on this host is using (probes its first participant port)."""
    start = 1 + os.getpid() % 200
    for offset in range(200):
        domain = 1 + (start + offset) % 200
        port = 7400 + 250 * domain + 10  # RTPS user unicast port of participant 0 (Fast DDS defaults)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        return domain
    return start


os.environ["ROS_DOMAIN_ID"] = str(_free_domain())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("CAREFULNESS_CACHE", "")  # set per session below

REPO = Path(__file__).resolve().parents[1]
REALWORLD = REPO.parent / "shared" / "realworld"


@pytest.fixture(scope="session", autouse=True)
def _private_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    os.environ["CAREFULNESS_CACHE"] = str(tmp_path_factory.mktemp("feature-cache"))


def realworld(name: str) -> Path:
    path = REALWORLD / name
    if not path.is_file():
        pytest.skip(f"real-world clip {path} is not present (../shared/realworld/ is absent on this machine)")
    return path


@pytest.fixture(scope="session")
def short_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short synthetic Shelves session (4 trials, ~30 s at 30 fps, raw rgb8, MCAP)."""
    from carefulness_ros.io.synthetic import WriteOptions, write_sessions
    from carefulness_ros.synth.session import scenario_sessions

    out = tmp_path_factory.mktemp("bags") / "short_shelves"
    write_sessions(scenario_sessions("shelves", 1, seed=11, trials=4), out, WriteOptions(), progress=False)
    return out


@pytest.fixture(scope="session")
def four_subjects(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four synthetic subjects in one bag, two Shelves trials each (the annotation topic names the subject)."""
    from carefulness_ros.io.synthetic import WriteOptions, write_sessions
    from carefulness_ros.synth.session import scenario_sessions

    out = tmp_path_factory.mktemp("curve") / "four"
    write_sessions(scenario_sessions("shelves", 4, seed=5, trials=2), out, WriteOptions(), progress=False)
    return out


def cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """Run the carefulness command in a subprocess (as a user would)."""
    import sys

    return subprocess.run([sys.executable, "-m", "carefulness_ros.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "CAREFULNESS_CACHE": os.environ["CAREFULNESS_CACHE"]})


@pytest.fixture(scope="session")
def random_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A valid model file with untrained weights (for tests that need any loadable model)."""
    import torch

    from carefulness_ros.ml.model import CarefulnessBiLSTM, Normalization
    from carefulness_ros.ml.recipe import ModelConfig
    from carefulness_ros.ml.store import save_model

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("models") / "untrained"
    save_model(path, CarefulnessBiLSTM(ModelConfig()), Normalization(30.0, 20.0),
               {"description": "untrained", "features": {"front_end": "default"}})
    return path


@pytest.fixture(scope="session")
def random_baseline_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A valid model with untrained weights that reads the person's baseline (V(t), elapsed and path relative to
    it), with a prior far from the synthetic sessions' pace so that the baseline moves its outputs."""
    import torch

    from carefulness_ros.core.baseline import Baseline, BaselineConfig
    from carefulness_ros.ml.model import CarefulnessBiLSTM, Normalization
    from carefulness_ros.ml.recipe import ModelConfig
    from carefulness_ros.ml.store import BaselineModel, save_model

    torch.manual_seed(1)
    path = tmp_path_factory.mktemp("models") / "untrained_baseline"
    config = ModelConfig(inputs=("speed", "elapsed_rel", "path_rel"))
    baseline = BaselineModel(BaselineConfig(window=3, prior_weight=1.0), Baseline(samples=60.0, path=200.0, peak=10.0))
    save_model(path, CarefulnessBiLSTM(config), Normalization((30.0, 1.0, 1.0), (20.0, 0.5, 0.5)),
               {"description": "untrained, reads the baseline", "features": {"front_end": "default"},
                "baseline": baseline.to_record()})
    return path
