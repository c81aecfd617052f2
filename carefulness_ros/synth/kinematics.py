"""Hand kinematics: minimum-jerk-family speed profiles and per-subject, per-scenario variability.

The base of every movement is the minimum-jerk profile (Flash & Hogan, 1985, J. Neurosci. 5:1688), whose
speed is v(τ) ∝ τ²(1-τ)² on normalised time τ ∈ [0, 1]: symmetric, AD/MD = 0.5. We generalise it to
v(τ) ∝ τ^a (1-τ)^b, whose position is the regularised incomplete beta function I_τ(a+1, b+1) and whose
peak sits at a/(a+b). Care and precision demands lengthen movements, lower their peak and prolong
the
deceleration phase (Marteniuk et al., 1987, Can. J. Psychol. 41:365 — fragile vs. robust objects;
MacKenzie et al., 1987, Q. J. Exp. Psychol. 39A:629 — deceleration time grows with accuracy demands;
Lastrico et al., 2021 — carefulness from glass transport). A careful transport is therefore slower
(duration ratio > 1) with b > a (AD/MD < 0.5); a not-careful transport, and reaching/returning without
an object, stays near the symmetric profile. Physiological tremor (8–12 Hz, a few tenths of a mm;
Elble & Koller 1990) is added on top, smaller for careful movements, which are smoother.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import betainc

from carefulness_ros.core.config import field, validate


@dataclass(frozen=True)
class CarefulnessEffect:
    """Size of the C/NC kinematic difference in a scenario (defaults follow the paper's findings)."""

    duration_ratio: float = field(1.45, "Mean duration of careful over not-careful transports", 0.5, 3.0)
    duration_ratio_sd: float = field(0.12, "Trial-to-trial SD of that ratio", 0.0, 1.0)
    careful_peak: float = field(0.42, "Mean normalised time of the speed peak (AD/MD) of careful transports",
                                0.15, 0.85)
    not_careful_peak: float = field(0.50, "Mean AD/MD of not-careful transports", 0.15, 0.85)
    peak_sd: float = field(0.06, "Trial-to-trial SD of AD/MD", 0.0, 0.3)

    def __post_init__(self) -> None:
        validate(self)


# Shelves and Advanced Table: clear MD and AD/MD differences (paper, Figs. 5 and 7). Simple Table: short,
# unobstructed moves with no significant difference (paper, Fig. 6, p > .2 for both).
SCENARIO_EFFECTS: dict[str, CarefulnessEffect] = {
    "shelves": CarefulnessEffect(),
    "simple_table": CarefulnessEffect(duration_ratio=1.01, duration_ratio_sd=0.12, careful_peak=0.497,
                                      not_careful_peak=0.50, peak_sd=0.07),
    "advanced_table": CarefulnessEffect(duration_ratio=1.6, careful_peak=0.40, peak_sd=0.06),
}


@dataclass(frozen=True)
class SubjectProfile:
    """Everything that makes one synthetic person move and look like themselves."""

    subject_id: str
    left_handed: bool
    speed_factor: float  # >1 faster than average
    amplitude_factor: float  # scales lift heights and path curvature
    tremor_mm: float
    pause_s: float  # mean grasp/release pause
    rest_s: float  # mean rest between trials
    curvature: float  # lateral bulge of paths, fraction of their length
    skin_bgr: tuple[int, int, int]
    sleeve_bgr: tuple[int, int, int]
    shirt_bgr: tuple[int, int, int]
    shoulder_half_width_m: float
    upper_arm_m: float
    forearm_m: float
    care_gain: float  # how strongly this person expresses care (scales the scenario effect)


SKIN_TONES = [(189, 208, 238), (160, 190, 225), (120, 160, 205), (90, 125, 170), (60, 90, 130), (45, 65, 100)]


def random_subject(rng: np.random.Generator, subject_id: str, left_handed_p: float = 0.1) -> SubjectProfile:
    """Draw a subject: speed, amplitude, handedness, tremor, pauses, curvature, colours and build."""
    def color(values: Any) -> tuple[int, int, int]:
        b, g, r = (int(np.clip(v, 0, 255)) for v in values)
        return b, g, r

    skin = color(np.asarray(SKIN_TONES[int(rng.integers(len(SKIN_TONES)))]) + rng.normal(0, 8, 3))
    sleeve = color(rng.integers(20, 235, 3))
    shirt = sleeve if rng.random() < 0.6 else color(rng.integers(20, 235, 3))
    scale = float(rng.normal(1.0, 0.06))
    return SubjectProfile(
        subject_id=subject_id,
        left_handed=bool(rng.random() < left_handed_p),
        speed_factor=float(np.clip(rng.normal(1.0, 0.12), 0.75, 1.3)),
        amplitude_factor=float(np.clip(rng.normal(1.0, 0.15), 0.6, 1.4)),
        tremor_mm=float(np.clip(rng.normal(0.25, 0.1), 0.05, 0.6)),
        pause_s=float(np.clip(rng.normal(0.55, 0.12), 0.35, 0.9)),
        rest_s=float(np.clip(rng.normal(1.2, 0.3), 0.7, 2.0)),
        curvature=float(rng.normal(0.0, 0.08)),
        skin_bgr=skin,
        sleeve_bgr=sleeve,
        shirt_bgr=shirt,
        shoulder_half_width_m=0.19 * scale,
        upper_arm_m=0.30 * scale,
        forearm_m=0.33 * scale,  # forearm plus hand to the grip point
        care_gain=float(np.clip(rng.normal(1.0, 0.25), 0.4, 1.6)),
    )


def beta_shape(peak: float, sharpness: float = 4.0) -> tuple[float, float]:
    """Exponents (a, b) of v ∝ τ^a (1-τ)^b with the peak at `peak` and a + b = sharpness (4: min-jerk)."""
    a = sharpness * float(np.clip(peak, 0.15, 0.85))
    return a, sharpness - a


def progress(tau: np.ndarray, a: float, b: float) -> np.ndarray:
    """Normalised path progress s(τ) ∈ [0, 1] of the profile v ∝ τ^a (1-τ)^b."""
    return betainc(a + 1.0, b + 1.0, np.clip(tau, 0.0, 1.0))


def speed_profile(tau: np.ndarray, a: float, b: float) -> np.ndarray:
    """ds/dτ of the same profile (integrates to 1 over [0, 1])."""
    from scipy.special import beta as beta_fn
    t = np.clip(tau, 0.0, 1.0)
    return t**a * (1.0 - t) ** b / beta_fn(a + 1.0, b + 1.0)


@dataclass(frozen=True)
class MovementTiming:
    duration_s: float
    a: float
    b: float

    @property
    def peak(self) -> float:
        return self.a / (self.a + self.b)


def natural_duration(distance_m: float, subject: SubjectProfile) -> float:
    """Duration of an unhurried, not-careful point-to-point move of this length (Fitts-like growth)."""
    return (0.80 + 1.30 * distance_m) / subject.speed_factor


def transport_timing(rng: np.random.Generator, distance_m: float, careful: bool, heavy: bool,
                     subject: SubjectProfile, effect: CarefulnessEffect) -> MovementTiming:
    """Duration and profile shape of one transport."""
    base = natural_duration(distance_m, subject) * (1.06 if heavy else 1.0) * float(rng.normal(1.0, 0.08))
    if careful:
        ratio = 1.0 + (effect.duration_ratio - 1.0) * subject.care_gain
        ratio = max(0.8, float(rng.normal(ratio, effect.duration_ratio_sd)))
        peak = effect.not_careful_peak + (effect.careful_peak - effect.not_careful_peak) * subject.care_gain
    else:
        ratio, peak = 1.0, effect.not_careful_peak
    peak = float(rng.normal(peak, effect.peak_sd))
    a, b = beta_shape(peak)
    return MovementTiming(duration_s=base * ratio, a=a, b=b)


def free_timing(rng: np.random.Generator, distance_m: float, subject: SubjectProfile) -> MovementTiming:
    """Reaching or returning without an object: not-careful-like, near-symmetric."""
    a, b = beta_shape(float(rng.normal(0.48, 0.06)))
    return MovementTiming(natural_duration(distance_m, subject) * 0.9 * float(rng.normal(1.0, 0.1)), a, b)


COUNTER_LAG = 0.4  # fraction of a movement the counter-moving segment lags behind the hand


def counter_motion(tau: np.ndarray, a: float, b: float, lag: float = COUNTER_LAG) -> np.ndarray:
    """How far a segment swinging against the hand is behind it, as a fraction of the hand's displacement.

    The segment follows the hand's own progress profile started `lag` later and compressed into the rest of
    the movement: zero at both ends, it grows while the hand accelerates (the segment moves against the hand)
    and shrinks as the segment catches up (it moves with the hand, faster). The peak is about 0.4 at lag 0.4.
    """
    late = (np.asarray(tau, float) - lag) / (1.0 - lag)
    return progress(tau, a, b) - progress(late, a, b)
