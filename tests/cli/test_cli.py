"""The command line: helpful --help, usage errors for unknown options, one-line errors for bad inputs, list options
that leave the positionals alone, --json FILE everywhere."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import cli

COMMANDS = ["synth", "dataset", "import-video", "train", "evaluate", "annotate", "replay", "record", "run", "demo",
            "echo", "bag-info", "frontend", "learning-curve", "ceiling", "bench"]


def test_every_command_has_help() -> None:
    result = cli("--help")
    assert result.returncode == 0
    for command in COMMANDS:
        assert command in result.stdout
    for command in COMMANDS:
        sub = cli(command, "--help")
        assert sub.returncode == 0 and "usage: carefulness " + command in sub.stdout


@pytest.mark.parametrize("args", [["evaluate", "x", "--frobnicate"], ["nonsense"], ["synth"],
                                  ["synth", "out", "--fps", "-3"], ["import-video", "a.mp4", "b", "--annotations",
                                                                    "/no/such.csv"]])
def test_usage_errors_exit_2(args: list[str]) -> None:
    result = cli(*args)
    assert result.returncode == 2
    assert "usage:" in result.stderr and "Traceback" not in result.stderr


@pytest.mark.parametrize(("argv", "expected"), [
    (["evaluate", "--annotations", "a.csv", "B"], {"bags": ["B"], "annotations": ["a.csv"]}),
    (["evaluate", "--annotations", "a.csv", "--annotations", "b.csv", "B", "C"],
     {"bags": ["B", "C"], "annotations": ["a.csv", "b.csv"]}),
    (["train", "--annotations", "a.csv", "B", "-o", "m"], {"inputs": ["B"], "annotations": ["a.csv"], "out": "m"}),
    (["train", "B", "--channels", "speed,elapsed", "--channels", "path", "--out", "m"],
     {"channels": ["speed", "elapsed", "path"], "out": "m"}),
    (["replay", "--topics", "t", "B"], {"bag": "B", "topics": ["t"]}),
    (["record", "--topics", "a,b", "--topics", "c", "OUT"], {"out": "OUT", "topics": ["a", "b", "c"]}),
    (["learning-curve", "--test-subjects", "s1,s2", "--sizes", "1,2", "B", "-o", "c.json"],
     {"inputs": ["B"], "test_subjects": ["s1", "s2"], "sizes": [1, 2]}),
    (["ceiling", "--seeds", "0,1", "B"], {"inputs": ["B"], "seeds": [0, 1]}),
    (["bench", "--bags", "B", "--bags", "C", "--compare-front-ends", "paper,default:x.yaml"],
     {"bags": ["B", "C"], "compare_front_ends": ["paper", "default:x.yaml"]}),
    (["annotate", "B", "d.csv"], {"bag": "B", "out": "d.csv"}),
    (["annotate", "--out", "d.csv", "B"], {"bag": "B", "out": "d.csv"}),  # the deprecated spelling
])
def test_list_options_leave_the_positionals_alone(argv: list[str], expected: dict[str, object]) -> None:
    from carefulness_ros.cli.main import build_parser

    args = vars(build_parser().parse_args(argv))
    got = {k: [str(v) for v in args[k]] if isinstance(args[k], list) and k not in ("sizes", "seeds") else
           str(args[k]) if k in ("bag", "out") else args[k] for k in expected}
    assert got == expected


@pytest.mark.parametrize(("args", "says"), [(["record", "o", "--topics", "a,,b"], "empty item"),
                                            (["train", "b", "-o", "m", "--channels", "speed,colour"], "'colour'"),
                                            (["learning-curve", "b", "-o", "c", "--sizes", "0", "--test-count", "1"],
                                             "must be at least 1")])
def test_a_bad_list_item_is_a_usage_error_naming_it(args: list[str], says: str) -> None:
    result = cli(*args)
    assert result.returncode == 2 and says in result.stderr and "Traceback" not in result.stderr


@pytest.mark.parametrize("argv", [["--annotations", "a.csv", "b.csv", "BAG"],
                                  ["BAG", "--annotations", "a.csv", "b.csv"]])
def test_a_csv_among_the_bags_says_how_to_give_annotation_files(argv: list[str], tmp_path: Path) -> None:
    """`--annotations labels/*.csv`: the shell spreads the CSVs; the second one lands among the bags, or after."""
    result = cli("evaluate", *[str(tmp_path / a) if a == "BAG" else a for a in argv])
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "b.csv" in result.stderr and "give each annotation file with its own --annotations" in result.stderr


def test_evaluate_takes_its_annotations_before_the_bag(short_bag: Path, random_model: Path, tmp_path: Path) -> None:
    import json

    out = tmp_path / "r" / "results.json"
    result = cli("evaluate", "--annotations", str(short_bag.with_suffix(".csv")), str(short_bag), "--model",
                 str(random_model), "--json", str(out), "--workers", "1")
    assert result.returncode == 0, result.stderr
    results = json.loads(out.read_text())
    assert results["annotated"] is True and results["transports"]["total"] == 4
    assert [b["path"] for b in results["bags"]] == [str(short_bag)] and results["partial"] is False
    assert f"wrote {out}" in result.stdout and not list(out.parent.glob(".*partial"))


def test_replay_takes_its_topics_before_the_bag(short_bag: Path) -> None:
    result = cli("replay", "--topics", "camera/image_raw", str(short_bag), "--rate", "20", timeout=120)
    assert result.returncode == 0, result.stderr
    assert f"playing {short_bag} (1080 messages on camera/image_raw)" in result.stdout


def test_bag_info_writes_json_to_a_file_or_to_stdout(short_bag: Path, tmp_path: Path) -> None:
    import json

    out = tmp_path / "info.json"
    result = cli("bag-info", str(short_bag), "--json", str(out))
    assert result.returncode == 0, result.stderr
    info = json.loads(out.read_text())
    assert info["damage"] == "" and "camera/image_raw" in result.stdout and f"wrote {out}" in result.stdout
    result = cli("bag-info", str(short_bag), "--json", "-")
    assert result.returncode == 0 and json.loads(result.stdout) == info  # JSON only: the text is left out


def test_a_missing_model_is_one_clear_line(short_bag: Path, tmp_path: Path) -> None:
    result = cli("evaluate", str(short_bag), "--model", str(tmp_path / "nope"))
    assert result.returncode == 1
    assert result.stderr.strip().count("\n") == 0
    assert "nope.json is missing" in result.stderr


def test_a_missing_bag_is_one_clear_line(tmp_path: Path, random_model: Path) -> None:
    result = cli("evaluate", str(tmp_path / "nothing"), "--model", str(random_model))
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert "no such bag" in result.stderr


def test_synth_writes_a_bag_and_its_csv(tmp_path: Path) -> None:
    result = cli("synth", str(tmp_path / "s"), "--trials", "1", "--fps", "15", "--storage", "sqlite3")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "s" / "metadata.yaml").is_file()
    assert (tmp_path / "s.csv").read_text().startswith("start_s,end_s,movement,label")
    again = cli("synth", str(tmp_path / "s"), "--trials", "1")
    assert again.returncode == 1 and "already exists" in again.stderr


def test_an_output_path_that_cannot_be_written_is_one_clear_line(tmp_path: Path) -> None:
    (tmp_path / "bags").symlink_to(tmp_path / "gone")  # e.g. a link to a data disk that is not mounted
    result = cli("dataset", str(tmp_path / "bags"), "--which", "g1")
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert result.stderr.strip().count("\n") == 0
    assert "is a symbolic link to" in result.stderr and "does not exist" in result.stderr
    (tmp_path / "file").write_text("")
    blocked = cli("synth", str(tmp_path / "file" / "s"), "--trials", "1")
    assert blocked.returncode == 1 and "Traceback" not in blocked.stderr
    assert str(tmp_path / "file") in blocked.stderr


@pytest.mark.parametrize(("argv", "model"), [([], None), (["--flow-method", "dis"], "carefulness_bilstm_dis"),
                                             (["--flow-method", "dis", "--model", "m/x"], "m/x"),
                                             (["--model", "m/y"], "m/y")])
def test_run_gives_the_classifier_the_model_for_its_flow_method(argv: list[str], model: str | None) -> None:
    from carefulness_ros.cli.graph_cmd import _options
    from carefulness_ros.cli.main import build_parser

    args = build_parser().parse_args(["run", *argv])
    options = _options(args, ("carefulness_optical_flow", "carefulness_classifier"), [], {})
    given = dict(options.node_params.get("carefulness_classifier", []))
    if model is None:
        assert "model" not in given  # the node's own default: the Farnebäck model
    else:
        assert given["model"].endswith(model)
    assert dict(options.node_params.get("carefulness_optical_flow", [])).get("flow.method") == (
        "dis" if "dis" in argv else None)


# a command's output longer than any pipe buffer (argparse's own --help swallows a broken pipe by itself)
_LONG_OUTPUT = """
from carefulness_ros.cli import main as m
def long_report(argv=None):
    for i in range(20000):
        print("line", i, "of a long report")
    return 0
m.run = long_report
m.main()
"""


def test_a_reader_that_goes_away_ends_the_command_quietly() -> None:
    """`carefulness ... | head`: no BrokenPipeError traceback, the shell's SIGPIPE status."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", _LONG_OUTPUT], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.readline()
    proc.stdout.close()  # like head after its lines
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141
    assert "Traceback" not in err and "BrokenPipe" not in err, err
