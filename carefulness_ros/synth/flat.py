"""A second, independent renderer of planned sessions: a flat 2D scene drawn in whole pixels.

The project's own renderer (scene.py) draws a shaded 3D scene with sub-pixel antialiased limbs. This
one draws the same session plan the way a different tool would: a flat light wall with dark straight
shelf boards and a door frame, the table and furniture as flat polygons, the torso as a rectangle, the
arm as two thick 8-connected lines whose elbow swings against the hand, the hand as a filled circle,
the glass as a small rectangle, then fresh gaussian pixel noise and a JPEG round trip every frame.

Only the hand is shared with the plan: it follows the planned 3D path (`Movement.hand_at`) and is
drawn where `plan.camera.project` puts it (rounded to the pixel), so ground truth computed from
`pose_at(t).hand` is the true image position of the drawn hand. Everything else is drawn here.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from carefulness_ros.synth.scene import HEIGHT, SHOULDER_Y, SHOULDER_Z, TABLE_X, TABLE_Y, TABLE_Z, WIDTH, Box
from carefulness_ros.synth.scene import make_layout as plan_layout
from carefulness_ros.synth.session import GRIP, Movement

if TYPE_CHECKING:
    from carefulness_ros.synth.session import SessionPlan

Color = tuple[int, int, int]
Pixel = tuple[int, int]

HAND_RADIUS_M = 0.045
UPPER_ARM_WIDTH_M = 0.09
FOREARM_WIDTH_M = 0.07
GLASS_HALF_WIDTH_M = 0.035
GLASS_HEIGHT_M = 0.11
ELBOW_OUT = 0.3  # at rest the elbow hangs this fraction of the upper arm's image length outside the shoulder
ELBOW_RANGE = 0.6  # the swing saturates (smoothly) at this fraction of the upper arm's image length


@dataclass(frozen=True)
class FlatPose:
    """What one frame shows: the planned 3D hand and the whole-pixel image positions drawn for it."""

    hand: np.ndarray  # (3,) world position of the hand, exactly as planned
    hand_px: Pixel
    shoulder_px: Pixel
    elbow_px: Pixel
    glass_base: np.ndarray  # (3,) world position of the glass base
    glass_full: bool  # careful: water to the brim; not careful: coins
    glass_in_hand: bool
    movement: Movement | None  # the movement under way, if any


def _pixel(uv: np.ndarray) -> Pixel:
    return round(float(uv[0])), round(float(uv[1]))


def _shade(color: Color, factor: float) -> Color:
    b, g, r = (int(np.clip(c * factor, 0, 255)) for c in color)
    return b, g, r


def _random_color(rng: np.random.Generator, low: int, high: int) -> Color:
    b, g, r = (int(c) for c in rng.integers(low, high, 3))
    return b, g, r


class FlatSessionRenderer:
    """Frames of a planned session drawn flat, in whole pixels, with noise and JPEG (same interface as
    session.SessionRenderer)."""

    def __init__(self, plan: SessionPlan, jpeg_quality: int = 75, *, noise_sigma: float = 3.0,
                 elbow_swing: float = 0.3, seed_offset: int = 0) -> None:
        if not 0 <= jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality {jpeg_quality} is out of range; use 1-100, or 0 for no JPEG")
        if noise_sigma < 0:
            raise ValueError(f"noise_sigma {noise_sigma} is negative; use 0 (no noise) or more")
        if seed_offset < 0 or plan.seed < 0:
            raise ValueError(f"seeds must not be negative (plan seed {plan.seed}, seed_offset {seed_offset})")
        if not plan.movements:
            raise ValueError("the session plan has no movements; plan at least one trial")
        self.plan = plan
        self.jpeg_quality = jpeg_quality
        self.noise_sigma = noise_sigma
        self.elbow_swing = elbow_swing  # px the elbow moves against each px of the hand's horizontal travel
        self.seed_offset = seed_offset
        self._starts = [m.start_s for m in plan.movements]
        self._rest = plan.movements[0].controls[0].copy()  # the first reach leaves from the resting place
        cam, s, side = plan.camera, plan.subject, plan.side
        self._f = cam.focal_px
        shoulder = np.array([side * s.shoulder_half_width_m, SHOULDER_Y, SHOULDER_Z])
        uv, depth = cam.project(shoulder[None])
        self._shoulder_px = _pixel(uv[0])
        self._upper_px = self._f * s.upper_arm_m / float(depth[0])
        self._rest_u = float(cam.project(self._rest[None])[0][0, 0])
        rng = np.random.default_rng([plan.seed, seed_offset, 0xF1A7])
        self._skin, self._sleeve = s.skin_bgr, s.sleeve_bgr
        self._forearm_color = _shade(s.sleeve_bgr, 0.8)  # a rolled sleeve: one shade darker than the upper arm
        self._background = self._draw_background(rng)

    # --- where things are -------------------------------------------------------------------------------------

    def hand_at(self, t_s: float) -> tuple[np.ndarray, Movement | None]:
        """The planned hand position at `t_s` and the movement under way (None at rest)."""
        i = bisect.bisect_right(self._starts, t_s)
        if i == 0:
            return self._rest.copy(), None
        m = self.plan.movements[i - 1]
        if t_s <= m.end_s:
            return m.hand_at(t_s), m
        return m.controls[-1].copy(), None

    def pose_at(self, t_s: float) -> FlatPose:
        hand, moving = self.hand_at(t_s)
        uv, _ = self.plan.camera.project(hand[None])
        hand_px = _pixel(uv[0])
        # The elbow turns about the shoulder against the hand's horizontal travel: while the hand goes
        # right the elbow goes left, so limb segments move in opposite directions within one frame.
        su, sv = self._shoulder_px
        span = ELBOW_RANGE * self._upper_px
        travel = float(uv[0, 0]) - self._rest_u
        du = self.plan.side * ELBOW_OUT * self._upper_px - span * float(np.tanh(self.elbow_swing * travel / span))
        elbow_px = _pixel(np.array([su + du, sv + np.sqrt(self._upper_px**2 - du**2)]))
        base, full, in_hand = self._glass_at(t_s, hand)
        return FlatPose(hand, hand_px, self._shoulder_px, elbow_px, base, full, in_hand, moving)

    def _glass_at(self, t_s: float, hand: np.ndarray) -> tuple[np.ndarray, bool, bool]:
        track = self.plan.glass_track
        for t0, t1, base, full, in_hand in track:
            if t0 <= t_s < t1:
                return (hand - GRIP if in_hand else np.asarray(base)), full, in_hand
        _t0, _t1, base, full, _in_hand = track[-1] if t_s >= track[-1][1] else track[0]
        return np.asarray(base), full, False

    def _size_px(self, size_m: float, point: np.ndarray) -> int:
        _uv, depth = self.plan.camera.project(point[None])
        return max(1, round(self._f * size_m / float(depth[0])))

    def _polygon(self, points: np.ndarray) -> np.ndarray:
        uv, _ = self.plan.camera.project(points)
        return np.round(uv).astype(np.int32)

    # --- drawing ----------------------------------------------------------------------------------------------

    def _draw_background(self, rng: np.random.Generator) -> np.ndarray:
        """Everything that never moves: wall, wall shelves, door frame, table, furniture, torso, other arm."""
        img = np.empty((HEIGHT, WIDTH, 3), np.uint8)
        img[:] = _random_color(rng, 185, 225)  # a flat light wall
        board = _random_color(rng, 35, 75)
        for _ in range(int(rng.integers(2, 5))):  # long straight dark shelf boards on the wall
            v = int(rng.integers(8, HEIGHT // 2))
            u0 = int(rng.integers(0, WIDTH // 3))
            u1 = int(rng.integers(2 * WIDTH // 3, WIDTH))
            cv2.rectangle(img, (u0, v), (u1, v + int(rng.integers(3, 7))), board, -1, cv2.LINE_8)
            for u in (u0 + 6, u1 - 6):  # brackets
                cv2.line(img, (u, v), (u, v + 12), board, 2, cv2.LINE_8)
        left = rng.random() < 0.5
        door_u = int(rng.integers(10, WIDTH // 4) if left else rng.integers(3 * WIDTH // 4, WIDTH - 50))
        door_w, door_top = int(rng.integers(40, 60)), int(rng.integers(0, 20))
        table = np.array([[TABLE_X[0], TABLE_Y, TABLE_Z[0]], [TABLE_X[1], TABLE_Y, TABLE_Z[0]],
                          [TABLE_X[1], TABLE_Y, TABLE_Z[1]], [TABLE_X[0], TABLE_Y, TABLE_Z[1]]])
        table_px = self._polygon(table)
        floor_v = int(table_px[2:, 1].min())
        cv2.rectangle(img, (door_u, door_top), (door_u + door_w, floor_v), _random_color(rng, 40, 90), 5, cv2.LINE_8)
        cv2.rectangle(img, (0, floor_v), (WIDTH, HEIGHT), _random_color(rng, 60, 110), -1, cv2.LINE_8)
        # the person sits behind the table: torso and head first, the table over the hips
        s, side = self.plan.subject, self.plan.side
        half = s.shoulder_half_width_m
        (l_u, top), (r_u, _), (_, hip) = (
            _pixel(p) for p in self.plan.camera.project(
                np.array([[-half, SHOULDER_Y, SHOULDER_Z], [half, SHOULDER_Y, SHOULDER_Z],
                          [0.0, TABLE_Y - 0.05, SHOULDER_Z]]))[0])
        cv2.rectangle(img, (l_u, top), (r_u, hip), s.shirt_bgr, -1, cv2.LINE_8)
        head = np.array([0.0, SHOULDER_Y + 0.24, SHOULDER_Z])
        head_px, head_r = _pixel(self.plan.camera.project(head[None])[0][0]), self._size_px(0.085, head)
        cv2.circle(img, head_px, head_r, s.skin_bgr, -1, cv2.LINE_8)
        cv2.ellipse(img, head_px, (head_r, head_r), 0, 180, 360, _random_color(rng, 20, 70), -1, cv2.LINE_8)
        cv2.fillPoly(img, [table_px], _random_color(rng, 90, 150), cv2.LINE_8)
        for box in plan_layout(self.plan.scenario, np.random.default_rng(self.plan.seed)).boxes:
            self._box_front(img, box)
        # the other arm rests on the table, bent inwards
        other_sh = np.array([-side * half, SHOULDER_Y, SHOULDER_Z])
        other_hand = np.array([-side * 0.20, TABLE_Y + 0.03, 0.92])
        other_el = np.array([-side * (half + 0.08), TABLE_Y + 0.02, SHOULDER_Z - 0.05])
        sh, el, ha = (_pixel(p) for p in self.plan.camera.project(np.stack([other_sh, other_el, other_hand]))[0])
        cv2.line(img, sh, el, self._sleeve, self._size_px(UPPER_ARM_WIDTH_M, other_el), cv2.LINE_8)
        cv2.line(img, el, ha, self._forearm_color, self._size_px(FOREARM_WIDTH_M, other_hand), cv2.LINE_8)
        cv2.circle(img, ha, self._size_px(HAND_RADIUS_M, other_hand), self._skin, -1, cv2.LINE_8)
        return img

    def _box_front(self, img: np.ndarray, box: Box) -> None:
        """A piece of furniture as two flat polygons, its top and its front face: straight dark edges."""
        (cx, cy, cz), (sx, sy, sz) = box.center, box.size
        x0, x1, y1, z0, z1 = cx - sx / 2, cx + sx / 2, cy + sy / 2, cz - sz / 2, cz + sz / 2
        top = np.array([[x0, y1, z0], [x1, y1, z0], [x1, y1, z1], [x0, y1, z1]])
        cv2.fillPoly(img, [self._polygon(top)], _shade(box.color, 0.8), cv2.LINE_8)
        face = np.array([[x0, cy - sy / 2, z0], [x1, cy - sy / 2, z0], [x1, y1, z0], [x0, y1, z0]])
        uv, _ = self.plan.camera.project(face)
        (u0, v0), (u1, v1) = np.floor(uv.min(axis=0)).astype(int), np.ceil(uv.max(axis=0)).astype(int)
        v1 = max(v1, v0 + 2)  # a thin board is still a visible dark line
        cv2.rectangle(img, (int(u0), int(v0)), (int(u1), int(v1)), _shade(box.color, 0.55), -1, cv2.LINE_8)

    def _glass(self, img: np.ndarray, base: np.ndarray, full: bool) -> None:
        uv, _ = self.plan.camera.project(np.stack([base, base + np.array([0.0, GLASS_HEIGHT_M, 0.0])]))
        (u0, v0), (_u1, v1) = _pixel(uv[0]), _pixel(uv[1])
        half = self._size_px(GLASS_HALF_WIDTH_M, base)
        cv2.rectangle(img, (u0 - half, v1), (u0 + half, v0), (205, 175, 120) if full else (160, 165, 170), -1,
                      cv2.LINE_8)
        if not full:  # coins at the bottom
            cv2.rectangle(img, (u0 - half, v0 - max(1, (v0 - v1) // 4)), (u0 + half, v0), (50, 140, 190), -1,
                          cv2.LINE_8)
        cv2.rectangle(img, (u0 - half, v1), (u0 + half, v0), (240, 240, 240), 1, cv2.LINE_8)

    def draw(self, pose: FlatPose) -> np.ndarray:
        """The noise-free frame of one pose."""
        img = self._background.copy()
        if not pose.glass_in_hand:
            self._glass(img, pose.glass_base, pose.glass_full)
        cv2.line(img, pose.shoulder_px, pose.elbow_px, self._sleeve,
                 self._size_px(UPPER_ARM_WIDTH_M, pose.hand), cv2.LINE_8)
        cv2.line(img, pose.elbow_px, pose.hand_px, self._forearm_color,
                 self._size_px(FOREARM_WIDTH_M, pose.hand), cv2.LINE_8)
        if pose.glass_in_hand:
            self._glass(img, pose.glass_base, pose.glass_full)
        cv2.circle(img, pose.hand_px, self._size_px(HAND_RADIUS_M, pose.hand), self._skin, -1, cv2.LINE_8)
        return img

    def frame(self, t_s: float) -> np.ndarray:
        """The BGR (240, 320, 3) frame at `t_s`: drawing, fresh pixel noise, then the JPEG round trip."""
        img = self.draw(self.pose_at(t_s))
        if self.noise_sigma > 0:
            # seeded by the frame's time, so a frame is the same whenever and however often it is drawn
            rng = np.random.default_rng([self.plan.seed, self.seed_offset, round(t_s * 1e6)])
            noise = rng.standard_normal(img.shape, dtype=np.float32) * np.float32(self.noise_sigma)
            img = np.clip(img + noise, 0, 255).round().astype(np.uint8)
        if self.jpeg_quality:
            _ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
            img = cv2.imdecode(buf, cv2.IMREAD_COLOR)  # type: ignore[assignment]
        return img

    def frames(self, fps: float = 30.0) -> Iterator[tuple[float, np.ndarray]]:
        for i in range(int(self.plan.duration_s * fps)):
            t = i / fps
            yield t, self.frame(t)
