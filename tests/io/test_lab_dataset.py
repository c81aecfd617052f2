"""import-dataset: the lab's cam_<N>/<participant>/<trial>/ layout of YARP JPEG dumps and its trial workbook become
one bag per participant whose transports are found by the front end and labelled from the workbook; the bags
evaluate."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from carefulness_ros.core.segmentation import Segment
from carefulness_ros.io.annotations import read_csv
from carefulness_ros.io.bags import open_reader, read_annotations
from carefulness_ros.io.errors import ImporterError, WorkbookError
from carefulness_ros.io.lab_dataset import (
    COLUMNS,
    DatasetSummary,
    choose_transport,
    find_participants,
    import_dataset,
    read_workbook,
)
from carefulness_ros.synth.render import session_renderer
from carefulness_ros.synth.session import plan_session, scenario_sessions
from tests.conftest import cli
from tests.io.test_yarp import T0, frame, log_ns, read_bag, write_dump

FPS = 15.0


def write_workbook(path: Path, labels: dict[int, str], sheet: str = "Trial description",
                   columns: tuple[str, ...] = COLUMNS) -> Path:
    """The 80-trial sequence: `labels` where given, alternating C/NC elsewhere; the first 16 familiarization."""
    import openpyxl

    book = openpyxl.Workbook()
    ws = book.active
    assert ws is not None
    ws.title = sheet
    ws.append(list(columns))
    for n in range(1, 81):
        values = {"Block": "Familiarization" if n <= 16 else f"Block {(n - 17) // 16 + 1}", "Trial Number": n,
                  "Weight": "W1" if n % 4 < 2 else "W2", "Carefulness": labels.get(n, "C" if n % 2 else "NC"),
                  "Object Position": "Shelf" if n % 3 else "Scale", "Shelf level": n % 3, "Position": n % 8,
                  "Position Label": f"P{n % 8}", "Position Nr": n % 8 + 1}
        ws.append([values.get(c, "") for c in columns])
    book.save(path)
    return path


def render_participant(folder: Path, seed: int, numbers: list[int], offset_s: float) -> list[tuple[int, int, str]]:
    """A synthetic Shelves session cut into one JPEG dump per trial (the rest between trials left out, so the bag
    has gaps); returns each trial's transport (start ns, end ns, label)."""
    spec = scenario_sessions("shelves", 1, seed, len(numbers))[0]
    plan = plan_session(spec.scenario, spec.subject, spec.seed, trials=len(numbers))
    frames = list(session_renderer(plan).frames(FPS))
    ms = plan.movements
    truth = []
    for k, number in enumerate(numbers):
        reach, transport, back = ms[3 * k:3 * k + 3]
        lo = reach.start_s - 0.5 if k == 0 else max(reach.start_s - 0.5, (ms[3 * k - 1].end_s + reach.start_s) / 2)
        hi = back.end_s + 0.5 if k == len(numbers) - 1 else min(back.end_s + 0.5,
                                                                (back.end_s + ms[3 * k + 3].start_s) / 2 - 0.2)
        chosen = [(t, f) for t, f in frames if lo <= t <= hi]
        write_dump(folder / f"trial_{number:02d}", [f for _, f in chosen], ext=".jpg", quality=90,
                   times=[T0 + offset_s + t for t, _ in chosen], counters=list(range(len(chosen))))
        truth.append((log_ns(T0 + offset_s + transport.start_s), log_ns(T0 + offset_s + transport.end_s),
                      transport.label))
    return truth


@pytest.fixture(scope="module")
def imported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, DatasetSummary, dict[str, list]]:
    root = tmp_path_factory.mktemp("dataset")
    truth = {"P01": render_participant(root / "cam_0" / "P01", 0, [1, 2, 3], 0.0),
             "P02": render_participant(root / "cam_0" / "P02", 5, [17, 18, 19], 100.0)}
    (root / "cam_0" / "P02" / "notes").mkdir()  # not a dump: ignored and said
    labels = {n: label for numbers, key in (([1, 2, 3], "P01"), ([17, 18, 19], "P02"))
              for n, (_, _, label) in zip(numbers, truth[key], strict=True)}
    workbook = write_workbook(root / "trials.xlsx", labels)
    out = root / "bags"
    summary = import_dataset(root, out, camera=0, workbook=workbook, workers=2, progress=False)
    return root, out, summary, truth


@pytest.mark.slow
def test_one_bag_per_participant_with_its_trials_gaps_and_csv(imported: tuple) -> None:
    root, out, summary, _ = imported
    assert sorted(p.name for p in out.iterdir()) == ["P01", "P01.csv", "P02", "P02.csv", "import-summary.txt"]
    assert not list(root.glob("*.partial"))
    for name, numbers in (("P01", [1, 2, 3]), ("P02", [17, 18, 19])):
        written = [ns for ns, _ in read_bag(out / name)["camera/image_raw/compressed"]]  # the JPEGs as they are
        logged = []
        for n in numbers:
            lines = (root / "cam_0" / name / f"trial_{n:02d}" / "data.log").read_text().splitlines()
            logged += [int(line.split()[1].replace(".", "")) * 1000 for line in lines]
        assert written == logged  # trials in order on the dumps' clock: the time between them stays a gap
        assert max(np.diff(written)) > 3e9 / FPS  # the rest between trials is not in the dumps
    assert [p.trials for p in summary.participants] == [[1, 2, 3], [17, 18, 19]]
    text = (out / "import-summary.txt").read_text()
    assert text.startswith(f"wrote {out}: 2 participant bags with 6 trials, ")
    assert "folders without a dump ignored: notes" in text and "no frame lost" in text


@pytest.mark.slow
def test_each_trials_transport_is_found_and_labelled_from_the_workbook(imported: tuple) -> None:
    _, out, summary, truth = imported
    found = 0
    for p in summary.participants:
        reader = open_reader(out / p.name)
        try:
            annotations = read_annotations(reader)
        finally:
            reader.close()
        transports = [a for a in annotations if a.is_transport]
        assert len(transports) == p.transports == 3 - len(p.not_annotated)
        assert {a.subject for a in annotations} == {p.name}
        for start, end, label in truth[p.name]:
            overlap = [a for a in transports if min(a.end_ns, end) - max(a.start_ns, start) >= 0.5 * (end - start)]
            found += len(overlap) == 1
            if overlap:
                assert overlap[0].label == label
        rows = [a for a in read_csv(out / f"{p.name}.csv", p.bag.topics[0].first_ns) if a.is_transport]
        assert [a.label for a in rows] == [a.label for a in transports]
        assert all(abs(r.start_ns - a.start_ns) < 100_000 for r, a in zip(rows, transports, strict=True))
    assert found >= 5, summary.paragraph()  # the detected transport covers the rendered one in (nearly) every trial
    assert sum(p.rules["middle of 3"] for p in summary.participants) >= 2


@pytest.mark.slow
def test_the_imported_bags_evaluate(imported: tuple, random_model: Path, tmp_path: Path) -> None:
    _, out, summary, _ = imported
    result = cli("evaluate", str(out), "--model", str(random_model), "--json", str(tmp_path / "r.json"))
    assert result.returncode == 0, result.stderr
    results = json.loads((tmp_path / "r.json").read_text())
    assert results["annotated"] is True
    assert results["transports"]["total"] == sum(p.transports for p in summary.participants)


def _segment(start_s: float, end_s: float) -> Segment:
    return Segment(round(start_s * 1e9), round(end_s * 1e9), np.ones(3, np.float32), 1 / 15, 0)


def test_the_transport_is_the_middle_of_three_else_the_longest() -> None:
    reach, transport, back = _segment(1.0, 2.0), _segment(2.5, 4.0), _segment(4.5, 5.2)
    neighbour = _segment(5.9, 8.0)  # its middle lies in the next trial
    chosen = choose_transport([reach, transport, back, neighbour], 0, round(6.5e9))
    assert (chosen.transport, chosen.rule, len(chosen.segments)) == (1, "middle of 3", 3)
    merged = choose_transport([_segment(1.0, 4.0), back], 0, round(6.5e9))
    assert (merged.transport, merged.rule) == (0, "longest of 2")
    split = choose_transport([reach, _segment(2.5, 3.0), _segment(3.1, 4.2), back], 0, round(6.5e9))
    assert (split.transport, split.rule) == (2, "longest of 4")
    assert choose_transport([neighbour], 0, round(6.5e9)).transport is None


def test_workbook_problems_are_one_sentence(tmp_path: Path) -> None:
    good = read_workbook(write_workbook(tmp_path / "good.xlsx", {1: "NC"}))
    assert len(good) == 80 and good[1].label == "NC" and good[2].get("Block") == "Familiarization"
    with pytest.raises(WorkbookError, match=r"has no sheet 'Trial description' \(sheets: Sheet1\)"):
        read_workbook(write_workbook(tmp_path / "sheet.xlsx", {}, sheet="Sheet1"))
    with pytest.raises(WorkbookError, match="has no column Carefulness"):
        read_workbook(write_workbook(tmp_path / "cols.xlsx", {}, columns=("Block", "Trial Number", "Weight")))
    with pytest.raises(WorkbookError, match=r"row 4: Carefulness 'MAYBE' must be C or NC"):
        read_workbook(write_workbook(tmp_path / "label.xlsx", {3: "maybe"}))
    not_xlsx = tmp_path / "trials.xlsx"
    not_xlsx.write_text("Trial Number,Carefulness\n1,C\n")
    with pytest.raises(WorkbookError, match=r"cannot be read as an \.xlsx workbook"):
        read_workbook(not_xlsx)
    with pytest.raises(WorkbookError, match="no such workbook"):
        read_workbook(tmp_path / "none.xlsx")


def test_layout_problems_are_one_sentence(tmp_path: Path) -> None:
    root = tmp_path / "root"
    write_dump(root / "cam_1" / "P01" / "trial_01", [frame(0)])
    with pytest.raises(ImporterError, match=r"has no cam_0 \(it has cam_1\); choose a camera with --camera"):
        find_participants(root, 0)
    write_dump(root / "cam_1" / "P01" / "7" / "left", [frame(0)])  # a trial folder with the dump one level down
    found = find_participants(root, 1)
    assert [(t.number, t.path.name) for t in found[0].trials] == [(1, "trial_01"), (7, "left")]
    with pytest.raises(ImporterError, match="has no participant P09"):
        find_participants(root, 1, ["P09"])
    write_dump(root / "cam_1" / "P01" / "trial_1_again" / "x", [frame(0)])
    with pytest.raises(ImporterError, match="both hold trial 1"):
        find_participants(root, 1)
    write_dump(root / "cam_2" / "P01" / "first", [frame(0)])
    with pytest.raises(ImporterError, match="holds no trial number"):
        find_participants(root, 2)


def test_familiarization_trials_left_out_unlabelled_drafts_and_a_forced_rerun(tmp_path: Path) -> None:
    root, out = tmp_path / "root", tmp_path / "out"
    for n, offset in ((15, 0.0), (17, 10.0)):
        write_dump(root / "cam_0" / "P01" / f"trial_{n}", [frame(i) for i in range(12)],
                   times=[T0 + offset + i / FPS for i in range(12)])
    summary = import_dataset(root, out, skip_familiarization=True, workers=1, progress=False)
    assert summary.participants[0].trials == [17]
    assert "1 familiarization trials left out" in summary.paragraph()
    assert "without a --trials workbook the transports are unlabelled draft rows" in summary.paragraph()
    reader = open_reader(out / "P01")
    try:
        assert read_annotations(reader) == []  # no label, nothing in the bag
    finally:
        reader.close()
    with pytest.raises(ImporterError, match="already exists; give --force"):
        import_dataset(root, out, skip_familiarization=True, progress=False)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    import_dataset(root, out, skip_familiarization=True, force=True, workers=1, progress=False)
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before  # idempotent
    (out / "import-summary.txt").unlink()
    (out / "mine.txt").write_text("not an import")
    with pytest.raises(ImporterError, match="is not an output of this importer"):
        import_dataset(root, out, force=True, progress=False)
