"""A stream's labels with the person's baseline: the same earlier movements offline and in the node."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from carefulness_ros.core.early import Prefix
from carefulness_ros.core.segmentation import Segment
from carefulness_ros.ml.errors import ModelError
from carefulness_ros.ml.infer import CarefulnessClassifier
from carefulness_ros.ml.store import load_model
from carefulness_ros.ml.stream import StreamClassifier

S = 1_000_000_000


def _segments(n: int = 6) -> list[Segment]:
    rng = np.random.default_rng(3)
    out = []
    for k in range(n):
        samples = int(rng.integers(15, 45))
        speeds = (rng.uniform(30, 90) * np.sin(np.linspace(0.1, np.pi - 0.1, samples))).astype(np.float32)
        start = k * 5 * S
        out.append(Segment(start, start + samples * S // 15, speeds, 1 / 15, k))
    return out


def test_the_baseline_moves_the_labels_and_follows_the_earlier_movements(random_baseline_model: Path) -> None:
    classifier = CarefulnessClassifier(random_baseline_model)
    stream = StreamClassifier(classifier)
    assert stream.reads_baseline
    segments = _segments()
    finals = [stream.final(s)[0].p_careful for s in segments]
    with_prior = [classifier.predict(s.speeds).p_careful for s in segments]
    assert finals[0] == pytest.approx(with_prior[0])  # nothing seen yet: the prior
    assert max(abs(a - b) for a, b in zip(finals[1:], with_prior[1:], strict=True)) > 1e-3  # it is read
    # a provisional label of the next movement reads the baseline of all of them, as its final will
    prefix = Prefix(len(segments) * 5 * S, len(segments) * 5 * S + S, segments[0].speeds[:15])
    expected = classifier.predict(prefix.speeds, stream.baseline_at(prefix.start_ns)).p_careful
    assert stream.on_prefix(prefix)[-1].p_careful == pytest.approx(expected)
    assert stream.counters()["baseline_movements"] == 3  # the card's window
    stream.reset()
    assert stream.on_prefix(prefix)[-1].p_careful == pytest.approx(classifier.predict(prefix.speeds).p_careful)


def test_a_model_without_baseline_is_the_plain_classifier(random_model: Path) -> None:
    classifier = CarefulnessClassifier(random_model)
    stream = StreamClassifier(classifier)
    assert not stream.reads_baseline and stream.counters() == {}
    for s in _segments(3):
        assert stream.final(s)[0].p_careful == classifier.predict(s.speeds).p_careful


@pytest.mark.parametrize(("change", "problem"), [
    (lambda card: card.pop("baseline"), "read the person's baseline but the card has none"),
    (lambda card: card["baseline"]["prior"].update(peak=-1), "baseline is malformed"),
    (lambda card: card["baseline"].update(quantile=3), "baseline is malformed"),
])
def test_a_card_whose_baseline_is_missing_or_wrong_is_refused(random_baseline_model: Path, tmp_path: Path,
                                                               change, problem: str) -> None:
    for suffix in (".json", ".safetensors"):
        shutil.copy(random_baseline_model.with_name(random_baseline_model.name + suffix), tmp_path / f"m{suffix}")
    card = json.loads((tmp_path / "m.json").read_text())
    change(card)
    (tmp_path / "m.json").write_text(json.dumps(card))
    with pytest.raises(ModelError, match=problem):
        load_model(tmp_path / "m")
