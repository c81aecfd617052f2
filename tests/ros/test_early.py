"""Provisional labels through the nodes: timing, cancellations, restarts, parity with offline, subscribers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from carefulness_msgs.msg import CarefulnessLabel, TangentialVelocity
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter

from carefulness_ros.core.early import early_events, early_labels
from carefulness_ros.io.images import stamp_ns, time_ns
from carefulness_ros.ros import qos
from carefulness_ros.ros.classifier import ClassifierNode
from carefulness_ros.ros.convert import to_time
from carefulness_ros.ros.echo import LabelEcho, ReceivedLabel, known_before_end_s
from carefulness_ros.ros.segmentation import SegmentationNode
from tests.ros.harness import ros

NS = 1_000_000_000
T0 = 30 * NS + 4321
pytestmark = pytest.mark.ros


def session() -> tuple[np.ndarray, np.ndarray]:
    """A 2 s movement that is kept, one that a 2 s gap aborts after 0.8 s, then rest."""
    rng = np.random.default_rng(7)
    first = list(20 + 40 * np.sin(np.linspace(0.1, 3.0, 30)) + rng.uniform(0, 3, 30))
    speeds = [0.0] * 5 + first + [0.0] * 5 + list(rng.uniform(15, 50, 12))
    stamps = [T0 + round(i * NS / 15) for i in range(len(speeds))]
    after = stamps[-1] + 2 * NS
    stamps += [after + round(i * NS / 15) for i in range(4)]
    speeds += [0.0] * 4
    return np.asarray(stamps, np.int64), np.asarray(speeds, np.float32)


def velocity_msg(stamp: int, speed: float) -> TangentialVelocity:
    msg = TangentialVelocity(speed=float(speed), dt=1 / 15)
    msg.header.stamp = to_time(stamp)
    return msg


def linked(h, segmentation: SegmentationNode, classifier: ClassifierNode) -> None:
    """Wait until the open-segment link is matched from both sides (else the first prefixes are lost)."""
    subs = [s for s in classifier.subscriptions if s.topic_name.endswith("carefulness/open_segment")]
    assert h.spin_until(lambda: segmentation._open_pub.get_subscription_count() >= 1
                        and all(s.get_publisher_count() >= 1 for s in subs))


def feed(h, pub, node: SegmentationNode, stamps: np.ndarray, speeds: np.ndarray) -> None:
    for stamp, speed in zip(stamps.tolist(), speeds.tolist(), strict=True):
        done = node._stage.counters.samples
        pub.publish(velocity_msg(stamp, speed))
        assert h.spin_until(lambda d=done: node._stage.counters.samples > d, 5.0)


def test_the_graph_labels_the_movement_under_way_and_cancels_the_aborted_one(random_model: Path) -> None:
    from carefulness_ros.ml.infer import CarefulnessClassifier

    stamps, speeds = session()
    with ros(["test", "--ros-args", "-p", f"model:={random_model}"]) as h:
        segmentation = h.add(SegmentationNode(context=h.context))
        classifier = h.add(ClassifierNode(context=h.context))
        early = h.collect(CarefulnessLabel, "carefulness/early_labels", qos.LABELS)
        final = h.collect(CarefulnessLabel, "carefulness/labels", qos.LABELS)
        pub = h.publisher(TangentialVelocity, "carefulness/velocity", qos.STAGE)
        linked(h, segmentation, classifier)
        feed(h, pub, segmentation, stamps, speeds)
        assert h.spin_until(lambda: len(early) >= 11 and len(final) >= 1), (len(early), len(final))
        h.spin_until(lambda: False, 0.3)  # nothing more may come

    assert len(final) == 1 and final[0].status == CarefulnessLabel.FINAL
    # each movement starts one sample before its crossing of tau (segmentation.onset_lead_samples, default 1)
    assert final[0].elapsed == pytest.approx(31 / 15, abs=1e-3)
    first_start, second_start = int(stamps[4]), int(stamps[39])
    provisional = [m for m in early if m.status == CarefulnessLabel.PROVISIONAL]
    # sample k of a movement is k/15 s in: the first label at 0.533 s (k=8), then every 200 ms (3 samples)
    assert [(time_ns(m.segment_start), round(m.elapsed * 15)) for m in provisional] == \
        [(first_start, k) for k in (8, 11, 14, 17, 20, 23, 26, 29)] + [(second_start, k) for k in (8, 11)]
    for m in provisional:
        assert stamp_ns(m.header) == time_ns(m.segment_end)
        assert (stamp_ns(m.header) - time_ns(m.segment_start)) / NS == pytest.approx(m.elapsed, abs=1e-6)
        assert m.label in (CarefulnessLabel.CAREFUL, CarefulnessLabel.NOT_CAREFUL) and m.sequence == 0
        assert m.model_name == "untrained"
    [cancel] = [m for m in early if m.status == CarefulnessLabel.CANCELLED]
    assert early[-1] is cancel and time_ns(cancel.segment_start) == second_start
    assert stamp_ns(cancel.header) == int(stamps[-4])  # the first sample after the gap showed the abort

    # parity: offline evaluation runs the same stages over the same samples and the same model
    model = CarefulnessClassifier(random_model)

    def predict(v: np.ndarray) -> tuple[str, float]:
        prediction = model.predict(v)
        return prediction.label, prediction.p_careful

    offline = early_labels(early_events(stamps, speeds), predict)
    live = [(time_ns(m.segment_start), stamp_ns(m.header), m.status == CarefulnessLabel.CANCELLED,
             "C" if m.label == CarefulnessLabel.CAREFUL else "NC" if m.label else None) for m in early]
    assert live == [(x.start_ns, x.stamp_ns, x.cancelled, x.label) for x in offline]
    assert [m.p_careful for m in early] == pytest.approx([x.p_careful for x in offline], abs=1e-5)


def test_a_restarted_segmentation_node_ends_the_series_it_left_open(random_model: Path) -> None:
    stamps, speeds = session()
    with ros(["test", "--ros-args", "-p", f"model:={random_model}"]) as h:
        segmentation = h.add(SegmentationNode(context=h.context))
        classifier = h.add(ClassifierNode(context=h.context))
        early = h.collect(CarefulnessLabel, "carefulness/early_labels", qos.LABELS)
        pub = h.publisher(TangentialVelocity, "carefulness/velocity", qos.STAGE)
        linked(h, segmentation, classifier)
        feed(h, pub, segmentation, stamps[:5 + 15], speeds[:5 + 15])  # 1 s into the first movement
        assert h.spin_until(lambda: len(early) == 3)  # 0.53, 0.73, 0.93 s
        h.executor.remove_node(segmentation)
        segmentation.destroy_node()  # "killed"; its successor knows nothing of the open movement
        successor = h.add(SegmentationNode(context=h.context))
        linked(h, successor, classifier)
        assert h.spin_until(lambda: pub.get_subscription_count() >= 1)
        feed(h, pub, successor, stamps[5 + 15: 5 + 16], speeds[5 + 15: 5 + 16])
        assert h.spin_until(lambda: len(early) == 4)
    cancel = early[-1]
    assert cancel.status == CarefulnessLabel.CANCELLED and time_ns(cancel.segment_start) == int(stamps[4])
    assert cancel.elapsed == pytest.approx(16 / 15, abs=1e-3)  # from the lead-in sample to the last one seen


def test_changing_the_segmentation_parameters_mid_movement_cancels_its_series(random_model: Path) -> None:
    stamps, speeds = session()
    with ros(["test", "--ros-args", "-p", f"model:={random_model}"]) as h:
        segmentation = h.add(SegmentationNode(context=h.context))
        classifier = h.add(ClassifierNode(context=h.context))
        early = h.collect(CarefulnessLabel, "carefulness/early_labels", qos.LABELS)
        pub = h.publisher(TangentialVelocity, "carefulness/velocity", qos.STAGE)
        linked(h, segmentation, classifier)
        feed(h, pub, segmentation, stamps[:15], speeds[:15])
        assert h.spin_until(lambda: len(early) == 1)
        assert segmentation.set_parameters([Parameter("segmentation.tau", Parameter.Type.DOUBLE, 6.0)])[0].successful
        feed(h, pub, segmentation, stamps[15:16], speeds[15:16])
        assert h.spin_until(lambda: len(early) == 2)
    assert early[-1].status == CarefulnessLabel.CANCELLED and time_ns(early[-1].segment_start) == int(stamps[4])


def test_early_timing_parameters_are_declared_with_descriptions_and_ranges() -> None:
    with ros(["test", "--ros-args", "-p", "early.period_s:=0.4", "-p", "early.min_elapsed_s:=1.0"]) as h:
        node = h.add(SegmentationNode(context=h.context))
        assert node._early.config.period_s == 0.4 and node._early.config.min_elapsed_s == 1.0
        d = node.describe_parameter("early.period_s")
        assert "provisional" in d.description and d.type == ParameterType.PARAMETER_DOUBLE
        assert d.floating_point_range[0].from_value > 0.0
        assert "first provisional" in node.describe_parameter("early.min_elapsed_s").description
        refused = node.set_parameters([Parameter("early.period_s", Parameter.Type.DOUBLE, 0.0)])[0]
        assert not refused.successful and "period_s" in refused.reason
        assert node._early.config.period_s == 0.4


def early_msg(start_ns: int, elapsed_s: float, status: int, label: int = 0, p: float = 0.5) -> CarefulnessLabel:
    msg = CarefulnessLabel(status=status, label=label, p_careful=p, elapsed=elapsed_s)
    msg.segment_start = to_time(start_ns)
    msg.header.stamp = msg.segment_end = to_time(start_ns + round(elapsed_s * NS))
    return msg


def test_behaviour_example_turns_gentle_on_a_confident_provisional_label_and_back_if_cancelled() -> None:
    from carefulness_ros.ros.behaviour_example import GENTLE, NORMAL, BehaviourExample

    c, nc = CarefulnessLabel.CAREFUL, CarefulnessLabel.NOT_CAREFUL
    with ros() as h:
        node = h.add(BehaviourExample(context=h.context))
        early = h.publisher(CarefulnessLabel, "carefulness/early_labels", qos.LABELS)
        final = h.publisher(CarefulnessLabel, "carefulness/labels", qos.LABELS)
        early.publish(early_msg(5 * NS, 0.53, CarefulnessLabel.PROVISIONAL, c, 0.7))  # below min_early_confidence
        early.publish(early_msg(5 * NS, 0.73, CarefulnessLabel.PROVISIONAL, nc, 0.05))  # NC: waits for the final
        early.publish(early_msg(5 * NS, 0.93, CarefulnessLabel.PROVISIONAL, c, 0.9))
        assert h.spin_until(lambda: node.profile == GENTLE)
        early.publish(early_msg(4 * NS, 1.0, CarefulnessLabel.CANCELLED))  # another movement's cancellation
        early.publish(early_msg(5 * NS, 1.2, CarefulnessLabel.CANCELLED))
        assert h.spin_until(lambda: node.profile == NORMAL)
        early.publish(early_msg(9 * NS, 0.53, CarefulnessLabel.PROVISIONAL, c, 0.95))
        assert h.spin_until(lambda: node.profile == GENTLE)
        done = early_msg(9 * NS, 1.6, CarefulnessLabel.FINAL, c, 0.9)
        final.publish(done)
        early.publish(early_msg(9 * NS, 1.6, CarefulnessLabel.CANCELLED))  # cannot undo a final decision
        h.spin_until(lambda: False, 0.3)
        assert node.profile == GENTLE


def test_echo_prints_provisional_and_cancelled_labels() -> None:
    lines: list[str] = []
    with ros() as h:
        node = h.add(LabelEcho(printer=lines.append, context=h.context))
        pub = h.publisher(CarefulnessLabel, "carefulness/early_labels", qos.LABELS)
        pub.publish(early_msg(5 * NS, 0.5333, CarefulnessLabel.PROVISIONAL, CarefulnessLabel.CAREFUL, 0.81))
        pub.publish(early_msg(5 * NS, 0.8, CarefulnessLabel.CANCELLED))
        assert h.spin_until(lambda: len(lines) == 2)
    assert "careful" in lines[0] and "provisional" in lines[0] and "0.53 s into" in lines[0] and "0.81" in lines[0]
    assert "cancelled" in lines[1] and "0.80 s" in lines[1]
    assert [r.status for r in node.received] == ["provisional", "cancelled"]


def received(end_s: float, label: str) -> ReceivedLabel:
    return ReceivedLabel(0, round(end_s * NS), label, 0.5, end_s, 1.0, 0, "provisional", end_s)


def test_the_demo_knows_a_movement_from_the_provisional_label_that_stayed() -> None:
    final = ReceivedLabel(0, 2 * NS, "C", 0.9, 2.0, 20.0, 0)
    series = [received(0.53, "NC"), received(0.73, "C"), received(0.93, "NC"), received(1.13, "C"),
              received(1.33, "C")]
    assert known_before_end_s(final, series) == pytest.approx(2.0 - 1.13)
    assert known_before_end_s(final, series[:3]) == 0.0  # the last provisional label was wrong: known at the end
    assert known_before_end_s(final, []) == 0.0


@pytest.mark.slow
def test_through_ros_gives_the_provisional_labels_of_offline_evaluation(
        offline_and_through_ros: tuple[dict[str, Any], dict[str, Any]]) -> None:
    results, live = offline_and_through_ros
    a, b = results["provisional"], live["provisional"]
    assert sum(x["status"] == "provisional" for x in a) >= 10
    key = [(x["start_s"], x["elapsed_s"], x["status"], x["label"]) for x in a]
    assert [(x["start_s"], x["elapsed_s"], x["status"], x["label"]) for x in b] == key
    assert [x["p_careful"] for x in b] == pytest.approx([x["p_careful"] for x in a], abs=1e-4)
    finals = {s["start_s"] for s in live["segments"]}
    last: dict[float, str] = {}
    for x in b:
        assert last.get(x["start_s"]) != "cancelled"  # nothing after a series' end
        last[x["start_s"]] = x["status"]
    for start, status in last.items():
        assert (start in finals) != (status == "cancelled"), start  # ended by its final label or cancelled
