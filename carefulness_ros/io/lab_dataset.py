"""The lab's dataset (cam_<N>/<participant>/<trial>/ YARP dumps, a trial workbook) as one bag per participant.

Each trial folder is a yarpdatadumper image dump; a participant's trials go into one bag in trial order, on the
dumps' own clock, so the time between trials stays in the bag as a gap. The workbook (sheet "Trial description")
gives every trial number its label (Carefulness C/NC), the same 80-trial sequence for every participant.

Every trial holds a reach, the transport and a return. The transport is found by the default front end: the
participant's bag runs through flow, velocity and segmentation as `carefulness evaluate` runs them, and
choose_transport() picks among the segments whose middle lies in the trial's time span: with three (reach,
transport, return) the middle one, with any other number the longest. A trial with no segment is not annotated.
"""

from __future__ import annotations

import re
import shutil
import zipfile
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.segmentation import Segment
from carefulness_ros.io.annotations import write_csv
from carefulness_ros.io.errors import ImporterError, WorkbookError
from carefulness_ros.io.image_folder import (
    BagOptions,
    FrameStream,
    ImportSummary,
    check_output,
    natural_key,
    staged_output,
    write_streams,
)
from carefulness_ros.io.yarp import dump_stream, read_dump

SHEET = "Trial description"
COLUMNS = ("Block", "Trial Number", "Weight", "Carefulness", "Object Position", "Shelf level", "Position",
           "Position Label", "Position Nr")
REQUIRED = ("Trial Number", "Carefulness")
FAMILIARIZATION_TRIALS = 16  # trials 1-16 of the sequence are the familiarization block
SUMMARY_FILE = "import-summary.txt"  # written into the output; marks it as one --force may replace
IMAGE_TOPIC = "camera/image_raw"
TRIALS_SHOWN = 8  # trial numbers a summary lists before "and N more"


@dataclass(frozen=True)
class TrialDescription:
    """One row of the workbook."""

    number: int
    label: str  # C or NC
    cells: tuple[tuple[str, str], ...] = ()  # every column of the row, as text

    def get(self, column: str) -> str:
        return dict(self.cells).get(column, "")


def _text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value).strip()


def read_workbook(path: Path) -> dict[int, TrialDescription]:
    """Trial number -> its row, from the sheet "Trial description"; WorkbookError naming what is wrong."""
    import openpyxl
    from openpyxl.utils.exceptions import InvalidFileException

    if not path.is_file():
        raise WorkbookError(f"{path}: no such workbook; give the dataset's .xlsx trial description with --trials")
    try:
        book = openpyxl.load_workbook(path, read_only=True, data_only=True)
    except (InvalidFileException, zipfile.BadZipFile, KeyError, OSError, ValueError) as err:
        raise WorkbookError(f"{path}: cannot be read as an .xlsx workbook ({type(err).__name__}); save it from "
                            "the spreadsheet program as Excel Workbook (.xlsx)") from err
    try:
        if SHEET not in book.sheetnames:
            raise WorkbookError(f"{path}: has no sheet {SHEET!r} (sheets: {', '.join(book.sheetnames)}); give the "
                                "dataset's trial workbook")
        rows = [[_text(v) for v in row] for row in book[SHEET].iter_rows(values_only=True)]
    finally:
        book.close()
    header_at = next((i for i, row in enumerate(rows[:20]) if "trial number" in (c.lower() for c in row)), None)
    if header_at is None:
        raise WorkbookError(f"{path}: sheet {SHEET!r} has no header row with a 'Trial Number' column "
                            f"(expected the columns {', '.join(COLUMNS)})")
    header = rows[header_at]
    names = {c.lower(): i for i, c in enumerate(header) if c}
    missing = [c for c in REQUIRED if c.lower() not in names]
    if missing:
        raise WorkbookError(f"{path}: sheet {SHEET!r} has no column {', '.join(missing)} (its header row "
                            f"{header_at + 1} names {', '.join(c for c in header if c)})")
    number_col, label_col = names["trial number"], names["carefulness"]
    trials: dict[int, TrialDescription] = {}
    for rowno, row in enumerate(rows[header_at + 1:], start=header_at + 2):
        if not any(row):
            continue
        cell = row[number_col] if number_col < len(row) else ""
        label = (row[label_col] if label_col < len(row) else "").upper()
        if not re.fullmatch(r"\d+", cell) or int(cell) < 1:
            raise WorkbookError(f"{path}: sheet {SHEET!r} row {rowno}: Trial Number {cell!r} is not a trial number "
                                "(1, 2, ...)")
        if label not in ("C", "NC"):
            raise WorkbookError(f"{path}: sheet {SHEET!r} row {rowno}: Carefulness {label!r} must be C or NC")
        number = int(cell)
        if number in trials:
            raise WorkbookError(f"{path}: sheet {SHEET!r} row {rowno}: trial {number} is described twice")
        cells = tuple((h, row[i] if i < len(row) else "") for i, h in enumerate(header) if h)
        trials[number] = TrialDescription(number, label, cells)
    if not trials:
        raise WorkbookError(f"{path}: sheet {SHEET!r} describes no trial below its header row")
    return trials


@dataclass(frozen=True)
class Trial:
    number: int
    path: Path  # the dump folder (the trial folder, or the one dump inside it)


@dataclass
class Participant:
    name: str
    path: Path
    trials: list[Trial]
    ignored: list[str] = field(default_factory=list)  # folders in it that are no dumps


def _dump_folder(folder: Path) -> Path | None:
    if (folder / "data.log").is_file():
        return folder
    inner = [p.parent for p in folder.glob("*/data.log")]
    return inner[0] if len(inner) == 1 else None


def _trials(folder: Path) -> tuple[list[Trial], list[str]]:
    trials: dict[int, Trial] = {}
    ignored: list[str] = []
    for sub in sorted((p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")),
                      key=lambda p: natural_key(p.name)):
        dump = _dump_folder(sub)
        if dump is None:
            ignored.append(sub.name)
            continue
        digits = re.findall(r"\d+", sub.name)
        if not digits:
            raise ImporterError(f"{sub}: the trial folder's name holds no trial number; name it after its trial "
                                "(for example trial_07)")
        number = int(digits[-1])
        if number in trials:
            raise ImporterError(f"{sub} and {trials[number].path} both hold trial {number}; keep one of them")
        trials[number] = Trial(number, dump)
    return [trials[n] for n in sorted(trials)], ignored


def find_participants(root: Path, camera: int, names: Sequence[str] | None = None) -> list[Participant]:
    """The participants of ROOT/cam_<camera>/ (all, or those named) with their trial dumps in trial order."""
    if not root.is_dir():
        raise ImporterError(f"{root}: no such folder; give the dataset's root folder (it holds cam_0, cam_1, ...)")
    cam = root / f"cam_{camera}"
    if not cam.is_dir():
        cameras = ", ".join(sorted(p.name for p in root.glob("cam_*") if p.is_dir())) or "no cam_<N> folder at all"
        raise ImporterError(f"{root} has no {cam.name} (it has {cameras}); choose a camera with --camera")
    folders = sorted((p for p in cam.iterdir() if p.is_dir() and not p.name.startswith(".")),
                     key=lambda p: natural_key(p.name))
    if names:
        known = {p.name: p for p in folders}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ImporterError(f"{cam} has no participant {', '.join(unknown)} (participants: "
                                f"{', '.join(known) or 'none'})")
        folders = [known[n] for n in names]
    if not folders:
        raise ImporterError(f"{cam} holds no participant folders")
    participants = []
    for folder in folders:
        trials, ignored = _trials(folder)
        participants.append(Participant(folder.name, folder, trials, ignored))
    if not any(p.trials for p in participants):
        raise ImporterError(f"{cam}: no participant folder holds a trial dump (a folder with data.log)")
    return participants


@dataclass(frozen=True)
class TrialMovements:
    """The segments detected in one trial, and which of them is its transport."""

    segments: tuple[Segment, ...]
    transport: int | None  # index into segments; None: the trial is not annotated
    rule: str  # how it was chosen: "middle of 3", "longest of N", "no segment"


def choose_transport(segments: Sequence[Segment], start_ns: int, end_ns: int) -> TrialMovements:
    """The trial's transport among the segments whose middle lies in [start_ns, end_ns]: with three segments
    (reach, transport, return) the middle one, with any other number the longest; none without a segment."""
    inside = tuple(s for s in segments if start_ns <= (s.start_ns + s.end_ns) // 2 <= end_ns)
    if not inside:
        return TrialMovements((), None, "no segment")
    if len(inside) == 3:
        return TrialMovements(inside, 1, "middle of 3")
    longest = max(range(len(inside)), key=lambda i: inside[i].end_ns - inside[i].start_ns)
    return TrialMovements(inside, longest, f"longest of {len(inside)}")


def trial_annotations(movements: TrialMovements, label: str, subject: str) -> list[Annotation]:
    """The trial's segments as annotations: the transport with `label`, around it reach and return when there
    are three, else other movements."""
    out = []
    for i, s in enumerate(movements.segments):
        if i == movements.transport:
            kind = "transport"
        elif len(movements.segments) == 3:
            kind = "reach" if i == 0 else "return"
        else:
            kind = "other"
        out.append(Annotation(s.start_ns, s.end_ns, kind, label if kind == "transport" else "", subject))
    return out


@dataclass
class ParticipantSummary:
    """What was imported for one participant."""

    name: str
    bag: ImportSummary
    trials: list[int]
    rules: Counter[str] = field(default_factory=Counter)  # how each trial's transport was chosen
    labels: Counter[str] = field(default_factory=Counter)
    not_annotated: list[int] = field(default_factory=list)  # trials with no segment
    unlabelled: list[int] = field(default_factory=list)  # annotated trials the workbook does not describe

    @property
    def transports(self) -> int:
        return sum(n for rule, n in self.rules.items() if rule != "no segment")

    def sentence(self) -> str:
        rules = ", ".join(f"{n} as the {rule}" for rule, n in sorted(self.rules.items()) if rule != "no segment")
        text = (f"{self.name}: {len(self.trials)} trials ({_numbers(self.trials)}), {self.bag.topics[0].sentence()}; "
                f"{self.transports} transports found ({rules or 'none'})")
        if self.labels:
            text += f", labelled {self.labels['C']} C and {self.labels['NC']} NC"
        if self.not_annotated:
            text += (f"; {len(self.not_annotated)} trials not annotated, no segment detected in them (trials "
                     f"{_numbers(self.not_annotated)})")
        if self.unlabelled:
            text += (f"; {len(self.unlabelled)} trials not in the workbook, left unlabelled (trials "
                     f"{_numbers(self.unlabelled)})")
        return text + "."


def _numbers(numbers: Sequence[int]) -> str:
    shown = ", ".join(map(str, numbers[:TRIALS_SHOWN]))
    return shown + (f" and {len(numbers) - TRIALS_SHOWN} more" if len(numbers) > TRIALS_SHOWN else "")


@dataclass
class DatasetSummary:
    """What import_dataset wrote: one paragraph, the totals first, then a sentence per participant."""

    out: Path
    participants: list[ParticipantSummary]
    notes: list[str] = field(default_factory=list)

    def paragraph(self) -> str:
        trials = sum(len(p.trials) for p in self.participants)
        missing = sum(len(p.not_annotated) for p in self.participants)
        head = (f"wrote {self.out}: {len(self.participants)} participant bags with {trials} trials, "
                f"{sum(p.transports for p in self.participants)} transports annotated, {missing} trials not "
                "annotated (no segment)")
        return " ".join([head + "".join(f"; {n}" for n in self.notes) + ".",
                         *(p.sentence() for p in self.participants)])


def _participant_stream(participant: Participant, trials: Sequence[Trial], rx_time: bool) -> tuple[
        FrameStream, list[tuple[int, int, int]]]:
    """The participant's trials as one stream (trial order must be time order), and each trial's (number, first
    stamp, last stamp [ns])."""
    stream = FrameStream(IMAGE_TOPIC, str(participant.path), [])
    spans: list[tuple[int, int, int]] = []
    lost: list[tuple[int, int]] = []
    notes: dict[str, list[int]] = {}
    for trial in trials:
        part = dump_stream(read_dump(trial.path), IMAGE_TOPIC, rx_time)
        for note in part.notes:
            notes.setdefault(note, []).append(trial.number)
        if not part.frames:
            stream.notes.append(f"trial {trial.number} has no timed frame")
            continue
        first, last = part.frames[0][0], part.frames[-1][0]
        if spans and first <= spans[-1][2]:
            raise ImporterError(f"{trial.path} (trial {trial.number}) starts before trial {spans[-1][0]} ends; "
                                "the trials' logs must follow each other in time, so check which folder holds "
                                "which trial")
        spans.append((trial.number, first, last))
        stream.frames += part.frames
        folder = trial.path.relative_to(participant.path).as_posix()
        for reason, names in part.skipped.items():
            for name in names:
                stream.skip(reason, f"{folder}/{name}")
        if part.lost:
            lost.append((trial.number, part.lost))
    for note, numbers in notes.items():  # a note every dump shares is said once
        stream.notes.append(f"{'every trial' if len(numbers) == len(trials) else 'trials ' + _numbers(numbers)}: "
                            f"{note}")
    stream.lost = sum(n for _, n in lost)
    if lost:
        worst = sorted(lost, key=lambda tn: -tn[1])[:5]
        stream.lost_detail = (f"{stream.lost} frames lost in {len(lost)} of {len(spans)} trials by the dumps' "
                              "counters and time gaps (" + ", ".join(f"trial {t}: {n}" for t, n in worst) + ")")
    else:
        stream.lost_detail = "no frame lost (counters and times continuous in every trial)"
    return stream, spans


def _annotate(segments: Sequence[Segment], spans: Sequence[tuple[int, int, int]],
              labels: dict[int, TrialDescription], summary: ParticipantSummary) -> tuple[list[Annotation],
                                                                                         list[Annotation]]:
    """(annotations for the bag: labelled trials only, annotations for the CSV: every annotated trial)."""
    in_bag: list[Annotation] = []
    in_csv: list[Annotation] = []
    for number, first, last in spans:
        movements = choose_transport(segments, first, last)
        summary.rules[movements.rule] += 1
        if movements.transport is None:
            summary.not_annotated.append(number)
            continue
        described = labels.get(number)
        annotations = trial_annotations(movements, described.label if described else "", summary.name)
        in_csv += annotations
        if described is not None:
            summary.labels[described.label] += 1
            in_bag += annotations
        elif labels:
            summary.unlabelled.append(number)
    return in_bag, in_csv


def import_dataset(root: Path, out: Path, camera: int = 0, workbook: Path | None = None,
                   participants: Sequence[str] | None = None, skip_familiarization: bool = False,
                   rx_time: bool = False, options: BagOptions | None = None, force: bool = False, workers: int = 2,
                   progress: bool = True) -> DatasetSummary:
    """One bag per participant in the new folder `out` (`out`/<participant>/, its annotation CSV
    `out`/<participant>.csv, and import-summary.txt), transports annotated as the module docstring says.

    The bag carries the annotations of the trials the workbook labels; the CSV every annotated trial (unlabelled
    ones as draft rows). All logs and the workbook are read before anything is written.
    """
    from carefulness_ros.io.extract import extract_many

    check_output(out, force, SUMMARY_FILE)
    labels = read_workbook(workbook) if workbook is not None else {}
    found = find_participants(root, camera, participants)
    notes: list[str] = []
    if workbook is None:
        notes.append("without a --trials workbook the transports are unlabelled draft rows in the CSVs: write C or "
                     "NC in their label and evaluate with --annotations")
    plans = []
    for p in found:
        trials = [t for t in p.trials if not (skip_familiarization and t.number <= FAMILIARIZATION_TRIALS)]
        if not trials:
            notes.append(f"{p.name} has no trial to import" + (" after the familiarization block" if p.trials else ""))
            continue
        stream, spans = _participant_stream(p, trials, rx_time)
        if p.ignored:
            stream.notes.append(f"folders without a dump ignored: {', '.join(p.ignored)}")
        if len(trials) < len(p.trials):
            stream.notes.append(f"{len(p.trials) - len(trials)} familiarization trials left out")
        plans.append((p, stream, spans))
    if not plans:
        raise ImporterError(f"{root}: no trial to import")
    with staged_output(out, force, SUMMARY_FILE) as target:
        target.mkdir()
        work = target.parent / (out.name + ".frames")  # the frames alone, for the front end
        work.mkdir()
        for p, stream, _ in plans:
            write_streams([stream], work / p.name, options, progress=progress, desc=f"frames of {p.name}")
        outcomes = extract_many([work / p.name for p, _, _ in plans], None, workers=workers, use_cache=False,
                                progress=progress, desc="find transports")
        summaries = []
        for (p, stream, spans), outcome in zip(plans, outcomes, strict=True):
            if outcome.features is None:
                raise ImporterError(f"{p.path}: the front end could not read its frames ({outcome.error})")
            summary = ParticipantSummary(p.name, ImportSummary(out / p.name, "", []), [n for n, _, _ in spans])
            in_bag, in_csv = _annotate(outcome.features.segments, spans, labels, summary)
            summary.bag = write_streams([stream], target / p.name, options, annotations=in_bag, progress=progress,
                                        desc=f"bag of {p.name}")
            summary.bag.out = out / p.name
            write_csv(target / f"{p.name}.csv", in_csv, summary.bag.topics[0].first_ns)
            summaries.append(summary)
        shutil.rmtree(work)
        result = DatasetSummary(out, summaries, notes)
        (target / SUMMARY_FILE).write_text(result.paragraph() + "\n")
    return result
