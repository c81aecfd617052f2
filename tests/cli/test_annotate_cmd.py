"""`carefulness annotate`, and `evaluate` / `train` reading the CSV once a person has labelled it."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from tests.conftest import cli


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _write(path: Path, rows: list[dict[str, str]]) -> Path:
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, ["start_s", "end_s", "movement", "label"])
        writer.writeheader()
        writer.writerows(rows)
    return path


def _overlap(a: dict[str, str], b: dict[str, str]) -> float:
    return max(0.0, min(float(a["end_s"]), float(b["end_s"])) - max(float(a["start_s"]), float(b["start_s"])))


@pytest.fixture(scope="module")
def drafted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """(bag, the renderer's ground-truth CSV, the draft `carefulness annotate` wrote for the bag)."""
    root = tmp_path_factory.mktemp("annotate")
    bag = root / "session"
    assert cli("synth", str(bag), "--trials", "2").returncode == 0
    result = cli("annotate", str(bag), str(root / "draft.csv"))
    assert result.returncode == 0, result.stderr
    assert f"wrote {root / 'draft.csv'}" in result.stdout and "draft.html" in result.stdout
    return bag, bag.with_suffix(".csv"), root / "draft.csv"


def test_annotate_does_not_overwrite_a_csv_someone_may_have_labelled(drafted: tuple[Path, Path, Path]) -> None:
    bag, _, draft = drafted
    labelled = draft.read_text().replace("transport,\n", "transport,C\n", 1)
    draft.write_text(labelled)
    again = cli("annotate", str(bag), "--out", str(draft))  # the deprecated spelling still works
    assert again.returncode == 1 and again.stderr.strip().count("\n") == 0
    assert "already exists" in again.stderr and "--force" in again.stderr
    assert draft.read_text() == labelled
    forced = cli("annotate", str(bag), str(draft), "--force")
    assert forced.returncode == 0, forced.stderr
    assert all(r["label"] == "" for r in _rows(draft))


@pytest.mark.parametrize(("args", "message"), [(["draft.txt"], "ending in .csv"),
                                               (["d.csv", "--frames", "0"], "must be at least 1"),
                                               ([], "give the draft CSV to write after the bag")])
def test_annotate_refuses_bad_arguments(drafted: tuple[Path, Path, Path], tmp_path: Path, args: list[str],
                                        message: str) -> None:
    bag, _, _ = drafted
    argv = ["annotate", str(bag), *[str(tmp_path / a) if a.endswith((".txt", ".csv")) else a for a in args]]
    result = cli(*argv)
    assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr
    assert not list(tmp_path.iterdir())


def test_annotate_on_a_missing_bag_is_one_clear_line(tmp_path: Path) -> None:
    result = cli("annotate", str(tmp_path / "nothing"), str(tmp_path / "d.csv"))
    assert result.returncode == 1 and result.stderr.strip().count("\n") == 0
    assert "no such bag" in result.stderr and not (tmp_path / "d.csv").exists()


def test_evaluate_skips_and_counts_the_rows_left_unlabelled(drafted: tuple[Path, Path, Path], tmp_path: Path,
                                                            random_model: Path) -> None:
    """Label the draft as a person would (by the renderer's truth), leaving one transport unlabelled."""
    bag, truth_csv, draft = drafted
    truth = _rows(truth_csv)
    rows = _rows(draft)
    kinds = []
    for row in rows:
        best = max(truth, key=lambda t: _overlap(row, t))
        kinds.append(best)
        row["movement"], row["label"] = ("transport", best["label"]) if best["movement"] == "transport" else (
            "other", "")
    transports = [i for i, t in enumerate(kinds) if t["movement"] == "transport"]
    assert len(transports) == 2, kinds
    rows[transports[-1]]["label"] = ""  # not decided yet
    completed = _write(tmp_path / "completed.csv", rows)
    out = tmp_path / "r.json"
    result = cli("evaluate", str(bag), "--annotations", str(completed), "--model", str(random_model),
                 "--json", str(out))
    assert result.returncode == 0, result.stderr
    skipped = [line for line in result.stderr.splitlines() if "unlabelled" in line]
    assert skipped == [f"carefulness evaluate: {completed}: skipping 1 unlabelled row (line {transports[-1] + 2}); "
                       "write C or NC in the label, or other as the movement"]
    results = json.loads(out.read_text())
    assert results["annotated"] is True
    assert results["transports"]["total"] == 1  # the unlabelled transport is not scored


def test_evaluate_and_train_refuse_a_row_outside_the_bag(drafted: tuple[Path, Path, Path], tmp_path: Path,
                                                         random_model: Path) -> None:
    bag, _, _ = drafted
    wrong = tmp_path / "other_bag.csv"
    wrong.write_text("start_s,end_s,movement,label\n3.2,6.4,transport,C\n95.0,97.5,transport,NC\n")
    for argv in (["evaluate", str(bag), "--annotations", str(wrong), "--model", str(random_model)],
                 ["train", str(bag), "--annotations", str(wrong), "--out", str(tmp_path / "m")]):
        result = cli(*argv)
        assert result.returncode == 1, result.stderr
        assert result.stderr.strip().count("\n") == 0 and "Traceback" not in result.stderr
        assert f"{wrong}:3: the row 95.00-97.50 s lies outside the bag {bag}" in result.stderr
    assert not (tmp_path / "m.json").exists()


def test_train_on_a_draft_nobody_labelled_says_so(drafted: tuple[Path, Path, Path], tmp_path: Path) -> None:
    bag, _, draft = drafted
    fresh = tmp_path / "fresh.csv"
    assert cli("annotate", str(bag), str(fresh)).returncode == 0
    n = len(_rows(fresh))
    result = cli("train", str(bag), "--annotations", str(fresh), "-o", str(tmp_path / "m"), "--epochs", "1")
    assert result.returncode == 1
    assert f"skipping {n} unlabelled rows" in result.stderr
    assert "no annotated transport matched" in result.stderr and "Traceback" not in result.stderr


def test_import_video_keeps_the_labelled_rows_and_counts_the_others(tmp_path: Path) -> None:
    from carefulness_ros.io.bags import open_reader, read_annotations
    from tests.conftest import realworld

    video = realworld("bottle-detection.mp4")
    rows = tmp_path / "bottle.csv"
    rows.write_text("start_s,end_s,movement,label\n5.8,7.4,transport,C\n11.2,13.5,transport,\n15.8,18.1,other,\n")
    result = cli("import-video", str(video), str(tmp_path / "bag"), "--annotations", str(rows))
    assert result.returncode == 0, result.stderr
    assert f"{rows}: skipping 1 unlabelled row (line 3)" in result.stderr
    reader = open_reader(tmp_path / "bag")
    try:
        kept = read_annotations(reader)
    finally:
        reader.close()
    assert [(a.kind, a.label, round(a.duration_s, 1)) for a in kept] == [("transport", "C", 1.6), ("other", "", 2.3)]
