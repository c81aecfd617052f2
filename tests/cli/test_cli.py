"""The command line: helpful --help, usage errors for unknown options, one-line errors for bad inputs."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import cli

COMMANDS = ["synth", "dataset", "import-video", "train", "evaluate", "annotate", "replay", "record", "run", "demo",
            "echo", "bench"]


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
    options = _options(args, ("optical_flow", "classifier"), [], {})
    given = dict(options.node_params.get("classifier", []))
    if model is None:
        assert "model" not in given  # the node's own default: the Farnebäck model
    else:
        assert given["model"].endswith(model)
    assert dict(options.node_params.get("optical_flow", [])).get("flow.method") == (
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
