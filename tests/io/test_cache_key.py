"""The feature cache is keyed on the code that computes the features, not only on the bag and configuration."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from carefulness_ros.core.front_end import FrontEndConfig
from carefulness_ros.io import extract
from tests.conftest import REPO
from tests.io.foreign_bags import camera_stream, moving_pattern, write_rosbags

PACKAGE = REPO / "carefulness_ros"


@pytest.fixture(scope="module")
def tiny_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One 1.5 s movement of a bright rectangle, 2.5 s at 15 fps."""
    out = tmp_path_factory.mktemp("cache-key") / "tiny"
    return write_rosbags(out, [camera_stream("/camera/image_raw", moving_pattern(320, 240, 15.0), 15.0)])


def test_the_hashed_sources_are_the_stages_and_what_reads_the_bags() -> None:
    names = {p.relative_to(PACKAGE).as_posix() for p in extract.feature_sources()}
    assert {"core/flow.py", "core/velocity.py", "core/segmentation.py", "core/pipeline.py", "core/config.py",
            "io/extract.py", "io/images.py", "io/bags.py"} <= names
    # nothing downstream of the features, nor the renderer of synthetic bags, nor ROS
    assert not {n for n in names if n.startswith(("ml/", "cli/", "eval/", "ros/", "synth/", "benchmark/"))}
    assert extract.NOT_IN_KEY == ("core/segmentation.py",)  # cut anew from the series on every extract


def test_a_changed_stage_source_misses_and_an_unchanged_one_hits(tmp_path: Path, tiny_bag: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    sources = []
    for p in extract.feature_sources():
        copy = tmp_path / p.relative_to(PACKAGE)
        copy.parent.mkdir(parents=True, exist_ok=True)
        sources.append(Path(shutil.copy(p, copy)))
    monkeypatch.setattr(extract, "feature_sources", lambda: sources)
    monkeypatch.setattr(extract, "_package_root", lambda: tmp_path)

    def key() -> str:
        extract.code_fingerprint.cache_clear()
        return extract._cache_key(tiny_bag, FrontEndConfig(), None, None)

    try:
        before = key()
        assert key() == before  # the same tree, the same key
        velocity = tmp_path / "core" / "velocity.py"
        velocity.write_bytes(velocity.read_bytes().replace(b"def update", b"def  update", 1))
        changed = key()
        assert changed != before
        segmentation = tmp_path / "core" / "segmentation.py"
        segmentation.write_bytes(segmentation.read_bytes().replace(b"def update", b"def  update", 1))
        assert key() == changed  # segments are not cached: their code is no part of the key
    finally:
        extract.code_fingerprint.cache_clear()


_PROBE = """
import json, sys
from pathlib import Path
from carefulness_ros.core.front_end import FrontEndConfig
from carefulness_ros.io import extract as e
bag = Path(sys.argv[1])
hit = (e.cache_dir() / (e._cache_key(bag, FrontEndConfig(), None, None) + ".npz")).is_file()
f = e.extract(bag)
print(json.dumps({"module": e.__file__, "hit": hit, "peak": float(f.speeds.max()), "segments": len(f.segments)}))
"""

# appended to the copy's core/velocity.py: every V(t) sample doubled, a change no configuration shows
_DOUBLED = """

import dataclasses as _dc

_update = VelocityStage.update


def _doubled(self, *args, **kwargs):
    sample = _update(self, *args, **kwargs)
    return _dc.replace(sample, speed=2 * sample.speed)


VelocityStage.update = _doubled
"""


def test_a_changed_stage_is_recomputed_not_read_from_the_cache(tmp_path: Path, tiny_bag: Path) -> None:
    """The package copied to tmp_path and run from there: unchanged, the second run hits; with the velocity stage
    changed, the run misses and gives the changed stage's numbers, not the cached ones."""
    tree = tmp_path / "tree"
    shutil.copytree(PACKAGE, tree / "carefulness_ros", ignore=shutil.ignore_patterns("__pycache__"))
    env = {**os.environ, "PYTHONPATH": str(tree), "CAREFULNESS_CACHE": str(tmp_path / "cache")}

    def probe() -> dict[str, object]:
        run = subprocess.run([sys.executable, "-c", _PROBE, str(tiny_bag)], capture_output=True, text=True,
                             env=env, cwd=tmp_path, timeout=120, check=True)
        return json.loads(run.stdout.strip().splitlines()[-1])

    first = probe()
    assert Path(str(first["module"])).is_relative_to(tree)
    assert not first["hit"] and first["segments"] == 1
    second = probe()
    assert second["hit"] and second["peak"] == first["peak"]
    velocity = tree / "carefulness_ros" / "core" / "velocity.py"
    velocity.write_text(velocity.read_text() + _DOUBLED)
    changed = probe()
    assert not changed["hit"]
    assert changed["peak"] == pytest.approx(2 * float(first["peak"]))  # type: ignore[arg-type]
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 2


def test_segments_are_cut_anew_from_the_cached_series_exactly_as_without_the_cache(
        tmp_path: Path, tiny_bag: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from carefulness_ros.core.segmentation import SegmentationConfig

    monkeypatch.setenv("CAREFULNESS_CACHE", str(tmp_path / "cache"))
    first = extract.extract(tiny_bag)
    assert len(first.segments) == 1 and len(list((tmp_path / "cache").glob("*.npz"))) == 1
    for segmentation in (SegmentationConfig(), SegmentationConfig(tau=400.0), SegmentationConfig(onset_lead_samples=0)):
        config = FrontEndConfig(segmentation=segmentation)
        cached = extract.extract(tiny_bag, config)
        fresh = extract.extract(tiny_bag, config, use_cache=False)
        assert len(list((tmp_path / "cache").glob("*.npz"))) == 1  # the same series served every configuration
        assert [(s.start_ns, s.end_ns, s.speeds.tolist()) for s in cached.segments] == \
            [(s.start_ns, s.end_ns, s.speeds.tolist()) for s in fresh.segments]
        assert cached.counters == fresh.counters and len(cached.processing_ms) == len(cached.segments)
        assert np.array_equal(cached.geometry, fresh.geometry) and cached.geometry.shape == (len(cached.stamps), 5)
    assert extract.extract(tiny_bag, FrontEndConfig(segmentation=SegmentationConfig(tau=400.0))).segments == []
    lead, paper = (extract.extract(tiny_bag, FrontEndConfig(segmentation=SegmentationConfig(onset_lead_samples=n)))
                   for n in (2, 0))
    assert lead.segments[0].start_ns < paper.segments[0].start_ns == int(first.stamps[
        np.searchsorted(first.stamps, paper.segments[0].start_ns)])


def test_every_blobs_series_of_the_following_front_end_is_cached_with_the_followed_one(
        tmp_path: Path, tiny_bag: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from carefulness_ros.core.front_end import preset

    monkeypatch.setenv("CAREFULNESS_CACHE", str(tmp_path / "cache"))
    config = preset("default")
    fresh = extract.extract(tiny_bag, config, use_cache=False)
    extract.extract(tiny_bag, config)
    cached = extract.extract(tiny_bag, config)
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 1
    assert fresh.speeds_all.shape == fresh.speeds.shape and np.array_equal(cached.speeds_all, fresh.speeds_all)
    assert [(s.start_ns, s.end_ns) for s in cached.segments] == [(s.start_ns, s.end_ns) for s in fresh.segments]
    assert len(fresh.segments) == 1
    assert len(extract.extract(tiny_bag, preset("paper")).speeds_all) == 0  # without following: one series
