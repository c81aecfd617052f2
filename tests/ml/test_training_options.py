"""Training beyond the paper: reaching/returning as NC, prefixes, the causal variant, fine-tuning, the curve."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.segmentation import Segment
from carefulness_ros.io.bags import ReadReport
from carefulness_ros.io.extract import BagFeatures
from carefulness_ros.ml.curve import learning_curve
from carefulness_ros.ml.infer import CarefulnessClassifier, pad
from carefulness_ros.ml.model import CarefulnessBiLSTM, Normalization
from carefulness_ros.ml.prefixes import prefix_accuracy, samples_at_fraction, samples_at_time
from carefulness_ros.ml.recipe import ModelConfig
from carefulness_ros.ml.store import LoadedModel, load_model, save_model
from carefulness_ros.ml.train import (
    Sample,
    TrainConfig,
    TrainResult,
    collect_samples,
    collect_split,
    prefix,
    split_samples,
    stretch,
    train,
)
from carefulness_ros.synth.session import plan_session, scenario_sessions

S = 1_000_000_000



def _seg(start_s: float, end_s: float) -> Segment:
    n = max(2, round((end_s - start_s) * 15))
    return Segment(round(start_s * S), round(end_s * S), np.full(n, 20.0, np.float32), 1 / 15, 0)


def _features(segments: list[Segment], annotations: list[Annotation]) -> BagFeatures:
    return BagFeatures(Path("bag"), 0, np.zeros(0, np.int64), np.zeros(0, np.float32), segments,
                       [0.0] * len(segments), annotations, ReadReport(Path("bag")))


def test_reaching_and_returning_segments_become_nc_examples_and_split_transports_do_not() -> None:
    a = [Annotation(0 * S, 2 * S, "reach", "", "s1", "shelves"),
         Annotation(3 * S, 6 * S, "transport", "C", "s1", "shelves"),
         Annotation(7 * S, 9 * S, "return", "", "s1", "shelves")]
    segments = [_seg(0.1, 1.9),  # the reach
                _seg(3.0, 5.0),  # the transport's first two thirds: matched
                _seg(5.1, 6.0),  # the transport's tail, cut off by a pause: no label to give it
                _seg(7.2, 8.0)]  # 40% of the return: too little of it
    plain, stats = collect_samples([_features(segments, a)])
    assert [(s.kind, s.label) for s in plain] == [("transport", "C")] and stats.other_segments == 3
    samples, stats = collect_samples([_features(segments, a)], others_as_nc=True)
    assert [(s.kind, s.label) for s in samples] == [("transport", "C"), ("reach", "NC")]
    assert stats.other_used == 1 and samples[1].subject == "s1"
    assert len(samples[1].speeds) == len(segments[0].speeds)


def _kinematic(subjects: int, seed: int, others: bool = False) -> list[Sample]:
    """Ground-truth hand speed profiles in px/s (~290 px per metre), reaching/returning as NC if asked."""
    rng = np.random.default_rng(seed)
    out = []
    for spec in scenario_sessions("shelves", subjects, seed):
        for m in plan_session("shelves", spec.subject, spec.seed).movements:
            if m.kind != "transport" and not others:
                continue
            px = m.speed_profile() * 290.0
            px = px[px > 20.0] + rng.normal(0, 3, int((px > 20.0).sum()))
            if len(px) >= 8:
                out.append(Sample(px.astype(np.float32), m.label if m.kind == "transport" else "NC",
                                  spec.subject.subject_id, "shelves", "synthetic", m.kind))
    return out


def test_subject_split_keeps_each_subjects_other_movements_with_them() -> None:
    samples = _kinematic(5, seed=3, others=True)
    train_set, val_set, test_set = split_samples(samples, TrainConfig())
    for part in (train_set, val_set, test_set):
        assert {s.subject for s in part if not s.is_transport} <= {s.subject for s in part if s.is_transport}
    _, _, random_test = split_samples(samples, TrainConfig(split="random"))
    assert 0 < sum(not s.is_transport for s in random_test) < len(random_test)


def test_training_on_other_movements_makes_them_nc_and_reports_it() -> None:
    samples = _kinematic(6, seed=5, others=True)
    config = TrainConfig(seed=0, epochs=60)
    train_set, val_set, test_set = split_samples(samples, config)
    result = train(train_set, val_set, test_set, config, progress=False)
    assert result.test["sequences"] == sum(s.is_transport for s in test_set)
    assert result.test["other_movements"]["sequences"] == sum(not s.is_transport for s in test_set)
    assert result.test["other_movements"]["nc_fraction"] > 0.8
    assert result.test["accuracy"] > 0.75
    calibration = result.test["calibration"]
    assert calibration["temperature"] == result.temperature > 0
    assert calibration["calibrated"]["n"] == result.test["sequences"]


def test_prefix_augmented_causal_training_is_reproducible_and_good_on_half_movements() -> None:
    samples = _kinematic(6, seed=5)
    config = TrainConfig(seed=1, epochs=40, prefix_augment=True)
    parts = split_samples(samples, config)
    causal = ModelConfig(bidirectional=False)
    result = train(*parts, config, causal, progress=False)
    again = train(*parts, config, causal, progress=False)
    assert again.test == result.test
    assert not result.module.config.bidirectional
    transports = parts[2]
    table = prefix_accuracy(CarefulnessClassifier(result.loaded()), [s.speeds for s in transports],
                            [s.label for s in transports])
    assert table["by_fraction_seen"]["1"]["accuracy"] == pytest.approx(result.test["accuracy"], abs=1e-4)
    assert table["by_fraction_seen"]["0.5"]["accuracy"] > 0.6  # chance is 0.5


def test_a_causal_model_is_also_blind_to_padding() -> None:
    torch.manual_seed(0)
    model = CarefulnessBiLSTM(ModelConfig(bidirectional=False)).eval()
    seq = np.linspace(5, 60, 17).astype(np.float32)
    x, lengths = pad([seq, np.ones(40, np.float32)])
    x[0, len(seq):, 0] = 999.0
    with torch.no_grad():
        assert torch.allclose(model(x, lengths)[0], model(pad([seq])[0], torch.tensor([17]))[0], atol=1e-6)


def test_prefixes_are_labelled_as_the_whole_and_never_empty() -> None:
    s = Sample(np.arange(10, dtype=np.float32), "C", "s", "shelves", "b")
    assert len(prefix(s, 0.25).speeds) == 3 and prefix(s, 0.25).label == "C"
    assert len(prefix(s, 0.01).speeds) == 2 and len(prefix(s, 1.0).speeds) == 10
    assert [samples_at_fraction(20, f) for f in (0.25, 0.5, 0.75, 1.0)] == [5, 10, 15, 20]
    assert [samples_at_time(t, 15.0) for t in (0.0, 0.5, 1.0, 1.5)] == [1, 8, 16, 23]


class _SaysCarefulWhenLong:
    """A stand-in classifier: C once more than 10 samples have been seen."""

    def predict_batch(self, sequences: list[np.ndarray], baselines: object = None) -> list[object]:
        from carefulness_ros.ml.infer import Prediction

        return [Prediction("C" if len(s) > 10 else "NC", 0.5, (0.5, 0.5)) for s in sequences]


def test_prefix_accuracy_table_by_hand() -> None:
    seqs = [np.ones(n, np.float32) for n in (8, 16, 24, 40)]
    labels = ["NC", "C", "C", "C"]
    table = prefix_accuracy(_SaysCarefulWhenLong(), seqs, labels)  # type: ignore[arg-type]
    assert table["final_accuracy"] == 1.0
    # half: 4, 8, 12, 20 samples -> NC NC C C: right for 8 (NC), 24, 40
    assert table["by_fraction_seen"]["0.5"] == {"n": 4, "accuracy": 0.75, "of_final": 0.75}
    # 0.5 s at 15 Hz = 8 samples: the 8-sample movement has ended (NC, right); the 16, 24 and 40 sample
    # movements are still moving and still read NC -> wrong
    assert table["by_time_since_onset_s"]["0.5"] == {"n": 4, "accuracy": 0.25, "of_final": 0.25,
                                                     "still_moving": 3, "accuracy_still_moving": 0.0}
    # 1.0 s = 16 samples: everyone right; still moving are the 24 and 40 sample ones
    assert table["by_time_since_onset_s"]["1"]["accuracy"] == 1.0
    assert table["by_time_since_onset_s"]["1"]["still_moving"] == 2


def test_fine_tuning_starts_from_the_model_and_never_ends_worse_on_validation(tmp_path: Path) -> None:
    base_parts = split_samples(_kinematic(6, seed=5), TrainConfig(seed=0))
    base = train(*base_parts, TrainConfig(seed=0, epochs=30), progress=False)
    save_model(tmp_path / "base", base.module, base.normalization, {"calibration": base.calibration})
    init = load_model(tmp_path / "base")
    new_lab = _kinematic(3, seed=9)
    parts = split_samples(new_lab, TrainConfig(split="random", seed=2))
    config = TrainConfig(seed=2, epochs=15, learning_rate=1e-3)
    tuned = train(*parts, config, progress=False, init=init)
    assert tuned.normalization == init.normalization
    epoch0 = train(*parts, TrainConfig(seed=2, epochs=1, learning_rate=1e-9, patience=1), progress=False, init=init)
    for k, v in init.module.state_dict().items():  # a step too small to help: the init weights are kept
        assert torch.equal(epoch0.module.state_dict()[k], v)
    assert epoch0.best_epoch == 0
    assert min(r["val_loss"] for r in tuned.history) >= 0 and tuned.best_epoch >= 0
    with pytest.raises(ValueError, match="init model"):
        train(*parts, config, ModelConfig(bidirectional=False), progress=False, init=init)


def test_learning_curve_trains_on_nested_subject_sets_and_tests_on_the_others() -> None:
    samples = _kinematic(5, seed=7)
    subjects = sorted({s.subject for s in samples})
    test = [s for s in samples if s.subject == subjects[0]]
    pool = [s for s in samples if s.subject != subjects[0]]
    curve = learning_curve(pool, test, sizes=(1, 2), config=TrainConfig(epochs=8), draws=2, progress=False)
    runs = curve["runs"]
    assert len(runs) == 4 and curve["test_subjects"] == [subjects[0]]
    for d in (0, 1):
        one, two = (next(r for r in runs if r["draw"] == d and r["subjects"] == n) for n in (1, 2))
        assert set(one["train_subjects"]) < set(two["train_subjects"]) and subjects[0] not in two["train_subjects"]
    assert [row["draws"] for row in curve["summary"]] == [2, 2]
    with pytest.raises(ValueError, match="pool has 4"):
        learning_curve(pool, test, sizes=(5,), progress=False)
    torch.manual_seed(0)
    init = LoadedModel(CarefulnessBiLSTM(ModelConfig()), Normalization(30.0, 20.0), "untrained", "ab" * 32, {})
    with_init = learning_curve(pool, test, sizes=(1,), init=init, config=TrainConfig(epochs=3), progress=False)
    assert [(r["subjects"], r["start"]) for r in with_init["summary"]] == [(0, "init"), (1, "scratch"), (1, "init")]
    assert with_init["runs"][0]["train_subjects"] == [] and with_init["init"]["sha256"] == "ab" * 32


def test_train_refuses_a_broken_init_model_in_one_line(tmp_path: Path) -> None:
    from tests.conftest import cli

    (tmp_path / "bad.json").write_text("{}")
    (tmp_path / "bad.safetensors").write_bytes(b"")
    r = cli("train", str(tmp_path), "--init", str(tmp_path / "bad"), "--out", str(tmp_path / "m"))
    assert r.returncode == 1, r.stderr
    assert "--init" in r.stderr and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "m.json").exists()


def test_loss_weights_of_other_and_prefix_examples() -> None:
    from carefulness_ros.ml.train import _weights

    s = Sample(np.arange(10, dtype=np.float32), "C", "s", "shelves", "b")
    reach = Sample(np.arange(10, dtype=np.float32), "NC", "s", "shelves", "b", "reach")
    config = TrainConfig(other_weight=0.5, prefix_weight=0.25)
    assert _weights([s, s], config) is None  # plain transports: the paper's unweighted mean
    w = _weights([s, reach, prefix(s, 0.5), prefix(reach, 0.5)], config)
    assert w is not None and w.tolist() == [1.0, 0.5, 0.25, 0.125]


def test_a_random_split_of_very_few_sequences_still_has_a_validation_set() -> None:
    """Two transports of each class and two reaches (a first session of a new lab): 8 % rounds to none."""
    from carefulness_ros.ml.train import split_samples

    data = [Sample(np.arange(10, dtype=np.float32), label, "s", "shelves", "b") for label in ("C", "C", "NC", "NC")]
    data += [Sample(np.arange(10, dtype=np.float32), "NC", "s", "shelves", "b", "reach") for _ in range(2)]
    train_set, val_set, test_set = split_samples(data, TrainConfig(split="random", seed=0))
    assert len(val_set) == 3 and len(train_set) == 3 and test_set == []  # one of each group validates
    assert sorted(s.label for s in val_set if s.is_transport) == ["C", "NC"]
    big = [Sample(np.arange(10, dtype=np.float32), label, "s", "shelves", "b") for label in ("C", "NC") * 50]
    assert [len(p) for p in split_samples(big, TrainConfig(split="random", seed=0))] == [72, 8, 20]  # unchanged


def test_stretching_resamples_the_speed_profile_over_a_longer_or_shorter_path() -> None:
    s = Sample(np.array([0.0, 10.0, 20.0, 10.0, 0.0], np.float32), "NC", "s", "shelves", "b")
    longer = stretch(s, 2.0)
    assert len(longer.speeds) == 10 and longer.label == "NC" and longer.speeds.dtype == np.float32
    assert longer.speeds[0] == 0.0 and longer.speeds[-1] == 0.0 and longer.speeds.max() <= 20.0
    assert longer.speeds.sum() == pytest.approx(2.0 * s.speeds.sum(), rel=0.15)  # twice the path, same speeds
    np.testing.assert_allclose(stretch(s, 0.6).speeds, [0.0, 20.0, 0.0])  # 3 samples at 0, 2, 4
    assert stretch(s, 1.0) is s and len(stretch(s, 0.01).speeds) == 2
    with pytest.raises(ValueError, match="stretch_augment"):
        train([s], [s], [], TrainConfig(stretch_augment=0.5), progress=False)


def test_stretch_augmentation_stops_a_longer_path_from_reading_as_careful() -> None:
    # careful transports take longer over the same path; a model that learnt duration alone calls a not-careful
    # transport over a longer path careful (Advanced Table); trained on stretched copies it reads the speeds too
    samples = _kinematic(6, seed=5)
    config = TrainConfig(seed=0, epochs=40, calibration="none")
    train_set, val_set, test_set = split_samples(samples, config)
    longer_nc = [stretch(s, 1.5) for s in test_set if s.label == "NC"]

    def nc_share(result: TrainResult) -> float:
        predictions = CarefulnessClassifier(result.loaded()).predict_batch([s.speeds for s in longer_nc])
        return float(np.mean([p.label == "NC" for p in predictions]))

    plain = train(train_set, val_set, test_set, config, progress=False)
    stretched = train(train_set, val_set, test_set, replace(config, stretch_augment=1.6), progress=False)
    assert nc_share(stretched) > nc_share(plain) + 0.2
    assert stretched.test["accuracy"] > 0.75  # the unstretched held-out transports are still read


def _paced_stream(subject: str, pace: float, trials: int, rng: np.random.Generator) -> BagFeatures:
    """One person's stream: reach, transport (C slow, NC brisk), return, trial after trial; `pace` stretches
    every movement of the stream in time at the same speeds (a scene whose paths are all longer)."""
    segments, annotations, t = [], [], 1.0
    for k in range(trials):
        label = "C" if k % 2 else "NC"
        for kind, duration in (("reach", 1.0), ("transport", 2.0 if label == "C" else 1.4), ("return", 1.0)):
            d = duration * pace * rng.uniform(0.92, 1.08)
            n = round(d * 15)
            speeds = (90.0 * np.sin(np.linspace(0.1, np.pi - 0.1, n))).astype(np.float32)
            start, end = round(t * S), round((t + d) * S)
            segments.append(Segment(start, end, speeds, 1 / 15, len(segments)))
            annotations.append(Annotation(start, end, kind, label if kind == "transport" else "", subject, "paced"))
            t += d + 0.5
    return BagFeatures(Path(f"{subject}.bag"), 0, np.zeros(0, np.int64), np.zeros(0, np.float32), segments,
                       [0.0] * len(segments), annotations, ReadReport(Path(f"{subject}.bag")))


def test_the_persons_baseline_carries_careful_over_to_longer_paths() -> None:
    # trained on streams of about one pace, tested on one whose every movement lasts 1.45 times longer at the
    # same speeds: its brisk transports look like the others' careful ones; only the baseline (the stream's own
    # reaches and returns) tells them apart
    rng = np.random.default_rng(7)
    train_bags = [_paced_stream(f"p{i}", pace, 12, rng) for i, pace in enumerate((0.9, 0.95, 1.0, 1.05, 1.1, 1.0))]
    slow = _paced_stream("slow", 1.45, 12, rng)
    config = TrainConfig(seed=0, epochs=40, calibration="none", split="random")
    accuracy = {}
    for name, inputs in (("absolute", ("speed", "elapsed", "path")),
                         ("relative", ("speed_rel", "elapsed_rel", "path_rel"))):
        model_config = ModelConfig(inputs=inputs)
        samples, _, (train_set, val_set, _), baseline = collect_split(train_bags, config, model_config)
        assert (baseline is None) == (name == "absolute")
        result = train(train_set, val_set, [], config, model_config, progress=False, baseline=baseline)
        test, _ = collect_samples([slow], others_as_nc=True, baseline=baseline)
        transports = [s for s in test if s.is_transport]
        predictions = CarefulnessClassifier(result.loaded()).predict_batch([s.speeds for s in transports],
                                                                           [s.baseline for s in transports])
        accuracy[name] = np.mean([p.label == s.label for p, s in zip(predictions, transports, strict=True)])
    assert accuracy["relative"] >= 0.9
    assert accuracy["absolute"] <= 0.7
