"""--params FILE for run, demo, evaluate, train and bench: one file, read as the nodes read it, recorded in the
model card, compared with the model's."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from carefulness_ros.core.front_end import FrontEndConfig, preset, to_record
from tests.conftest import cli
from tests.io.foreign_bags import camera_stream, movement_spans, moving_pattern, write_rosbags

TOPIC = "/camera/image_raw"
# each pattern movement lasts 1.5 s: with this file no segment is long enough to count
NO_SEGMENTS = "segmentation:\n  ros__parameters:\n    segmentation.min_duration_s: 2.0\n"


def _command(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, list[str]]:
    """Exit status, stdout and the lines of stderr of one `carefulness` command run in this process."""
    from carefulness_ros.cli.main import run

    status = run(list(argv))
    out, err = capsys.readouterr()
    return status, out, [line for line in err.splitlines() if line.strip()]


def _file(tmp_path: Path, text: str, name: str = "params.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def pattern_bags(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[Path, Path]]:
    """Three 6 s bags of two 1.5 s movements each (C then NC), one subject each, with their CSVs."""
    root = tmp_path_factory.mktemp("pattern")
    out = []
    for k in range(3):
        bag = write_rosbags(root / f"b{k}", [camera_stream(TOPIC, moving_pattern(64, 48, 15.0, moves=2), 15.0)])
        rows = ["start_s,end_s,movement,label,subject"]
        rows += [f"{s},{e},transport,{'C' if i == 0 else 'NC'},s{k}" for i, (s, e) in enumerate(movement_spans(2))]
        csv = root / f"b{k}.csv"
        csv.write_text("\n".join(rows) + "\n")
        out.append((bag, csv))
    return out


BAD = {
    "missing": (None, "no such parameter file"),
    "malformed": ("velocity:\n  ros__parameters: {region.magnitude_threshold: [\n", "not valid YAML"),
    "unknown": ("velocity:\n  ros__parameters:\n    region.magnitude: 9.0\n",
                "region.magnitude is not a parameter of carefulness_velocity"),
    "type": ("velocity:\n  ros__parameters:\n    region.magnitude_threshold: 9\n",
             "region.magnitude_threshold must be a floating-point number"),
    "range": ("segmentation:\n  ros__parameters:\n    segmentation.tau: -1.0\n",
              "segmentation.tau=-1.0 is below its minimum"),
}


@pytest.mark.parametrize("kind", sorted(BAD))
def test_evaluate_refuses_a_bad_file_in_one_sentence_exit_2(kind: str, tmp_path: Path, random_model: Path,
                                                            pattern_bags: list[tuple[Path, Path]],
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    text, says = BAD[kind]
    path = tmp_path / "params.yaml" if text is None else _file(tmp_path, text)
    status, out, err = _command(capsys, "evaluate", str(pattern_bags[0][0]), "--model", str(random_model),
                                "--params", str(path))
    assert status == 2 and out == ""
    assert len(err) == 1 and err[0].startswith(f"carefulness evaluate: --params {path}: ") and says in err[0]


@pytest.mark.parametrize("argv", [["train", "BAG", "--out", "OUT"], ["bench"], ["run"], ["demo"],
                                  ["learning-curve", "BAG", "--test-count", "1", "--out", "OUT"]])
def test_every_command_refuses_a_bad_file_before_any_work(argv: list[str], tmp_path: Path,
                                                          pattern_bags: list[tuple[Path, Path]],
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    path = _file(tmp_path, BAD["unknown"][0])  # type: ignore[arg-type]
    argv = [str(pattern_bags[0][0]) if a == "BAG" else str(tmp_path / "m") if a == "OUT" else a for a in argv]
    status, out, err = _command(capsys, *argv, "--params", str(path))
    assert status == 2
    assert err == [f"carefulness {argv[0]}: --params {path}: region.magnitude is not a parameter of "
                   "carefulness_velocity; did you mean region.magnitude_threshold?"]
    assert not (tmp_path / "m.json").exists()


def test_the_console_script_exits_2_without_a_traceback(tmp_path: Path) -> None:
    result = cli("bench", "--params", str(_file(tmp_path, BAD["range"][0])))  # type: ignore[arg-type]
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip().count("\n") == 0 and "segmentation.tau=-1.0" in result.stderr


def _transports(path: Path) -> dict[str, int]:
    return json.loads(path.read_text())["transports"]


def test_evaluate_runs_the_file_and_names_what_differs_from_the_model(
        tmp_path: Path, random_model: Path, pattern_bags: list[tuple[Path, Path]],
        capsys: pytest.CaptureFixture[str]) -> None:
    bag, csv = pattern_bags[0]
    common = ["evaluate", str(bag), "--annotations", str(csv), "--model", str(random_model), "--workers", "1"]
    status, _, err = _command(capsys, *common, "--json", str(tmp_path / "plain.json"))
    assert (status, err) == (0, [])  # the random model's card records the default front end
    assert _transports(tmp_path / "plain.json") == {"total": 2, "detected": 2}

    path = _file(tmp_path, NO_SEGMENTS)
    status, _, err = _command(capsys, *common, "--params", str(path), "--json", str(tmp_path / "file.json"))
    assert status == 0
    assert err == ["carefulness evaluate: warning: model untrained was trained on another front-end configuration: "
                   "segmentation.min_duration_s 1.0 (model) vs 2.0 (this run); expect poor labels (pass the model's "
                   "parameters, or train one on these)"]
    results = json.loads((tmp_path / "file.json").read_text())
    assert results["transports"] == {"total": 2, "detected": 0}
    assert results["front_end"] == {"config": to_record(_with(FrontEndConfig(), min_duration_s=2.0)),
                                    "params_file": str(path)}


def _with(config: FrontEndConfig, **segmentation: Any) -> FrontEndConfig:
    import dataclasses

    return dataclasses.replace(config, segmentation=dataclasses.replace(config.segmentation, **segmentation))


def test_the_named_front_end_is_the_base_and_the_file_overrides_it(tmp_path: Path, random_model: Path,
                                                                  pattern_bags: list[tuple[Path, Path]],
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    path = _file(tmp_path, "velocity:\n  ros__parameters: {region.magnitude_threshold: 25.0}\n")
    status, _, err = _command(capsys, "evaluate", str(pattern_bags[0][0]), "--model", str(random_model),
                              "--workers", "1", "--front-end", "paper", "--params", str(path),
                              "--json", str(tmp_path / "r.json"))
    assert status == 0
    config = json.loads((tmp_path / "r.json").read_text())["front_end"]["config"]
    paper = to_record(preset("paper"))
    paper["region"]["magnitude_threshold"] = 25.0
    assert config == paper
    named = re.findall(r"([a-z_]+\.[a-z_]+) \S+ (?:\(model\) )?vs", err[0])
    assert "region.magnitude_threshold" in named and "flow.change_gate" in named and "region.region_speed" in named


def test_train_records_the_configuration_it_ran_and_evaluate_takes_it_from_the_card(
        tmp_path: Path, pattern_bags: list[tuple[Path, Path]], capsys: pytest.CaptureFixture[str]) -> None:
    from carefulness_ros.ml.store import load_model

    bags = [str(b) for b, _ in pattern_bags]
    csvs = [str(c) for _, c in pattern_bags]
    train = ["train", *bags, *[a for c in csvs for a in ("--annotations", c)], "--epochs", "2", "--workers", "1"]
    status, _, err = _command(capsys, *train, "--params", str(_file(tmp_path, NO_SEGMENTS)), "--out",
                              str(tmp_path / "none"))
    assert status == 1 and "no annotated transport matched a segment" in err[-1]  # the file was applied

    path = _file(tmp_path, "segmentation:\n  ros__parameters: {segmentation.end_hold_samples: 2}\n", "hold.yaml")
    status, out, err = _command(capsys, *train, "--params", str(path), "-o", str(tmp_path / "m"))
    assert status == 0, err
    assert "3 bags: 6 annotated transports, 6 matched to a segment" in out
    expected = _with(FrontEndConfig(), end_hold_samples=2)
    card = json.loads((tmp_path / "m.json").read_text())
    assert card["features"] == {"front_end": to_record(expected), "params_file": str(path)}
    assert load_model(tmp_path / "m").front_end_config == expected

    evaluate = ["evaluate", bags[0], "--model", str(tmp_path / "m"), "--workers", "1"]
    status, _, err = _command(capsys, *evaluate)
    warnings = [line for line in err if "warning" in line]
    assert (status, warnings) == (0, [])  # without options: the model's own configuration
    status, _, err = _command(capsys, *evaluate, "--front-end", "default")
    warnings = [line for line in err if "warning" in line]
    assert status == 0 and len(warnings) == 1
    assert "segmentation.end_hold_samples 2 (model) vs 1 (this run)" in warnings[0]


def test_old_cards_are_the_named_front_end_they_record(tmp_path: Path, random_model: Path) -> None:
    from carefulness_ros.ml.shipped import SHIPPED_MODELS
    from carefulness_ros.ml.store import load_model, paths_for

    assert load_model(random_model).front_end_config == preset("default")  # features: {front_end: default}
    dis = load_model(SHIPPED_MODELS["dis"])
    if "pipeline" not in dis.card["features"]:
        assert dis.front_end_config == preset("default", "dis")
    _, card_path = paths_for(random_model)
    card = json.loads(card_path.read_text())
    del card["features"]
    weights, _ = paths_for(tmp_path / "old")
    weights.write_bytes(paths_for(random_model)[0].read_bytes())
    (tmp_path / "old.json").write_text(json.dumps(card))
    assert load_model(tmp_path / "old").front_end_config == preset("paper")  # before front ends had names
    card["features"] = {"front_end": "default", "pipeline": {"region": {"magnitude_threshold": "six"}}}
    (tmp_path / "old.json").write_text(json.dumps(card))
    with pytest.raises(Exception, match="front-end configuration"):
        load_model(tmp_path / "old")


def test_run_warns_before_launching_and_picks_the_model_for_the_files_flow(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from carefulness_ros.cli.graph_cmd import _options
    from carefulness_ros.cli.main import build_parser

    def options(*argv: str) -> tuple[dict[str, Any], str]:
        got = _options(build_parser().parse_args(["run", *argv]),
                       ("carefulness_optical_flow", "carefulness_classifier"), [], {})
        return got.node_params, capsys.readouterr().err

    assert options() == ({}, "")
    path = _file(tmp_path, "/**:\n  ros__parameters:\n    region.magnitude_threshold: 20.0\n    flow.method: dis\n")
    params, err = options("--params", str(path))
    # the file's flow picks the DIS model
    assert params["carefulness_classifier"][0][1].endswith("carefulness_bilstm_dis")
    assert "model carefulness_bilstm_dis was trained on another front-end configuration: " in err
    assert re.search(r"region\.magnitude_threshold 6\.0( \(model\))? vs 20\.0", err), err
    params, err = options("--params", str(path), "--flow-method", "farneback")  # the option wins over the file
    assert dict(params["carefulness_optical_flow"])["flow.method"] == "farneback"
    assert "model carefulness_bilstm was" in err and "flow.method" not in err


def test_bench_gives_the_file_over_each_named_front_end(tmp_path: Path) -> None:
    from carefulness_ros.benchmark.front_ends import front_end_params

    path = _file(tmp_path, "velocity:\n  ros__parameters: {region.magnitude_threshold: 25.0}\n")
    paper = dict(front_end_params("paper", path)["carefulness_velocity"])
    assert paper["region.magnitude_threshold"] == "25.0" and paper["region.region_speed"] == "signed"
    assert front_end_params("default", path) == {"carefulness_velocity": [("region.magnitude_threshold", "25.0")]}


def test_bench_compares_a_named_front_end_with_its_own_file_and_refuses_a_bad_one_first(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = _file(tmp_path, BAD["unknown"][0])  # type: ignore[arg-type]
    status, out, err = _command(capsys, "bench", "--compare-front-ends", f"default,default:{bad}")
    assert status == 2
    assert err == [f"carefulness bench: --params {bad}: region.magnitude is not a parameter of carefulness_velocity; "
                   "did you mean region.magnitude_threshold?"]
    status, out, err = _command(capsys, "bench", "--compare-front-ends", "default", "--compare-front-ends",
                                "nonesuch:x.yaml")
    assert status == 1 and err == ["carefulness bench: unknown front end 'nonesuch'; use default, paper"]


def test_run_gives_the_nodes_the_named_front_end_with_the_file_over_it(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    from carefulness_ros.benchmark.front_ends import front_end_params
    from carefulness_ros.cli.graph_cmd import _options
    from carefulness_ros.cli.main import build_parser

    path = _file(tmp_path, "velocity:\n  ros__parameters: {region.magnitude_threshold: 25.0}\n")
    for argv in (["--front-end", "paper"], ["--front-end", "paper", "--params", str(path)]):
        args = build_parser().parse_args(["run", *argv])
        nodes = ("carefulness_optical_flow", "carefulness_velocity", "carefulness_segmentation")
        given = _options(args, nodes, [], {}).node_params
        assert given == front_end_params("paper", args.params)  # what bench gives the graph for the same front end
    assert dict(given["carefulness_velocity"])["region.magnitude_threshold"] == "25.0"
    assert "warning: model carefulness_bilstm was trained on another front-end configuration" in capsys.readouterr().err
