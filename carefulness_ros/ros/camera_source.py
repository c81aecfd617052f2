"""carefulness_camera_source node: a bag played in real time (rate, loop) or the live synthetic iCub-eye stream."""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from carefulness_msgs.msg import MovementAnnotation
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from carefulness_ros.core.annotations import kind_code, label_code
from carefulness_ros.ros import qos
from carefulness_ros.ros.convert import to_time
from carefulness_ros.ros.diagnostics import StageMonitor
from carefulness_ros.ros.graph import CAMERA_TOPIC
from carefulness_ros.ros.params import declare
from carefulness_ros.ros.spin import StartupError, main_for
from carefulness_ros.synth.scene import SCENARIOS

MAX_CATCH_UP_FRAMES = 15  # a stall longer than this (half a second at 30 fps) skips frames instead
# The next synthetic session (its plan and its rendered scene) is built this long before it starts, on a
# thread of its own: built on the timer, it stalled the stream for about 150 ms at every session change.
PREPARE_AHEAD_S = 10.0


class CameraSourceNode(Node):
    """Publishes camera/image_raw (or .../compressed), camera/camera_info and ground_truth/movements."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("carefulness_camera_source", **kwargs)
        self._source = declare(self, "source", "synthetic", "What to publish: synthetic (the iCub-eye stream) "
                               "or bag", choices=("synthetic", "bag"))
        self._fps = declare(self, "fps", 30.0, "Synthetic camera rate [Hz]", low=1.0, high=120.0)
        scenario = declare(self, "scenario", "shelves", "Synthetic scenario", choices=SCENARIOS)
        seed = declare(self, "seed", 0, "Seed of the synthetic subjects and sessions", low=0, high=2**31 - 1)
        self._compressed = declare(self, "compressed", False, "Publish JPEG CompressedImage on "
                                   "camera/image_raw/compressed instead of raw Image")
        bag = declare(self, "bag", "", "Bag to play when source is bag")
        self._rate = declare(self, "rate", 1.0, "Playback rate of the bag (1 = real time)", low=0.05, high=20.0)
        self._loop = declare(self, "loop", False, "Start the bag again at its end")
        self._restamp = declare(self, "restamp", True, "Stamp bag frames with the current time (keeps the "
                                "original spacing), so latency at subscribers is meaningful")
        self._frame_id = declare(self, "frame_id", "camera_optical_frame", "frame_id of the images")
        self._image_pub = (self.create_publisher(CompressedImage, qos.camera_topic(self, "compressed"), qos.CAMERA_OUT)
                           if self._compressed else self.create_publisher(Image, CAMERA_TOPIC, qos.CAMERA_OUT))
        self._info_pub = self.create_publisher(CameraInfo, "camera/camera_info", qos.CAMERA_OUT)
        self._gt_pub = self.create_publisher(MovementAnnotation, "ground_truth/movements", qos.LABELS)
        self._published = 0
        self._caught_up = 0  # synthetic frames rendered late because the timer missed their period
        self._behind = 0  # synthetic frames skipped after a stall longer than MAX_CATCH_UP_FRAMES
        self._frame_index = 0
        self._monitor = StageMonitor(self, "camera source", lambda: {
            "published": self._published, "late_rendered": self._caught_up, "dropped_behind": self._behind})
        if self._source == "synthetic":
            self._start_synthetic(scenario, int(seed))
        else:
            self._start_bag(Path(bag))

    # synthetic ---------------------------------------------------------------------------------------
    def _start_synthetic(self, scenario: str, seed: int) -> None:
        from carefulness_ros.synth.session import SessionRenderer, plan_session, scenario_sessions

        self._session_index = 0
        self._plan_factory = lambda i: plan_session(scenario, scenario_sessions(scenario, i + 1, seed)[i].subject,
                                                    seed * 1000 + i)
        self._renderer_type = SessionRenderer
        self._last_grid_ns: int | None = None  # the timer period the last frame belongs to
        self._preparer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="next_session")
        self._next_session: Future[Any] | None = None
        self._new_session(self.get_clock().now().nanoseconds, self._build_session(0))
        self._timer = self.create_timer(1.0 / self._fps, self._tick_synthetic)

    def _build_session(self, index: int) -> Any:
        """The renderer of session `index` (its plan and its scene): about 100 ms of work."""
        return self._renderer_type(self._plan_factory(index), jpeg_quality=0)

    def _new_session(self, t0_ns: int, renderer: Any) -> None:
        self._renderer = renderer
        plan = renderer.plan
        self._t0_ns = t0_ns
        self._pending = sorted(plan.movements, key=lambda m: m.end_s)
        self._info = plan.camera.camera_info()
        self.get_logger().info(f"synthetic {plan.scenario} session of subject {plan.subject.subject_id}, "
                               f"{plan.duration_s:.0f} s, {len(plan.transports)} transports")

    def _tick_synthetic(self) -> None:
        """One frame per timer period, captured on the timer's grid; periods the timer missed are rendered late.

        rclpy's timer skips the periods it could not keep under load; a camera does not. Every frame is
        captured at its grid time and stamped when its rendering would have been complete had it started on
        time, so the stream stays regular (the 15 Hz series loses no sample) and any lateness of this process
        counts as latency downstream rather than disappearing. A stall longer than MAX_CATCH_UP_FRAMES skips
        frames (counted as dropped_behind).
        """
        t0 = time.perf_counter()
        period = self._timer.timer_period_ns
        now = self.get_clock().now().nanoseconds
        until_next = self._timer.time_until_next_call()
        grid = now if until_next is None else now + until_next - period
        if self._last_grid_ns is not None:
            missed = round((grid - self._last_grid_ns) / period) - 1
            if missed > MAX_CATCH_UP_FRAMES:
                self._behind += missed
                self._monitor.warn("behind", f"the synthetic camera was stalled for {missed} frame periods; "
                                   "those frames are skipped (count in /diagnostics as dropped_behind)")
            else:
                for i in range(1, missed + 1):
                    self._caught_up += 1
                    self._render(self._last_grid_ns + i * period, period)
        self._render(grid, period)
        self._last_grid_ns = grid
        self._monitor.processed(time.perf_counter() - t0)

    def _render(self, grid_ns: int, period_ns: int) -> None:
        """Render and publish the frame captured at `grid_ns`."""
        remaining_s = self._renderer.plan.duration_s - (grid_ns - self._t0_ns) / 1e9
        if remaining_s <= PREPARE_AHEAD_S and self._next_session is None:
            self._next_session = self._preparer.submit(self._build_session, self._session_index + 1)
        if remaining_s <= 0:
            self._session_index += 1
            pending, self._next_session = self._next_session, None
            # ready long before, as a rule (a session shorter than PREPARE_AHEAD_S waits for it here)
            self._new_session(grid_ns, pending.result() if pending else self._build_session(self._session_index))
        t_s = (grid_ns - self._t0_ns) / 1e9
        started = time.perf_counter_ns()
        frame = self._renderer.frame(t_s)
        # stamped when the frame is complete, as a camera stamps at capture: rendering is not pipeline latency
        # (capped at half a period so stamps keep their order even if one frame renders slowly)
        stamp = grid_ns + min(time.perf_counter_ns() - started, period_ns // 2)
        self._publish_bgr(frame, stamp)
        while self._pending and self._pending[0].end_s <= t_s:
            m = self._pending.pop(0)
            self._publish_annotation(m.kind, m.label, self._t0_ns + round(m.start_s * 1e9),
                                     self._t0_ns + round(m.end_s * 1e9), self._renderer.plan.subject.subject_id,
                                     self._renderer.plan.scenario)

    def _publish_annotation(self, kind: str, label: str, start_ns: int, end_ns: int, subject: str,
                            scenario: str) -> None:
        msg = MovementAnnotation(kind=kind_code(kind), label=label_code(label), subject_id=subject,
                                 scenario=scenario)
        msg.header.stamp = to_time(end_ns)
        msg.start, msg.end = to_time(start_ns), to_time(end_ns)
        self._gt_pub.publish(msg)

    def _publish_bgr(self, bgr: np.ndarray, stamp: int) -> None:
        if self._compressed:
            _ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 90])
            msg: Any = CompressedImage(format="jpeg")
            msg.data = buf.tobytes()
        else:
            h, w = bgr.shape[:2]
            msg = Image(height=h, width=w, encoding="bgr8", step=w * 3)
            msg.data = bgr.tobytes()
        msg.header.stamp = to_time(stamp)
        msg.header.frame_id = self._frame_id
        self._image_pub.publish(msg)
        self._published += 1
        if self._frame_index % max(1, round(self._fps)) == 0:
            self._publish_info(stamp, bgr.shape[1], bgr.shape[0], self._info.get("k"))
        self._frame_index += 1

    def _publish_info(self, stamp: int, width: int, height: int, k: Any) -> None:
        info = CameraInfo(width=width, height=height, distortion_model="plumb_bob")
        if k is not None:
            info.k = [float(x) for x in k]
        info.header.stamp = to_time(stamp)
        info.header.frame_id = self._frame_id
        self._info_pub.publish(info)

    # bag ---------------------------------------------------------------------------------------------
    def _start_bag(self, path: Path) -> None:
        from carefulness_ros.io.bags import ReadReport, choose_image_topic, iter_frames, open_reader, read_annotations
        from carefulness_ros.io.errors import BagError

        if not str(path) or str(path) == ".":
            raise StartupError("source is bag but no bag parameter was given; pass -p bag:=PATH")
        try:
            reader = open_reader(path)
            topic, _ = choose_image_topic(reader, path, None)
            self._annotations = read_annotations(reader)
        except BagError as err:
            raise StartupError(str(err)) from err
        self._bag_reader, self._bag_topic, self._bag_path = reader, topic, path
        self._iter_factory = lambda: iter_frames(reader, topic, ReadReport(path))
        self._frames = self._iter_factory()
        self._bag_origin: int | None = None
        self._wall_origin = self.get_clock().now().nanoseconds
        self._shift = 0
        self._next: Any = None
        self._info = {"k": None}
        self._gt_sent = 0
        self.create_timer(0.002, self._tick_bag)
        self.get_logger().info(f"playing {path} ({topic}) at {self._rate}x{' in a loop' if self._loop else ''}")

    def _tick_bag(self) -> None:
        now = self.get_clock().now().nanoseconds
        while True:
            if self._next is None:
                self._next = next(self._frames, None)
                if self._next is None:
                    if not self._loop:
                        self.get_logger().info(f"end of {self._bag_path} after {self._published} frames",
                                               once=True)
                        return
                    self._frames = self._iter_factory()
                    self._bag_origin = None
                    self._gt_sent = 0
                    continue
            frame = self._next
            if self._bag_origin is None:
                self._bag_origin, self._wall_origin = frame.stamp_ns, now
            due = self._wall_origin + round((frame.stamp_ns - self._bag_origin) / self._rate)
            if due > now:
                return
            self._next = None
            stamp = due if self._restamp else frame.stamp_ns
            self._publish_bag_frame(frame.msg, stamp)
            self._send_due_annotations(frame.stamp_ns, stamp - frame.stamp_ns)

    def _send_due_annotations(self, bag_ns: int, offset: int) -> None:
        while self._gt_sent < len(self._annotations) and self._annotations[self._gt_sent].end_ns <= bag_ns:
            a = self._annotations[self._gt_sent]
            self._publish_annotation(a.kind, a.label, a.start_ns + offset, a.end_ns + offset, a.subject, a.scenario)
            self._gt_sent += 1

    def _publish_bag_frame(self, m: Any, stamp: int) -> None:
        if hasattr(m, "format"):
            if not self._compressed:  # raw output requested: decode once here
                bgr = cv2.imdecode(np.frombuffer(m.data, np.uint8), cv2.IMREAD_COLOR)
                if bgr is None:
                    self._monitor.warn("decode", "a compressed bag frame does not decode; skipped")
                    return
                self._publish_bgr(bgr, stamp)
                return
            msg: Any = CompressedImage(format=m.format)
            msg.data = m.data.tobytes()
        else:
            if self._compressed:
                from carefulness_ros.io.images import image_to_gray
                self._publish_bgr(cv2.cvtColor(image_to_gray(m), cv2.COLOR_GRAY2BGR), stamp)
                return
            msg = Image(height=m.height, width=m.width, encoding=m.encoding, is_bigendian=m.is_bigendian,
                        step=m.step)
            msg.data = m.data.tobytes()
        msg.header.stamp = to_time(stamp)
        msg.header.frame_id = self._frame_id
        self._image_pub.publish(msg)
        self._published += 1

    def close(self) -> None:
        preparer = getattr(self, "_preparer", None)
        if preparer is not None:
            preparer.shutdown(wait=True, cancel_futures=True)
        reader = getattr(self, "_bag_reader", None)
        if reader is not None:
            reader.close()


main = main_for(CameraSourceNode)

if __name__ == "__main__":
    main()
