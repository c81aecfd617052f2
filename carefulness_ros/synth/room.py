"""The room around the iCub scene under a Variation: wall clutter, near objects, a passer-by and the lighting.

Everything here is geometry and numbers (world metres, BGR colours); synth/scene.py draws it. Every
random choice comes from generators seeded by (session seed, purpose), never from the scene's own generator,
so a session with any knobs has the same furniture, person and timings as the same session without them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from carefulness_ros.synth.scene import HFOV_DEG, TABLE_X, TABLE_Y, TABLE_Z, Box, Camera, Quad
from carefulness_ros.synth.variation import OCCLUDER_KINDS, Variation

Color = tuple[int, int, int]
# purposes of the seeded generators (the second element of their seed)
CLUTTER, OCCLUDERS, WALKER, LIGHT = 11, 12, 13, 14
SIDE_ZONE = (0.45, 2.3)  # |x| range of the wall either side of the person


def _rng(seed: int, purpose: int) -> np.random.Generator:
    return np.random.default_rng([seed, purpose])


def _color(rng: np.random.Generator, low: int, high: int) -> Color:
    b, g, r = (int(v) for v in rng.integers(low, high, 3))
    return b, g, r


BOOK_COLORS: tuple[Color, ...] = ((30, 30, 150), (140, 60, 20), (40, 110, 40), (20, 20, 25), (225, 225, 220),
                                  (30, 150, 200), (120, 40, 100), (90, 90, 95), (20, 60, 110), (180, 200, 210))


@dataclass
class Room:
    """What a Variation adds to the scene, far to near; empty: the scene as before."""

    wall: Color | None = None  # the wall's colour, when the clutter style sets it
    clutter: list[Box | Quad] = field(default_factory=list)  # on and at the back wall
    floor: list[Box | Quad] = field(default_factory=list)  # seen under the table when the camera is moved back
    table_base: list[Box | Quad] = field(default_factory=list)  # the table's apron and legs
    near: list[tuple[np.ndarray, list[Box]]] = field(default_factory=list)  # (reference point, boxes) per object
    walker: Walker | None = None


def _wall_quad(x0: float, y0: float, x1: float, y1: float, z: float, color: Color) -> Quad:
    return Quad(((x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)), color)


def _bookcase(x0: float, width: float, wall_z: float, rng: np.random.Generator, fullness: float) -> list[Box | Quad]:
    depth, height = 0.30, float(rng.uniform(1.7, 2.0))
    frame = ((60, 90, 130), (235, 235, 230), (30, 30, 32))[int(rng.integers(3))]
    front = wall_z - depth
    back: Color = (int(frame[0] * 0.7), int(frame[1] * 0.7), int(frame[2] * 0.7))
    items: list[Box | Quad] = [_wall_quad(x0, 0.0, x0 + width, height, wall_z - 0.01, back)]
    boards = np.arange(0.05, height - 0.1, float(rng.uniform(0.33, 0.40)))
    for y_board, y_next in zip(boards, [*boards[1:], height], strict=True):
        x = x0 + 0.03
        while x < x0 + width - 0.05:
            w = float(rng.uniform(0.02, 0.06))
            if rng.random() < fullness:
                h = min(float(rng.uniform(0.17, 0.30)), y_next - y_board - 0.04)
                d = float(rng.uniform(0.17, 0.24))
                color = BOOK_COLORS[int(rng.integers(len(BOOK_COLORS)))]
                items.append(Box((x + w / 2, y_board + 0.0125 + h / 2, front + 0.03 + d / 2), (w * 0.95, h, d),
                                 color))
            x += w
        items.append(Box((x0 + width / 2, y_board, front + depth / 2), (width, 0.025, depth), frame))
    for x in (x0 + 0.01, x0 + width - 0.01):
        items.append(Box((x, height / 2, front + depth / 2), (0.02, height, depth), frame))
    return items


def _door(x0: float, width: float, wall_z: float, rng: np.random.Generator) -> list[Box | Quad]:
    frame = ((235, 235, 235), (40, 60, 90), (25, 25, 25))[int(rng.integers(3))]
    panel = _color(rng, 60, 200)
    door_w = width - 0.14
    z = wall_z - 0.015
    return [_wall_quad(x0 + 0.07, 0.0, x0 + 0.07 + door_w, 2.05, wall_z - 0.005, panel),
            Box((x0 + 0.035, 1.06, z), (0.07, 2.12, 0.03), frame),
            Box((x0 + width - 0.035, 1.06, z), (0.07, 2.12, 0.03), frame),
            Box((x0 + width / 2, 2.085, z), (width, 0.07, 0.03), frame),
            Box((x0 + 0.07 + door_w * 0.88, 1.02, z), (0.1, 0.025, 0.05), (200, 200, 200))]


def _poster(x0: float, width: float, y0: float, height: float, wall_z: float, rng: np.random.Generator) -> list[Quad]:
    z = wall_z - 0.004
    paper: Color = (235, 235, 232) if rng.random() < 0.6 else _color(rng, 20, 240)
    items = [_wall_quad(x0, y0, x0 + width, y0 + height, z, paper)]
    kind = int(rng.integers(3))
    if kind == 0:  # bold bars
        for k in range(int(rng.integers(3, 9))):
            length = float(rng.uniform(0.3, 1.0))
            top = y0 + height * (0.1 + 0.8 * (k + 0.6) / 9)
            items.append(_wall_quad(x0 + 0.05 * width, y0 + height * (0.1 + 0.8 * k / 9),
                                    x0 + width * (0.1 + 0.85 * length), top, z - 0.001, _color(rng, 0, 255)))
    elif kind == 1:  # text lines
        line = float(rng.uniform(0.018, 0.03))
        y = y0 + height * 0.08
        while y < y0 + height * 0.9:
            items.append(_wall_quad(x0 + 0.06 * width, y, x0 + width * float(rng.uniform(0.5, 0.94)), y + line * 0.5,
                                    z - 0.001, (30, 30, 30)))
            y += line * 1.6
    else:  # blocks
        for i in range(2):
            for j in range(3):
                items.append(_wall_quad(x0 + width * (0.08 + 0.44 * i), y0 + height * (0.06 + 0.31 * j),
                                        x0 + width * (0.48 + 0.44 * i), y0 + height * (0.33 + 0.31 * j), z - 0.001,
                                        _color(rng, 0, 255)))
    return items


def _boards(x0: float, width: float, wall_z: float, rng: np.random.Generator) -> list[Box | Quad]:
    dark: Color = _color(rng, 15, 60)
    items: list[Box | Quad] = []
    for y in np.sort(rng.uniform(0.85, 1.95, int(rng.integers(2, 5)))):
        depth = float(rng.uniform(0.18, 0.25))
        items.append(Box((x0 + width / 2, float(y), wall_z - depth / 2), (width, 0.025, depth), dark))
        x = x0 + 0.05
        while x < x0 + width - 0.1 and rng.random() < 0.6:  # binders and boxes standing on the board
            w, h = float(rng.uniform(0.04, 0.15)), float(rng.uniform(0.08, 0.25))
            items.append(Box((x + w / 2, float(y) + 0.0125 + h / 2, wall_z - depth / 2), (w, h, depth * 0.8),
                             _color(rng, 10, 120)))
            x += w + float(rng.uniform(0.0, 0.2))
    return items


def _blinds(x0: float, width: float, wall_z: float, rng: np.random.Generator) -> list[Quad]:
    y0, height = float(rng.uniform(0.7, 0.9)), float(rng.uniform(1.0, 1.3))
    z = wall_z - 0.004
    frame: Color = (40, 40, 42) if rng.random() < 0.5 else (245, 245, 245)
    items = [_wall_quad(x0 - 0.05, y0 - 0.05, x0 + width + 0.05, y0 + height + 0.05, z, frame),
             _wall_quad(x0, y0, x0 + width, y0 + height, z - 0.001, (240, 242, 245))]
    pitch = float(rng.uniform(0.035, 0.05))
    slat = tuple(int(v) for v in rng.integers(120, 175, 3))
    for y in np.arange(y0 + pitch / 2, y0 + height - pitch / 2, pitch):
        items.append(_wall_quad(x0, float(y), x0 + width, float(y) + pitch * 0.45, z - 0.002, slat))  # type: ignore[arg-type]
    return items


def _whiteboard(x0: float, width: float, wall_z: float, rng: np.random.Generator) -> list[Quad]:
    y0, height = float(rng.uniform(0.9, 1.1)), width * 0.7
    z = wall_z - 0.004
    items = [_wall_quad(x0, y0, x0 + width, y0 + height, z, (150, 150, 155)),
             _wall_quad(x0 + 0.02, y0 + 0.02, x0 + width - 0.02, y0 + height - 0.02, z - 0.001, (248, 248, 248))]
    step = float(rng.uniform(0.08, 0.14))
    for x in np.arange(x0 + step, x0 + width - 0.02, step):
        items.append(_wall_quad(float(x), y0 + 0.02, float(x) + 0.008, y0 + height - 0.02, z - 0.002, (60, 60, 60)))
    for y in np.arange(y0 + step, y0 + height - 0.02, step):
        items.append(_wall_quad(x0 + 0.02, float(y), x0 + width - 0.02, float(y) + 0.008, z - 0.002, (60, 60, 60)))
    return items


def _picture(x0: float, width: float, wall_z: float, rng: np.random.Generator) -> list[Quad]:
    y0 = float(rng.uniform(1.0, 1.5))
    height = width * float(rng.uniform(0.7, 1.3))
    z = wall_z - 0.004
    items = [_wall_quad(x0, y0, x0 + width, y0 + height, z, (20, 20, 22)),
             _wall_quad(x0 + 0.04, y0 + 0.04, x0 + width - 0.04, y0 + height - 0.04, z - 0.001, (230, 230, 228))]
    items += _poster(x0 + 0.09, width - 0.18, y0 + 0.09, height - 0.18, wall_z - 0.006, rng)[1:]
    return items


def _conduit(wall_z: float, rng: np.random.Generator) -> list[Quad]:
    y = float(rng.uniform(1.6, 2.1))
    x = float(rng.choice([-1, 1])) * float(rng.uniform(0.6, 1.8))
    color: Color = _color(rng, 20, 70)
    return [_wall_quad(-3.0, y, 3.0, y + 0.035, wall_z - 0.003, color),
            _wall_quad(x, 0.0, x + 0.035, y, wall_z - 0.003, color)]


def wall_clutter(variation: Variation, seed: int) -> tuple[Color | None, list[Box | Quad]]:
    """(wall colour if the style sets one, items far to near): `clutter` of each side of the wall filled."""
    if variation.clutter <= 0:
        return None, []
    rng = _rng(seed, CLUTTER)
    wall_z, level = variation.room_depth_m, variation.clutter
    wall: Color | None = None
    items: list[Box | Quad] = []
    if variation.clutter_style == "b":
        wall = _color(rng, 200, 228)  # a light wall
        kinds: tuple[str, ...] = ("boards", "blinds", "whiteboard", "picture", "boards")
        widths = {"boards": (0.6, 1.4), "blinds": (0.8, 1.2), "whiteboard": (0.9, 1.3), "picture": (0.3, 0.6)}
        items += _conduit(wall_z, rng) if rng.random() < level else []
    else:
        kinds = ("bookcase", "door", "poster", "bookcase")
        widths = {"bookcase": (0.8, 1.0), "door": (0.95, 1.05), "poster": (0.4, 0.7)}
    zone = SIDE_ZONE[1] - SIDE_ZONE[0]
    for side in (-1, 1):
        filled, x = 0.0, SIDE_ZONE[0] + float(rng.uniform(0.0, 0.15))
        while filled < level * zone:
            kind = kinds[int(rng.integers(len(kinds)))]
            width = float(rng.uniform(*widths[kind]))
            if x + width > SIDE_ZONE[1]:
                break
            x0 = x if side > 0 else -x - width
            if kind == "bookcase":
                items += _bookcase(x0, width, wall_z, rng, 0.5 + 0.5 * level)
            elif kind == "door":
                items += _door(x0, width, wall_z, rng)
            elif kind == "poster":
                items += _poster(x0, width, float(rng.uniform(0.9, 1.3)), width * 1.4, wall_z, rng)
            elif kind == "boards":
                items += _boards(x0, width, wall_z, rng)
            elif kind == "blinds":
                items += _blinds(x0, width, wall_z, rng)
            elif kind == "whiteboard":
                items += _whiteboard(x0, width, wall_z, rng)
            else:
                items += _picture(x0, width, wall_z, rng)
            x += width + float(rng.uniform(0.05, 0.3))
            filled += width
    return wall, items


def floor_and_table(wall_z: float, camera: Camera) -> tuple[list[Box | Quad], list[Box | Quad]]:
    """(floor, the table's front apron and legs): seen under the table when the camera is moved back."""
    near = camera.position[2] + 0.3  # the floor from just in front of the camera (nearer is out of view)
    floor: list[Box | Quad] = [Quad(((-4.0, 0.0, near), (4.0, 0.0, near), (4.0, 0.0, wall_z), (-4.0, 0.0, wall_z)),
                                    (105, 110, 118))]
    wood: Color = (45, 55, 70)
    legs: list[Box | Quad] = [Box((x, TABLE_Y / 2, z), (0.05, TABLE_Y, 0.05), wood)
                              for x in (TABLE_X[0] + 0.05, TABLE_X[1] - 0.05)
                              for z in (TABLE_Z[0] + 0.05, TABLE_Z[1] - 0.05)]
    legs.append(Quad(((TABLE_X[0], TABLE_Y, TABLE_Z[0]), (TABLE_X[1], TABLE_Y, TABLE_Z[0]),
                      (TABLE_X[1], TABLE_Y - 0.07, TABLE_Z[0]), (TABLE_X[0], TABLE_Y - 0.07, TABLE_Z[0])), wood))
    return floor, legs


# --- near objects ----------------------------------------------------------------------------------------


def _in_view(camera: Camera, u_frac: float, v_frac: float, depth: float) -> np.ndarray:
    """World point at image position (u_frac, v_frac) of the width/height (0..1) and `depth` along the axis."""
    from carefulness_ros.synth.scene import HEIGHT, WIDTH

    f = camera.focal_px
    pc = np.array([(u_frac * WIDTH - WIDTH / 2) * depth / f, (HEIGHT / 2 - v_frac * HEIGHT) * depth / f, depth])
    return pc @ camera.rotation() + np.asarray(camera.position)


def near_objects(variation: Variation, camera: Camera, seed: int) -> list[tuple[np.ndarray, list[Box]]]:
    """(reference point, boxes) of each near object: a bottle, a monitor edge, the robot's hand, as many as asked."""
    rng = _rng(seed, OCCLUDERS)
    out: list[tuple[np.ndarray, list[Box]]] = []
    for kind in OCCLUDER_KINDS[:variation.occluders]:
        if kind == "bottle":  # standing on the table, or on a stand in front of it when the table is farther
            u = float(rng.choice([-1, 1])) * float(rng.uniform(0.12, 0.35))  # beside the middle of the view
            base = _in_view(camera, 0.5 + u, 0.9, float(rng.uniform(0.42, 0.55)))
            x, z = float(base[0]), float(base[2])
            y0 = TABLE_Y if TABLE_Z[0] <= z <= TABLE_Z[1] else float(base[1]) - 0.02
            color = ((50, 100, 40), (30, 60, 110), (190, 160, 120))[int(rng.integers(3))]
            h = float(rng.uniform(0.17, 0.22))
            boxes = [Box((x, y0 + h * 0.35, z), (0.07, h * 0.7, 0.07), color),
                     Box((x, y0 + h * 0.78, z), (0.045, h * 0.16, 0.045), color),
                     Box((x, y0 + h * 0.93, z), (0.025, h * 0.14, 0.025), color),
                     Box((x, y0 + h * 1.01, z), (0.03, 0.02, 0.03), (230, 230, 230)),
                     Box((x - 0.02, y0 + h * 0.4, z - 0.036), (0.012, h * 0.45, 0.002),
                         tuple(int(min(255, c * 1.5 + 40)) for c in color))]  # type: ignore[arg-type]
            out.append((np.array([x, y0 + h / 2, z]), boxes))
        elif kind == "monitor":  # its edge covers one side of the view
            side = 1 if rng.random() < 0.5 else -1
            depth = float(rng.uniform(0.30, 0.40))
            edge = _in_view(camera, 0.5 + side * float(rng.uniform(0.32, 0.42)), 0.55, depth)  # the outer 8-18%
            w = 0.55
            center = edge + np.array([side * w / 2, 0.0, 0.0])
            boxes = [Box((float(center[0]), float(edge[1]), float(center[2])), (w, 0.34, 0.04), (28, 28, 30)),
                     Box((float(edge[0]) + side * 0.012, float(edge[1]), float(center[2]) - 0.021),
                         (0.024, 0.34, 0.002), (55, 55, 58))]
            out.append((center, boxes))
        else:  # the robot's own hand, low in the view
            palm = _in_view(camera, 0.5 + float(rng.choice([-1, 1])) * float(rng.uniform(0.1, 0.3)), 0.95,
                            float(rng.uniform(0.32, 0.40)))
            grey, joint = (190, 190, 195), (90, 90, 95)
            px, py, pz = (float(v) for v in palm)
            boxes = [Box((px, py, pz), (0.075, 0.03, 0.085), grey)]
            for k in range(4):
                fx = px - 0.03 + k * 0.02
                boxes += [Box((fx, py, pz + 0.06), (0.015, 0.018, 0.035), joint),
                          Box((fx, py - 0.004, pz + 0.09), (0.015, 0.016, 0.03), grey)]
            boxes.append(Box((px + 0.05, py, pz + 0.01), (0.03, 0.02, 0.03), grey))
            out.append((palm, boxes))
    return out


# --- a passer-by -----------------------------------------------------------------------------------------


class Walker:
    """Someone walking across the back of the room now and then, at a constant speed."""

    def __init__(self, variation: Variation, duration_s: float, seed: int) -> None:
        rng = _rng(seed, WALKER)
        self.speed = variation.distractor_speed_mps
        self.depth = variation.distractor_depth_m
        self.contrast = variation.distractor_contrast
        self.half_width = (self.depth + 0.6) * math.tan(math.radians(HFOV_DEG / 2)) + 0.6
        self.height = float(rng.uniform(1.6, 1.9))
        self.top: Color = _color(rng, 20, 200)
        self.trousers: Color = _color(rng, 20, 120)
        self.skin: Color = (120, 150, 190)
        self.passes: list[tuple[float, int]] = []  # (start time, direction)
        t, direction = float(rng.uniform(0.0, 4.0)), 1 if rng.random() < 0.5 else -1
        crossing = 2 * self.half_width / self.speed
        while t < duration_s:
            self.passes.append((t, direction))
            t += crossing + float(rng.uniform(2.0, 10.0))
            direction = -direction
        self._crossing = crossing

    def at(self, t_s: float) -> tuple[float, int, float] | None:
        """(x, direction, gait phase) at time t, or None when nobody is in the room."""
        for start, direction in self.passes:
            if start <= t_s < start + self._crossing:
                walked = self.speed * (t_s - start)
                return -direction * self.half_width + direction * walked, direction, walked / 1.4 * 2 * math.pi
        return None

    def figure(self, t_s: float) -> list[tuple[np.ndarray, np.ndarray, float, Color]] | None:
        """The figure's limbs as (from, to, width m, colour) at time t (the head as a zero-length limb)."""
        state = self.at(t_s)
        if state is None:
            return None
        x, _direction, phase = state
        h, z = self.height, self.depth
        swing = 0.25 * math.sin(phase)  # stride: the feet 0.25 m either side of the hips

        def p(dx: float, y: float) -> np.ndarray:
            return np.array([x + dx, y * h / 1.75, z])

        hips, neck = p(0.0, 0.95), p(0.0, 1.45)
        return [(p(-0.04, 0.95), p(swing, 0.05), 0.12, self.trousers),
                (p(0.04, 0.95), p(-swing, 0.05), 0.12, self.trousers),
                (hips, neck, 0.36, self.top),
                (p(0.0, 1.42), p(-0.8 * swing, 0.85), 0.09, self.top),
                (p(0.0, 1.42), p(0.8 * swing, 0.85), 0.09, self.top),
                (p(0.0, 1.62), p(0.0, 1.62), 0.22, self.skin)]


# --- lighting --------------------------------------------------------------------------------------------


class Lighting:
    """Per-frame colour gains: mains flicker beating with the frame rate, auto-exposure error, white-balance
    wander and a slow drift. Deterministic in (session seed, frame time)."""

    def __init__(self, variation: Variation, seed: int) -> None:
        rng = _rng(seed, LIGHT)
        self.v = variation
        self._seed = seed
        self._flicker_phase = float(rng.uniform(0, 2 * math.pi))
        self._drift_phase = float(rng.uniform(0, 2 * math.pi))
        self._wb_periods = rng.uniform(2.0, 10.0, (3, 3))  # (channel, component)
        self._wb_phases = rng.uniform(0, 2 * math.pi, (3, 3))

    def gains(self, t_s: float) -> np.ndarray:
        """(3,) float32 factors for B, G, R at time t."""
        v = self.v
        g = 1.0 + v.flicker_amplitude * math.cos(2 * math.pi * v.flicker_hz * t_s + self._flicker_phase)
        g += v.drift_amplitude * math.sin(2 * math.pi * t_s / v.drift_period_s + self._drift_phase)
        if v.exposure_jitter > 0:
            key = [self._seed, LIGHT, round(t_s * 1e6)]
            g += v.exposure_jitter * float(np.random.default_rng(key).standard_normal())
        wb = np.sin(2 * math.pi * t_s / self._wb_periods + self._wb_phases).sum(axis=1) / math.sqrt(1.5)
        return np.maximum(g * (1.0 + v.white_balance_jitter * wb), 0.0).astype(np.float32)


def build_room(variation: Variation, camera: Camera, duration_s: float, seed: int) -> Room | None:
    """Everything `variation` adds around the scene seen by `camera`, or None when it adds nothing."""
    room = Room()
    room.wall, room.clutter = wall_clutter(variation, seed)
    if variation.workspace_distance_m is not None:
        room.floor, room.table_base = floor_and_table(variation.room_depth_m, camera)
    room.near = near_objects(variation, camera, seed)
    if variation.distractor_speed_mps > 0:
        room.walker = Walker(variation, duration_s, seed)
    empty = room.wall is None and not (room.clutter or room.floor or room.near or room.walker)
    return None if empty else room


def lighting(variation: Variation, seed: int) -> Lighting | None:
    """The per-frame lighting of `variation`, or None when it changes nothing."""
    v = variation
    if not (v.flicker_amplitude or v.exposure_jitter or v.white_balance_jitter or v.drift_amplitude):
        return None
    return Lighting(variation, seed)
