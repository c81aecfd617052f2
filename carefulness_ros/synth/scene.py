"""The robot's view: a pinhole iCub-eye camera, the table, the person and each scenario's furniture.

Geometry (metres, world frame: x to the robot's right, y up, z away from the robot towards the person):
the camera is the robot's eye at (0, 1.02, 0) — a seated iCub's eyes are about 25 cm above a 75 cm
table — pitched 11° down, 320x240 px with a 64° horizontal field of view (f ≈ 256 px). The table top
is at y = 0.75 from z = 0.30 to z = 1.05; the person sits behind it with the shoulders at z ≈ 1.12,
y ≈ 1.18. The hand works at 0.6–1.0 m from the camera, where 1 px ≈ 2.5–4 mm, so a hand moving at
0.5 m/s moves at about 130–200 px/s and a 40 cm transport spans about 100–160 px. Each session draws
a slightly different camera pose (±2.5° in pitch and yaw, ±1.5° in roll, ±3 cm in position).

A Variation (synth/variation.py) adds what real cameras, rooms and people do differently; its defaults
draw exactly the frames drawn without one.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from carefulness_ros.synth.variation import Variation

if TYPE_CHECKING:
    from carefulness_ros.synth.room import Lighting, Room

WIDTH, HEIGHT = 320, 240
HFOV_DEG = 64.0
TABLE_Y = 0.75
TABLE_Z = (0.30, 1.05)
TABLE_X = (-0.75, 0.75)
SHOULDER_Y = 1.18
SHOULDER_Z = 1.12
SHIFT = 4  # drawing with 1/16-pixel precision: sub-pixel motion must not jump by whole pixels
NOISE_BANK = 16
WORKSPACE = (0.0, TABLE_Y + 0.08, 0.80)  # the centre of the scenarios' places (the scale)


def _fixed(uv: np.ndarray, shift: int = SHIFT) -> np.ndarray:
    """Pixel coordinates as OpenCV fixed-point integers (`shift` fractional bits)."""
    return np.round(np.asarray(uv) * (1 << shift)).astype(np.int32)


def _rotation(pitch: float, yaw: float, roll: float) -> np.ndarray:
    cp, sp, cy, sy, cr, sr = (math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw),
                              math.cos(roll), math.sin(roll))
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return rz @ rx @ ry


@dataclass(frozen=True)
class Camera:
    """Pinhole camera looking along +z, pitched down; projects world points to pixels."""

    position: tuple[float, float, float] = (0.0, 1.02, 0.0)
    pitch_deg: float = -11.0
    yaw_deg: float = 0.0
    roll_deg: float = 0.0
    hfov_deg: float = HFOV_DEG

    @property
    def focal_px(self) -> float:
        return (WIDTH / 2) / math.tan(math.radians(self.hfov_deg / 2))

    def rotation(self) -> np.ndarray:
        # world -> camera; a negative pitch looks down
        return _rotation(math.radians(self.pitch_deg), math.radians(self.yaw_deg), math.radians(self.roll_deg))

    @functools.cached_property
    def _world_to_camera(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.position), self.rotation().T

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        position, rotation_t = self._world_to_camera
        return (np.atleast_2d(points) - position) @ rotation_t

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) and depths (N,) of world points (N, 3)."""
        pc = self.to_camera(points)
        z = np.maximum(pc[:, 2], 1e-3)
        f = self.focal_px
        uv = np.stack([WIDTH / 2 + f * pc[:, 0] / z, HEIGHT / 2 - f * pc[:, 1] / z], axis=1)
        return uv, z

    def camera_info(self) -> dict[str, Any]:
        f = self.focal_px
        return {"width": WIDTH, "height": HEIGHT, "k": [f, 0.0, WIDTH / 2, 0.0, f, HEIGHT / 2, 0.0, 0.0, 1.0]}


def random_camera(rng: np.random.Generator) -> Camera:
    return Camera(position=(float(rng.normal(0, 0.03)), 1.02 + float(rng.normal(0, 0.03)), float(rng.normal(0, 0.03))),
                  pitch_deg=-11.0 + float(rng.uniform(-2.5, 2.5)), yaw_deg=float(rng.uniform(-2.5, 2.5)),
                  roll_deg=float(rng.uniform(-1.5, 1.5)))


def camera_at_depth(camera: Camera, workspace_depth_m: float) -> Camera:
    """The same camera slid along its optical axis until the workspace centre is `workspace_depth_m` in front."""
    depth = float(camera.to_camera(np.asarray(WORKSPACE))[0, 2])
    axis = camera.rotation()[2]  # the optical axis in world coordinates
    position = np.asarray(camera.position) + (depth - workspace_depth_m) * axis
    return dataclasses.replace(camera, position=tuple(float(v) for v in position))  # type: ignore[arg-type]


@dataclass(frozen=True)
class Box:
    """An axis-aligned box: furniture, containers, the scale, shelf boards, columns."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    color: tuple[int, int, int]
    occluder: bool = False  # drawn over the arm when nearer to the camera than the hand

    def corners(self) -> np.ndarray:
        c, s = np.asarray(self.center), np.asarray(self.size) / 2
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        return c + signs * s


@dataclass(frozen=True)
class Quad:
    """A flat coloured quadrilateral in the world (a poster, a door panel, a window slat), corners in order."""

    corners: tuple[tuple[float, float, float], ...]
    color: tuple[int, int, int]


# the six faces of a Box as corner indices (4*x + 2*y + z sign bits), counter-clockwise seen from outside,
# with their outward normals and shades
_FACES = (((0, 2, 6, 4), (0, 0, -1), 1.0), ((5, 7, 3, 1), (0, 0, 1), 0.7), ((2, 3, 7, 6), (0, 1, 0), 1.15),
          ((0, 4, 5, 1), (0, -1, 0), 0.6), ((0, 1, 3, 2), (-1, 0, 0), 0.8), ((4, 6, 7, 5), (1, 0, 0), 0.8))


@dataclass(frozen=True)
class Layout:
    """A scenario's furniture and the places a glass can stand."""

    name: str
    boxes: tuple[Box, ...]
    places: dict[str, tuple[float, float, float]]  # name -> glass base position on a surface
    home: str | None  # the scale, when the scenario has one


def _shelf(side: int, color: tuple[int, int, int]) -> tuple[list[Box], dict[str, tuple[float, float, float]]]:
    """A two-level open shelf on the table at the person's left or right, 4 places."""
    x = side * 0.50
    boxes = [
        Box((x, TABLE_Y + 0.005, 0.78), (0.30, 0.01, 0.40), color),  # bottom board
        Box((x, TABLE_Y + 0.19, 0.78), (0.30, 0.015, 0.40), color, occluder=True),  # upper board
        Box((x, TABLE_Y + 0.37, 0.78), (0.30, 0.015, 0.40), color, occluder=True),  # top
        Box((x + side * 0.15, TABLE_Y + 0.19, 0.78), (0.015, 0.38, 0.40), color),  # outer side panel
        Box((x - side * 0.15, TABLE_Y + 0.19, 0.60), (0.02, 0.38, 0.02), color, occluder=True),  # front post
        Box((x + side * 0.15, TABLE_Y + 0.19, 0.60), (0.02, 0.38, 0.02), color, occluder=True),
    ]
    places = {}
    for level, y in enumerate((TABLE_Y + 0.012, TABLE_Y + 0.20)):
        for k, z in enumerate((0.70, 0.86)):
            places[f"{'R' if side > 0 else 'L'}{level * 2 + k + 1}"] = (x - side * 0.02, y, z)
    return boxes, places


def make_layout(scenario: str, rng: np.random.Generator) -> Layout:
    """Furniture of the paper's three scenarios (Fig. 2), with colours varied per session."""
    wood = tuple(int(c) for c in np.clip(np.array([60, 110, 160]) + rng.normal(0, 15, 3), 0, 255))
    scale = Box((0.0, TABLE_Y + 0.01, 0.80), (0.20, 0.02, 0.16), (70, 70, 75))
    home_place = (0.0, TABLE_Y + 0.02, 0.80)
    if scenario == "shelves":
        boxes, places = [scale], {"S": home_place}
        for side in (-1, 1):
            b, p = _shelf(side, wood)  # type: ignore[arg-type]
            boxes += b
            places.update(p)
        return Layout(scenario, tuple(boxes), places, "S")
    if scenario == "simple_table":
        places = {"S": home_place}
        boxes = [scale]
        for i, (x, z) in enumerate(((-0.38, 0.66), (-0.16, 0.44), (0.16, 0.44), (0.38, 0.66))):
            places["ABCD"[i]] = (x, TABLE_Y + 0.01, z)
            boxes.append(Box((x, TABLE_Y + 0.005, z), (0.14, 0.01, 0.14), (40, 40, 150)))
        return Layout(scenario, tuple(boxes), places, "S")
    if scenario == "advanced_table":
        places, boxes = {}, []
        for name, (x, z) in zip("ABC", ((-0.42, 0.72), (0.0, 0.52), (0.42, 0.72)), strict=True):
            color = tuple(int(c) for c in rng.integers(40, 200, 3))
            boxes.append(Box((x, TABLE_Y + 0.02, z), (0.30, 0.04, 0.18), color))  # type: ignore[arg-type]
            for k, dx in enumerate((-0.07, 0.07)):
                places[f"{name}{k + 1}"] = (x + dx, TABLE_Y + 0.04, z)
            for dx in (-0.15, 0.15):  # columns on the frontal corners
                boxes.append(Box((x + dx, TABLE_Y + 0.14, z - 0.09), (0.03, 0.28, 0.03), (200, 200, 205),
                                 occluder=True))
        return Layout(scenario, tuple(boxes), places, None)
    raise ValueError(f"unknown scenario {scenario!r}; use shelves, simple_table or advanced_table")


SCENARIOS = ("shelves", "simple_table", "advanced_table")


@dataclass
class Pose:
    """What moves in one frame: the hand, the arm, the torso lean, and where the glass is."""

    shoulder: np.ndarray
    elbow: np.ndarray
    hand: np.ndarray
    other_hand: np.ndarray
    torso_shift: np.ndarray
    glass: np.ndarray  # base position of the glass
    glass_full: bool  # water to the brim (careful) or coins (not careful)
    glass_in_hand: bool


def elbow_position(shoulder: np.ndarray, hand: np.ndarray, upper: float, fore: float, side: int,
                   swing: np.ndarray | None = None) -> np.ndarray:
    """Two-link inverse kinematics with the elbow pointing down and out, then moved by `swing` [m] (a counter-
    motion; the segments stretch or shorten by as much, which a single camera hardly sees)."""
    d_vec = hand - shoulder
    d = float(np.linalg.norm(d_vec))
    d = min(max(d, 1e-3), upper + fore - 1e-3)
    direction = d_vec / max(float(np.linalg.norm(d_vec)), 1e-6)
    a = (upper**2 - fore**2 + d**2) / (2 * d)
    h = math.sqrt(max(upper**2 - a**2, 0.0))
    pole = np.array([0.55 * side, -1.0, -0.25])
    n = pole - pole.dot(direction) * direction
    n /= max(float(np.linalg.norm(n)), 1e-6)
    elbow = shoulder + a * direction + h * n
    return elbow if swing is None else elbow + swing


@dataclass(frozen=True)
class _Layer:
    depth: float  # of the object's reference point, along the camera axis
    box: tuple[int, int, int, int]  # y0, y1, x0, x1 of the pixels it covers
    color: np.ndarray  # (h, w, 3) float32, weighted by coverage
    alpha: np.ndarray  # (h, w, 1) float32 coverage

    def paint(self, img: np.ndarray) -> None:
        y0, y1, x0, x1 = self.box
        roi = img[y0:y1, x0:x1]
        roi[:] = np.clip(roi * (1.0 - self.alpha) + self.color + 0.5, 0, 255).astype(np.uint8)


class Renderer:
    """Draws frames of one session: static background once, the person and glass per frame.

    `variation`, `room` and `lighting` (built by synth/room.py from a Variation) add the clutter, near
    objects, passer-by, drawing mode, fresh noise and lighting changes; without them every frame is drawn
    exactly as before. `seed` keys the per-frame noise and lighting draws.
    """

    def __init__(self, camera: Camera, layout: Layout, skin: tuple[int, int, int],
                 sleeve: tuple[int, int, int], shirt: tuple[int, int, int], rng: np.random.Generator,
                 noise_sigma: float = 2.5, gain: float = 1.0, tint: tuple[float, float, float] = (1, 1, 1),
                 variation: Variation | None = None, room: Room | None = None, lighting: Lighting | None = None,
                 seed: int = 0) -> None:
        self.camera = camera
        self.layout = layout
        self.skin, self.sleeve, self.shirt = skin, sleeve, shirt
        self.variation = variation or Variation()
        self._shift = SHIFT if self.variation.subpixel else 0
        self._line = cv2.LINE_AA if self.variation.subpixel else cv2.LINE_8
        self.noise_sigma = noise_sigma if self.variation.noise_sigma is None else self.variation.noise_sigma
        self.gain = gain
        self.tint = np.asarray(tint, dtype=np.float32)
        self._rng = rng
        self._room = room
        self._lighting = lighting
        self._seed = seed
        # a bank of seeded noise frames, picked by frame time: deterministic, and cheap per frame
        # int8 holds these rounded values exactly (|noise| <= 127 is > 30 sigma) in a quarter of float32's memory
        # (drawn even when a Variation's fresh noise replaces it, so the rest of the scene keeps its random draws)
        self._noise = np.clip(np.round(rng.normal(0.0, noise_sigma, (NOISE_BANK, HEIGHT, WIDTH, 3))), -127,
                              127).astype(np.int8) if noise_sigma > 0 else None
        if self.variation.noise_sigma is not None:
            self._noise = None
        self._far: np.ndarray | None = None  # pixels behind the table, where a passer-by can be seen
        self._background = self._draw_background(rng)
        self._fixed = [b for b in layout.boxes if not b.occluder]
        self._occluders = [b for b in layout.boxes if b.occluder]
        self._near = [self._layer(reference, boxes) for reference, boxes in (room.near if room is not None else [])]
        self._static = self._background.copy()  # the background with the furniture that is never in front
        for box in self._fixed:
            self._box(self._static, box)
        if self._far is not None:  # a passer-by is hidden by that furniture too
            mask = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
            for box in self._fixed:
                self._box(mask, dataclasses.replace(box, color=(255, 255, 255)))
            self._far &= mask[..., :1] < 128

    def _layer(self, reference: np.ndarray, shapes: list[Box]) -> _Layer:
        """A static near object drawn once, pasted into every frame in front of or behind the hand."""
        color = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
        mask = np.zeros((HEIGHT, WIDTH), np.uint8)
        for shape in shapes:
            self._shape(color, shape)
            self._shape(mask, shape, 255)
        ys, xs = np.nonzero(mask)
        if not len(ys):
            return _Layer(float("inf"), (0, 0, 0, 0), np.zeros((0, 0, 3), np.float32), np.zeros((0, 0, 1), np.float32))
        y0, y1, x0, x1 = int(ys.min()), int(ys.max()) + 1, int(xs.min()), int(xs.max()) + 1
        alpha = mask[y0:y1, x0:x1, None].astype(np.float32) / 255
        # the colour layer was drawn over black, so its antialiased edges are already weighted by coverage
        return _Layer(float(self.camera.to_camera(reference[None])[0, 2]), (y0, y1, x0, x1),
                      color[y0:y1, x0:x1].astype(np.float32), alpha)

    def _px(self, uv: np.ndarray) -> np.ndarray:
        return _fixed(uv, self._shift)

    def _draw_background(self, rng: np.random.Generator) -> np.ndarray:
        img = np.empty((HEIGHT, WIDTH, 3), np.uint8)
        wall = np.array([150, 160, 170]) + rng.normal(0, 12, 3)
        room = self._room
        if room is not None and room.wall is not None:
            wall = np.asarray(room.wall, float)
        self.wall_color = tuple(int(c) for c in np.clip(wall, 0, 255))
        ramp = np.linspace(1.08, 0.85, HEIGHT)[:, None, None]
        img[:] = np.clip(wall * ramp, 0, 255).astype(np.uint8)
        # with a passer-by: a mask of what is nearer than them (the table and its legs)
        near = np.zeros((HEIGHT, WIDTH), np.uint8) if room is not None and room.walker is not None else None
        for item in [*room.clutter, *room.floor] if room is not None else []:
            self._shape(img, item)
        for item in room.table_base if room is not None else []:
            self._shape(img, item)
            if near is not None:
                self._shape(near, item, 255)
        table = np.array([[TABLE_X[0], TABLE_Y, TABLE_Z[0]], [TABLE_X[1], TABLE_Y, TABLE_Z[0]],
                          [TABLE_X[1], TABLE_Y, TABLE_Z[1]], [TABLE_X[0], TABLE_Y, TABLE_Z[1]]])
        uv, _ = self.camera.project(table)
        top = tuple(int(c) for c in np.clip(np.array([120, 140, 160]) + rng.normal(0, 20, 3), 0, 255))
        cv2.fillConvexPoly(img, self._px(uv), top, self._line, self._shift)
        if near is not None:
            cv2.fillConvexPoly(near, self._px(uv), 255, self._line, self._shift)
            self._far = (near < 128)[..., None]
        # a fixed, low-contrast texture (wood grain, wall paint) so the scene is not flat
        texture = cv2.GaussianBlur(rng.normal(0, 6, (HEIGHT, WIDTH)).astype(np.float32), (0, 0), 1.2)
        img = np.clip(img.astype(np.float32) + texture[..., None], 0, 255).astype(np.uint8)
        return img

    def _box(self, img: np.ndarray, box: Box) -> None:
        c = box.corners()
        uv, z = self.camera.project(c)
        if (z < 0.05).any():
            return
        p = self._px(uv)
        # corners are indexed by (x, y, z) sign bits: 4*x + 2*y + z
        faces = [((0, 2, 6, 4), 1.0), ((2, 3, 7, 6), 1.15), ((0, 1, 3, 2), 0.8), ((4, 5, 7, 6), 0.8)]
        base = np.asarray(box.color, np.float32)
        for idx, shade in faces:
            color = tuple(int(v) for v in np.clip(base * shade, 0, 255))
            cv2.fillConvexPoly(img, p[list(idx)], color, self._line, self._shift)

    def _shape(self, img: np.ndarray, shape: Box | Quad, value: int | None = None) -> None:
        """A Box (only its faces turned to the camera) or a Quad, of the room; `value` paints a mask instead."""
        eye = np.asarray(self.camera.position)
        if isinstance(shape, Quad):
            corners = np.asarray(shape.corners, float)
            uv, z = self.camera.project(corners)
            if (z > 0.05).all():
                cv2.fillConvexPoly(img, self._px(uv), shape.color if value is None else value, self._line, self._shift)
            return
        c = shape.corners()
        uv, z = self.camera.project(c)
        if (z < 0.05).any():
            return
        p = self._px(uv)
        base = np.asarray(shape.color, np.float32)
        center, half = np.asarray(shape.center), np.asarray(shape.size) / 2
        for idx, normal, shade in _FACES:
            n = np.asarray(normal, float)
            if n.dot(eye - (center + n * half)) <= 0:
                continue  # turned away from the camera
            color: tuple[int, ...] | int = tuple(int(v) for v in np.clip(base * shade, 0, 255)) if value is None \
                else value
            cv2.fillConvexPoly(img, p[list(idx)], color, self._line, self._shift)

    def _limb(self, img: np.ndarray, a: np.ndarray, b: np.ndarray, width_m: float,
              color: tuple[int, int, int]) -> None:
        uv, z = self.camera.project(np.stack([a, b]))
        f = self.camera.focal_px
        w = max(2, round(f * width_m / float(z.mean())))
        p = self._px(uv)
        p0, p1 = (int(p[0, 0]), int(p[0, 1])), (int(p[1, 0]), int(p[1, 1]))
        dark = tuple(int(c * 0.65) for c in color)
        light = tuple(int(min(255, c * 1.15)) for c in color)
        cv2.line(img, p0, p1, dark, w, self._line, self._shift)
        cv2.line(img, p0, p1, color, max(1, int(w * 0.7)), self._line, self._shift)
        o = round(-w * 0.15 * (1 << self._shift))
        cv2.line(img, (p0[0] + o, p0[1] + o), (p1[0] + o, p1[1] + o), light, max(1, int(w * 0.25)), self._line,
                 self._shift)

    def _blob(self, img: np.ndarray, center: np.ndarray, radius_m: float, color: tuple[int, int, int]) -> None:
        uv, z = self.camera.project(center[None])
        r = max(2.0, self.camera.focal_px * radius_m / float(z[0])) * (1 << self._shift)
        c = self._px(uv)[0]
        cx, cy = int(c[0]), int(c[1])
        cv2.circle(img, (cx, cy), round(r), tuple(int(v * 0.7) for v in color), -1, self._line, self._shift)
        cv2.circle(img, (cx - round(r / 4), cy - round(r / 4)), round(r * 0.75), color, -1, self._line, self._shift)

    def _glass(self, img: np.ndarray, base: np.ndarray, full: bool) -> None:
        top = base + np.array([0.0, 0.11, 0.0])
        uv, z = self.camera.project(np.stack([base, top]))
        f = self.camera.focal_px
        half = max(2, round(f * 0.036 / float(z.mean())))
        (u0, v0), (_u1, v1) = np.round(uv).astype(int)
        roi = img[max(0, v1):max(0, v0), max(0, u0 - half):max(0, u0 + half)]
        if roi.size:
            fill = np.array([200, 170, 120] if full else [150, 160, 165], np.float32)
            roi[:] = np.clip(roi * 0.55 + fill * 0.45, 0, 255).astype(np.uint8)
            if not full:  # coins at the bottom
                k = max(1, (v0 - v1) // 4)
                img[max(0, v0 - k):max(0, v0), max(0, u0 - half):max(0, u0 + half)] = (60, 150, 185)
        cv2.rectangle(img, (u0 - half, v1), (u0 + half, v0), (230, 230, 235), 1, self._line)

    def _walker(self, img: np.ndarray, t_s: float) -> None:
        walker = self._room.walker if self._room is not None else None
        figure = walker.figure(t_s) if walker is not None else None
        if walker is None or figure is None or self._far is None:
            return
        wall = np.asarray(self.wall_color, float)
        limbs = []
        for a, b, width_m, color in figure:
            shade = tuple(int(c) for c in wall + walker.contrast * (np.asarray(color, float) - wall))
            uv, z = self.camera.project(np.stack([a, b]))
            limbs.append((uv, max(1, round(self.camera.focal_px * width_m / float(z.mean()))), shade))
        corners = np.concatenate([uv for uv, _w, _c in limbs])
        reach = max(w for _uv, w, _c in limbs)  # the figure's bounding box, where the layer is drawn
        x0, y0 = (max(0, int(v) - reach) for v in corners.min(axis=0))
        x1, y1 = (int(v) + reach + 2 for v in corners.max(axis=0))
        x1, y1 = min(x1, WIDTH), min(y1, HEIGHT)
        if x0 >= x1 or y0 >= y1:
            return
        layer = img[y0:y1, x0:x1].copy()
        for uv, w, shade in limbs:
            p = self._px(uv - np.array([x0, y0]))
            cv2.line(layer, (int(p[0, 0]), int(p[0, 1])), (int(p[1, 0]), int(p[1, 1])), shade, w, self._line,
                     self._shift)
        np.copyto(img[y0:y1, x0:x1], layer, where=self._far[y0:y1, x0:x1])

    def draw(self, pose: Pose, side: int, t_s: float = 0.0) -> np.ndarray:
        """One BGR frame of the scene before the camera's gain, lighting, noise."""
        img = self._static.copy()
        self._walker(img, t_s)
        shift = pose.torso_shift
        # torso, head, the resting other arm
        hw = abs(float(pose.shoulder[0] - (shift[0]))) or 0.19
        l_sh = np.array([shift[0] - hw, SHOULDER_Y + shift[1], SHOULDER_Z + shift[2]])
        r_sh = np.array([shift[0] + hw, SHOULDER_Y + shift[1], SHOULDER_Z + shift[2]])
        hips = [np.array([shift[0] + s * hw * 0.85, TABLE_Y - 0.02, SHOULDER_Z + 0.05]) for s in (1, -1)]
        uv, _ = self.camera.project(np.stack([l_sh, r_sh, *hips]))
        cv2.fillConvexPoly(img, self._px(uv), self.shirt, self._line, self._shift)
        self._blob(img, np.array([shift[0], SHOULDER_Y + 0.24 + shift[1], SHOULDER_Z + shift[2] + 0.02]), 0.085,
                   self.skin)
        other_sh = l_sh if side > 0 else r_sh
        other_el = elbow_position(other_sh, pose.other_hand, 0.30, 0.33, -side)
        self._limb(img, other_sh, other_el, 0.085, self.sleeve)
        self._limb(img, other_el, pose.other_hand, 0.065, self.sleeve)
        self._blob(img, pose.other_hand, 0.04, self.skin)
        hand_depth = float(self.camera.to_camera(pose.hand[None])[0, 2])
        in_front = []  # occluders nearer than the hand are drawn over the arm
        for box in self._occluders:
            depth = float(self.camera.to_camera(np.asarray(box.center)[None])[0, 2])
            if depth < hand_depth:
                in_front.append(box)
            else:
                self._box(img, box)
        near_in_front = []
        for layer in self._near:
            if layer.depth < hand_depth:
                near_in_front.append(layer)
            else:
                layer.paint(img)
        if not pose.glass_in_hand:
            self._glass(img, pose.glass, pose.glass_full)
        self._limb(img, pose.shoulder, pose.elbow, 0.09, self.sleeve)
        self._limb(img, pose.elbow, pose.hand, 0.07, self.sleeve)
        if pose.glass_in_hand:
            self._glass(img, pose.glass, pose.glass_full)
        self._blob(img, pose.hand, 0.045, self.skin)
        for box in in_front:
            self._box(img, box)
        for layer in near_in_front:
            layer.paint(img)
        return img

    def render(self, pose: Pose, side: int, t_s: float = 0.0) -> np.ndarray:
        """One BGR frame with lighting and camera noise."""
        return self.finish(self.draw(pose, side, t_s), t_s)

    def finish(self, img: np.ndarray, t_s: float) -> np.ndarray:
        """The camera's part: gain, white balance and lighting, sensor noise, 8-bit output."""
        out = img.astype(np.float32)
        if self._lighting is None:
            out *= self.gain * self.tint
        else:
            out *= self.gain * self.tint * self._lighting.gains(t_s)
        if self._noise is not None:
            out += self._noise[(round(t_s * 1000) * 2654435761) % NOISE_BANK]
        elif self.variation.noise_sigma:
            noise = np.empty_like(out)
            cv2.setRNGSeed((self._seed * 2654435761 + round(t_s * 1e6)) % 2147483647)  # fresh, but reproducible
            sigma = float(self.noise_sigma)
            cv2.randn(noise, np.zeros(3), np.full(3, sigma))
            out += noise
        return np.clip(out, 0, 255).astype(np.uint8)

