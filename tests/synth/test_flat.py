"""The flat renderer: deterministic, the hand drawn where the plan puts it, the noise asked for, and an
elbow that moves against the hand."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from carefulness_ros.synth.flat import FlatSessionRenderer
from carefulness_ros.synth.scene import HEIGHT, SHOULDER_Y, SHOULDER_Z, WIDTH
from carefulness_ros.synth.session import Movement, SessionPlan, plan_session, scenario_sessions


def _plan(scenario: str = "shelves", seed: int = 4, trials: int = 2, index: int = 0) -> SessionPlan:
    spec = scenario_sessions(scenario, index + 1, seed=seed, trials=trials)[index]
    return plan_session(scenario, spec.subject, spec.seed, trials=trials)


def _clean(plan: SessionPlan, **knobs: float) -> FlatSessionRenderer:
    return FlatSessionRenderer(plan, 0, noise_sigma=0.0, **knobs)  # type: ignore[arg-type]


def _hand_blob(frame: np.ndarray, color: tuple[int, int, int], at: tuple[int, int]) -> tuple[np.ndarray, int]:
    """Centroid (u, v) and area of the connected skin-coloured blob covering pixel `at`."""
    mask = np.all(frame == np.asarray(color, np.uint8), axis=2).astype(np.uint8)
    _n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    label = int(labels[at[1], at[0]])
    assert label != 0, f"no skin-coloured pixel at {at}"
    return centroids[label], int(stats[label, cv2.CC_STAT_AREA])


def test_same_plan_same_frames_in_any_order_other_seed_other_frames() -> None:
    plan = _plan(trials=1)
    t = plan.transports[0].start_s + 0.4
    a = FlatSessionRenderer(plan).frame(t)
    renderer = FlatSessionRenderer(plan)
    renderer.frame(t + 1.0)  # drawing another frame first changes nothing
    b = renderer.frame(t)
    assert a.shape == (HEIGHT, WIDTH, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    assert not np.array_equal(a, FlatSessionRenderer(plan, seed_offset=1).frame(t))
    assert not np.array_equal(a, FlatSessionRenderer(_plan(seed=5, trials=1)).frame(t))


def test_frames_cover_the_session_at_the_asked_rate() -> None:
    plan = _plan(trials=1)
    times = [t for t, _frame in FlatSessionRenderer(plan, noise_sigma=0.0).frames(10.0)]
    assert len(times) == int(plan.duration_s * 10.0)
    assert np.allclose(np.diff(times), 0.1)


@pytest.mark.parametrize("scenario", ["shelves", "simple_table", "advanced_table"])
def test_drawn_hand_is_where_the_camera_projects_the_planned_hand(scenario: str) -> None:
    plan = _plan(scenario, trials=2)
    renderer = _clean(plan)
    checked = 0
    for t in np.arange(0.0, plan.duration_s, 0.2):
        hand = renderer.pose_at(float(t)).hand
        uv, depth = plan.camera.project(hand[None])
        radius = plan.camera.focal_px * 0.045 / float(depth[0])
        u, v = uv[0]
        if not (radius + 1 < u < WIDTH - radius - 1 and radius + 1 < v < HEIGHT - radius - 1):
            continue  # part of the hand is outside the image
        frame = renderer.frame(float(t))
        centroid, area = _hand_blob(frame, plan.subject.skin_bgr, (round(u), round(v)))
        disc = np.zeros((HEIGHT, WIDTH), np.uint8)
        disc_area = int(cv2.circle(disc, (round(u), round(v)), round(radius), 1, -1).sum())
        assert area >= 0.9 * disc_area, f"the hand's disc is cut (t={t:.1f} s)"
        if area > disc_area + 2:
            continue  # the hand passes over the other, resting hand: one blob of skin, no centroid of its own
        assert np.hypot(*(centroid - uv[0])) <= 2.0, f"hand drawn at {centroid}, planned at {uv[0]} (t={t:.1f} s)"
        checked += 1
    assert checked >= 0.7 * len(np.arange(0.0, plan.duration_s, 0.2))


@pytest.mark.parametrize("sigma", [3.0, 6.0])
def test_pixel_noise_has_the_asked_sigma_and_changes_every_frame(sigma: float) -> None:
    plan = _plan(trials=1)
    t = 0.1  # at rest
    clean = _clean(plan).frame(t).astype(np.float64)
    noisy = FlatSessionRenderer(plan, 0, noise_sigma=sigma)
    first, second = noisy.frame(t).astype(np.float64), noisy.frame(t + 1 / 30).astype(np.float64)
    # whole-pixel rounding adds 1/12 to the variance
    assert np.std(first - clean) == pytest.approx(np.sqrt(sigma**2 + 1 / 12), rel=0.03)
    assert abs(np.mean(first - clean)) < 0.05
    assert np.std(second - first) == pytest.approx(np.sqrt(2 * (sigma**2 + 1 / 12)), rel=0.03)


def test_jpeg_quality_sets_the_compression_loss() -> None:
    plan = _plan(trials=1)
    t = plan.transports[0].start_s + 0.4
    clean = _clean(plan).frame(t).astype(np.float64)

    def loss(quality: int) -> float:
        return float(np.abs(FlatSessionRenderer(plan, quality, noise_sigma=0.0).frame(t) - clean).mean())

    assert loss(0) == 0.0
    assert 0.0 < loss(90) < loss(30) < 10.0


def test_bad_knobs_are_refused_with_a_sentence() -> None:
    plan = _plan(trials=1)
    with pytest.raises(ValueError, match="jpeg_quality"):
        FlatSessionRenderer(plan, 101)
    with pytest.raises(ValueError, match="noise_sigma"):
        FlatSessionRenderer(plan, noise_sigma=-1.0)


def _horizontal_transport() -> tuple[SessionPlan, float, float]:
    """A session whose shirt differs from the sleeve, and its transport with the longest horizontal travel."""
    for index in range(12):
        plan = _plan("shelves", seed=9, trials=3, index=index)
        if plan.subject.shirt_bgr != plan.subject.sleeve_bgr:
            def travel(m: Movement, plan: SessionPlan = plan) -> float:
                (u0, _v0), (u1, _v1) = plan.camera.project(m.controls[[0, 3]])[0]
                return abs(float(u1 - u0))

            best = max(plan.transports, key=travel)
            return plan, best.start_s, best.end_s
    raise AssertionError("no subject with a shirt unlike the sleeve in 12 draws")


def _upper_arm_u(plan: SessionPlan, frame: np.ndarray) -> float:
    """Mean column of the sleeve-coloured pixels within an upper arm's length of the moving arm's shoulder."""
    s = plan.subject
    shoulder = np.array([plan.side * s.shoulder_half_width_m, SHOULDER_Y, SHOULDER_Z])
    (su, sv), depth = plan.camera.project(shoulder[None])[0][0], plan.camera.project(shoulder[None])[1][0]
    reach = 1.1 * plan.camera.focal_px * s.upper_arm_m / depth
    vv, uu = np.nonzero(np.all(frame == np.asarray(s.sleeve_bgr, np.uint8), axis=2))
    near = np.hypot(uu - su, vv - sv) < reach
    return float(uu[near].mean())


def test_elbow_moves_against_the_hand_in_a_horizontal_transport() -> None:
    plan, t0, t1 = _horizontal_transport()
    renderer = _clean(plan)
    hand_u = [float(plan.camera.project(renderer.pose_at(t).hand[None])[0][0, 0]) for t in (t0, t1)]
    hand_move = hand_u[1] - hand_u[0]
    assert abs(hand_move) > 60  # a transport across the table
    arm_move = _upper_arm_u(plan, renderer.frame(t1)) - _upper_arm_u(plan, renderer.frame(t0))
    assert np.sign(arm_move) == -np.sign(hand_move)
    assert abs(arm_move) > 3
    still = _clean(plan, elbow_swing=0.0)
    still_move = _upper_arm_u(plan, still.frame(t1)) - _upper_arm_u(plan, still.frame(t0))
    assert abs(still_move) < abs(arm_move) / 3  # the knob is what swings it
