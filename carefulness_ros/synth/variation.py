"""Renderer knobs for what real cameras, rooms and people do differently, and the variation datasets drawn with them.

`Variation()` (every knob at its default) draws exactly today's frames. Each knob changes one thing:

==========================  ===========================================================================
knob                        what it does
==========================  ===========================================================================
clutter, clutter_style      edge-rich things on and at the back wall (style "a": bookcases full of books, a
                            door frame, posters; style "b": dark shelf boards on a light wall, window blinds,
                            a grid whiteboard, picture frames, a conduit)
subpixel                    False: whole-pixel drawing, no antialiasing (edges and motion jump by pixels)
noise_sigma                 fresh Gaussian pixel noise per frame (None: today's bank of 16 noise frames)
jpeg_quality                every frame JPEG-encoded and decoded, as a camera streaming MJPEG
flicker_*, exposure_jitter  mains light flicker sampled once per frame (beats with the frame rate), per-frame
white_balance_jitter        auto-exposure gain error, slow per-channel white-balance wander
drift_*                     slow lighting drift (clouds, auto exposure hunting)
exposure_ms                 motion blur: a frame averages sub-frame renders over its exposure, centred on its time
elbow_counter               the elbow swings against the hand early in every movement (shoulder_counter: the
shoulder_counter            shoulder too), then catches up, so arm segments move in opposite directions
occluders                   near objects between the camera and the hand: a bottle, a monitor edge, the robot's
                            own hand
workspace_distance_m        the camera slides along its axis: the person nearer or farther
distractor_*                someone walking by at the back of the room, low contrast, behind the table
==========================  ===========================================================================

The variation datasets (`dataset_sessions` in synth/session.py, `carefulness dataset --which`):

- `vtune` — for choosing front-end defaults: 7 of the 14 TRAINING subjects (train-01, -03, ..., -13), new
  session seeds, one shortened session (6 trials) each of Shelves, Advanced Table and Simple Table.
- `variation` — held out, never tuned on: 7 new subjects, other seeds and other knob values (table below),
  the same three scenarios and trial counts.
- `still` — held out: 8 new subjects at rest for 75 s each (10 minutes in all, no movement at all), with noise,
  JPEG, flicker and drift, for counting false segments per 10 minutes of rest.

Knob values drawn per session (uniform in [lo, hi]; "x | y": one of them, equally likely). Except for the
clutter level (in another style), the drawing mode, the occluder count (the robot's hand only in variation)
and the passer-by's depth, the ranges of vtune and variation do not overlap: a default chosen on vtune has
not seen the held-out values.

======================  ======================  ============================  ==========================
knob                    vtune                   variation                     still
======================  ======================  ============================  ==========================
clutter_style           a                       b                             a | b
clutter                 0.3-1.0                 0.5-1.0                       0.4-1.0
room_depth_m            3.45-4.0                2.6-3.4                       2.6-4.0
subpixel                True | False            True | False                  True | False
noise_sigma             1-3.5                   3.5-6                         2-6
jpeg_quality            61-95                   30-60                         30-80
flicker_hz              100                     120                           100 | 120
flicker_amplitude       0-0.038                 0.04-0.10                     0.02-0.10
exposure_jitter         0-0.0095                0.01-0.03                     0.005-0.03
white_balance_jitter    0-0.019                 0.02-0.04                     0.01-0.04
drift_amplitude         0-0.095                 0.10-0.25                     0.05-0.25
drift_period_s          31-90                   10-30                         10-60
exposure_ms             0-9.5                   10-20                         0-20
elbow_counter           0-0.7                   0.8-1.5                       0 (nobody moves)
shoulder_counter        0-0.19                  0.2-0.5                       0
occluders               0-2 (bottle, monitor)   1-3 (+ the robot's hand)      0-3
workspace_distance_m    0.70-0.95               0.55-0.65 | 1.05-1.25         0.55-1.25
distractor_speed_mps    0.3-0.55                0.6-1.0                       0 (nobody moves)
distractor_depth_m      room depth - (0.4-0.8)  room depth - (0.4-0.8)        -
distractor_contrast     0.08-0.145              0.15-0.30                     -
======================  ======================  ============================  ==========================

Where the hand is (depth from the camera, the median over sessions and the 1-99% range of its samples,
measured on 6 sessions per setting): 0.9 m (0.52-1.0) as drawn by default; in vtune 0.75-1.0 m
(0.39-1.09); in variation 0.6-0.7 m (0.24-0.79) near and 1.1-1.3 m (0.74-1.39) far.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from carefulness_ros.core.config import field, validate
from carefulness_ros.core.errors import ConfigError

OCCLUDER_KINDS = ("bottle", "monitor", "robot_hand")


@dataclass(frozen=True)
class Variation:
    """How a synthetic session's camera, room and person differ from the plain iCub scene (defaults: no change)."""

    renderer: str = field("icub", "Renderer that draws the session: the iCub eye's 3D scene, or the flat 2D scene "
                          "of synth/flat.py", choices=("icub", "flat"))
    clutter: float = field(0.0, "How much edge-rich clutter is on and at the back wall: 0 a bare wall (as before), "
                           "1 every place filled", 0.0, 1.0)
    clutter_style: str = field("a", "What the clutter is: 'a' bookcases with books, a door frame, posters; 'b' dark "
                               "shelf boards on a light wall, window blinds, a grid whiteboard, picture frames",
                               choices=("a", "b"))
    room_depth_m: float = field(3.0, "Distance of the back wall from the robot [m] (where the clutter hangs)",
                                2.0, 8.0)
    subpixel: bool = field(True, "Draw edges with 1/16-pixel precision and antialiasing (True), or on whole pixels "
                           "without antialiasing (False)")
    noise_sigma: float | None = field(None, "SD of Gaussian pixel noise drawn afresh every frame [grey levels]; "
                                      "None: as before (1.5-3.5 per session, from a bank of 16 noise frames)",
                                      0.0, 6.0)
    jpeg_quality: int = field(0, "JPEG quality every frame is encoded and decoded at, as by a camera streaming "
                              "MJPEG; 0: no compression", 0, 100)
    flicker_amplitude: float = field(0.0, "Relative brightness modulation of mains-powered lighting as it shows in "
                                     "the frames (what is left after integration over the exposure); sampled once "
                                     "per frame, it beats with the frame rate", 0.0, 0.3)
    flicker_hz: float = field(100.0, "Frequency of that flicker: twice the mains frequency (100 Hz with 50 Hz mains, "
                              "120 Hz with 60 Hz)", 50.0, 240.0)
    exposure_jitter: float = field(0.0, "SD of the relative gain error auto exposure makes on each frame", 0.0, 0.1)
    white_balance_jitter: float = field(0.0, "SD of the slow per-channel gain wander of auto white balance "
                                        "(periods of 2-10 s)", 0.0, 0.1)
    drift_amplitude: float = field(0.0, "Relative amplitude of a slow lighting drift (clouds, auto exposure)",
                                   0.0, 0.5)
    drift_period_s: float = field(60.0, "Period of that drift [s]", 5.0, 600.0)
    exposure_ms: float = field(0.0, "Exposure time [ms]: each frame averages sub-frame renders over it, centred on "
                               "the frame time (motion blur); 0: instantaneous",
                               0.0, 40.0)
    elbow_counter: float = field(0.0, "How far the elbow swings against the hand early in each movement, as a "
                                 "fraction of the hand's displacement (0: the arm as before; 1: back by up to ~40% "
                                 "of it, then catching up)", 0.0, 2.0)
    shoulder_counter: float = field(0.0, "The same counter-motion of the shoulder (trunk rotation), as a fraction "
                                    "of the hand's displacement", 0.0, 0.5)
    occluders: int = field(0, "How many near objects stand between the camera and the hand, in this order: a "
                           "bottle on the table, a monitor edge, the robot's own hand", 0, len(OCCLUDER_KINDS))
    workspace_distance_m: float | None = field(None, "Depth of the workspace centre in front of the camera [m]: "
                                               "the camera slides along its axis to it (the hand works ±0.2 m "
                                               "around it); None: as drawn (about 0.82 m)", 0.35, 1.5)
    distractor_speed_mps: float = field(0.0, "Walking speed of someone passing by at the back of the room [m/s]; "
                                        "0: nobody", 0.0, 2.0)
    distractor_depth_m: float = field(3.5, "Distance from the robot of the path they walk along [m]; in front of "
                                      "the back wall", 1.5, 8.0)
    distractor_contrast: float = field(0.15, "Contrast of the passer-by against the wall: 0 invisible, 1 their "
                                       "clothes' own colours", 0.0, 1.0)

    def __post_init__(self) -> None:
        validate(self)
        if self.distractor_speed_mps > 0 and self.distractor_depth_m > self.room_depth_m - 0.35:
            raise ConfigError(f"distractor_depth_m={self.distractor_depth_m} is behind or in the clutter of the "
                              f"back wall at room_depth_m={self.room_depth_m}; walk at least 0.35 m in front of it.")

    @property
    def is_default(self) -> bool:
        return self == Variation()

    def changed(self) -> dict[str, Any]:
        """The knobs that differ from their defaults, by name."""
        default = Variation()
        return {f.name: getattr(self, f.name) for f in fields(self)
                if getattr(self, f.name) != getattr(default, f.name)}


# --- drawing knob values for a dataset ------------------------------------------------------------------------


@dataclass(frozen=True)
class Uniform:
    lo: float
    hi: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.lo, self.hi))


@dataclass(frozen=True)
class Integers:
    lo: int
    hi: int  # inclusive

    def draw(self, rng: np.random.Generator) -> int:
        return int(rng.integers(self.lo, self.hi + 1))


@dataclass(frozen=True)
class OneOf:
    options: tuple[Any, ...]

    def draw(self, rng: np.random.Generator) -> Any:
        option = self.options[int(rng.integers(len(self.options)))]
        return option.draw(rng) if hasattr(option, "draw") else option


# room_depth_m is drawn first: the passer-by walks distractor_gap_m in front of the wall
_GAP = Uniform(0.4, 0.8)

VARIATION_SETS: dict[str, dict[str, Any]] = {
    "vtune": {
        "room_depth_m": Uniform(3.45, 4.0), "clutter_style": "a", "clutter": Uniform(0.3, 1.0),
        "subpixel": OneOf((True, False)), "noise_sigma": Uniform(1.0, 3.5), "jpeg_quality": Integers(61, 95),
        "flicker_hz": 100.0, "flicker_amplitude": Uniform(0.0, 0.038), "exposure_jitter": Uniform(0.0, 0.0095),
        "white_balance_jitter": Uniform(0.0, 0.019), "drift_amplitude": Uniform(0.0, 0.095),
        "drift_period_s": Uniform(31.0, 90.0), "exposure_ms": Uniform(0.0, 9.5),
        "elbow_counter": Uniform(0.0, 0.7), "shoulder_counter": Uniform(0.0, 0.19), "occluders": Integers(0, 2),
        "workspace_distance_m": Uniform(0.70, 0.95), "distractor_speed_mps": Uniform(0.3, 0.55),
        "distractor_gap_m": _GAP, "distractor_contrast": Uniform(0.08, 0.145),
    },
    "variation": {
        "room_depth_m": Uniform(2.6, 3.4), "clutter_style": "b", "clutter": Uniform(0.5, 1.0),
        "subpixel": OneOf((True, False)), "noise_sigma": Uniform(3.5, 6.0), "jpeg_quality": Integers(30, 60),
        "flicker_hz": 120.0, "flicker_amplitude": Uniform(0.04, 0.10), "exposure_jitter": Uniform(0.01, 0.03),
        "white_balance_jitter": Uniform(0.02, 0.04), "drift_amplitude": Uniform(0.10, 0.25),
        "drift_period_s": Uniform(10.0, 30.0), "exposure_ms": Uniform(10.0, 20.0),
        "elbow_counter": Uniform(0.8, 1.5), "shoulder_counter": Uniform(0.2, 0.5), "occluders": Integers(1, 3),
        "workspace_distance_m": OneOf((Uniform(0.55, 0.65), Uniform(1.05, 1.25))),
        "distractor_speed_mps": Uniform(0.6, 1.0), "distractor_gap_m": _GAP,
        "distractor_contrast": Uniform(0.15, 0.30),
    },
    "flat": {  # held out: drawn by the independent flat renderer (synth/flat.py), no knob of scene.py
        "renderer": "flat", "noise_sigma": Uniform(2.0, 4.0), "jpeg_quality": Integers(50, 80),
        "elbow_counter": Uniform(0.5, 1.5),
    },
    "still": {
        "room_depth_m": Uniform(2.6, 4.0), "clutter_style": OneOf(("a", "b")), "clutter": Uniform(0.4, 1.0),
        "subpixel": OneOf((True, False)), "noise_sigma": Uniform(2.0, 6.0), "jpeg_quality": Integers(30, 80),
        "flicker_hz": OneOf((100.0, 120.0)), "flicker_amplitude": Uniform(0.02, 0.10),
        "exposure_jitter": Uniform(0.005, 0.03), "white_balance_jitter": Uniform(0.01, 0.04),
        "drift_amplitude": Uniform(0.05, 0.25), "drift_period_s": Uniform(10.0, 60.0),
        "exposure_ms": Uniform(0.0, 20.0), "occluders": Integers(0, 3),
        "workspace_distance_m": Uniform(0.55, 1.25),
    },
}


def draw_variation(set_name: str, rng: np.random.Generator) -> Variation:
    """One session's knob values of variation set `set_name` (see the table in this module's docstring)."""
    try:
        ranges = VARIATION_SETS[set_name]
    except KeyError:
        raise ConfigError(f"unknown variation set {set_name!r}; use {', '.join(VARIATION_SETS)}") from None
    values = {name: r.draw(rng) if hasattr(r, "draw") else r for name, r in ranges.items()}
    gap = values.pop("distractor_gap_m", None)
    if gap is not None:
        values["distractor_depth_m"] = values["room_depth_m"] - gap
    return Variation(**values)

