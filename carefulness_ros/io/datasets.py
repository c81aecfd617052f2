"""The paper-like and variation datasets as directories of session bags, rendered in parallel.

Each bag of a variation dataset (vtune: training subjects, for choosing defaults; variation and still: held
out; the knob values are listed in synth/variation.py) has `<bag>.variation.json` beside it: the
knobs it was drawn with.
"""

from __future__ import annotations

import dataclasses
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from tqdm import tqdm

from carefulness_ros.io.extract import ignore_sigint
from carefulness_ros.io.synthetic import WriteOptions, write_sessions
from carefulness_ros.synth.session import SessionSpec, dataset_sessions


def session_name(spec: SessionSpec, index: int) -> str:
    return f"{spec.subject.subject_id}_{spec.scenario}_{index:02d}"


def _write_one(job: tuple[SessionSpec, Path, WriteOptions]) -> Path:
    spec, path, options = job
    write_sessions([spec], path, options, progress=False)
    return path


def write_variation_json(spec: SessionSpec, path: Path) -> None:
    """The knobs a session was drawn with, beside its bag, as `<bag>.variation.json`."""
    record = {"scenario": spec.scenario, "subject": spec.subject.subject_id, "seed": spec.seed,
              "trials": spec.trials, "duration_s": spec.duration_s, "changed": sorted(spec.variation.changed()),
              "variation": dataclasses.asdict(spec.variation)}
    path.with_name(path.name + ".variation.json").write_text(json.dumps(record, indent=1) + "\n")


def write_dataset(name: str, out: Path, seed: int = 0, fps: float = 30.0, compressed: bool = False,
                  storage: str = "mcap", workers: int = 2) -> list[Path]:
    """Write every session of dataset `name` as its own bag under `out`; existing bags are kept."""
    out.mkdir(parents=True, exist_ok=True)
    options = WriteOptions(fps=fps, compressed=compressed, storage=storage)
    jobs, bags = [], []
    for i, spec in enumerate(dataset_sessions(name, seed)):
        path = out / session_name(spec, i)
        bags.append(path)
        if not spec.variation.is_default:
            write_variation_json(spec, path)
        if not (path / "metadata.yaml").exists():
            if path.exists():  # an interrupted earlier run
                import shutil
                shutil.rmtree(path)
            jobs.append((spec, path, options))
    if jobs:
        with ProcessPoolExecutor(max_workers=workers, initializer=ignore_sigint) as pool:
            for _ in tqdm(pool.map(_write_one, jobs), total=len(jobs), unit="session", desc=f"dataset {name}"):
                pass
    return bags
