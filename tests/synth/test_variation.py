"""Renderer variation knobs: the default draws exactly the frames drawn before the knobs existed, and each knob
changes the frames the way a real camera, room or person would."""

from __future__ import annotations

import dataclasses
import hashlib
import itertools

import cv2
import numpy as np
import pytest

from carefulness_ros.core.config import replace
from carefulness_ros.core.errors import ConfigError
from carefulness_ros.synth.scene import HEIGHT, WIDTH
from carefulness_ros.synth.session import (
    SessionPlan,
    SessionRenderer,
    dataset_sessions,
    plan_session,
    scenario_sessions,
)
from carefulness_ros.synth.variation import VARIATION_SETS, Variation, draw_variation

# sha256 (first 16 hex digits) of five frames of a one-trial session, computed with the renderer as it was
# before Variation existed (commit 23c7edc), by the recipe of _digest below. Two were re-pinned when the trial
# plan changed (1bdfefc: every place receives both classes, so these sessions' first trial carries another
# glass); with the earlier plan put back, this renderer still draws 23c7edc's digests (52b9030eedc10439,
# 8e1f304df4f7eb66).
FRAMES_BEFORE_KNOBS = {
    ("shelves", 5, 0): "2c620fde4f235fec",
    ("simple_table", 11, 0): "c715c17733ad0483",
    ("advanced_table", 4, 0): "c7bcdb4b64013307",
    ("shelves", 7, 80): "9d27819c26411230",  # with the renderer's own JPEG at quality 80
}
CLEAN = Variation(noise_sigma=0.0)  # no pixel noise: differences come from the knob under test only


def _digest(scenario: str, seed: int, jpeg: int, variation: Variation | None) -> str:
    spec = scenario_sessions(scenario, 1, seed=seed, trials=1)[0]
    plan = plan_session(scenario, spec.subject, spec.seed, trials=1, variation=variation)
    renderer = SessionRenderer(plan, jpeg_quality=jpeg)
    m = plan.transports[0]
    h = hashlib.sha256()
    for t in (0.0, m.start_s + 0.3, (m.start_s + m.end_s) / 2, m.end_s + 0.1, plan.duration_s - 0.05):
        h.update(renderer.frame(t).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize(("key", "expected"), FRAMES_BEFORE_KNOBS.items())
@pytest.mark.parametrize("variation", [None, Variation()], ids=["no variation", "Variation()"])
def test_default_variation_draws_the_frames_drawn_before_the_knobs(
        key: tuple[str, int, int], expected: str, variation: Variation | None) -> None:
    assert _digest(*key, variation) == expected, ("the default path no longer draws the same frames (or OpenCV/"
                                                  "numpy changed how they draw)")


def _plan(variation: Variation, scenario: str = "shelves", seed: int = 5, trials: int | None = 2,
          duration_s: float | None = None) -> SessionPlan:
    spec = scenario_sessions(scenario, 1, seed=seed, trials=trials)[0]
    return plan_session(scenario, spec.subject, spec.seed, trials=trials, variation=variation, duration_s=duration_s)


def _still(variation: Variation, seconds: float = 12.0, scenario: str = "shelves", seed: int = 5) -> SessionRenderer:
    """A session in which nobody moves (the hand rests, trembling by a fraction of a millimetre)."""
    return SessionRenderer(_plan(variation, scenario, seed, trials=0, duration_s=seconds))


def _mean_bgr(frame: np.ndarray) -> np.ndarray:
    return frame.reshape(-1, 3).mean(axis=0)


# --- each knob changes the frames the intended way ------------------------------------------------------------


def test_variation_ranges_are_checked() -> None:
    with pytest.raises(ConfigError, match="noise_sigma"):
        Variation(noise_sigma=7.0)
    with pytest.raises(ConfigError, match="renderer"):
        Variation(renderer="raytraced")
    with pytest.raises(ConfigError, match="distractor_depth_m"):
        Variation(distractor_speed_mps=0.5, room_depth_m=3.0, distractor_depth_m=2.9)
    assert replace(Variation(), renderer="flat").renderer == "flat"
    assert Variation().is_default and not Variation(clutter=0.2).is_default
    assert Variation(clutter=0.2, jpeg_quality=50).changed() == {"clutter": 0.2, "jpeg_quality": 50}


@pytest.mark.parametrize("sigma", [1.0, 3.0, 6.0])
def test_noise_has_the_asked_sd_and_is_fresh_every_frame(sigma: float) -> None:
    clean = _still(CLEAN)
    noisy = _still(Variation(noise_sigma=sigma))
    frames = [noisy.frame(2.0 + i / 30).astype(float) for i in range(6)]
    base = clean.frame(2.0).astype(float)
    inside = (base > 3 * sigma).all(axis=2) & (base < 255 - 3 * sigma).all(axis=2)  # away from clipping
    # truncation to 8 bits adds two uniform rounding errors (variance 1/12 each) to the noise
    residual = (frames[0] - base)[inside]
    assert residual.std() == pytest.approx(np.sqrt(sigma**2 + 1 / 6), rel=0.03)
    # consecutive frames of a still scene differ by two independent noise draws (the hand's tremor aside)
    for a, b in itertools.pairwise(frames):
        d = (b - a)[inside]
        assert d.std() == pytest.approx(np.sqrt(2 * sigma**2 + 1 / 6), rel=0.05)


def test_jpeg_adds_block_artefacts_that_grow_as_quality_drops() -> None:
    t = _plan(CLEAN).transports[0].start_s + 0.5

    def frame(q: int) -> np.ndarray:
        return SessionRenderer(_plan(dataclasses.replace(CLEAN, jpeg_quality=q))).frame(t).astype(float)

    raw, q90, q30 = frame(0), frame(90), frame(30)
    assert np.abs(q30 - raw).mean() > 1.5 * np.abs(q90 - raw).mean() > 0

    def blockiness(img: np.ndarray) -> float:
        """Mean jump across 8x8 JPEG block borders over the mean jump inside blocks."""
        jumps = np.abs(np.diff(img.mean(axis=2), axis=1)).mean(axis=0)  # per column boundary
        border = jumps[7::8]
        inside = np.delete(jumps, np.arange(7, len(jumps), 8))
        return float(border.mean() / inside.mean())

    assert blockiness(raw) < 1.1
    assert blockiness(q30) > blockiness(raw) + 0.15


def test_flicker_beats_with_the_frame_rate() -> None:
    """100 Hz light sampled at 30 frames/s: a 10 Hz beat, three phases 120 degrees apart, SD = amplitude/sqrt 2."""
    amplitude = 0.08
    steady = _still(CLEAN)
    flicker = _still(dataclasses.replace(CLEAN, flicker_amplitude=amplitude, flicker_hz=100.0))
    times = [1.0 + i / 30 for i in range(30)]
    base = np.array([_mean_bgr(steady.frame(t)).mean() for t in times])
    lit = np.array([_mean_bgr(flicker.frame(t)).mean() for t in times])
    assert base.std() / base.mean() < 0.002
    ratio = lit / base
    assert ratio.std() == pytest.approx(amplitude / np.sqrt(2), rel=0.12)
    assert np.allclose(ratio[3:], ratio[:-3], atol=0.01)  # a period of exactly three frames
    assert not np.allclose(ratio[1:], ratio[:-1], atol=0.01)


def test_exposure_jitter_white_balance_and_drift() -> None:
    steady = _still(CLEAN, seconds=40.0)
    times = np.arange(1.0, 39.0, 0.5)
    base = np.array([_mean_bgr(steady.frame(t)) for t in times])
    jitter = _still(dataclasses.replace(CLEAN, exposure_jitter=0.03), seconds=40.0)
    gain = np.array([_mean_bgr(jitter.frame(t)) for t in times]).mean(axis=1) / base.mean(axis=1)
    assert gain.std() == pytest.approx(0.03, rel=0.3)
    wb = _still(dataclasses.replace(CLEAN, white_balance_jitter=0.04), seconds=40.0)
    colour = np.array([_mean_bgr(wb.frame(t)) for t in times]) / base
    blue_red = colour[:, 0] / colour[:, 2]
    assert blue_red.std() > 0.03  # the colour balance wanders...
    frames = np.arange(10.0, 12.0, 1 / 30)
    colour = np.array([_mean_bgr(wb.frame(t)) for t in frames]) / np.array([_mean_bgr(steady.frame(t)) for t in frames])
    assert np.abs(np.diff(colour[:, 0] / colour[:, 2])).max() < 0.01  # ...slowly, over seconds
    drift = _still(dataclasses.replace(CLEAN, drift_amplitude=0.2, drift_period_s=20.0), seconds=40.0)
    level = np.array([_mean_bgr(drift.frame(t)) for t in times]).mean(axis=1) / base.mean(axis=1)
    assert level.max() - level.min() > 0.3  # a +-20% swing, a little less where bright pixels clip
    assert np.abs(np.diff(level)).max() < 0.05


def _hand_window(plan: SessionPlan, renderer: SessionRenderer, t: float, half: int = 22) -> tuple[slice, slice]:
    uv, _ = plan.camera.project(renderer.pose_at(t).hand[None])
    u, v = (round(c) for c in uv[0])
    return slice(max(0, v - half), v + half), slice(max(0, u - half), u + half)


def _peak_time(plan: SessionPlan) -> float:
    m = plan.transports[0]
    profile = m.speed_profile(rate_hz=100.0)
    return m.start_s + float(np.argmax(profile)) / 100.0


def test_motion_blur_smears_along_the_motion_and_leaves_still_things_sharp() -> None:
    sharp_plan = _plan(CLEAN)
    blur_plan = _plan(dataclasses.replace(CLEAN, exposure_ms=20.0))
    sharp, blurred = SessionRenderer(sharp_plan), SessionRenderer(blur_plan)
    t = _peak_time(sharp_plan)
    uv, _ = sharp_plan.camera.project(np.stack([sharp.pose_at(t - 0.01).hand, sharp.pose_at(t + 0.01).hand]))
    along = (uv[1] - uv[0]) / np.linalg.norm(uv[1] - uv[0])
    assert np.linalg.norm(uv[1] - uv[0]) > 2.0  # the hand moves several pixels within the exposure
    rows, cols = _hand_window(sharp_plan, sharp, t)

    def energy(img: np.ndarray) -> tuple[float, float]:
        grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.float32)
        gx, gy = cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1)
        g_along = gx * along[0] + gy * along[1]
        g_across = -gx * along[1] + gy * along[0]
        return float((g_along[rows, cols] ** 2).mean()), float((g_across[rows, cols] ** 2).mean())

    sharp_along, sharp_across = energy(sharp.frame(t))
    blur_along, blur_across = energy(blurred.frame(t))
    assert blur_along < 0.7 * sharp_along
    assert blur_along / blur_across < 0.8 * sharp_along / sharp_across  # smeared along more than across
    # the hand drawn in a blurred frame is the hand at the middle of its exposure
    assert np.allclose(blurred.pose_at(t).hand, sharp.pose_at(t).hand)
    # what does not move during the exposure stays sharp
    over_exposure = [sharp.frame(t + dt) for dt in np.linspace(-0.0105, 0.0105, 22)]
    still = np.all([(f == over_exposure[0]).all(axis=2) for f in over_exposure], axis=0)
    assert still.mean() > 0.5
    assert np.array_equal(sharp.frame(t)[still], blurred.frame(t)[still])


def test_whole_pixel_drawing_moves_edges_by_whole_pixels_only() -> None:
    def changes(subpixel: bool) -> np.ndarray:
        """How much pixels change from one millisecond to the next at the hand's peak speed (~0.2 px/ms)."""
        plan = _plan(dataclasses.replace(CLEAN, subpixel=subpixel))
        r = SessionRenderer(plan)
        t = _peak_time(plan)
        frames = [r.frame(t + k * 0.001).astype(int) for k in range(12)]
        d = np.concatenate([np.abs(b - a).max(axis=2).ravel() for a, b in itertools.pairwise(frames)])
        return d[d > 0]

    sub, whole = changes(True), changes(False)
    assert len(sub) > 100 and len(whole) > 100
    assert (sub < 10).mean() > 0.5  # antialiased edges change by a little as they slide
    assert (whole < 10).mean() < 0.1  # whole-pixel edges jump: a pixel is one colour or the other


def test_clutter_adds_straight_high_contrast_edges() -> None:
    def edges(variation: Variation) -> tuple[float, int]:
        """Edge density and long near-horizontal straight edges of the wall (above the table's far edge)."""
        plan = _plan(variation, scenario="simple_table", seed=3)
        far_edge = int(plan.camera.project(np.array([[0.0, 0.75, 1.05]]))[0][0, 1])
        grey = cv2.cvtColor(SessionRenderer(plan).frame(1.0)[:far_edge], cv2.COLOR_BGR2GRAY)
        canny = cv2.Canny(grey, 60, 150)
        found = cv2.HoughLinesP(canny, 1, np.pi / 180, 20, minLineLength=20, maxLineGap=1)
        lines = np.zeros((0, 4)) if found is None else found.reshape(-1, 4)
        horizontal = np.abs(lines[:, 3] - lines[:, 1]) < 0.2 * np.abs(lines[:, 2] - lines[:, 0])
        return float((canny > 0).mean()), int(horizontal.sum())

    bare_density, bare_lines = edges(CLEAN)
    for style, more_lines in (("a", 3), ("b", 10)):
        half = edges(dataclasses.replace(CLEAN, clutter=0.5, clutter_style=style))
        full = edges(dataclasses.replace(CLEAN, clutter=1.0, clutter_style=style))
        assert bare_density < half[0] < full[0]
        assert full[0] > 1.6 * bare_density
        assert full[1] >= bare_lines + more_lines  # shelf boards, blinds, frames: long straight edges


def test_style_b_puts_dark_boards_on_a_light_wall() -> None:
    frame = SessionRenderer(_plan(dataclasses.replace(CLEAN, clutter=1.0, clutter_style="b"),
                                  scenario="simple_table", seed=3)).frame(1.0)
    bare = SessionRenderer(_plan(CLEAN, scenario="simple_table", seed=3)).frame(1.0)
    top = cv2.cvtColor(frame[:40], cv2.COLOR_BGR2GRAY).astype(float)
    assert np.median(top) > np.median(cv2.cvtColor(bare[:40], cv2.COLOR_BGR2GRAY))
    assert np.median(top) > 170 and (top < 70).mean() > 0.01  # light wall, some dark things on it


def test_elbow_counter_motion_moves_the_elbow_against_the_hand_and_not_the_hand() -> None:
    def opposed(counter: float) -> tuple[float, np.ndarray]:
        plan = _plan(Variation(elbow_counter=counter), trials=4)
        r = SessionRenderer(plan)
        fractions, hands = [], []
        for m in plan.transports:
            ts = np.linspace(m.start_s, m.end_s, 40)
            poses = [r.pose_at(t) for t in ts]
            hand, _ = plan.camera.project(np.stack([p.hand for p in poses]))
            elbow, _ = plan.camera.project(np.stack([p.elbow for p in poses]))
            dot = (np.diff(hand, axis=0) * np.diff(elbow, axis=0)).sum(axis=1)
            fractions.append((dot < 0).mean())
            hands.append(hand)
        return float(np.mean(fractions)), np.concatenate(hands)

    base, base_hand = opposed(0.0)
    against, hand = opposed(1.0)
    assert against > base + 0.15  # the elbow moves against the hand for a larger part of each transport
    assert np.array_equal(hand, base_hand)  # the hand (the front end's truth) is where it was
    plan = _plan(Variation(elbow_counter=1.0))
    t = plan.transports[0].start_s + 0.3 * (plan.transports[0].end_s - plan.transports[0].start_s)
    assert not np.array_equal(SessionRenderer(plan).frame(t), SessionRenderer(_plan(Variation())).frame(t))


def test_occluders_cover_the_hand_when_it_passes_behind_them() -> None:
    covered = []
    for seed in range(6):
        plain = _plan(CLEAN, scenario="simple_table", seed=seed, trials=4)
        near = _plan(dataclasses.replace(CLEAN, occluders=1), scenario="simple_table", seed=seed, trials=4)
        a, b = SessionRenderer(plain), SessionRenderer(near)
        for t in np.arange(1.0, plain.duration_s, 0.25):
            uv, _ = plain.camera.project(a.pose_at(t).hand[None])
            u, v = (round(c) for c in uv[0])
            if 0 <= u < WIDTH and 0 <= v < HEIGHT:
                covered.append(not np.array_equal(a.frame(t)[v, u], b.frame(t)[v, u]))
    assert 0.01 < np.mean(covered) < 0.5  # the bottle hides the hand sometimes, not mostly


def test_more_occluders_cover_more_of_the_view_and_stay_put() -> None:
    plain = SessionRenderer(_plan(CLEAN))
    t1, t2 = 1.0, plain.plan.transports[0].start_s + 0.5
    bare1, bare2 = plain.frame(t1), plain.frame(t2)
    covered = []
    for n in (1, 2, 3):
        r = SessionRenderer(_plan(dataclasses.replace(CLEAN, occluders=n)))
        frame1, frame2 = r.frame(t1), r.frame(t2)
        changed = (frame1 != bare1).any(axis=2)
        covered.append(changed.mean())
        # the near objects are the same pixels whatever the person does (where they cover the scene both times)
        occluder = changed & (frame2 != bare2).any(axis=2)
        assert (frame1[occluder] == frame2[occluder]).all(axis=1).mean() > 0.95
    assert 0.02 < covered[0] < covered[1] < covered[2] < 0.5


@pytest.mark.parametrize("scenario", ["shelves", "advanced_table"])
def test_distance_scales_the_hands_image_size_and_speed(scenario: str) -> None:
    def hand(distance: float) -> tuple[float, float, float]:
        plan = _plan(dataclasses.replace(CLEAN, workspace_distance_m=distance), scenario=scenario)
        r = SessionRenderer(plan)
        t = _peak_time(plan)
        uv, depth = plan.camera.project(np.stack([r.pose_at(t).hand, r.pose_at(t + 1 / 15).hand]))
        speed = float(np.linalg.norm(uv[1] - uv[0])) * 15
        # the hand's skin blob: the connected pixels of the colour at its centre
        frame = r.frame(t)
        u, v = (round(c) for c in uv[0])
        center = frame[v, u].astype(int)
        mask = (np.abs(frame.astype(int) - center).max(axis=2) < 12).astype(np.uint8)
        _n, labels, stats, _c = cv2.connectedComponentsWithStats(mask, connectivity=8)
        return speed, float(stats[labels[v, u], cv2.CC_STAT_AREA]), float(depth[0])

    near, far = hand(0.6), hand(1.1)
    assert far[2] - near[2] == pytest.approx(0.5, abs=0.02)  # the camera slid 0.5 m along its axis
    expected = far[2] / near[2]
    assert near[0] / far[0] == pytest.approx(expected, rel=0.25)  # image speed ~ 1 / depth
    assert np.sqrt(near[1] / far[1]) == pytest.approx(expected, rel=0.25)  # image size ~ 1 / depth


def test_a_passer_by_walks_behind_the_table_at_the_asked_speed() -> None:
    speed, depth = 0.8, 3.0
    knobs = dataclasses.replace(CLEAN, room_depth_m=3.6, distractor_speed_mps=speed, distractor_depth_m=depth,
                                distractor_contrast=0.2)
    plain, walked = _still(CLEAN, seconds=40.0, scenario="simple_table"), _still(knobs, 40.0, "simple_table")
    f = plain.plan.camera.focal_px
    centres, times, most = [], [], 0
    for t in np.arange(0.0, 40.0, 0.2):
        d = np.abs(walked.frame(t).astype(int) - plain.frame(t).astype(int)).max(axis=2)
        ys, xs = np.nonzero(d > 3)
        if len(xs) > 30:
            centres.append(xs.mean())
            times.append(t)
            most = max(most, int(d.max()))
            assert ys.max() < plain.plan.camera.project(np.array([[0.0, 0.75, 1.05]]))[0][0, 1]  # above the table
    assert len(times) > 10  # someone passed
    assert most < 0.2 * 255  # low contrast
    # image speed of the figure's centre ~ f v / depth, while it walks clear of the person
    times_a, centres_a = np.asarray(times), np.asarray(centres)
    steps = np.abs(np.diff(centres_a) / np.diff(times_a))[np.diff(times_a) < 0.3]
    assert np.median(steps) == pytest.approx(f * speed / depth, rel=0.3)


# --- sessions of rest, and the variation datasets -------------------------------------------------------


def test_a_session_of_rest_has_no_movement_and_a_resting_hand() -> None:
    plan = _plan(Variation(), trials=0, duration_s=30.0)
    assert plan.movements == () and plan.transports == [] and plan.duration_s == pytest.approx(30.0)
    r = SessionRenderer(plan)
    hands = np.stack([r.pose_at(t).hand for t in np.arange(0.0, 30.0, 0.5)])
    assert np.ptp(hands, axis=0).max() < 2e-3  # tremor only
    frames = list(r.frames(fps=2.0))
    assert len(frames) == 60 and frames[-1][1].shape == (HEIGHT, WIDTH, 3)


def test_variation_datasets_keep_tuning_and_held_out_apart() -> None:
    train = {s.subject.subject_id for s in dataset_sessions("train")}
    train_seeds = {s.seed for s in dataset_sessions("train")}
    paper = {s.subject.subject_id for n in ("g1", "g2") for s in dataset_sessions(n)}
    vtune, variation, still = (dataset_sessions(n) for n in ("vtune", "variation", "still"))
    for specs in (vtune, variation):
        assert len({s.subject.subject_id for s in specs}) == 7
        assert sorted(s.scenario for s in specs) == sorted(["shelves", "advanced_table", "simple_table"] * 7)
        assert all(s.trials == 6 for s in specs)
    assert {s.subject.subject_id for s in vtune} <= train  # tuning: training subjects...
    assert not {s.seed for s in vtune} & train_seeds  # ...in sessions of their own
    held_out = {s.subject.subject_id for s in variation} | {s.subject.subject_id for s in still}
    assert not held_out & (train | paper)
    seeds = [s.seed for n in ("train", "g1", "g2", "vtune", "variation", "still") for s in dataset_sessions(n)]
    assert len(seeds) == len(set(seeds))
    assert sum(s.duration_s or 0.0 for s in still) >= 600.0 and all(s.trials == 0 for s in still)
    # the held-out knob values lie outside the tuning ranges
    for name in ("noise_sigma", "jpeg_quality", "flicker_amplitude", "exposure_ms", "elbow_counter",
                 "shoulder_counter", "workspace_distance_m", "distractor_speed_mps", "drift_amplitude"):
        tune = [getattr(s.variation, name) for s in vtune]
        held = [getattr(s.variation, name) for s in variation]
        assert max(held) < min(tune) or min(held) > max(tune) or name == "workspace_distance_m", name
    distances = [s.variation.workspace_distance_m or 0.0 for s in variation]
    tune_distances = [s.variation.workspace_distance_m or 0.0 for s in vtune]
    assert not [d for d in distances if min(tune_distances) <= d <= max(tune_distances)]  # nearer or farther
    assert min(distances) < min(tune_distances) and max(distances) > max(tune_distances)
    assert {s.variation.clutter_style for s in vtune} == {"a"}
    assert {s.variation.clutter_style for s in variation} == {"b"}
    assert {s.variation.flicker_hz for s in vtune} == {100.0}
    assert {s.variation.flicker_hz for s in variation} == {120.0}


@pytest.mark.parametrize("name", sorted(VARIATION_SETS))
def test_every_set_draws_valid_variations(name: str) -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        v = draw_variation(name, rng)
        assert not v.is_default
        if v.distractor_speed_mps:
            assert v.distractor_depth_m <= v.room_depth_m - 0.35
    with pytest.raises(ConfigError, match="unknown variation set"):
        draw_variation("nope", rng)


@pytest.mark.parametrize("name", ["vtune", "variation", "still"])
def test_variation_sessions_render(name: str) -> None:
    spec = dataset_sessions(name)[0]
    plan = plan_session(spec.scenario, spec.subject, spec.seed, trials=spec.trials, variation=spec.variation,
                        duration_s=spec.duration_s)
    assert plan.variation == spec.variation
    r = SessionRenderer(plan)
    frame = r.frame(plan.duration_s / 2)
    assert frame.shape == (HEIGHT, WIDTH, 3) and frame.dtype == np.uint8
    assert np.array_equal(frame, SessionRenderer(plan).frame(plan.duration_s / 2))  # deterministic
