"""`carefulness train`, `learning-curve` and `ceiling`: sequences from bags with the live stage code, then training."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from carefulness_ros.cli.args import (
    ANNOTATIONS_DEFAULT,
    add_list_option,
    add_path_list_option,
    add_research_parser,
    positive_int,
    refuse_csv_inputs,
)
from carefulness_ros.cli.front_end_args import add_front_end_arguments
from carefulness_ros.cli.output import add_json_option, write_json
from carefulness_ros.ml.inputs import INPUTS
from carefulness_ros.ml.recipe import CALIBRATIONS, MAX_MEMBERS, SHIPPED_MODEL, SHIPPED_RECIPE

if TYPE_CHECKING:
    from carefulness_ros.core.front_end import FrontEndConfig
    from carefulness_ros.io.extract import BagFeatures
    from carefulness_ros.ml.store import LoadedModel
    from carefulness_ros.ml.train import MatchStats, Sample

CURVE_CALIBRATION = "validation"  # learning-curve's many runs would cost K extra trainings each with crossfit
CURVE_SIZES = (1, 2, 4)
CEILING_SEEDS = (0, 1, 2, 3)


def _add_data_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("inputs", nargs="+", type=Path, metavar="BAG_OR_DIR", help="bags, or directories holding bags")
    add_path_list_option(p, "--annotations", metavar="CSV", help="a start_s,end_s,movement,label CSV per bag, in "
                         "the bags' order", default=ANNOTATIONS_DEFAULT)
    p.add_argument("--image-topic", default=None, help="image topic (default: the bag's only image topic)")
    p.add_argument("--workers", type=positive_int, default=2, help="processes for extraction (default: %(default)s)")
    p.add_argument("--no-cache", action="store_true", help="recompute optical flow even when cached")
    add_front_end_arguments(p, "the front end (--front-end's); the whole configuration is recorded in the model card",
                            "the V(t) features come from (default: default)")


def _add_recipe_arguments(p: argparse.ArgumentParser) -> None:
    """How each network is trained (the shipped models' recipe by default): the options `ceiling` shares with
    `train` and `learning-curve`."""
    r, m = SHIPPED_RECIPE, SHIPPED_MODEL
    p.add_argument("--epochs", type=int, default=r.epochs, help="maximum epochs; early stopping ends sooner "
                   "(default: %(default)s)")
    p.add_argument("--learning-rate", type=float, default=r.learning_rate,
                   help="Adam's initial learning rate (default: %(default)s)")
    p.add_argument("--others-as-nc", action=argparse.BooleanOptionalAction, default=r.others_as_nc,
                   help="also train on segments that detect an annotated reaching/returning movement (no "
                   "transport), as not careful (default: on)")
    p.add_argument("--other-weight", type=float, default=r.other_weight,
                   help="loss weight of such a reaching/returning example relative to a transport (default: "
                   "%(default)s)")
    p.add_argument("--prefix-augment", action=argparse.BooleanOptionalAction, default=r.prefix_augment,
                   help="each epoch also train on one random prefix (25-100%% of its length) of every sequence, "
                   "labelled as the whole movement, so provisional labels on a movement under way are good "
                   "(default: on)")
    p.add_argument("--prefix-weight", type=float, default=r.prefix_weight,
                   help="loss weight of a prefix example relative to a whole sequence (default: %(default)s)")
    p.add_argument("--stretch-augment", type=float, default=r.stretch_augment, metavar="MAX",
                   help="each epoch resample every training sequence in time by a factor drawn log-uniformly from "
                   "[1/MAX, MAX], its speeds kept, so the model leans less on duration where your scenes' paths "
                   "differ from the training scenario's; 1 is off (default: %(default)s)")
    p.add_argument("--causal", action="store_true",
                   help="a unidirectional (causal) LSTM instead of the paper's bidirectional one")
    add_list_option(p, "--channels", choices=INPUTS, metavar="CHANNEL",
                    help="what the network reads per sample: speed (V(t), the paper's only input), elapsed (samples "
                    "since onset), path (V summed so far), and the same three over the person's baseline (speed_rel, "
                    "elapsed_rel, path_rel: relative to the movements that ended before this one); derived from V "
                    "causally, so provisional labels read the same",
                    default=f"{','.join(m.inputs)}; with --init, the init model's")
    p.add_argument("--members", type=int, default=None, metavar="K",
                   help=f"train an ensemble of K networks, each stopped early on its own draw of validation "
                   f"subjects, and average their logits; 1 is the paper's single network (default: {m.members}; "
                   "with --init, the init model's)")


def _add_training_arguments(p: argparse.ArgumentParser) -> None:
    _add_recipe_arguments(p)
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the split, initial weights and batch order (default: %(default)s)")
    p.add_argument("--init", type=Path, default=None, metavar="MODEL",
                   help="start from this model's weights and input normalisation (fine-tuning; its architecture "
                   "is kept and its SHA-256 recorded in the new card) (default: random initial weights)")
    p.add_argument("--refit-normalization", action="store_true",
                   help="with --init: z-score the input with the new training data instead of the init model's "
                   "mean and std (try it when the new camera sees people much nearer or farther)")
    p.add_argument("--calibration", choices=CALIBRATIONS, default=None,
                   help="where the temperature that calibrates p_careful is fitted: none; validation (the "
                   "validation transports); crossfit (out-of-fold predictions of --calibration-folds extra "
                   f"models over the training and validation subjects) (default: train {SHIPPED_RECIPE.calibration}, "
                   "falling back to validation when the subjects are too few for the folds; learning-curve "
                   f"{CURVE_CALIBRATION})")
    p.add_argument("--calibration-folds", type=int, default=SHIPPED_RECIPE.calibration_folds, metavar="K",
                   help="folds of --calibration crossfit, each one extra training (default: %(default)s)")


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "train", help="train the BiLSTM on bags (synthetic or your own recordings)",
        description="Extract V(t) segments from the bags with exactly the live nodes' stage code, match them to "
        "annotated transports (a segment covering >= 50% of a transport's span), and train the paper's BiLSTM "
        "(Adam, BCE, exponential LR decay, batch 30, early stopping with patience 5). A temperature calibrates "
        "p_careful, cross-fitted by default over the training subjects (--calibration). Extracted sequences are "
        "cached, so retraining does not recompute optical flow.")
    _add_data_arguments(p)
    p.add_argument("-o", "--out", type=Path, required=True, metavar="MODEL",
                   help="model path prefix to write MODEL.json and MODEL.safetensors at, e.g. models/my_lab "
                   "(required)")
    p.add_argument("--split", choices=("subject", "random"), default="subject",
                   help="hold out whole subjects, or a stratified random 72/8/20 split (default: %(default)s)")
    _add_training_arguments(p)
    p.set_defaults(func=run)


def add_research_parsers(sub: Any) -> None:
    p = add_research_parser(
        sub, "learning-curve", "held-out accuracy against the number of training subjects",
        "Hold out some subjects for testing, train on 1, 2, 4, ... of the others (20% of their sequences for "
        "validation), from scratch and, with --init, from an existing model; prints a table and writes every run "
        "as JSON. Use it to decide how many people of a new lab to record.")
    _add_data_arguments(p)
    group = p.add_mutually_exclusive_group(required=True)
    add_list_option(group, "--test-subjects", metavar="SUBJECT", help="the subjects to test on (this or "
                    "--test-count is required)")
    group.add_argument("--test-count", type=int, metavar="N", help="test on N subjects drawn with --seed")
    add_list_option(p, "--sizes", positive_int, metavar="N", help="numbers of training subjects",
                    default=",".join(map(str, CURVE_SIZES)))
    p.add_argument("--draws", type=positive_int, default=1,
                   help="draws of training subjects per size, averaged (default: %(default)s)")
    p.add_argument("-o", "--out", type=Path, required=True, metavar="FILE",
                   help="JSON file to write every run and the summary to (required)")
    _add_training_arguments(p)
    p.set_defaults(func=run_curve)

    p = add_research_parser(
        sub, "ceiling", "the network on the pipeline's V(t) and on the ideal V(t)",
        "For each seed's subject split, train the same recipe twice, on the pipeline's V(t) segments "
        "and on the ideal front end's (the hand's true image speed from NAME.truth.csv, written by carefulness "
        "synth/dataset, cut at the same tau), and fit a logistic regression on each transport's duration, path "
        "length and speed-peak time to both on the same training subjects. Prints the held-out accuracies and the "
        "pooled calibration; tells whether the front end or the image speed itself limits the classifier.")
    _add_data_arguments(p)
    add_list_option(p, "--seeds", int, metavar="SEED", help="one subject split (and training seed) each",
                    default=",".join(map(str, CEILING_SEEDS)))
    add_json_option(p, "figures")
    _add_recipe_arguments(p)
    # what a model file needs and a ceiling does not: no temperature (the pooled ECE is reported instead)
    p.set_defaults(func=run_ceiling, seed=0, init=None, refit_normalization=False, calibration="none",
                   calibration_folds=SHIPPED_RECIPE.calibration_folds)


def _pipeline_config(args: argparse.Namespace) -> FrontEndConfig:
    """--front-end (default: default), then the --params file, then --flow-method."""
    from carefulness_ros.cli.front_end_args import resolve
    from carefulness_ros.core.front_end import FrontEndConfig

    return resolve(args, FrontEndConfig())


def _features(args: argparse.Namespace, command: str,
              bags: list[Path] | None = None) -> tuple[list[Path], list[BagFeatures]]:
    """Check the training options, then extract the bags (found from args.inputs unless given; cached)."""
    from carefulness_ros.cli.annotate_cmd import report_unlabelled
    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.io.extract import extract_many, find_bags

    refuse_csv_inputs(args.inputs)
    if args.epochs < 1:
        raise UserError("--epochs must be at least 1")
    if not args.learning_rate > 0:
        raise UserError("--learning-rate must be positive")
    if not args.other_weight > 0:
        raise UserError("--other-weight must be positive")
    if not args.prefix_weight > 0:
        raise UserError("--prefix-weight must be positive")
    if not 1.0 <= args.stretch_augment <= 3.0:
        raise UserError("--stretch-augment must be between 1 (off) and 3")
    if args.calibration_folds < 2:
        raise UserError("--calibration-folds must be at least 2")
    if args.members is not None and not 1 <= args.members <= MAX_MEMBERS:
        raise UserError(f"--members must be between 1 and {MAX_MEMBERS}")
    bags = find_bags(args.inputs) if bags is None else bags
    if args.annotations and len(args.annotations) != len(bags):
        raise UserError(f"{len(args.annotations)} annotation files for {len(bags)} bags; give one per bag")
    report_unlabelled(command, args.annotations, bags)
    outcomes = extract_many(bags, _pipeline_config(args), topic=args.image_topic, annotations=args.annotations,
                            workers=args.workers, use_cache=not args.no_cache, desc="extract")
    failed = [o for o in outcomes if o.features is None]
    for o in failed:
        print(f"carefulness {command}: {o.error}", file=sys.stderr)
    if failed:
        raise UserError(f"{len(failed)} of {len(bags)} bags could not be read; fix or remove them and run again")
    features = [o.features for o in outcomes if o.features is not None]
    for f in features:
        if f.report.partial:
            print(f"carefulness {command}: partly read: {f.report.summary()}", file=sys.stderr)
        elif f.report.notes:  # how the bag was read (stamps chosen, empty topics), once per bag
            print(f"carefulness {command}: {f.path}: {'; '.join(f.report.notes)}", file=sys.stderr)
    return bags, features


def _collect(args: argparse.Namespace, features: list[BagFeatures]) -> tuple[list[Sample], MatchStats]:
    """The bags' labelled sequences (reaching and returning as NC with --others-as-nc); UserError without any."""
    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.ml.train import collect_samples

    samples, stats = collect_samples(features, others_as_nc=args.others_as_nc)
    others = (f"{stats.other_used} of the {stats.other_segments} other segments used as NC examples"
              if args.others_as_nc else f"{stats.other_segments} other segments not used")
    print(f"{len(features)} bags: {stats.transports} annotated transports, {stats.matched} matched to a segment, "
          f"{stats.unmatched} unmatched; {others}")
    if not any(s.is_transport for s in samples):
        raise UserError("no annotated transport matched a segment; check the annotations (or the bag's "
                        "ground-truth topic) and that the camera sees the movements")
    return samples, stats


def _init_model(args: argparse.Namespace) -> LoadedModel | None:
    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.ml.errors import ModelError
    from carefulness_ros.ml.store import load_model

    if args.init is None:
        return None
    try:
        model = load_model(args.init)
    except ModelError as err:
        raise UserError(f"--init: {err}") from err
    if args.causal and model.module.config.bidirectional:
        raise UserError(f"--init {args.init} is a bidirectional model; drop --causal to fine-tune it")
    flow_method = _pipeline_config(args).flow.method
    if model.flow_method != flow_method:
        raise UserError(f"--init {args.init} was trained on {model.flow_method} features, not {flow_method}; "
                        f"pass --flow-method {model.flow_method}")
    return model


def _configs(args: argparse.Namespace, split: str, init: LoadedModel | None,
             default: str = SHIPPED_RECIPE.calibration) -> tuple[Any, Any]:
    from carefulness_ros.cli.errors import UserError

    train_config = replace(SHIPPED_RECIPE, epochs=args.epochs, seed=args.seed, split=split,
                           learning_rate=args.learning_rate, other_weight=args.other_weight,
                           others_as_nc=args.others_as_nc, prefix_augment=args.prefix_augment,
                           prefix_weight=args.prefix_weight, stretch_augment=args.stretch_augment,
                           refit_normalization=args.refit_normalization, calibration=args.calibration or default,
                           calibration_folds=args.calibration_folds)
    if init is None:
        model_config = replace(SHIPPED_MODEL, bidirectional=not args.causal,
                               members=args.members or SHIPPED_MODEL.members,
                               inputs=tuple(args.channels or SHIPPED_MODEL.inputs))
    else:  # the init model's architecture, with its own number of members unless --members says otherwise
        model_config = replace(init.module.config, members=args.members or init.module.config.members)
        if args.channels and tuple(args.channels) != init.module.config.inputs:
            raise UserError(f"--init {args.init} reads {' '.join(init.module.config.inputs)}, not "
                            f"{' '.join(args.channels)}; drop --channels to fine-tune it")
    return train_config, model_config


def run(args: argparse.Namespace) -> int:
    import torch

    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.ml.card import held_out_metrics, split_counts, training_card
    from carefulness_ros.ml.store import save_model
    from carefulness_ros.ml.train import collect_split, crossfit_folds, train

    torch.set_num_threads(1)
    config = _pipeline_config(args)  # a bad --params file fails here, before any work
    init = _init_model(args)
    train_config, model_config = _configs(args, args.split, init)  # bad network options fail before any work
    bags, features = _features(args, "train")
    collected = _collect(args, features)  # says what matched; refuses data without a matched transport
    try:
        _, stats, splits, baseline = collect_split(features, train_config, model_config, init, collected)
    except ValueError as err:
        raise UserError(str(err)) from err
    train_set, val_set, test_set = splits
    print("split:", json.dumps(split_counts(*splits)))
    if args.calibration is None and train_config.calibration == "crossfit":
        try:
            crossfit_folds(train_set + val_set, train_config)
        except ValueError as err:  # a default the user did not ask for must not stop the training
            print(f"carefulness train: {err}; fitting the temperature on the validation split instead")
            train_config = replace(train_config, calibration="validation")
    try:
        result = train(train_set, val_set, test_set, train_config, model_config, init=init, baseline=baseline)
    except ValueError as err:  # e.g. too few subjects for the calibration folds
        raise UserError(str(err)) from err
    test = held_out_metrics(result, test_set)
    card = save_model(args.out, result.module, result.normalization,
                      training_card(result, splits, bags, stats, train_config, config, args.params, test,
                                    "carefulness train " + " ".join(sys.argv[2:]), init, args.init))
    if test:
        print(f"held-out test: accuracy {test['accuracy']:.3f}, F1(NC) {test['f1'] or 0:.3f}, "
              f"precision {test['precision'] or 0:.3f}, recall {test['recall'] or 0:.3f}, "
              f"confusion {json.dumps(test['confusion'])}")
        cal = test["calibration"]
        print(f"calibration: temperature {result.temperature:.3f}, ECE (10 bins) on the test transports "
              f"{cal['uncalibrated']['ece']} before, {cal['calibrated']['ece']} after")
        if "other_movements" in test:
            print(f"reaching/returning labelled NC: {test['other_movements']['nc_fraction']:.3f} "
                  f"of {test['other_movements']['sequences']}")
        half = test["prefixes"]["by_fraction_seen"]["0.5"]
        print(f"early recognition: accuracy {half['accuracy']} with half of each movement seen "
              f"({half['of_final']} of the final label's)")
    print(f"wrote {card} and {card.with_suffix('.safetensors').name} (best epoch {result.best_epoch})")
    return 0


def run_curve(args: argparse.Namespace) -> int:
    import random

    import torch

    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.ml.curve import learning_curve
    from carefulness_ros.ml.train import collect_samples, training_baseline

    torch.set_num_threads(1)
    _pipeline_config(args)  # a bad --params file fails here, before any work
    init = _init_model(args)
    train_config, model_config = _configs(args, "random", init, CURVE_CALIBRATION)
    _, features = _features(args, "learning-curve")
    samples, _ = _collect(args, features)
    subjects = sorted({s.subject for s in samples})
    if args.test_subjects:
        unknown = sorted(set(args.test_subjects) - set(subjects))
        if unknown:
            raise UserError(f"--test-subjects {' '.join(unknown)} not in the data (its subjects: "
                            f"{' '.join(subjects)})")
        test_subjects = set(args.test_subjects)
    else:
        if not 1 <= args.test_count < len(subjects):
            raise UserError(f"--test-count must be between 1 and {len(subjects) - 1} (the data has "
                            f"{len(subjects)} subjects)")
        order = list(subjects)
        random.Random(args.seed).shuffle(order)
        test_subjects = set(order[:args.test_count])
    pool = [s for s in samples if s.subject not in test_subjects]
    baseline = init.baseline if init is not None and init.baseline else training_baseline(pool, model_config)
    if baseline is not None:  # every sample with its stream's baseline, the prior from the pool's movements
        samples, _ = collect_samples(features, others_as_nc=args.others_as_nc, baseline=baseline)
        pool = [s for s in samples if s.subject not in test_subjects]
    test = [s for s in samples if s.subject in test_subjects]
    try:
        curve = learning_curve(pool, test, args.sizes or list(CURVE_SIZES), init, train_config, args.draws,
                               model_config=model_config, baseline=baseline)
    except ValueError as err:
        raise UserError(str(err)) from err
    curve["command"] = "carefulness learning-curve " + " ".join(sys.argv[2:])
    wrote = write_json(args.out, curve)
    print(f"test subjects {' '.join(curve['test_subjects'])} ({curve['test_transports']} transports)")  # type: ignore[arg-type]
    print(f"{'subjects':>8}  {'start':<8}  {'mean accuracy':>13}  {'min':>6}  {'max':>6}")
    for row in curve["summary"]:  # type: ignore[attr-defined]
        print(f"{row['subjects']:>8}  {row['start']:<8}  {row['mean_accuracy']!s:>13}  {row['min_accuracy']!s:>6}  "
              f"{row['max_accuracy']!s:>6}")
    if wrote:
        print(wrote)
    return 0


def run_ceiling(args: argparse.Namespace) -> int:
    import torch

    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.core.front_end import to_record
    from carefulness_ros.eval.ceiling import ceiling, format_summary, summarize
    from carefulness_ros.eval.frontend import ideal_features
    from carefulness_ros.io.errors import BagError
    from carefulness_ros.io.extract import find_bags
    from carefulness_ros.io.truth import truth_path

    torch.set_num_threads(1)
    config = _pipeline_config(args)  # a bad --params file fails here, before any work
    train_config, model_config = _configs(args, "subject", None, "none")
    refuse_csv_inputs(args.inputs)
    try:
        bags = find_bags(args.inputs)
    except BagError as err:
        raise UserError(str(err)) from err
    missing = [b for b in bags if not truth_path(b).is_file()]  # before any optical flow is computed
    if missing:
        raise UserError(f"{len(missing)} of {len(bags)} bags have no NAME.truth.csv beside them (first: "
                        f"{missing[0]}); the ideal front end needs the hand's true image track, which only "
                        "synthetic bags (carefulness synth / dataset) carry")
    _, features = _features(args, "ceiling", bags)
    ideal = [ideal_features(f, config) for f in features]
    if any(i is None for i in ideal):
        raise UserError("a truth file vanished while the bags were read; run again")
    samples, _ = _collect(args, features)
    subjects = sorted({s.subject for s in samples})
    if len(subjects) < 3:
        raise UserError(f"ceiling holds out whole subjects and needs at least 3 (the data has {len(subjects)}: "
                        f"{' '.join(subjects)}); give it more people's sessions")
    ideal_bags = [i for i in ideal if i is not None]
    _collect(args, ideal_bags)
    try:
        splits = ceiling({"pipeline": features, "ideal": ideal_bags}, args.seeds or list(CEILING_SEEDS),
                         train_config, model_config, config.segmentation.sample_period_s)
    except ValueError as err:  # too few subjects for a split, one class only
        raise UserError(str(err)) from err
    summary = summarize(splits)
    summary.update(command="carefulness ceiling " + " ".join(sys.argv[2:]), front_end=to_record(config),
                   recipe={"train": asdict(train_config), "model": model_config.to_dict()})
    for split in summary["splits"]:
        print(f"seed {split['seed']}: test subjects {' '.join(split['test_subjects'])}, validation "
              f"{' '.join(split['validation_subjects'])}")
    print(format_summary(summary))
    if args.json is not None and (wrote := write_json(args.json, summary)):
        print(wrote)
    return 0
