"""The benchmark's accounting (not its timings: those are measured, never asserted)."""

from __future__ import annotations

import re

from carefulness_ros.benchmark.graph import lost_samples
from carefulness_ros.benchmark.report import format_bench

PERIOD = 66_666_667


def test_lost_samples_counts_missing_periods_of_the_15_hz_series() -> None:
    stamps = [i * PERIOD for i in range(30)]
    assert lost_samples(stamps) == 0
    gapped = stamps[:10] + stamps[12:20] + stamps[23:]  # 2 + 3 samples missing
    assert lost_samples(gapped) == 5
    jittered = [s + (5_000_000 if i % 2 else -5_000_000) for i, s in enumerate(stamps)]
    assert lost_samples(jittered) == 0  # jitter is not loss


def test_the_table_shows_each_measure_with_its_target_and_the_stage_breakdown() -> None:
    results = {"latency_ms": {"median_of_runs": 27.5, "run_medians": [27.0, 27.5, 28.0], "p99_of_runs": 44.0,
                              "run_p99": [43.0, 44.0, 45.0], "labels": [30, 31, 29], "velocity_median": 21.0,
                              "segment_median": 23.0},
               "graph_ready_s": {"median": 3.5, "runs": [3.4, 3.5, 3.6]},
               "inference_ms": {"median": 0.4, "p99": 1.1}}
    table = format_bench(results)
    rows = {re.split(r"\s{2,}", line.strip())[0]: line for line in table.splitlines()[2:]}
    assert "27.5" in rows["recognition latency, median [ms]"] and "<= 35" in rows["recognition latency, median [ms]"]
    assert "27.0, 27.5, 28.0" in rows["recognition latency, median [ms]"]
    assert "21.0" in rows["of which: frame to V(t) sample [ms]"]
    assert "<= 2" in rows["classifier inference, median [ms]"]
    assert not any("live load" in r for r in rows)  # measures that were not run are not printed


def test_a_measurement_that_cannot_be_taken_is_one_line_and_exit_1(monkeypatch, capsys) -> None:
    from carefulness_ros.benchmark import transport
    from carefulness_ros.benchmark.errors import BenchError
    from carefulness_ros.cli.main import run

    def failing(**_: object) -> list:
        raise BenchError("the publishing process failed: no subscriber matched within 30 s")

    monkeypatch.setattr(transport, "measure_transport", failing)
    assert run(["bench", "--transport"]) == 1
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and "could not measure" in err and "no subscriber matched" in err


def test_the_transport_peer_refuses_wrong_arguments_with_its_usage() -> None:
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "-m", "carefulness_ros.benchmark.hop_publisher", "10", "sometimes", "1",
                             "15"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1 and "usage: python -m carefulness_ros.benchmark.hop_publisher" in result.stderr


def test_the_live_counters_cover_the_measured_window_only(monkeypatch) -> None:
    """Frames the flow node received, frames the camera published and V(t) samples are all counted over the
    same window: the totals the nodes report while the graph shuts down (since their start, warm-up
    included) must not leak into it."""
    import time

    from carefulness_ros.benchmark.graph import live_run
    from carefulness_ros.ros.launcher import Launcher

    stop = Launcher.stop

    def slow_stop(self: Launcher) -> None:  # the nodes keep reporting for a while after the window
        time.sleep(2.5)
        stop(self)

    monkeypatch.setattr(Launcher, "stop", slow_stop)
    run = live_run(6.0, model=None)
    received = run.flow_counters["optical flow:frames"]
    published = run.flow_counters["camera source:published"]
    expected = run.window_s * 30
    # the two nodes report once a second, at different moments: up to ~1 s (30 frames) apart
    assert abs(received - published) <= 45, run.flow_counters
    assert abs(published - expected) <= 45, (published, expected)
    assert abs(len(run.velocity_stamps) - run.window_s * 15) <= 8, (len(run.velocity_stamps), run.window_s)


def test_front_end_params_turn_the_default_graph_into_the_named_front_end() -> None:
    import dataclasses

    import yaml

    from carefulness_ros.benchmark.front_ends import front_end_params
    from carefulness_ros.core.front_end import FrontEndConfig, preset

    assert front_end_params("default") == {}
    params = front_end_params("paper")
    rebuilt = FrontEndConfig()
    for node, attr in (("carefulness_optical_flow", "flow"), ("carefulness_velocity", "region"),
                       ("carefulness_segmentation", "segmentation")):
        values = {name.split(".", 1)[1]: yaml.safe_load(text) for name, text in params.get(node, [])}
        rebuilt = dataclasses.replace(rebuilt, **{attr: dataclasses.replace(getattr(rebuilt, attr), **values)})
    assert rebuilt == preset("paper")
