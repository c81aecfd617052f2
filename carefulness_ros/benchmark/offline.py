"""Speed without DDS: the offline stages on bags (real-time factor, where the time goes) and the classifier."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from carefulness_ros.core.front_end import FrontEndConfig


def offline_throughput(bags: list[Path], workers: int, method: str = "farneback",
                       config: FrontEndConfig | None = None) -> dict[str, float]:
    """Real-time factor of the offline stages (`config`, default the defaults, with `method` flow) on `bags` and
    the share of time inside the flow call."""
    from concurrent.futures import ProcessPoolExecutor

    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool:
        parts = list(pool.map(_profile_bag, bags, [method] * len(bags), [config] * len(bags)))
    wall = time.perf_counter() - t0
    media = sum(p["media_s"] for p in parts)
    busy = sum(p["total_s"] for p in parts)
    flow = sum(p["flow_s"] for p in parts)
    return {"media_s": media, "wall_s": wall, "realtime_factor": media / wall, "flow_share": flow / busy,
            "decode_share": sum(p["decode_s"] for p in parts) / busy,
            "read_share": sum(p["read_s"] for p in parts) / busy}


def _profile_bag(bag: Path, method: str, config: FrontEndConfig | None = None) -> dict[str, float]:
    import dataclasses

    import cv2

    from carefulness_ros.core import flow as flow_module
    from carefulness_ros.core.front_end import FrontEndConfig
    from carefulness_ros.core.pipeline import FeaturePipeline
    from carefulness_ros.io.bags import ReadReport, choose_image_topic, iter_frames, open_reader
    from carefulness_ros.io.images import message_to_gray

    cv2.setNumThreads(1)
    spent = {"flow": 0.0, "decode": 0.0}
    original = cv2.calcOpticalFlowFarneback
    dis_calc = None

    def timed(*a: Any, **k: Any) -> Any:
        t = time.perf_counter()
        out = original(*a, **k)
        spent["flow"] += time.perf_counter() - t
        return out

    flow_module.cv2.calcOpticalFlowFarneback = timed
    try:
        t_total = time.perf_counter()
        base = config or FrontEndConfig()
        pipeline = FeaturePipeline(dataclasses.replace(base, flow=dataclasses.replace(base.flow, method=method)))
        if method == "dis":
            dis_calc = pipeline.flow._dis.calc  # type: ignore[union-attr]

            class Timed:
                def calc(self, *a: Any) -> Any:
                    t = time.perf_counter()
                    out = dis_calc(*a)  # type: ignore[misc]
                    spent["flow"] += time.perf_counter() - t
                    return out

            pipeline.flow._dis = Timed()
        reader = open_reader(bag)
        topic, _ = choose_image_topic(reader, bag, None)
        first = last = None
        t_read = time.perf_counter()
        read_s = 0.0
        for frame in iter_frames(reader, topic, ReadReport(bag)):
            read_s += time.perf_counter() - t_read
            first = first or frame.stamp_ns
            last = frame.stamp_ns
            if pipeline.accepts(frame.stamp_ns):
                t = time.perf_counter()
                gray = message_to_gray(frame.msg)
                spent["decode"] += time.perf_counter() - t
                pipeline.update(frame.stamp_ns, gray)
            t_read = time.perf_counter()
        reader.close()
        total = time.perf_counter() - t_total
    finally:
        flow_module.cv2.calcOpticalFlowFarneback = original
    return {"media_s": ((last or 0) - (first or 0)) / 1e9, "total_s": total, "flow_s": spent["flow"],
            "decode_s": spent["decode"], "read_s": read_s}


def inference_ms(model: Path | None, n: int = 300) -> tuple[float, float]:
    import torch

    from carefulness_ros.ml.infer import CarefulnessClassifier

    torch.set_num_threads(1)
    clf = CarefulnessClassifier(model)
    rng = np.random.default_rng(0)
    seqs = [rng.uniform(5, 120, int(rng.integers(15, 60))).astype(np.float32) for _ in range(n)]
    clf.predict(seqs[0])
    times = []
    for s in seqs:
        t = time.perf_counter()
        clf.predict(s)
        times.append((time.perf_counter() - t) * 1e3)
    return float(np.median(times)), float(np.percentile(times, 99))
