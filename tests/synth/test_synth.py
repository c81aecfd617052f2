"""Synthetic sessions: the paper's protocol, determinism, and the configured kinematic differences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import mannwhitneyu

from carefulness_ros.core.segmentation import asymmetry
from carefulness_ros.synth.session import SessionRenderer, dataset_sessions, plan_session, scenario_sessions


@pytest.mark.parametrize(("scenario", "transports"), [("shelves", 32), ("simple_table", 32), ("advanced_table", 16)])
def test_protocol_counts_per_subject(scenario: str, transports: int) -> None:
    spec = scenario_sessions(scenario, 1, seed=3)[0]
    plan = plan_session(scenario, spec.subject, spec.seed)
    labels = [m.label for m in plan.transports]
    assert len(labels) == transports
    assert labels.count("C") == labels.count("NC") == transports // 2
    heavy = [m.heavy for m in plan.transports]
    assert sum(heavy) == transports // 2
    kinds = [m.kind for m in plan.movements]
    assert kinds == ["reach", "transport", "return"] * transports  # each trial: reach, transport, return
    starts = [m.start_s for m in plan.movements]
    assert starts == sorted(starts)
    assert all(b.start_s > a.end_s for a, b in zip(plan.movements, plan.movements[1:], strict=False))


@pytest.mark.parametrize("scenario", ["shelves", "simple_table"])
def test_where_a_glass_goes_says_nothing_about_how_it_is_carried(scenario: str) -> None:
    """Every place away from the scale receives as many careful as not careful transports (the sessions
    once tied each place to one class, so the target alone gave the label away)."""
    spec = scenario_sessions(scenario, 1, seed=4)[0]
    transports = plan_session(scenario, spec.subject, spec.seed).transports
    def point(m: object, i: int) -> tuple[float, ...]:
        return tuple(np.round(m.controls[i], 3))  # type: ignore[attr-defined]

    ends = [point(m, i) for m in transports for i in (0, -1)]
    home = max(set(ends), key=ends.count)
    per_place: dict[tuple[float, ...], list[str]] = {}
    for m in transports:
        per_place.setdefault(point(m, -1) if point(m, 0) == home else point(m, 0), []).append(m.label)
    assert len(per_place) == {"shelves": 8, "simple_table": 4}[scenario]
    for labels in per_place.values():
        assert labels.count("C") == labels.count("NC") > 0


def test_datasets_match_the_paper() -> None:
    train = dataset_sessions("train")
    assert len({s.subject.subject_id for s in train}) == 14
    assert sum(32 for _ in train) == 896  # ~878 detected sequences, balanced
    g1, g2 = dataset_sessions("g1"), dataset_sessions("g2")
    assert {s.scenario for s in g1} == {"shelves", "simple_table"}
    assert {s.scenario for s in g2} == {"shelves", "advanced_table"}
    ids = {s.subject.subject_id for s in train} | {s.subject.subject_id for s in g1}
    assert not ids & {s.subject.subject_id for s in g2}


def test_same_seed_same_frames_different_seed_different_frames() -> None:
    def frame(seed: int) -> np.ndarray:
        spec = scenario_sessions("shelves", 1, seed=seed, trials=1)[0]
        plan = plan_session("shelves", spec.subject, spec.seed, trials=1)
        return SessionRenderer(plan).frame(plan.transports[0].start_s + 0.5)

    a, b, c = frame(5), frame(5), frame(6)
    assert a.shape == (240, 320, 3)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def _ground_truth(scenario: str, subjects: int) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    md: dict[str, list[float]] = {"C": [], "NC": []}
    ad: dict[str, list[float]] = {"C": [], "NC": []}
    for spec in scenario_sessions(scenario, subjects, seed=21):
        for m in plan_session(scenario, spec.subject, spec.seed).transports:
            md[m.label].append(m.end_s - m.start_s)
            ad[m.label].append(asymmetry(m.speed_profile()))
    return md, ad


def test_shelves_kinematics_differ_between_classes() -> None:
    md, ad = _ground_truth("shelves", 6)
    assert mannwhitneyu(md["C"], md["NC"]).pvalue < 0.01
    assert mannwhitneyu(ad["C"], ad["NC"]).pvalue < 0.01
    assert np.median(md["C"]) > np.median(md["NC"])
    assert np.median(ad["C"]) < np.median(ad["NC"])


def test_simple_table_kinematics_do_not_differ() -> None:
    md, ad = _ground_truth("simple_table", 6)
    assert mannwhitneyu(md["C"], md["NC"]).pvalue > 0.01
    assert mannwhitneyu(ad["C"], ad["NC"]).pvalue > 0.01


def test_pixel_speeds_follow_the_documented_geometry() -> None:
    spec = scenario_sessions("shelves", 1, seed=3, trials=2)[0]
    plan = plan_session("shelves", spec.subject, spec.seed, trials=2)
    m = plan.transports[0]
    peak_mps = m.speed_profile().max()
    assert 0.2 < peak_mps < 1.5  # human transport speeds
    t = m.start_s + (m.end_s - m.start_s) * np.argmax(m.speed_profile()) / len(m.speed_profile())
    uv, depth = plan.camera.project(np.stack([m.hand_at(t), m.hand_at(t + 1 / 15)]))
    px_per_s = float(np.linalg.norm(uv[1] - uv[0])) * 15
    assert 0.3 < depth.mean() < 1.5
    assert 40 < px_per_s < 600
