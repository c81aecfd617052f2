"""Writing synthetic sessions to rosbag2 (+ annotation CSV), one bag per call, sessions back to back."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.io.annotations import write_csv
from carefulness_ros.io.bags import BagWriter
from carefulness_ros.io.truth import truth_path, write_truth
from carefulness_ros.synth.render import session_renderer
from carefulness_ros.synth.session import SessionSpec, plan_session
from carefulness_ros.synth.truth import HandTrack, hand_track

# Sessions in one bag are separated by this much time, longer than any stage's gap limit, so each session
# starts the pipeline afresh (like a recording paused between participants).
SESSION_GAP_NS = 3_000_000_000
EPOCH_NS = 1_700_000_000_000_000_000  # a fixed, deterministic start time for synthetic bags


@dataclass(frozen=True)
class WriteOptions:
    fps: float = 30.0
    compressed: bool = False
    storage: str = "mcap"
    jpeg_quality: int = 90
    image_topic: str = "camera/image_raw"


def write_sessions(specs: Sequence[SessionSpec], out: Path, options: WriteOptions = WriteOptions(),
                   progress: bool = True) -> list[Annotation]:
    """Render `specs` into the bag `out`, the annotation CSV `out`.csv and the hand's image track
    `out`.truth.csv beside it; returns the annotations."""
    plans = [plan_session(s.scenario, s.subject, s.seed, trials=s.trials, variation=s.variation,
                          duration_s=s.duration_s) for s in specs]
    total = sum(int(p.duration_s * options.fps) for p in plans)
    annotations: list[Annotation] = []
    tracks: list[HandTrack] = []
    t0 = EPOCH_NS
    bar = tqdm(total=total, unit="frame", desc=f"synth {out.name}", disable=None if progress else True, leave=False)
    with BagWriter(out, image_topic=options.image_topic, compressed=options.compressed,
                   storage=options.storage, jpeg_quality=options.jpeg_quality) as writer:
        for spec, plan in zip(specs, plans, strict=True):
            renderer = session_renderer(plan)
            info = plan.camera.camera_info()
            times: list[float] = []
            for t_s, frame in renderer.frames(options.fps):
                times.append(t_s)
                ns = t0 + round(t_s * 1e9)
                writer.write_frame(ns, frame)
                if round(t_s * options.fps) % max(1, round(options.fps)) == 0:
                    writer.write_camera_info(ns, int(info["width"]), int(info["height"]), info["k"])
                bar.update()
            for m in plan.movements:
                a = Annotation(t0 + round(m.start_s * 1e9), t0 + round(m.end_s * 1e9), m.kind, m.label,
                               spec.subject.subject_id, spec.scenario)
                writer.write_annotation(a)
                annotations.append(a)
            tracks.append(hand_track(renderer, plan.camera, times, t0))
            t0 += round(plan.duration_s * 1e9) + SESSION_GAP_NS
    bar.close()
    write_csv(out.with_name(out.name + ".csv"), annotations, EPOCH_NS)
    write_truth(truth_path(out), tracks, EPOCH_NS)
    return annotations
