"""Annotation drafting: rows where the movements are, one contact sheet per row, an index linking them."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from carefulness_ros.eval.annotate import check_annotations, draft_annotations
from carefulness_ros.io.errors import AnnotationError
from carefulness_ros.io.video import import_video
from tests.conftest import cli, realworld
from tests.test_realworld import BOTTLE_MOVING

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _overlap(a: tuple[float, float], b: tuple[float, float]) -> float:
    return max(0.0, min(a[1], b[1]) - max(a[0], b[0]))


def _assert_sheets_and_index_match_the_rows(draft_csv: Path) -> list[tuple[float, float]]:
    """Every row has its sheet, the index links every sheet once, and each sheet names its row and index."""
    rows = _rows(draft_csv)
    assert rows and list(rows[0]) == ["start_s", "end_s", "movement", "label"]
    assert all(r["movement"] == "transport" and r["label"] == "" for r in rows)
    index = draft_csv.with_suffix(".html")
    text = index.read_text()
    links = re.findall(r'href="([^"]+\.png)"', text)
    assert len(links) == len(rows), (len(links), len(rows))
    for i, link in enumerate(links):
        sheet = index.parent / link
        assert sheet.is_file() and sheet.read_bytes()[:8] == PNG_MAGIC, sheet
        assert f'id="line-{i + 2}"' in text and f'src="{link}"' in text
        with Image.open(sheet) as png:
            assert png.width >= 600 and png.height >= 250
            assert png.text["Title"] == f"{draft_csv.name} line {i + 2}"
            assert index.name in png.text["Description"]
    assert sorted(p.name for p in (draft_csv.parent / f"{draft_csv.stem}_sheets").iterdir()) == sorted(
        Path(link).name for link in links)
    return [(float(r["start_s"]), float(r["end_s"])) for r in rows]


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A two-trial synthetic session written by the CLI, and the renderer's ground-truth CSV beside it."""
    bag = tmp_path_factory.mktemp("synth") / "session"
    result = cli("synth", str(bag), "--trials", "2")
    assert result.returncode == 0, result.stderr
    return bag, bag.with_suffix(".csv")


def test_a_synthetic_session_gives_one_row_per_movement_where_the_movements_are(synthetic: tuple[Path, Path],
                                                                                tmp_path: Path) -> None:
    bag, truth_csv = synthetic
    draft = draft_annotations(bag, tmp_path / "draft.csv", progress=False)
    spans = _assert_sheets_and_index_match_the_rows(draft.csv)
    truth = [((float(r["start_s"]), float(r["end_s"])), r["movement"]) for r in _rows(truth_csv)]
    assert len(truth) == 6 and sum(kind == "transport" for _, kind in truth) == 2
    for span in spans:  # every row lies on a rendered movement ...
        best = max(truth, key=lambda t: _overlap(span, t[0]))
        assert _overlap(span, best[0]) >= 0.5 * (span[1] - span[0]), (span, truth)
    for movement, kind in truth:  # ... and every transport has its row, covering most of it
        if kind == "transport":
            assert any(_overlap(span, movement) >= 0.6 * (movement[1] - movement[0]) for span in spans), movement
    assert len(spans) >= 4  # of the 6 movements; the last one ends with the bag


def test_a_second_draft_replaces_the_sheets_of_the_first(synthetic: tuple[Path, Path], tmp_path: Path) -> None:
    bag, _ = synthetic
    folder = tmp_path / "draft_sheets"
    folder.mkdir()
    (folder / "movement_099.png").write_bytes(PNG_MAGIC)  # left by a draft with more movements
    (folder / "notes.txt").write_text("mine")
    draft = draft_annotations(bag, tmp_path / "draft.csv", frames_per_sheet=3, progress=False)
    assert not (folder / "movement_099.png").exists() and (folder / "notes.txt").read_text() == "mine"
    assert sorted(folder.glob("movement_*.png")) == draft.sheets


def test_the_real_bottle_clip_gives_rows_on_the_arm_movements(tmp_path: Path) -> None:
    bag = tmp_path / "bottle"
    import_video(realworld("bottle-detection.mp4"), bag, progress=False)
    draft = draft_annotations(bag, tmp_path / "bottle.csv", progress=False)
    spans = _assert_sheets_and_index_match_the_rows(draft.csv)
    # read off the clip frame by frame (tests/test_realworld.py): every arm movement has a row on it
    found = [m for m in BOTTLE_MOVING if any(_overlap(s, m) >= 0.5 * (m[1] - m[0]) for s in spans)]
    assert len(found) >= 6, (spans, BOTTLE_MOVING)
    on_motion = [s for s in spans if any(_overlap(s, m) > 0 for m in BOTTLE_MOVING)]
    assert len(on_motion) >= len(spans) - 1, spans  # at most one row on a still stretch (camera noise)


def test_a_completed_csv_is_checked_against_its_bag(synthetic: tuple[Path, Path], tmp_path: Path) -> None:
    bag, _ = synthetic
    good = tmp_path / "good.csv"
    good.write_text("start_s,end_s,movement,label\n1.5,2.7,other,\n3.2,6.4,transport,NC\n9.2,11.0,transport,\n")
    assert check_annotations(good, bag) == [4]
    wrong = tmp_path / "wrong.csv"
    wrong.write_text("start_s,end_s,movement,label\n3.2,6.4,transport,C\n300.0,303.5,transport,NC\n"
                     "400,401,other,\n")
    with pytest.raises(AnnotationError, match=r"wrong\.csv:3: the row 300\.00-303\.50 s lies outside the bag .*"
                       r"\(and 1 more rows\)"):
        check_annotations(wrong, bag)


def test_a_still_video_gives_a_header_only_draft_and_says_so(tmp_path: Path) -> None:
    import cv2
    import numpy as np

    video = tmp_path / "still.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (320, 240))
    rng = np.random.default_rng(3)
    scene = rng.integers(0, 255, (240, 320, 3), dtype=np.uint8)  # texture, no movement
    for _ in range(90):
        writer.write(scene)
    writer.release()
    import_video(video, tmp_path / "bag", progress=False)
    draft = draft_annotations(tmp_path / "bag", tmp_path / "still.csv", progress=False)
    assert draft.csv.read_text().splitlines() == ["start_s,end_s,movement,label"]
    assert draft.sheets == [] and list((tmp_path / "still_sheets").iterdir()) == []
    assert "no movement was detected" in draft.index.read_text()


def _axes_box(pixels: np.ndarray) -> tuple[int, int, int, int]:
    """(left, right, top, bottom) pixel of a strip's axes: the columns and rows its black frame runs along."""
    dark = pixels.max(axis=2) < 80
    cols = np.flatnonzero(dark.sum(axis=0) > 0.5 * dark.sum(axis=0).max())
    rows = np.flatnonzero(dark.sum(axis=1) > 0.5 * dark.sum(axis=1).max())
    return int(cols.min()), int(cols.max()), int(rows.min()), int(rows.max())


def _shaded(column: np.ndarray) -> bool:
    """A movement's orange span (tab:orange at alpha 0.25 on white) fills most of this column of the axes."""
    r, g, b = (column[:, k].astype(int) for k in range(3))
    return bool(np.mean((r > 235) & (g > 195) & (g < 240) & (b > 160) & (b < 225)) > 0.4)


def _blue_height(block: np.ndarray) -> float:
    """How far up the axes (0 bottom, 1 top) the blue V(t) line reaches in these columns."""
    r, b = block[..., 0].astype(int), block[..., 2].astype(int)
    rows = np.flatnonzero(((b > 120) & (b > r + 60)).any(axis=1))
    return 0.0 if not len(rows) else 1.0 - rows.min() / len(block)


def test_the_index_shows_the_whole_bags_v_with_the_drafted_movements_and_what_they_missed(
        synthetic: tuple[Path, Path], tmp_path: Path) -> None:
    import dataclasses

    from carefulness_ros.core.front_end import FrontEndConfig

    bag, truth_csv = synthetic
    base = FrontEndConfig()
    config = dataclasses.replace(base, segmentation=dataclasses.replace(base.segmentation, min_duration_s=1.5))
    draft = draft_annotations(bag, tmp_path / "draft.csv", config, progress=False)
    rows = [(float(r["start_s"]), float(r["end_s"])) for r in _rows(draft.csv)]
    truth = [(float(r["start_s"]), float(r["end_s"])) for r in _rows(truth_csv)]
    missed = [m for m in truth if m[1] < draft.features.duration_s - 0.5
              and not any(_overlap(m, row) > 0 for row in rows)]
    assert rows and missed, (rows, truth)  # movements shorter than 1.5 s have no row
    text = draft.index.read_text()
    assert draft.strips == [tmp_path / "draft_vt" / "vt_001.png"]  # a short bag: one strip
    assert 'src="draft_vt/vt_001.png"' in text and 'id="vt-1"' in text and 'href="#whole"' in text
    assert all(f'<tr id="line-{i + 2}"><td>{i + 2} <a href="#vt-1">' in text for i in range(len(rows)))
    with Image.open(draft.strips[0]) as png:
        span = re.fullmatch(r"draft\.csv V\(t\) 0-(\d+) s", png.info["Title"])
        pixels = np.asarray(png.convert("RGB"))
    assert span and draft.features.duration_s <= int(span[1]) < draft.features.duration_s + 5  # to the end
    left, right, top, bottom = _axes_box(pixels)
    axes = pixels[top + 2:bottom - 1]

    def column(t: float) -> int:
        return round(left + (right - left) * t / int(span[1]))

    for start, end in rows:  # every row's movement is shaded ...
        assert _shaded(axes[:, column((start + end) / 2)]), (start, end)
    for start, end in missed:  # ... and a movement the draft missed shows as an unshaded bump of V(t)
        middle = column((start + end) / 2)
        assert not _shaded(axes[:, middle]), (start, end)
        assert _blue_height(axes[:, column(start):column(end) + 1]) > 0.1, (start, end)
    assert _blue_height(axes[:, column(0.0) + 2:column(0.9)]) < 0.05  # at rest before the first movement


def test_a_longer_bag_gets_one_strip_a_minute_each_linked_from_its_rows(synthetic: tuple[Path, Path], tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from carefulness_ros.eval import annotate

    bag, _ = synthetic
    monkeypatch.setattr(annotate, "STRIP_S", 6.0)  # this short session then needs several strips
    draft = draft_annotations(bag, tmp_path / "long.csv", progress=False)
    count = int(np.ceil(draft.features.duration_s / 6.0))
    assert count >= 2 and [p.name for p in draft.strips] == [f"vt_{k + 1:03d}.png" for k in range(count)]
    text = draft.index.read_text()
    for i, row in enumerate(_rows(draft.csv)):
        strip = 1 + int(float(row["start_s"]) // 6.0)
        assert f'<tr id="line-{i + 2}"><td>{i + 2} <a href="#vt-{strip}">' in text
        assert f'id="vt-{strip}"' in text
    with Image.open(draft.strips[0]) as first, Image.open(draft.strips[-1]) as last:
        assert first.info["Title"] == "long.csv V(t) 0-6 s"
        assert last.info["Title"].startswith(f"long.csv V(t) {6 * (count - 1)}-")
        assert last.width <= first.width  # the same seconds per pixel: the last strip stops after the recording
    (tmp_path / "long_vt" / "vt_099.png").write_bytes(PNG_MAGIC)  # left by a draft of a longer bag
    again = draft_annotations(bag, tmp_path / "long.csv", progress=False)
    assert sorted((tmp_path / "long_vt").iterdir()) == again.strips
