"""The launcher's graph: node names, former names in parameter files, one process with a duration."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from carefulness_ros.ros.graph import NODES, PIPELINE
from carefulness_ros.ros.launcher import GraphOptions, Launcher, live_graph
from tests.ros.harness import ros

OLD = """# written for the nodes' former names
segmentation:
  ros__parameters: {segmentation.tau: 7.5}
/**/velocity:
  ros__parameters:
    region.magnitude_threshold: 8.0
"""


def test_nodes_are_named_as_whose_they_are_and_former_names_still_work() -> None:
    assert all(name.startswith("carefulness_") for name in NODES)
    options = GraphOptions(nodes=("optical_flow", "carefulness_classifier"),
                           node_params={"optical_flow": [("flow.method", "dis")],
                                        "carefulness_optical_flow": [("image_transport", "raw")]})
    assert options.nodes == ("carefulness_optical_flow", "carefulness_classifier")
    assert options.node_params == {"carefulness_optical_flow": [("flow.method", "dis"), ("image_transport", "raw")]}
    with pytest.raises(ValueError, match="'optical_flw' is not a node of the graph"):
        GraphOptions(nodes=("optical_flw",))


def test_the_live_graph_refuses_an_option_outside_its_choices() -> None:
    assert live_graph().nodes == PIPELINE
    with pytest.raises(ValueError, match="image_transport 'auto' is not one of raw, compressed"):
        live_graph(image_transport="auto")
    with pytest.raises(ValueError, match="source bag needs a bag"):
        live_graph(source="bag")


def test_the_launcher_gives_every_node_a_copy_with_the_current_names_and_warns_once(tmp_path: Path) -> None:
    old = tmp_path / "old.yaml"
    old.write_text(OLD)
    lines: list[str] = []
    launcher = Launcher(GraphOptions(params_file=str(old)), log=lines.append)
    warnings = [line for line in lines if "former names" in line]
    assert warnings == [f"[launcher] warning: {old} addresses nodes by their former names; read segmentation as "
                        "carefulness_segmentation, velocity as carefulness_velocity (rename the entries to silence "
                        "this warning)"]
    files = {p.argv[p.argv.index("--params-file") + 1] for p in launcher.processes}
    assert len(files) == 1 and launcher.options.params_file in files
    copy = Path(files.pop())
    assert copy.read_text() == OLD.replace("\nsegmentation:", "\ncarefulness_segmentation:").replace(
        "/**/velocity:", "/**/carefulness_velocity:")
    launcher.stop()  # never started: stopping still removes the copy
    assert not copy.exists()
    current = tmp_path / "current.yaml"
    current.write_text("carefulness_velocity:\n  ros__parameters: {region.magnitude_threshold: 8.0}\n")
    lines.clear()
    untouched = Launcher(GraphOptions(params_file=str(current)), log=lines.append)
    assert lines == [] and untouched.options.params_file == str(current)


def test_a_node_started_by_hand_reads_former_names_with_one_warning(tmp_path: Path) -> None:
    """What `ros2 run carefulness_ros carefulness-segmentation --ros-args --params-file old.yaml` does, and what
    `ros2 param set` on a start-up parameter gets."""
    old = tmp_path / "old.yaml"
    old.write_text(OLD)
    proc = subprocess.Popen([sys.executable, "-m", "carefulness_ros.ros.segmentation", "--ros-args", "--params-file",
                             str(old)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "RCUTILS_COLORIZED_OUTPUT": "0"})
    try:
        with ros() as h:
            client = AsyncParameterClient(h.probe, "carefulness_segmentation")
            assert client.wait_for_services(timeout_sec=30.0), "the node did not come up"
            future = client.get_parameters(["segmentation.tau"])
            assert h.spin_until(future.done, 10.0)
            assert future.result().values[0].double_value == 7.5
            future = client.set_parameters([Parameter("flow.feature_rate_hz", value=10.0)])
            assert h.spin_until(future.done, 10.0)
            refused = future.result().results[0]
            assert not refused.successful and "read-only" in refused.reason
    finally:
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0, out
    warnings = [line for line in out.splitlines() if "former names" in line]
    assert len(warnings) == 1 and "[WARN]" in warnings[0], out
    assert "read segmentation as carefulness_segmentation, velocity as carefulness_velocity" in warnings[0]


def test_a_single_process_graph_stops_after_its_duration() -> None:
    script = ("import sys; from carefulness_ros.ros.launcher import GraphOptions, run_single_process; "
              "sys.exit(run_single_process(GraphOptions(nodes=('carefulness_velocity', 'carefulness_segmentation')), "
              "duration=1.0))")
    started = time.monotonic()
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    took = time.monotonic() - started
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr and "terminate called" not in result.stderr, result.stderr
    assert 1.0 <= took < 30.0
