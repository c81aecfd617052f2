"""The paper's metrics on hand-made cases with known answers, and the JSON schema."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.evaluation import Confusion, median_mad
from carefulness_ros.core.matching import match
from carefulness_ros.eval.results import LabelledSegment, build_results, score_bag
from carefulness_ros.eval.table import format_table
from tests.conftest import cli

S = 1_000_000_000


def test_confusion_scores_with_nc_positive() -> None:
    c = Confusion(c_c=2, c_nc=8, nc_c=1, nc_nc=9)  # rows truth
    scores = c.scores("NC")
    assert scores["accuracy"] == pytest.approx(11 / 20)
    assert scores["precision"] == pytest.approx(9 / 17)
    assert scores["recall"] == pytest.approx(9 / 10)
    assert scores["f1"] == pytest.approx(2 * (9 / 17) * 0.9 / ((9 / 17) + 0.9))
    assert c.as_dict() == {"C": {"C": 2, "NC": 8}, "NC": {"C": 1, "NC": 9}}


def test_paper_simple_table_numbers_are_consistent() -> None:
    # 96.25 % recall, 50.33 % precision -> F1 66.09 % (the paper's Simple Table result)
    p, r = 0.5033, 0.9625
    assert 2 * p * r / (p + r) == pytest.approx(0.6609, abs=5e-4)


def test_a_transport_is_detected_by_the_segment_covering_half_of_it() -> None:
    t = Annotation(10 * S, 12 * S, "transport", "C")
    def spans(*bounds: tuple[int, int]) -> list[Annotation]:
        return [Annotation(a, b, "other", "") for a, b in bounds]

    assert match(spans((int(10.9 * S), 13 * S)), [t]).transport_to_segment == {0: 0}
    assert match(spans((int(11.1 * S), 13 * S)), [t]).transport_to_segment == {}
    two = match(spans((10 * S, int(10.8 * S)), (int(10.9 * S), 12 * S)), [t])
    assert two.transport_to_segment == {0: 1} and two.segment_to_transport == [None, 0]


def test_median_mad() -> None:
    assert median_mad([1.0, 2.0, 3.0, 4.0, 100.0]) == (3.0, 1.0)
    assert median_mad([]) == (None, None)


def _case() -> dict:
    truth = [Annotation(i * 10 * S, (i * 10 + 2) * S, "transport", lab, f"s{i % 2}", "shelves")
             for i, lab in enumerate(["C", "C", "NC", "NC", "NC"])]
    truth.append(Annotation(60 * S, 61 * S, "reach", "", "s0", "shelves"))
    speeds = np.array([1, 5, 3], np.float32)
    predicted = ["C", "NC", "NC", "NC", "C"]
    segments = [LabelledSegment("b", i * 10 * S, (i * 10 + 2) * S, lab, 0.5, 10.0 + i, speeds)
                for i, lab in enumerate(predicted)]
    segments.append(LabelledSegment("b", 60 * S, int(61.5 * S), "NC", 0.2, 20.0, speeds))  # an "other" movement
    return build_results([score_bag(segments, truth, 0)], annotated=True)


def test_known_confusion_matrix_end_to_end() -> None:
    r = _case()
    assert r["transports"] == {"total": 5, "detected": 5}
    assert r["classifier_invocations"] == 6
    assert r["classification"]["confusion"] == {"C": {"C": 1, "NC": 1}, "NC": {"C": 1, "NC": 2}}
    assert r["classification"]["accuracy"] == pytest.approx(0.6)
    assert r["other_movements"] == {"detected": 1, "nc_fraction": 1.0}
    assert r["recognition_time_ms"]["median"] == pytest.approx(12.5)
    assert set(r["per_subject"]) == {"s0", "s1"}
    assert r["per_subject"]["s0"]["transports"]["total"] == 3
    assert "all" in format_table(r)


def test_the_table_prints_the_calibration_error_and_the_early_recognition() -> None:
    r = _case()
    r["early_recognition"]["by_fraction_seen"]["0.5"] = {"n": 5, "accuracy": 0.6, "of_final": 1.0}
    table = format_table(r)
    assert f"expected calibration error {r['calibration']['ece']:.3f} over 5 transports" in table
    assert "50% 60.0% (1.00)" in table and "0.5 s -" in table  # a time nobody reached stays a dash
    r["early_recognition"]["by_fraction_seen"]["0.5"] = {"n": 5, "accuracy": 0.2, "of_final": None}
    assert "50% 20.0%  75%" in format_table(r)  # no ratio when every final label was wrong


def test_json_schema_fields(tmp_path: Path) -> None:
    r = _case()
    for key in ("transports.total", "transports.detected", "classification.accuracy", "classification.f1",
                "classification.precision", "classification.recall", "classification.confusion",
                "other_movements.detected", "other_movements.nc_fraction", "recognition_time_ms.median",
                "recognition_time_ms.mad"):
        node = r
        for part in key.split("."):
            node = node[part]
    seg = r["segments"][0]
    assert set(seg) >= {"start_s", "end_s", "label", "p_careful", "matched"}
    json.dumps(r)  # serialisable


def test_evaluate_cli_writes_json_and_report(short_bag: Path, tmp_path: Path, random_model: Path) -> None:
    out, report = tmp_path / "r.json", tmp_path / "report"
    result = cli("evaluate", str(short_bag), "--model", str(random_model), "--json", str(out), "--report",
                 str(report))
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert data["schema"] == "carefulness_ros.evaluation/1" and data["partial"] is False
    assert data["transports"]["total"] == 4
    assert data["transports"]["detected"] >= 3
    assert (report / "report.md").is_file()
    assert (report / "confusion_all.png").stat().st_size > 1000
    assert (report / "timeline_0.png").stat().st_size > 1000
    assert "detected" in result.stdout


def test_ctrl_c_reports_what_was_computed(short_bag: Path, tmp_path: Path, random_model: Path) -> None:
    import os
    import shutil
    import signal
    import subprocess
    import sys
    import time

    cache = tmp_path / "cache"
    second = tmp_path / "second"
    shutil.copytree(short_bag, second)
    os.utime(second / "metadata.yaml")  # a different cache key: the second bag is computed afresh
    out = tmp_path / "r.json"
    proc = subprocess.Popen([sys.executable, "-m", "carefulness_ros.cli", "evaluate", str(short_bag), str(second),
                             "--model", str(random_model), "--json", str(out), "--workers", "1"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "CAREFULNESS_CACHE": str(cache)},
                            # background jobs of a script inherit SIGINT ignored: give the child Ctrl-C back
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # noqa: PLW1509
    deadline = time.monotonic() + 120
    while not [p for p in cache.glob("*.npz") if ".tmp." not in p.name] and time.monotonic() < deadline \
            and proc.poll() is None:
        time.sleep(0.05)  # waiting for the first bag's result to land, with a deadline
    # the cache file is written before the bag's segments are cut from its series (milliseconds); the second
    # bag's flow then takes seconds: interrupt inside it, not inside the first bag's last step
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "interrupted" in stderr and "Traceback" not in stderr
    report = json.loads(out.read_text())
    assert report["partial"] is True
    assert report["transports"]["total"] == 4  # the first bag's results were kept


def test_dis_flow_picks_the_shipped_dis_model_unless_one_is_given(short_bag: Path, tmp_path: Path,
                                                                   random_model: Path) -> None:
    out = tmp_path / "dis.json"
    result = cli("evaluate", str(short_bag), "--flow-method", "dis", "--json", str(out))
    assert result.returncode == 0, result.stderr
    assert json.loads(out.read_text())["model"]["name"] == "carefulness_bilstm_dis"
    assert "warning" not in result.stderr  # model and flow agree
    mismatched = cli("evaluate", str(short_bag), "--flow-method", "dis", "--model", str(random_model),
                     "--json", str(out))
    assert mismatched.returncode == 0 and "flow.method farneback (model) vs dis (this run)" in mismatched.stderr
