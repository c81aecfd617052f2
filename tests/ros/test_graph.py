"""The multi-process graph: same labels as offline evaluation, restart after kill -9, clean SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from carefulness_msgs.msg import CarefulnessLabel, TangentialVelocity

from carefulness_ros.io.images import time_ns
from carefulness_ros.ros import qos
from carefulness_ros.ros.graph import CAMERA_SOURCE, CLASSIFIER, OPTICAL_FLOW
from carefulness_ros.ros.launcher import ALL_NODES, GraphOptions, Launcher
from tests.conftest import cli
from tests.ros.harness import ros

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_through_ros_gives_the_labels_of_offline_evaluation(
        offline_and_through_ros: tuple[dict[str, Any], dict[str, Any]]) -> None:
    a, b = offline_and_through_ros
    assert a["classifier_invocations"] >= 4  # transports and some reaches/returns passed segmentation
    key = [(s["start_s"], s["end_s"], s["label"]) for s in a["segments"]]
    assert [(s["start_s"], s["end_s"], s["label"]) for s in b["segments"]] == key
    for x, y in zip(a["segments"], b["segments"], strict=True):
        assert x["p_careful"] == pytest.approx(y["p_careful"], abs=1e-4)
    stamps = [s["end_s"] for s in b["segments"]]
    assert stamps == sorted(stamps)
    assert b["recognition_time_ms"]["median"] > 0


def _graph(random_model: Path, nodes=ALL_NODES) -> Launcher:
    lines: list[str] = []
    launcher = Launcher(GraphOptions(nodes=nodes, node_params={CLASSIFIER: [("model", str(random_model))],
                                                               CAMERA_SOURCE: [("seed", "3")]}),
                        log=lines.append)
    launcher.lines = lines  # type: ignore[attr-defined]
    return launcher


@pytest.mark.parametrize("victim", [OPTICAL_FLOW, "carefulness_segmentation", CLASSIFIER])
def test_a_killed_node_is_restarted_and_labels_resume(random_model: Path, victim: str) -> None:
    launcher = _graph(random_model)
    with ros() as h:
        labels = h.collect(CarefulnessLabel, "carefulness/labels", qos.LABELS, wait=False)
        velocity = h.collect(TangentialVelocity, "carefulness/velocity", qos.STAGE, wait=False)
        launcher.start()
        try:
            assert h.spin_until(lambda: len(labels) >= 1, 40.0), "\n".join(launcher.lines)  # type: ignore[attr-defined]
            proc = next(p for p in launcher.processes if p.name == victim)
            old_pid = proc.process.pid
            killed_at = time.time_ns()
            os.kill(old_pid, signal.SIGKILL)
            assert h.spin_until(lambda: proc.process.pid != old_pid and proc.restarts == 1, 5.0)
            before = len(velocity)
            assert h.spin_until(lambda: len(velocity) > before + 15, 8.0)  # the 15 Hz series is back
            first_after = len(labels)
            assert h.spin_until(lambda: len(labels) > first_after, 30.0), "no label after the restart"
            for m in labels[first_after:]:  # the interrupted movement is dropped, never merged with the next
                assert not (time_ns(m.segment_start) < killed_at < time_ns(m.segment_end))
        finally:
            launcher.stop()
    assert all(p.process.poll() is not None for p in launcher.processes)


def test_sigterm_stops_every_process_cleanly_within_3_s(random_model: Path, tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "carefulness_ros.cli", "run", "--source", "synthetic",
                             "--model", str(random_model)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=os.environ.copy())
    with ros() as h:
        labels = h.collect(CarefulnessLabel, "carefulness/labels", qos.LABELS, wait=False)
        assert h.spin_until(lambda: h.probe.count_publishers("/carefulness/labels") >= 1, 30.0)
        assert h.spin_until(lambda: len(labels) >= 1, 40.0)
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    assert len(children) == len(ALL_NODES)
    started = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=10)
    assert time.monotonic() - started < 3.0
    assert proc.returncode == 0, out
    assert "terminate called" not in out and "Traceback" not in out, out
    for pid in children:
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text()


def test_a_node_that_cannot_start_stops_the_graph_with_a_reason(tmp_path: Path) -> None:
    result = cli("run", "--model", str(tmp_path / "nope"), "--duration", "20", timeout=60)
    assert result.returncode == 1
    assert "nope.json is missing" in result.stdout + result.stderr
    assert "carefulness_classifier could not start" in result.stdout + result.stderr


def test_a_node_that_cannot_start_stops_the_graph_however_slowly_it_failed(tmp_path: Path, monkeypatch) -> None:
    """The classifier imports torch before it finds the model missing: on a slow machine that takes longer
    than the launcher's startup window, and the node must still not be restarted over and over."""
    from carefulness_ros.ros import launcher as launcher_module

    monkeypatch.setattr(launcher_module, "STARTUP_WINDOW_S", 0.0)  # every exit is "late"
    lines: list[str] = []
    graph = Launcher(GraphOptions(nodes=(CLASSIFIER,), node_params={CLASSIFIER: [("model", str(tmp_path / "nope"))]}),
                     log=lines.append)
    graph.start()
    try:
        deadline = time.monotonic() + 60
        while not graph.failed and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        graph.stop()
    assert graph.failed == "carefulness_classifier could not start (exit status 78; its message is above)", lines
    assert graph.processes[0].restarts == 0
    assert any("nope.json is missing" in line for line in lines), lines


def test_nodes_do_not_outlive_a_killed_launcher(random_model: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "carefulness_ros.cli", "run", "--model", str(random_model)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=os.environ.copy())
    deadline = time.monotonic() + 30
    children: list[str] = []
    while len(children) < 4 and time.monotonic() < deadline:
        children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
        time.sleep(0.1)  # polling the process table with a deadline
    assert len(children) == 4
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 5
    while any(Path(f"/proc/{pid}").exists() for pid in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(Path(f"/proc/{pid}").exists() for pid in children)
