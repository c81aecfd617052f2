"""Each node in-process through real DDS: message in, stage, message out; bad input counted, not fatal."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from carefulness_msgs.msg import CarefulnessLabel, FlowField, MotionSegment, TangentialVelocity
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy
from sensor_msgs.msg import CompressedImage, Image

from carefulness_ros.ros import qos
from carefulness_ros.ros.classifier import ClassifierNode
from carefulness_ros.ros.convert import to_time
from carefulness_ros.ros.optical_flow import OpticalFlowNode
from carefulness_ros.ros.segmentation import SegmentationNode
from carefulness_ros.ros.spin import StartupError
from carefulness_ros.ros.velocity import VelocityNode
from tests.core.test_change_gate import patch_stream
from tests.core.test_flow import translated_stream
from tests.ros.harness import ros

NS = 1_000_000_000
pytestmark = pytest.mark.ros


def image_msg(stamp_ns: int, gray: np.ndarray) -> Image:
    msg = Image(height=gray.shape[0], width=gray.shape[1], encoding="mono8", step=gray.shape[1])
    msg.header.stamp = to_time(stamp_ns)
    msg.data = gray.tobytes()
    return msg


def prime(h, pub, node) -> None:
    """Best-effort DDS drops the first samples after matching: send a warm-up frame until one arrives."""
    warmup = image_msg(0, np.zeros((240, 320), np.uint8))
    for _ in range(100):
        pub.publish(warmup)
        if h.spin_until(lambda: node._counters["frames"] >= 1, 0.1):
            return
    raise AssertionError("the camera link never delivered a frame")


def moving_patch(speed: float, seconds: float):
    """(stamp, gray frame) of a textured patch sliding right over a still scene after 0.3 s of rest."""
    return ((stamp, frame) for stamp, _, frame in patch_stream([(speed, 0.0)], seconds, still_s=0.3))


def feed(h, pub, node, frames, offset_ns: int = 10 * NS) -> None:
    """Publish frames one at a time, each once the stage has taken the previous (the newest would win)."""
    for stamp, frame in frames:
        done = node._stage.counters.frames
        pub.publish(image_msg(stamp + offset_ns, frame))
        assert h.spin_until(lambda d=done: node._stage.counters.frames > d, 5.0)


def test_optical_flow_node_publishes_flow_at_15_hz_in_px_per_s() -> None:
    with ros() as h:
        node = h.add(OpticalFlowNode(context=h.context))
        flows = h.collect(FlowField, "carefulness/flow", qos.STAGE)
        pub = h.publisher(Image, "camera/image_raw", qos.CAMERA_OUT)
        prime(h, pub, node)
        # a textured patch sliding right at 45 px/s over a still scene, after a gap: no pair with the warm-up
        feed(h, pub, node, moving_patch(45.0, 1.5))
        # 45 frames at 30 fps: 23 kept at 15 Hz, the first only starts a pair
        assert h.spin_until(lambda: len(flows) == 22, 5.0), len(flows)
        f = flows[-1]
        assert (f.width, f.height) == (320, 240)
        assert f.dt == pytest.approx(1 / 15, rel=1e-3)
        assert f.encoding == "16FC2" and len(f.data) == 240 * 320 * 2 * 2  # half floats: 307 kB
        field = np.frombuffer(f.data, "<f2").reshape(240, 320, 2).astype(np.float32)
        moving = np.hypot(field[..., 0], field[..., 1]) > 10.0
        assert 0.02 < moving.mean() < 0.3  # the patch and its surroundings; the still scene's flow is gated off
        assert np.median(field[moving, 0]) == pytest.approx(45.0, rel=0.15)
        assert node._counters["dropped_superseded"] == 0


def test_the_camera_subscription_keeps_the_newest_frame_unless_told_to_hold_more() -> None:
    """Live, the camera link holds one frame (the newest wins); through-ROS evaluation asks for 10."""
    with ros() as h:
        live = h.add(OpticalFlowNode(context=h.context))
        held = h.add(OpticalFlowNode(context=h.context, namespace="held",
                                     parameter_overrides=[Parameter("camera_queue_depth", Parameter.Type.INTEGER,
                                                                    10)]))
        for node, depth in ((live, 1), (held, 10)):  # (the graph API reports no depth: the node's own objects)
            camera = {s.topic_name: (s.qos_profile.depth, s.qos_profile.reliability) for s in node.subscriptions
                      if "camera" in s.topic_name}
            assert camera == {node.resolve_topic_name("camera/image_raw"): (depth, qos.CAMERA_IN.reliability)}


def _camera(node) -> dict[str, tuple[type, ReliabilityPolicy]]:
    return {s.topic_name: (s.msg_type, s.qos_profile.reliability) for s in node.subscriptions
            if "image" in s.topic_name}


def test_the_camera_is_a_base_topic_and_a_transport_raw_by_default() -> None:
    """image_transport's convention: remap the base topic; compressed images are on <base>/compressed. Nothing
    else is subscribed, so a camera driver does not encode JPEG for nobody."""
    with ros(["test", "--ros-args", "-r", "camera/image_raw:=/head/image"]) as h:
        raw = h.add(OpticalFlowNode(context=h.context))
        compressed = h.add(OpticalFlowNode(context=h.context, namespace="c", parameter_overrides=[
            Parameter("image_transport", value="compressed"), Parameter("camera_reliability", value="reliable")]))
        former = h.add(OpticalFlowNode(context=h.context, namespace="f", parameter_overrides=[
            Parameter("image_transport", value="auto")]))  # the former "both" is read as raw, with a warning
        assert _camera(raw) == _camera(former) == {"/head/image": (Image, ReliabilityPolicy.BEST_EFFORT)}
        assert _camera(compressed) == {"/head/image/compressed": (CompressedImage, ReliabilityPolicy.RELIABLE)}
        # a driver that publishes reliably: a reliable camera subscription gets its frames
        pub = h.publisher(CompressedImage, "/head/image/compressed", qos.STAGE)
        msg = CompressedImage(format="jpeg")
        msg.data = cv2.imencode(".jpg", np.zeros((240, 320), np.uint8))[1].tobytes()
        for i in range(3):  # one at a time: the link holds only the newest
            msg.header.stamp = to_time(NS + i * NS // 15)
            pub.publish(msg)
            assert h.spin_until(lambda n=i + 1: compressed._counters["frames"] == n, 5.0)
        assert raw._counters["frames"] == former._counters["frames"] == 0


def test_a_camera_on_the_other_transport_is_pointed_out(monkeypatch: pytest.MonkeyPatch) -> None:
    from carefulness_ros.ros import optical_flow

    monkeypatch.setattr(optical_flow, "TRANSPORT_HINT_S", 0.1)
    with ros() as h:
        node = h.add(OpticalFlowNode(context=h.context))
        warned: list[str] = []
        node._monitor.warn = lambda key, text, period_s=5.0: warned.append(text)
        h.probe.create_publisher(CompressedImage, "camera/image_raw/compressed", qos.CAMERA_OUT)
        assert h.spin_until(lambda: bool(warned), 5.0)
        assert warned[0] == ("no camera images: nothing publishes /camera/image_raw, but /camera/image_raw/compressed "
                             "has a publisher; set image_transport: compressed")


def test_start_up_parameters_are_read_only() -> None:
    """`ros2 param set` on a parameter read only at start-up is refused instead of reporting a change it never
    makes; the stages' other parameters still take effect while the node runs."""
    with ros() as h:
        flow = h.add(OpticalFlowNode(context=h.context))
        segmentation = h.add(SegmentationNode(context=h.context))
        for node, name, value in ((flow, "image_transport", "compressed"), (flow, "camera_reliability", "reliable"),
                                  (flow, "camera_queue_depth", 5), (flow, "frame_id", "x"),
                                  (flow, "flow.feature_rate_hz", 10.0), (segmentation, "flow.feature_rate_hz", 10.0)):
            result = node.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful and result.reason == f"Trying to set a read-only parameter: {name}."
        assert flow.set_parameters([Parameter("flow.method", value="dis")])[0].successful
        assert flow._stage.config.method == "dis"


def test_the_period_of_v_t_follows_the_feature_rate() -> None:
    """One value: the segmentation node's period of V(t) is 1 / flow.feature_rate_hz, which it reads as the optical
    flow node does; V(t) arriving at another rate is pointed out."""
    with ros() as h:
        default = h.add(SegmentationNode(context=h.context))
        assert default._stage.config.sample_period_s == 1.0 / 15.0  # bit for bit the offline default
        assert not default.has_parameter("segmentation.sample_period_s")
        node = h.add(SegmentationNode(context=h.context, namespace="ten", parameter_overrides=[
            Parameter("flow.feature_rate_hz", value=10.0)]))
        assert node._stage.config.sample_period_s == 0.1
        warned: list[str] = []
        node._monitor.warn = lambda key, text, period_s=5.0: warned.append(text)
        out = h.collect(MotionSegment, "ten/carefulness/segments", qos.STAGE)
        pub = h.publisher(TangentialVelocity, "ten/carefulness/velocity", qos.STAGE)
        h.publish_speeds(pub, [0.0] * 5 + [30.0] * 20 + [0.0] * 3)  # at 15 Hz
        assert h.spin_until(lambda: len(out) == 1)
        assert out[0].sample_period == pytest.approx(0.1)
        assert warned and warned[0].startswith("V(t) arrives every 67 ms, but flow.feature_rate_hz here is 10 Hz")


def test_a_stalled_flow_worker_loses_no_kept_frame_until_its_queue_is_full() -> None:
    import threading

    from carefulness_ros.ros.optical_flow import PENDING_FRAMES

    assert PENDING_FRAMES >= 3  # a burst of 3 kept frames after an upstream stall was measured
    with ros() as h:
        node = h.add(OpticalFlowNode(context=h.context))
        release, taken, processed = threading.Event(), threading.Event(), []

        def slow_process(stage, msg) -> None:  # the first frame stalls the worker until released
            processed.append(msg.header.stamp.nanosec)
            taken.set()
            release.wait(5.0)

        node._process = slow_process
        # all kept: one taken by the worker, PENDING_FRAMES waiting, and one more
        frames = [image_msg(NS + i * NS // 15, np.zeros((240, 320), np.uint8)) for i in range(PENDING_FRAMES + 2)]
        node._on_image(frames[0])
        assert taken.wait(5.0)
        for msg in frames[1:-1]:
            node._on_image(msg)
        assert node._counters["dropped_superseded"] == 0  # a full queue has lost nothing yet
        node._on_image(frames[-1])
        assert node._counters["dropped_superseded"] == 1  # the last one pushed out the oldest waiting
        release.set()
        assert h.spin_until(lambda: len(processed) == PENDING_FRAMES + 1, 5.0), processed
        assert processed == [f.header.stamp.nanosec for f in (frames[0], *frames[2:])]


def test_optical_flow_node_counts_malformed_images_and_keeps_running() -> None:
    with ros() as h:
        node = h.add(OpticalFlowNode(context=h.context))
        diagnostics = h.collect(DiagnosticArray, "/diagnostics", qos.STAGE)
        pub = h.publisher(Image, "camera/image_raw", qos.CAMERA_OUT)
        prime(h, pub, node)
        bad = Image(height=240, width=320, encoding="mono8", step=320)
        bad.data = b"\0" * 1000  # far shorter than step x height
        bad.header.stamp = to_time(2 * NS)
        pub.publish(bad)
        assert h.spin_until(lambda: node._counters["invalid_images"] == 1, 5.0)
        unsupported = image_msg(4 * NS, np.zeros((240, 320), np.uint8))
        unsupported.encoding = "32FC1"
        pub.publish(unsupported)
        assert h.spin_until(lambda: node._counters["invalid_images"] == 2, 5.0)
        def warned() -> bool:
            return any(s.level == DiagnosticStatus.WARN for d in diagnostics for s in d.status)

        assert h.spin_until(warned, 5.0)
        flows = h.collect(FlowField, "carefulness/flow", qos.STAGE)
        feed(h, pub, node, translated_stream(30.0, 15.0, 0.3))
        assert h.spin_until(lambda: len(flows) >= 4, 5.0), len(flows)


def test_the_optical_flow_worker_outlives_an_unexpected_error() -> None:
    with ros() as h:
        node = h.add(OpticalFlowNode(context=h.context))
        flows = h.collect(FlowField, "carefulness/flow", qos.STAGE)
        pub = h.publisher(Image, "camera/image_raw", qos.CAMERA_OUT)
        prime(h, pub, node)
        stage, calls = node._stage, []
        real_update = stage.update

        def failing_once(stamp, gray):
            calls.append(stamp)
            if len(calls) == 1:
                raise RuntimeError("injected")
            return real_update(stamp, gray)

        stage.update = failing_once
        feed(h, pub, node, translated_stream(30.0, 30.0, 0.5))
        assert node._counters["errors"] == 1
        assert h.spin_until(lambda: len(flows) >= 5, 5.0), len(flows)


def test_velocity_node_measures_a_moving_patch() -> None:
    with ros() as h:
        node = h.add(VelocityNode(context=h.context))
        out = h.collect(TangentialVelocity, "carefulness/velocity", qos.STAGE)
        pub = h.publisher(FlowField, "carefulness/flow", qos.STAGE)
        field = np.zeros((240, 320, 2), np.float32)
        field[80:160, 100:200] = (30.0, 40.0)
        # a float32 field from a third-party publisher, then the half floats optical_flow sends
        msg = FlowField(dt=1 / 15, width=320, height=240, encoding="32FC2")
        msg.header.stamp = to_time(NS)
        msg.data = field.tobytes()
        pub.publish(msg)
        broken = FlowField(dt=1 / 15, width=320, height=240, encoding="16FC2")
        broken.data = b"\0" * 10
        pub.publish(broken)
        half = FlowField(dt=1 / 15, width=320, height=240, encoding="16FC2")
        half.header.stamp = to_time(NS + 66_666_667)
        half.data = field.astype(np.float16).tobytes()
        pub.publish(half)
        assert h.spin_until(lambda: len(out) >= 2)
        for sample in out:
            assert sample.speed == pytest.approx(50.0, rel=1e-3)
            assert sample.speed_all == sample.speed  # one blob: every blob is the followed region
            assert sample.moving_fraction == pytest.approx(80 * 100 / (240 * 320))
        assert (out[0].header.stamp.sec, out[0].header.stamp.nanosec) == (1, 0)
        assert node._counters["invalid_flows"] == 1


def test_debug_outputs_show_the_flow_and_the_moving_region_when_subscribed() -> None:
    with ros() as h:
        flow_node = h.add(OpticalFlowNode(context=h.context))
        h.add(VelocityNode(context=h.context))
        flow_images = h.collect(Image, "carefulness/debug/flow_image", qos.DEBUG)
        masks = h.collect(Image, "carefulness/debug/moving_region", qos.DEBUG)
        pub = h.publisher(Image, "camera/image_raw", qos.CAMERA_OUT)
        prime(h, pub, flow_node)
        feed(h, pub, flow_node, moving_patch(45.0, 1.0))
        assert h.spin_until(lambda: len(flow_images) >= 3 and len(masks) >= 3, 5.0), (len(flow_images), len(masks))
        mask = np.frombuffer(masks[-1].data, np.uint8).reshape(240, 320)
        assert masks[-1].encoding == "mono8" and set(np.unique(mask)) <= {0, 255}
        assert 0.03 < (mask == 255).mean() < 0.3  # the 60x60 patch moves, the scene around it does not
        assert mask[90:150, :].mean() > 4 * mask[160:, :].mean()  # and it is where the patch is
        colour = np.frombuffer(flow_images[-1].data, np.uint8).reshape(240, 320, 3)
        assert flow_images[-1].encoding == "bgr8"
        brightest = colour.max(axis=2)
        assert brightest[mask == 255].mean() > 20 > 4 * brightest[mask == 0].mean()  # 45 px/s shows, the rest dark


def test_segmentation_node_emits_movements_when_they_end() -> None:
    with ros() as h:
        h.add(SegmentationNode(context=h.context))
        out = h.collect(MotionSegment, "carefulness/segments", qos.STAGE)
        pub = h.publisher(TangentialVelocity, "carefulness/velocity", qos.STAGE)
        speeds = [0.0] * 5 + [30.0] * 20 + [0.0] * 3 + [25.0] * 5 + [0.0] * 3  # one long, one short
        h.publish_speeds(pub, speeds)
        assert h.spin_until(lambda: len(out) >= 1)
        h.spin_until(lambda: False, 0.3)
        assert len(out) == 1
        seg = out[0]
        assert len(seg.speed) == 21 and seg.sequence == 1  # 20 above tau and one sample of lead-in before them
        assert (seg.header.stamp.sec * NS + seg.header.stamp.nanosec) == 25 * NS // 15
        assert seg.start.sec * NS + seg.start.nanosec == 4 * NS // 15


def test_classifier_node_labels_a_segment_with_the_ending_stamp(random_model: Path) -> None:
    with ros(["test", "--ros-args", "-p", f"model:={random_model}"]) as h:
        node = h.add(ClassifierNode(context=h.context))
        out = h.collect(CarefulnessLabel, "carefulness/labels", qos.LABELS)
        pub = h.publisher(MotionSegment, "carefulness/segments", qos.STAGE)
        seg = MotionSegment(sample_period=1 / 15, speed=list(np.linspace(10, 80, 30)), asymmetry=0.9, sequence=4)
        seg.header.stamp = to_time(7 * NS + 5)
        seg.start, seg.end = to_time(5 * NS), to_time(7 * NS)
        pub.publish(seg)
        assert h.spin_until(lambda: len(out) == 1)
        label = out[0]
        assert (label.header.stamp.sec, label.header.stamp.nanosec) == (7, 5)
        assert label.label in (CarefulnessLabel.CAREFUL, CarefulnessLabel.NOT_CAREFUL)
        assert 0.0 <= label.p_careful <= 1.0 and label.sequence == 4
        assert label.duration == pytest.approx(2.0)
        assert label.model_hash == node._classifier.short_hash and label.model_name == "untrained"


def test_the_classifier_node_labels_with_the_persons_baseline_and_starts_it_over_when_told(
        random_baseline_model: Path) -> None:
    from std_msgs.msg import Empty

    from carefulness_ros.ml.infer import CarefulnessClassifier

    with ros(["test", "--ros-args", "-p", f"model:={random_baseline_model}"]) as h:
        h.add(ClassifierNode(context=h.context))
        out = h.collect(CarefulnessLabel, "carefulness/labels", qos.LABELS)
        pub = h.publisher(MotionSegment, "carefulness/segments", qos.STAGE)
        reset = h.publisher(Empty, "carefulness/reset_baseline", qos.LABELS)
        speeds = [float(v) for v in np.linspace(10, 80, 30)]

        def send(k: int) -> None:
            seg = MotionSegment(sample_period=1 / 15, speed=speeds, asymmetry=0.9, sequence=k)
            seg.start, seg.end = to_time((5 * k + 1) * NS), to_time((5 * k + 3) * NS)
            seg.header.stamp = seg.end
            pub.publish(seg)
            assert h.spin_until(lambda: len(out) == k + 1)

        for k in range(3):
            send(k)
        prior = CarefulnessClassifier(random_baseline_model).predict(np.array(speeds, np.float32)).p_careful
        first, later = out[0].p_careful, out[2].p_careful
        assert first == pytest.approx(prior, abs=1e-4)  # nothing seen yet: the model's prior
        assert abs(later - prior) > 1e-3  # the two movements before it moved its baseline
        reset.publish(Empty())
        h.spin_until(lambda: False, 0.3)
        send(3)
        assert out[3].p_careful == pytest.approx(prior, abs=1e-4)  # started over


def test_classifier_node_refuses_to_start_without_a_model(tmp_path: Path) -> None:
    with ros(["test", "--ros-args", "-p", f"model:={tmp_path / 'missing'}"]) as h, \
            pytest.raises(StartupError, match=r"missing\.json is missing"):
        ClassifierNode(context=h.context)


def test_invalid_parameters_are_refused_with_the_reason() -> None:
    with ros() as h:
        node = h.add(SegmentationNode(context=h.context))
        result = node.set_parameters([Parameter("segmentation.min_duration_s", Parameter.Type.DOUBLE, -1.0)])[0]
        assert not result.successful
        assert "min_duration_s" in result.reason or "range" in result.reason
        assert node._stage.config.min_duration_s == 1.0
        ok = node.set_parameters([Parameter("segmentation.tau", Parameter.Type.DOUBLE, 8.0)])[0]
        assert ok.successful and node._stage.config.tau == 8.0
        flow = h.add(VelocityNode(context=h.context))
        refused = flow.set_parameters([Parameter("region.release_threshold", Parameter.Type.DOUBLE, 50.0)])[0]
        assert not refused.successful and "release_threshold" in refused.reason


def test_parameters_are_declared_with_descriptions_and_ranges() -> None:
    with ros() as h:
        node = h.add(SegmentationNode(context=h.context))
        d = node.describe_parameter("segmentation.tau")
        assert "tau" in d.description and d.type == ParameterType.PARAMETER_DOUBLE
        assert d.floating_point_range[0].from_value == 0.0


def test_parameters_load_from_a_ros2_yaml_file(tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("carefulness_segmentation:\n  ros__parameters:\n    segmentation.tau: 9.5\n"
                      "    segmentation.end_hold_samples: 2\n")
    with ros(["test", "--ros-args", "--params-file", str(params)]) as h:
        node = h.add(SegmentationNode(context=h.context))
        assert node._stage.config.tau == 9.5
        assert node._stage.config.end_hold_samples == 2


def test_topics_are_relative_so_namespaces_and_remaps_work() -> None:
    with ros(["test", "--ros-args", "-r", "__ns:=/robot1", "-r", "carefulness/segments:=moves"]) as h:
        node = h.add(SegmentationNode(context=h.context))
        names = {p.topic_name for p in node.publishers}
        assert "/robot1/moves" in names


def test_behaviour_example_turns_gentle_after_a_careful_label() -> None:
    from std_msgs.msg import String

    from carefulness_ros.ros.behaviour_example import GENTLE, NORMAL, BehaviourExample

    with ros() as h:
        node = h.add(BehaviourExample(context=h.context))
        profiles = h.collect(String, "behaviour/handling_profile", qos.LABELS)
        pub = h.publisher(CarefulnessLabel, "carefulness/labels", qos.LABELS)
        pub.publish(CarefulnessLabel(label=CarefulnessLabel.CAREFUL, p_careful=0.55))  # not confident enough
        pub.publish(CarefulnessLabel(label=CarefulnessLabel.CAREFUL, p_careful=0.9))
        assert h.spin_until(lambda: node.profile == GENTLE)
        pub.publish(CarefulnessLabel(label=CarefulnessLabel.NOT_CAREFUL, p_careful=0.1))
        assert h.spin_until(lambda: node.profile == NORMAL)
        assert h.spin_until(lambda: any('"gentle"' in p.data for p in profiles))


def test_recorder_writes_the_pipeline_topics_to_mcap(tmp_path: Path) -> None:
    from carefulness_ros.io.bags import open_reader
    from carefulness_ros.ros.replay import Recorder

    out = tmp_path / "rec"
    with ros() as h:
        recorder = h.add(Recorder(out, ["carefulness/labels"], context=h.context))
        pub = h.probe.create_publisher(CarefulnessLabel, "carefulness/labels", qos.LABELS)
        assert h.spin_until(lambda: pub.get_subscription_count() >= 1, 10.0)
        for i in range(5):
            pub.publish(CarefulnessLabel(label=CarefulnessLabel.CAREFUL, p_careful=0.1 * i, sequence=i))
        assert h.spin_until(lambda: recorder.counts.get("/carefulness/labels", 0) == 5, 10.0)
    reader = open_reader(out)
    try:
        conn = [c for c in reader.connections if c.topic == "/carefulness/labels"]
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conn)]
    finally:
        reader.close()
    assert [m.sequence for m in msgs] == [0, 1, 2, 3, 4]


def test_camera_source_plays_a_bag_with_its_ground_truth(short_bag: Path) -> None:
    from carefulness_msgs.msg import MovementAnnotation

    from carefulness_ros.ros.camera_source import CameraSourceNode

    args = ["test", "--ros-args", "-p", "source:=bag", "-p", f"bag:={short_bag}", "-p", "rate:=8.0"]
    with ros(args) as h:
        images = h.collect(Image, "camera/image_raw", qos.CAMERA_IN, wait=False)
        truth = h.collect(MovementAnnotation, "ground_truth/movements", qos.LABELS, wait=False)
        h.add(CameraSourceNode(context=h.context))
        assert h.spin_until(lambda: len(truth) >= 6, 30.0)  # two trials at 8x real time
        assert len(images) > 10
        stamps = [stamp_ns_of(m) for m in images]
        assert stamps == sorted(stamps)
        assert {m.kind for m in truth} >= {MovementAnnotation.KIND_TRANSPORT, MovementAnnotation.KIND_REACH}


def test_camera_source_streams_the_synthetic_eye_live() -> None:
    from carefulness_ros.ros.camera_source import CameraSourceNode

    with ros(["test", "--ros-args", "-p", "fps:=30.0"]) as h:
        images = h.collect(Image, "camera/image_raw", qos.CAMERA_IN, wait=False)
        h.add(CameraSourceNode(context=h.context))
        assert h.spin_until(lambda: len(images) >= 10, 10.0)
        m = images[-1]
        assert (m.width, m.height, m.encoding) == (320, 240, "bgr8") and len(m.data) == 320 * 240 * 3


def test_the_synthetic_camera_renders_frames_its_timer_missed_and_skips_after_a_stall() -> None:
    """A loaded machine delays the timer; the 30 fps stream must stay regular or 15 Hz samples are lost."""
    import time

    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from carefulness_ros.ros.camera_source import MAX_CATCH_UP_FRAMES, CameraSourceNode

    deep = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
    with ros(["test", "--ros-args", "-p", "fps:=30.0"]) as h:
        images = h.collect(Image, "camera/image_raw", deep, wait=False)
        node = h.add(CameraSourceNode(context=h.context))
        assert h.spin_until(lambda: len(images) >= 10, 10.0)
        time.sleep(0.2)  # the executor is not spun: six timer periods pass without a callback
        before = len(images)
        assert h.spin_until(lambda: len(images) >= before + 12, 5.0)
        assert node._caught_up >= 5 and node._behind == 0
        gaps = np.diff([stamp_ns_of(m) for m in images]) / (NS / 30)
        assert gaps.min() > 0.5 and gaps.max() < 1.5, gaps  # every frame period has its frame
        time.sleep((MAX_CATCH_UP_FRAMES + 10) / 30)  # a stall longer than catching up is worth
        caught_up = node._caught_up
        h.spin_until(lambda: False, 0.3)
        assert node._behind >= MAX_CATCH_UP_FRAMES + 5 and node._caught_up == caught_up


def test_the_synthetic_camera_builds_its_next_session_off_the_timer() -> None:
    """Building a session's scene takes ~150 ms; on the timer thread it stalled the stream at every change."""
    import dataclasses
    import threading

    from carefulness_ros.ros.camera_source import CameraSourceNode

    with ros(["test", "--ros-args", "-p", "fps:=30.0"]) as h:
        images = h.collect(Image, "camera/image_raw", qos.CAMERA_IN, wait=False)
        node = h.add(CameraSourceNode(context=h.context))
        assert h.spin_until(lambda: len(images) >= 3, 10.0)
        built_on: list[str] = []
        build = node._build_session

        def recording_build(index: int):
            built_on.append(threading.current_thread().name)
            return build(index)

        node._build_session = recording_build
        elapsed_s = (node.get_clock().now().nanoseconds - node._t0_ns) / NS
        plan = node._renderer.plan
        node._renderer.plan = dataclasses.replace(plan, duration_s=elapsed_s + 1.0)  # ends in a second
        assert h.spin_until(lambda: node._session_index == 1, 10.0)
        count = len(images)
        assert h.spin_until(lambda: len(images) >= count + 5, 5.0)  # the new session streams
        assert node._renderer.plan is not plan and len(built_on) == 1
        assert built_on[0].startswith("next_session") and built_on[0] != threading.current_thread().name


def stamp_ns_of(msg) -> int:
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def test_a_burst_of_frames_is_absorbed_keeping_the_newest() -> None:
    with ros() as h:
        node = h.add(OpticalFlowNode(context=h.context))
        pub = h.publisher(Image, "camera/image_raw", qos.CAMERA_OUT)
        prime(h, pub, node)
        frame = np.zeros((240, 320), np.uint8)
        for i in range(40):  # a burst: 40 frames without giving the node time
            pub.publish(image_msg(20 * NS + i * NS // 15, frame))
        h.spin_until(lambda: False, 0.5)
        assert node._counters["frames"] <= 1 + 40
        assert not node._pending  # at most PENDING_FRAMES are ever held, and they have been taken
        # every frame received was decimated, processed or counted as superseded: none vanished
        assert node._counters["dropped_superseded"] + node._stage.counters.frames == node._counters["frames"]
        before = node._stage.counters.frames
        pub.publish(image_msg(30 * NS, frame))  # the node still works after the burst
        assert h.spin_until(lambda: node._stage.counters.frames > before, 5.0)


def test_velocity_node_counts_non_finite_flow_and_reads_it_as_rest() -> None:
    with ros() as h:
        node = h.add(VelocityNode(context=h.context))
        out = h.collect(TangentialVelocity, "carefulness/velocity", qos.STAGE)
        pub = h.publisher(FlowField, "carefulness/flow", qos.STAGE)
        field = np.full((240, 320, 2), np.nan, np.float16)
        msg = FlowField(dt=1 / 15, width=320, height=240, encoding="16FC2")
        msg.data = field.tobytes()
        pub.publish(msg)
        assert h.spin_until(lambda: len(out) == 1)
        assert out[0].speed == pytest.approx(1 / 15) and node._stage.counters.non_finite_flows == 1
