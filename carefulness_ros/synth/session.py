"""The paper's protocol as synthetic sessions: trials of reach → grasp → transport → release → return.

Per subject (paper Sec. 3): Shelves and Simple Table 32 transports (16 careful, 16 not careful), Advanced
Table 16 (8 and 8); light (167 g) and heavy (667 g) glasses in both classes. Datasets: a training set of
14 subjects (two Shelves sessions each, ~900 transports) and evaluation groups of other subjects,
G1 (5: Shelves and Simple Table) and G2 (6: Shelves and Advanced Table), as in the paper's counts.
The variation datasets `vtune` (training subjects, for choosing front-end defaults), `variation` (held out)
and `still` (held out, nobody moving) draw each session's Variation knobs as documented in
synth/variation.py.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from carefulness_ros.synth.kinematics import (
    SCENARIO_EFFECTS,
    CarefulnessEffect,
    MovementTiming,
    SubjectProfile,
    counter_motion,
    free_timing,
    progress,
    random_subject,
    speed_profile,
    transport_timing,
)
from carefulness_ros.synth.room import build_room, lighting
from carefulness_ros.synth.scene import (
    HEIGHT,
    SCENARIOS,
    SHOULDER_Y,
    SHOULDER_Z,
    TABLE_Y,
    WIDTH,
    Camera,
    Layout,
    Pose,
    Renderer,
    camera_at_depth,
    elbow_position,
    make_layout,
    random_camera,
)
from carefulness_ros.synth.variation import Variation, draw_variation

GRIP = np.array([0.0, 0.05, 0.045])  # hand grip point relative to the glass base (towards the person)
MAX_SWING_M = 0.25  # the elbow's counter-motion stays within this of where the arm would put it


@dataclass(frozen=True)
class Movement:
    """One annotated movement of the hand."""

    kind: str  # transport, reach, return
    label: str  # C, NC, or "" without an object
    start_s: float
    end_s: float
    controls: np.ndarray  # (4, 3) cubic Bézier control points of the hand path
    timing: MovementTiming
    heavy: bool = False

    @property
    def careful(self) -> bool:
        return self.label == "C"

    def hand_at(self, t_s: float) -> np.ndarray:
        tau = (t_s - self.start_s) / (self.end_s - self.start_s)
        return bezier(self.controls, float(progress(np.asarray(tau), self.timing.a, self.timing.b)))

    def path_length(self) -> float:
        pts = np.stack([bezier(self.controls, s) for s in np.linspace(0, 1, 33)])
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())

    def speed_profile(self, rate_hz: float = 15.0) -> np.ndarray:
        """Ground-truth hand speed [m/s] sampled at `rate_hz` over the movement."""
        duration = self.end_s - self.start_s
        tau = np.arange(0.0, duration, 1.0 / rate_hz) / duration
        return speed_profile(tau, self.timing.a, self.timing.b) * self.path_length() / duration


def bezier(c: np.ndarray, s: float) -> np.ndarray:
    u = 1.0 - s
    return u**3 * c[0] + 3 * u * u * s * c[1] + 3 * u * s * s * c[2] + s**3 * c[3]


@dataclass(frozen=True)
class SessionPlan:
    """Everything needed to render a session, deterministically."""

    scenario: str
    subject: SubjectProfile
    camera: Camera
    seed: int
    movements: tuple[Movement, ...]
    glass_track: tuple[tuple[float, float, np.ndarray, bool, bool], ...]  # (t0, t1, base, full, in hand)
    duration_s: float
    side: int  # -1: the arm appears on the robot's left (a right-handed person), +1 on its right
    variation: Variation = dataclasses.field(default_factory=Variation)  # how it is drawn (`camera` includes it)

    @property
    def transports(self) -> list[Movement]:
        return [m for m in self.movements if m.kind == "transport"]


def _trial_sequence(scenario: str, layout: Layout, rng: np.random.Generator) -> list[tuple[str, str, str, bool]]:
    """(from, to, label, heavy) for every transport of one session."""
    glasses = [("C", False), ("C", True), ("NC", False), ("NC", True)]
    if layout.home is not None:
        targets = [p for p in layout.places if p != layout.home]
        n_pairs = 16  # 32 transports: each pair goes out and back
        # every place sees both classes equally often (round r of the places shifts the glasses by 4r/rounds:
        # 8 shelf places, 2 rounds, one C and one NC each; 4 table places, 4 rounds, every glass once), so
        # where the glass goes says nothing about how it is carried
        rounds = n_pairs // len(targets)
        pairs = [(targets[i % len(targets)], glasses[(i + (i // len(targets)) * 4 // rounds) % 4])
                 for i in range(n_pairs)]
        order = rng.permutation(n_pairs)
        trials = []
        for i in order:
            place, (label, heavy) = pairs[int(i)]
            trials += [(layout.home, place, label, heavy), (place, layout.home, label, heavy)]
        return trials
    # Advanced Table: 16 transports between containers (never within one), 8 C and 8 NC
    places = list(layout.places)
    classes = [glasses[i % 4] for i in range(16)]
    classes = [classes[int(i)] for i in rng.permutation(16)]
    trials, here = [], places[int(rng.integers(len(places)))]
    for label, heavy in classes:
        options = [p for p in places if p[0] != here[0]]
        there = options[int(rng.integers(len(options)))]
        trials.append((here, there, label, heavy))
        here = there
    return trials


def _path(start: np.ndarray, end: np.ndarray, lift: float, bulge: np.ndarray) -> np.ndarray:
    up = np.array([0.0, lift, 0.0])
    return np.stack([start, start + up + bulge, end + up + bulge, end])


def plan_session(scenario: str, subject: SubjectProfile, seed: int,
                 effect: CarefulnessEffect | None = None, trials: int | None = None,
                 variation: Variation | None = None, duration_s: float | None = None) -> SessionPlan:
    """Lay out the trials, paths and timings of one session (the first `trials` only, if given).

    `variation` changes how it is drawn (and, with workspace_distance_m, where the camera is), never the
    plan itself; `duration_s` makes the session at least that long, the person resting after the last trial
    (`trials=0` with it: a session of rest only).
    """
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; use one of {', '.join(SCENARIOS)}")
    variation = variation or Variation()
    rng = np.random.default_rng(seed)
    effect = effect or SCENARIO_EFFECTS[scenario]
    layout = make_layout(scenario, rng)
    camera = random_camera(rng)
    if variation.workspace_distance_m is not None:
        camera = camera_at_depth(camera, variation.workspace_distance_m)
    side = 1 if subject.left_handed else -1
    rest = np.array([side * 0.17, TABLE_Y + 0.03, 0.93])
    amp = subject.amplitude_factor
    t = float(rng.uniform(0.8, 1.5))
    movements: list[Movement] = []
    glass_track: list[tuple[float, float, np.ndarray, bool, bool]] = []

    def pause(mean: float) -> float:
        return float(np.clip(rng.normal(mean, 0.25 * mean), 0.3, 3 * mean))

    sequence = _trial_sequence(scenario, layout, rng)
    for src, dst, label, heavy in sequence[:trials] if trials is not None else sequence:
        careful = label == "C"
        p_src, p_dst = np.asarray(layout.places[src]), np.asarray(layout.places[dst])
        grip_src, grip_dst = p_src + GRIP, p_dst + GRIP
        trial_start = t
        # reach (no object)
        bulge = np.array([0.0, 0.0, 0.03]) + subject.curvature * np.array([1.0, 0.0, 0.0]) * 0.2
        timing = free_timing(rng, float(np.linalg.norm(grip_src - rest)), subject)
        movements.append(Movement("reach", "", t, t + timing.duration_s,
                                  _path(rest, grip_src, 0.04 * amp, bulge), timing))
        t += timing.duration_s + pause(subject.pause_s)
        # transport
        distance = float(np.linalg.norm(grip_dst - grip_src))
        lateral = np.cross(grip_dst - grip_src, [0.0, 1.0, 0.0])
        lateral /= max(float(np.linalg.norm(lateral)), 1e-6)
        lift = (0.06 + 0.05 * rng.random()) * amp
        bulge = lateral * distance * subject.curvature
        if scenario == "advanced_table":  # up and around the columns, bowing towards the person
            lift = (0.20 + 0.05 * rng.random()) * amp
            bulge = bulge + np.array([0.0, 0.0, 0.12 + 0.05 * rng.random()])
            distance *= 1.35
        elif scenario == "shelves" and max(p_src[1], p_dst[1]) > TABLE_Y + 0.1:
            lift += 0.06
        timing = transport_timing(rng, distance, careful, heavy, subject, effect)
        t0, t1 = t, t + timing.duration_s
        movements.append(Movement("transport", label, t0, t1, _path(grip_src, grip_dst, lift, bulge), timing,
                                  heavy))
        glass_track.append((trial_start, t0, p_src, careful, False))
        glass_track.append((t0, t1, p_src, careful, True))
        t = t1 + pause(subject.pause_s)
        # return
        timing = free_timing(rng, float(np.linalg.norm(rest - grip_dst)), subject)
        movements.append(Movement("return", "", t, t + timing.duration_s,
                                  _path(grip_dst, rest, 0.05 * amp, np.array([0.0, 0.0, 0.02])), timing))
        glass_track.append((t1, t + timing.duration_s + 0.01, p_dst, careful, False))
        t += timing.duration_s + pause(subject.rest_s)
    duration = max(t + 0.5, duration_s or 0.0)
    return SessionPlan(scenario, subject, camera, seed, tuple(movements), tuple(glass_track), duration, side,
                       variation)


class SessionRenderer:
    """Frames of a planned session at any camera rate, drawn with the plan's Variation.

    `pose_at(t).hand` is the hand drawn in the frame at time t (with motion blur: at the middle of the
    exposure), seen by `plan.camera`. `jpeg_quality` (0: none) overrides the Variation's.
    """

    def __init__(self, plan: SessionPlan, jpeg_quality: int = 0) -> None:
        self.plan = plan
        v = plan.variation
        rng = np.random.default_rng(plan.seed + 7919)
        s = plan.subject
        self._layout = make_layout(plan.scenario, np.random.default_rng(plan.seed))
        self._renderer = Renderer(plan.camera, self._layout,
                                  s.skin_bgr, s.sleeve_bgr, s.shirt_bgr, rng,
                                  noise_sigma=float(rng.uniform(1.5, 3.5)), gain=float(rng.uniform(0.85, 1.15)),
                                  tint=tuple(float(x) for x in rng.uniform(0.92, 1.08, 3)),  # type: ignore[arg-type]
                                  variation=v, room=build_room(v, plan.camera, plan.duration_s, plan.seed),
                                  lighting=lighting(v, plan.seed), seed=plan.seed)
        self._jpeg_quality = jpeg_quality or v.jpeg_quality
        # motion blur: sub-frames every 3.5 ms or less across the exposure (0.7 px apart at 200 px/s)
        self._exposure_offsets = (np.linspace(-0.5, 0.5, 1 + math.ceil(v.exposure_ms / 3.5)) * v.exposure_ms * 1e-3
                                  if v.exposure_ms > 0 else None)
        self._tremor_phase = rng.uniform(0, 2 * math.pi, 3)
        self._tremor_hz = rng.uniform(8.0, 12.0, 3)
        shoulder_x = plan.side * s.shoulder_half_width_m
        self._shoulder = np.array([shoulder_x, SHOULDER_Y, SHOULDER_Z])
        self._rest = np.array([plan.side * 0.17, TABLE_Y + 0.03, 0.93])
        self._other_hand = np.array([-plan.side * 0.22, TABLE_Y + 0.03, 0.92])
        self._idx = 0

    def hand_at(self, t_s: float) -> tuple[np.ndarray, Movement | None]:
        moves = self.plan.movements
        if not moves:
            return self._rest.copy(), None
        while self._idx + 1 < len(moves) and moves[self._idx + 1].start_s <= t_s:
            self._idx += 1
        while self._idx > 0 and moves[self._idx].start_s > t_s:
            self._idx -= 1
        m = moves[self._idx]
        if t_s < m.start_s:
            return self._rest.copy(), None
        if t_s <= m.end_s:
            return m.hand_at(t_s), m
        return m.controls[-1].copy(), None

    def pose_at(self, t_s: float) -> Pose:
        hand: np.ndarray
        hand, moving = self.hand_at(t_s)
        tremor_m = self.plan.subject.tremor_mm * 1e-3 * (0.5 if moving is not None and moving.careful else 1.0)
        hand = hand + tremor_m * np.sin(2 * math.pi * self._tremor_hz * t_s + self._tremor_phase)
        lean = 0.12 * (hand - self._rest) * np.array([0.4, 0.2, 1.0])  # the trunk follows a far reach a little
        shoulder = self._shoulder + lean
        s, v = self.plan.subject, self.plan.variation
        swing = None
        if moving is not None and (v.elbow_counter > 0 or v.shoulder_counter > 0):
            tau = (t_s - moving.start_s) / (moving.end_s - moving.start_s)
            behind = float(counter_motion(np.asarray(tau), moving.timing.a, moving.timing.b))
            against = -(moving.controls[-1] - moving.controls[0]) * behind
            shoulder = shoulder + v.shoulder_counter * against
            swing = v.elbow_counter * against
            swing *= min(1.0, MAX_SWING_M / max(float(np.linalg.norm(swing)), 1e-9))
        elbow = elbow_position(shoulder, hand, s.upper_arm_m, s.forearm_m, self.plan.side, swing)
        glass, full, in_hand = self._glass_at(t_s, hand)
        return Pose(shoulder=shoulder, elbow=elbow, hand=hand, other_hand=self._other_hand + lean * 0.3,
                    torso_shift=lean, glass=glass, glass_full=full, glass_in_hand=in_hand)

    def _glass_at(self, t_s: float, hand: np.ndarray) -> tuple[np.ndarray, bool, bool]:
        track = self.plan.glass_track
        if not track:  # nobody moves: the glass stands where the first trial would have found it
            place = self._layout.home or next(iter(self._layout.places))
            return np.asarray(self._layout.places[place]), True, False
        for t0, t1, base, full, in_hand in track:
            if t0 <= t_s < t1:
                return (hand - GRIP if in_hand else base), full, in_hand
        last = track[-1] if t_s >= track[-1][1] else track[0]
        return last[2], last[3], False

    def frame(self, t_s: float) -> np.ndarray:
        if self._exposure_offsets is None:
            img = self._renderer.render(self.pose_at(t_s), self.plan.side, t_s)
        else:  # the sensor integrates the scene over the exposure
            acc = np.zeros((HEIGHT, WIDTH, 3), np.float32)
            for dt in self._exposure_offsets:
                acc += self._renderer.draw(self.pose_at(t_s + dt), self.plan.side, t_s + dt)
            img = self._renderer.finish(acc / len(self._exposure_offsets), t_s)
        if self._jpeg_quality:
            _ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, self._jpeg_quality])
            img = cv2.imdecode(buf, cv2.IMREAD_COLOR)  # type: ignore[assignment]
        return img

    def frames(self, fps: float = 30.0) -> Iterator[tuple[float, np.ndarray]]:
        n = int(self.plan.duration_s * fps)
        for i in range(n):
            t = i / fps
            yield t, self.frame(t)


@dataclass(frozen=True)
class SessionSpec:
    """One session of one subject in one scenario, within a dataset."""

    dataset: str
    group: str
    scenario: str
    subject: SubjectProfile
    seed: int
    trials: int | None = None  # None: the full protocol
    variation: Variation = dataclasses.field(default_factory=Variation)  # how it is drawn
    duration_s: float | None = None  # at least this long (rest after the last trial)


def _subject(dataset_seed: int, group: str, index: int, left_handed_p: float) -> SubjectProfile:
    key = [dataset_seed, sum(map(ord, group)), index]
    return random_subject(np.random.default_rng(key), f"{group}-{index + 1:02d}", left_handed_p)


VARIATION_TRIALS = 6  # trials per session of the variation datasets: a few minutes to render each dataset
VARIATION_SUBJECTS = 7
STILL_SESSIONS, STILL_S = 8, 75.0  # 10 minutes of rest in all


def _variation_sessions(name: str, seed: int) -> list[SessionSpec]:
    """vtune: training subjects in new sessions; variation: new subjects; still: new subjects at rest."""
    specs: list[SessionSpec] = []
    if name == "still":
        for i in range(STILL_SESSIONS):
            rng = np.random.default_rng([seed, sum(map(ord, name)), i])
            specs.append(SessionSpec(name, "still", SCENARIOS[i % len(SCENARIOS)], _subject(seed, name, i, 0.1),
                                     seed * 1000 + 980 + i, 0, draw_variation(name, rng), STILL_S))
        return specs
    for i in range(VARIATION_SUBJECTS):
        if name == "vtune":  # every other training subject, sessions seeded apart from theirs
            subject, base = _subject(seed, "train", 2 * i, 0.07), seed * 1000 + 2 * i * 10 + 5
        else:  # variation, flat: new subjects
            subject, base = _subject(seed, name, i, 0.1), seed * 1000 + (900 if name == "variation" else 950) + i * 10
        for k, scenario in enumerate(("shelves", "advanced_table", "simple_table")):
            rng = np.random.default_rng([seed, sum(map(ord, name)), i, k])
            specs.append(SessionSpec(name, name, scenario, subject, base + k, VARIATION_TRIALS,
                                     draw_variation(name, rng)))
    return specs


def dataset_sessions(name: str, seed: int = 0) -> list[SessionSpec]:
    """The paper-like datasets 'train' (14 subjects), 'g1' / 'g2' (evaluation groups of new subjects), and the
    variation datasets 'vtune', 'variation', 'still' (synth/variation.py says which is which)."""
    if name in ("vtune", "variation", "flat", "still"):
        return _variation_sessions(name, seed)
    specs: list[SessionSpec] = []
    if name == "train":
        for i in range(14):
            subject = _subject(seed, "train", i, 0.07)
            specs += [SessionSpec(name, "train", "shelves", subject, seed * 1000 + i * 10 + k) for k in range(2)]
    elif name in ("g1", "g2"):
        count, second = (5, "simple_table") if name == "g1" else (6, "advanced_table")
        for i in range(count):
            subject = _subject(seed, name, i, 0.1)
            base = seed * 1000 + (500 if name == "g1" else 700) + i * 10
            specs += [SessionSpec(name, name.upper(), "shelves", subject, base),
                      SessionSpec(name, name.upper(), second, subject, base + 1)]
    else:
        raise ValueError(f"unknown dataset {name!r}; use train, g1, g2, vtune, variation, flat or still")
    return specs


def scenario_sessions(scenario: str, subjects: int, seed: int, trials: int | None = None) -> list[SessionSpec]:
    """`subjects` new subjects performing one scenario (the synth command)."""
    return [SessionSpec("custom", "S", scenario, _subject(seed, f"S{scenario}", i, 0.1), seed * 1000 + i, trials)
            for i in range(subjects)]
