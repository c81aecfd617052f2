"""Run the feature stages over a bag's frames (exactly the live nodes' code), with a per-bag cache.

The cache holds the expensive part, the V(t) series (flow and velocity over every frame), keyed on the bag, the
flow and region configuration and the code that computes them. Segments are cut from the series on every
extract, cached or not, by the segmentation stage itself: it sees nothing but (stamp, V) samples, so cutting
them afterwards gives exactly what the live node gives, and a change of tau, of any segmentation parameter or
of the segmentation code costs no flow.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import importlib.metadata
import importlib.util
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from carefulness_ros import __version__
from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.front_end import FrontEndConfig
from carefulness_ros.core.pipeline import FeaturePipeline
from carefulness_ros.core.segmentation import Segment, SegmentationConfig, Segmenter
from carefulness_ros.io.annotations import beside, read_csv, rows_outside, unlabelled_rows
from carefulness_ros.io.bags import ReadReport, choose_image_topic, iter_frames, open_reader, read_annotations
from carefulness_ros.io.errors import AnnotationError, BagError, ImageError, IoError
from carefulness_ros.io.images import message_to_gray

PACKAGE = "carefulness_ros"
# Segments are recomputed from the cached series on every extract (see the module docstring), so the
# segmentation code is no part of the series' key.
NOT_IN_KEY = ("core/segmentation.py",)
# Besides the package's own code: the libraries that read the bags and compute on the frames (OpenCV's flow,
# numpy's reductions); their versions are part of the cache key.
LIBRARY_VERSIONS = {"numpy": lambda: np.__version__, "opencv": lambda: cv2.__version__,
                    "rosbags": lambda: importlib.metadata.version("rosbags")}


@dataclass
class BagFeatures:
    """Everything the offline stages produced for one bag."""

    path: Path
    origin_ns: int  # stamp of the first camera frame
    stamps: np.ndarray  # int64, velocity samples
    speeds: np.ndarray  # float32
    segments: list[Segment]
    processing_ms: list[float]  # per segment: stage time spent on the frame that ended it [ms]
    annotations: list[Annotation]
    report: ReadReport
    frames: int = 0
    bad_frames: int = 0
    counters: dict[str, int] = field(default_factory=dict)
    # per velocity sample: the time its frame took in conversion, flow and velocity [ms]
    sample_ms: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    # per velocity sample: the moving region's VelocitySample.geometry (area fraction, centroid, extent)
    geometry: np.ndarray = field(default_factory=lambda: np.zeros((0, 5), np.float32))
    # per velocity sample: V(t) over every moving blob where region.follow_radius kept only some (speed_all;
    # what segmentation.follow_fallback reads); empty when it is the same as speeds
    speeds_all: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))

    @property
    def every_blob_speeds(self) -> np.ndarray:
        """V(t) over every moving blob: speeds_all where follow_radius kept only some, else speeds."""
        return self.speeds_all if len(self.speeds_all) else self.speeds

    @property
    def duration_s(self) -> float:
        return float(self.stamps[-1] - self.origin_ns) / 1e9 if len(self.stamps) else 0.0


def cache_dir() -> Path:
    return Path(os.environ.get("CAREFULNESS_CACHE", Path.home() / ".cache" / "carefulness_ros" / "features"))


def feature_sources() -> list[Path]:
    """The source files the features are computed by: this module and every module of the package it imports,
    transitively (imports inside functions included, type-checking-only ones not)."""
    return list(_feature_sources())


def _package_root() -> Path:
    spec = importlib.util.find_spec(PACKAGE)
    assert spec is not None and spec.origin is not None
    return Path(spec.origin).parent


@functools.cache
def _feature_sources() -> tuple[Path, ...]:
    root = _package_root()
    seen: dict[Path, None] = {}
    todo = [__name__]
    while todo:
        source = _module_file(root, todo.pop())
        if source is None or source in seen:
            continue
        seen[source] = None
        todo += _package_imports(source)
    return tuple(sorted(seen))


def _module_file(root: Path, module: str) -> Path | None:
    if module != PACKAGE and not module.startswith(PACKAGE + "."):
        return None
    base = root.joinpath(*module.split(".")[1:])
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None  # a name imported from a module, not a module


def _package_imports(source: Path) -> list[str]:
    names: list[str] = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                for branch in child.orelse:
                    visit(branch)
                continue
            if isinstance(child, ast.Import):
                names.extend(a.name for a in child.names)
            elif isinstance(child, ast.ImportFrom) and child.module and child.level == 0:
                names.append(child.module)
                names.extend(f"{child.module}.{a.name}" for a in child.names)  # `from pkg import module`
            visit(child)

    visit(ast.parse(source.read_bytes(), str(source)))
    return names


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 over the bytes of feature_sources(), the package version and LIBRARY_VERSIONS: a change to any of
    them gives every bag a new cache key. Computed once per process (extract_many computes it before forking)."""
    h = hashlib.sha256()
    root = _package_root()
    for source in feature_sources():
        data = source.read_bytes()
        name = source.relative_to(root).as_posix() if source.is_relative_to(root) else source.name
        if name in NOT_IN_KEY:
            continue
        h.update(f"{name}:{len(data)}:".encode() + data)
    h.update(f"{PACKAGE}=={__version__}".encode())
    for library, version in LIBRARY_VERSIONS.items():
        h.update(f";{library}=={version()}".encode())
    return h.hexdigest()


def _cache_key(path: Path, config: FrontEndConfig, topic: str | None, annotations: Path | None) -> str:
    """The bag's files (names, sizes, mtimes), the configuration, the topic, the annotations and the code."""
    h = hashlib.sha256(code_fingerprint().encode())
    files = sorted(path.rglob("*")) if path.is_dir() else [path]
    for f in files:
        if f.is_file():
            st = f.stat()
            h.update(f"{f.relative_to(path) if path.is_dir() else f.name}:{st.st_size}:{st.st_mtime_ns}".encode())
    h.update(repr((config.flow, config.region)).encode())  # the segmentation's parameters do not change the series
    h.update(str(topic).encode())
    if annotations is not None and annotations.is_file():
        h.update(annotations.read_bytes())
    elif annotations is None and (found := beside(path)) is not None:  # read when the bag has no topic
        h.update(f"beside:{found.name}:".encode() + found.read_bytes())
    return h.hexdigest()[:32]


def extract(path: Path, config: FrontEndConfig | None = None, topic: str | None = None,
            annotations: Path | None = None, use_cache: bool = True,
            on_frame: Callable[[], None] | None = None) -> BagFeatures:
    """Flow → velocity → segmentation over the bag's image topic; reads what it can of damaged bags."""
    config = config or FrontEndConfig()
    key = _cache_key(path, config, topic, annotations) if use_cache else ""
    cached = cache_dir() / f"{key}.npz"
    if use_cache and cached.is_file():
        try:
            return segment_series(_load(cached, path), config.segmentation)
        except (OSError, ValueError, KeyError):
            cached.unlink(missing_ok=True)
    features = _extract(path, config, topic, annotations, on_frame)
    if use_cache and not features.report.partial:
        cached.parent.mkdir(parents=True, exist_ok=True)
        _save(features, cached)
    return segment_series(features, config.segmentation)


def segment_series(features: BagFeatures, config: SegmentationConfig) -> BagFeatures:
    """The bag's segments cut from its V(t) series by a fresh segmentation stage, as the live node cuts them."""
    segmenter = Segmenter(config)
    segments: list[Segment] = []
    processing: list[float] = []
    ms = features.sample_ms
    for i, (stamp, speed, speed_all) in enumerate(zip(features.stamps.tolist(), features.speeds.tolist(),
                                                      features.every_blob_speeds.tolist(), strict=True)):
        t0 = time.perf_counter()
        segment = segmenter.update(stamp, speed, speed_all)
        if segment is not None:
            segments.append(segment)
            frame_ms = float(ms[i]) if i < len(ms) else 0.0  # features built without timings have none
            processing.append(frame_ms + (time.perf_counter() - t0) * 1e3)
    counters = {k: v for k, v in features.counters.items() if not k.startswith("segmentation_")}
    counters |= {f"segmentation_{k}": v for k, v in dataclasses.asdict(segmenter.counters).items()}
    return dataclasses.replace(features, segments=segments, processing_ms=processing, counters=counters)


def _extract(path: Path, config: FrontEndConfig, topic: str | None, annotations: Path | None,
             on_frame: Callable[[], None] | None) -> BagFeatures:
    cv2.setNumThreads(1)  # parallelism comes from one process per bag
    reader = open_reader(path)
    try:
        name, _ = choose_image_topic(reader, path, topic)
        gt = read_annotations(reader)
        report = ReadReport(path)
        pipeline = FeaturePipeline(config)  # flow and velocity; segments are cut by segment_series
        stamps: list[int] = []
        speeds: list[float] = []
        sample_ms: list[float] = []
        geometry: list[tuple[float, ...]] = []
        speeds_all: list[float] = []
        origin: int | None = None
        frames = bad = converted = 0
        for frame in iter_frames(reader, name, report):
            frames += 1
            if on_frame is not None:
                on_frame()
            if origin is None:
                origin = frame.stamp_ns
            if not pipeline.accepts(frame.stamp_ns):
                pipeline.flow.skip()
                continue
            t0 = time.perf_counter()
            try:
                gray = message_to_gray(frame.msg)
            except ImageError as err:
                bad += 1
                report.unusable(str(err))
                continue
            converted += 1
            sample = pipeline.sample(frame.stamp_ns, gray)
            if sample is None:
                continue
            stamps.append(sample.stamp_ns)
            speeds.append(sample.speed)
            geometry.append(sample.geometry)
            speeds_all.append(sample.every_blob_speed)
            sample_ms.append((time.perf_counter() - t0) * 1e3)
    finally:
        reader.close()
    if origin is None:
        raise BagError(f"{path}: the image topic {name} has no readable frames"
                       + (f" ({report.error})" if report.error else ""))
    if converted == 0 and bad:
        raise BagError(f"{path}: none of the {bad} frames on {name} could be converted to an image: "
                       f"{report.conversion_error}")
    if annotations is not None:
        gt = read_csv(annotations, origin)
    elif not gt and (found := beside(path)) is not None:
        gt = _read_beside(found, path, origin, (stamps[-1] - origin) / 1e9 if stamps else 0.0, report)
    counters = {f"flow_{k}": v for k, v in dataclasses.asdict(pipeline.flow.counters).items()}
    return BagFeatures(path, origin, np.asarray(stamps, np.int64), np.asarray(speeds, np.float32), [], [], gt,
                       report, frames, bad, counters, np.asarray(sample_ms, np.float32),
                       np.asarray(geometry, np.float32).reshape(-1, 5),
                       np.asarray(speeds_all if config.region.follow_radius > 0 else [], np.float32))


def _read_beside(csv: Path, bag: Path, origin_ns: int, duration_s: float, report: ReadReport) -> list[Annotation]:
    """The annotations of a CSV found by name beside a bag without an annotation topic (io.annotations.beside);
    the reading notes which file it was, and rows outside the recording are an error (another bag's CSV)."""
    annotations = read_csv(csv, origin_ns)
    outside = [] if report.partial else rows_outside(csv, duration_s)
    if outside:
        line, start, end = outside[0]
        raise AnnotationError(f"{csv}:{line}: the row {start:.2f}-{end:.2f} s lies outside the bag {bag} "
                              f"(0.00-{duration_s:.2f} s), which has no annotation topic and took this CSV by its "
                              "name; rename the CSV if it belongs to another bag, or give the right one with "
                              "--annotations")
    unlabelled = unlabelled_rows(csv)
    skipped = f"; {len(unlabelled)} unlabelled transport rows skipped" if unlabelled else ""
    report.note(f"annotations from {csv} (the bag has no annotation topic{skipped})")
    return annotations


def _save(f: BagFeatures, target: Path) -> None:
    meta = {"report": dataclasses.asdict(f.report) | {"path": str(f.report.path)}, "frames": f.frames,
            "bad_frames": f.bad_frames, "counters": f.counters,
            "annotations": [dataclasses.asdict(a) for a in f.annotations]}
    tmp = target.with_suffix(".tmp.npz")
    np.savez(tmp, origin=np.int64(f.origin_ns), stamps=f.stamps, speeds=f.speeds, sample_ms=f.sample_ms,
             geometry=f.geometry, speeds_all=f.speeds_all, meta=np.array(json.dumps(meta)))
    tmp.replace(target)


def _load(source: Path, path: Path) -> BagFeatures:
    """The cached series (segments are cut from it by segment_series)."""
    with np.load(source, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        report = ReadReport(**{**meta["report"], "path": path})
        return BagFeatures(path, int(z["origin"]), z["stamps"].copy(), z["speeds"].copy(), [], [],
                           [Annotation(**a) for a in meta["annotations"]], report, meta["frames"],
                           meta["bad_frames"], meta["counters"], z["sample_ms"].copy(), z["geometry"].copy(),
                           z["speeds_all"].copy())


def find_bags(inputs: list[Path]) -> list[Path]:
    """Bag directories given directly or found (by metadata.yaml) under the given directories."""
    bags: list[Path] = []
    for p in inputs:
        holds_data = p.is_dir() and (any(p.glob("*.mcap")) or any(p.glob("*.db3")))
        if p.is_dir() and not (p / "metadata.yaml").exists() and not holds_data:
            found = sorted(m.parent for m in p.rglob("metadata.yaml"))
            if not found:
                raise BagError(f"{p}: contains no rosbag2 directory (no metadata.yaml below it)")
            bags += found
        else:
            bags.append(p)
    return bags


def ignore_sigint() -> None:
    """Pool workers leave Ctrl-C to the parent, which stops them and reports what was finished."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a multi-bag run; carries what was finished before it."""

    def __init__(self, partial: list[Any]) -> None:
        super().__init__("interrupted")
        self.partial = partial


@dataclass
class ExtractOutcome:
    path: Path
    features: BagFeatures | None
    error: str = ""


def _extract_job(job: tuple[Path, FrontEndConfig, str | None, Path | None, bool]) -> ExtractOutcome:
    path, config, topic, annotations, use_cache = job
    try:
        return ExtractOutcome(path, extract(path, config, topic, annotations, use_cache))
    except IoError as err:  # bag, image and annotation errors already name their file
        return ExtractOutcome(path, None, str(err))
    except Exception as err:  # unexpected damage inside a worker must not kill the whole run
        return ExtractOutcome(path, None, f"{path}: {type(err).__name__}: {err}")


def extract_many(bags: list[Path], config: FrontEndConfig | None = None, topic: str | None = None,
                 annotations: list[Path] | None = None, workers: int = 2, use_cache: bool = True,
                 progress: bool = True, desc: str = "extract") -> list[ExtractOutcome]:
    """extract() over many bags in a process pool, results in input order."""
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    config = config or FrontEndConfig()
    if use_cache:
        code_fingerprint()  # of the code this process runs, before the workers fork
    if annotations and len(annotations) != len(bags):
        raise BagError(f"{len(annotations)} annotation files for {len(bags)} bags; give one CSV per bag, in order")
    jobs = [(b, config, topic, annotations[i] if annotations else None, use_cache) for i, b in enumerate(bags)]
    bar = tqdm(total=len(jobs), unit="bag", desc=desc, disable=None if progress else True, leave=False)
    results: list[ExtractOutcome] = []
    pool = None
    try:
        if workers <= 1 or len(jobs) == 1:
            for job in jobs:
                results.append(_extract_job(job))
                bar.update()
        else:
            pool = ProcessPoolExecutor(max_workers=min(workers, len(jobs)), initializer=ignore_sigint)
            for outcome in pool.map(_extract_job, jobs):
                results.append(outcome)
                bar.update()
    except KeyboardInterrupt:
        raise Interrupted(results) from None
    finally:
        bar.close()
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
    return results
