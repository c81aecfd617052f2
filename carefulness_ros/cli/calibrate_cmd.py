"""`carefulness calibrate` (refit p_careful on a lab's labelled transports) and `calibration-curve` (how many)."""

from __future__ import annotations

import argparse
import sys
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
from carefulness_ros.cli.front_end_args import PARAMS_HELP
from carefulness_ros.cli.output import add_json_option, write_json

if TYPE_CHECKING:
    from carefulness_ros.ml.infer import CarefulnessClassifier
    from carefulness_ros.ml.recalibrate import LabelledLogits

FIT_CHOICES = ("regularized", "temperature", "temperature-bias")


def _add_data_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", type=Path, metavar="MODEL", help="model path prefix to recalibrate, e.g. "
                   "models/carefulness_bilstm")
    p.add_argument("bags", nargs="+", type=Path, metavar="BAG", help="the lab's labelled bags, or directories "
                   "holding them")
    add_path_list_option(p, "--annotations", metavar="CSV", help="a start_s,end_s,movement,label CSV per bag, in "
                         "the bags' order", default=ANNOTATIONS_DEFAULT)
    p.add_argument("--image-topic", default=None, help="image topic (default: the bag's only one)")
    p.add_argument("--workers", type=positive_int, default=2, help="processes for extraction (default: %(default)s)")
    p.add_argument("--no-cache", action="store_true", help="recompute optical flow even when cached")
    # the model's own front end, and the parameter file the live graph will run it with; no other preset or flow
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help=PARAMS_HELP.format(base="the model's front end (give the file 'run' will be given)"))
    p.set_defaults(front_end=None, flow_method=None)


def add_parser(sub: Any) -> None:
    from carefulness_ros.ml.recalibrate import FITS, MIN_TRANSPORTS

    p = sub.add_parser(
        "calibrate", help="refit a model's p_careful on your own labelled transports (no retraining)",
        description="Runs the model's front end over the bags, matches segments to the annotated transports (as "
        "train does), and fits the map from the network's outputs to p_careful by likelihood on them: a "
        "temperature, and a bias where p_careful is shifted on your people, not only over-confident. The weights, "
        "and so the labels, stay; the new model's card records the calibration, what it was fitted on and the one "
        f"it replaced. Needs at least {MIN_TRANSPORTS} labelled transports with both labels; 40 or more of "
        "several people are what the model card measured. Prints ECE before and after on those transports, "
        "beside the ECE a perfectly calibrated p_careful would score on that many.")
    _add_data_arguments(p)
    p.add_argument("-o", "--out", type=Path, required=True, metavar="MODEL2",
                   help="model path prefix to write MODEL2.json and MODEL2.safetensors at (required)")
    p.add_argument("--fit", choices=FIT_CHOICES, default="temperature",
                   help="; ".join(f"{name}: {FITS[name]}" for name in FIT_CHOICES).replace("%", "%%")
                   + " (default: %(default)s)")
    add_json_option(p, "calibration record (the new card's calibration section)")
    p.set_defaults(func=run)


def add_research_parsers(sub: Any) -> None:
    from carefulness_ros.eval.recalibration import SIZES

    p = add_research_parser(
        sub, "calibration-curve", "ECE on other people after calibrating on 10, 20, 40 labelled transports",
        "Stands in for many labs: per draw, subjects drawn at random until they hold N transports, N of those "
        "fitted on (regularized; a temperature; a temperature and a bias), then ECE, log-loss and accuracy measured on "
        "every transport of the other subjects, beside the ECE a perfectly calibrated p_careful scores on that "
        "many. Prints the mean and 90 % range per N and writes every draw as JSON.")
    _add_data_arguments(p)
    add_list_option(p, "--sizes", positive_int, metavar="N", help="numbers of labelled transports",
                    default=",".join(map(str, SIZES)))
    p.add_argument("--draws", type=positive_int, default=20, help="draws per size (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the draws (default: %(default)s)")
    p.add_argument("-o", "--out", type=Path, required=True, metavar="FILE",
                   help="JSON file to write every draw and the summary to (required)")
    p.set_defaults(func=run_curve)


def _lab_transports(args: argparse.Namespace, command: str) -> tuple[list[Path], CarefulnessClassifier,
                                                                     LabelledLogits]:
    """The model, and the logits of the bags' labelled transports under its front end; UserError on any bag that
    could not be read whole (a calibration must not rest on part of what the user gave)."""
    import torch

    from carefulness_ros.cli.annotate_cmd import report_unlabelled
    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.cli.front_end_args import resolve, warn_if_different
    from carefulness_ros.io.extract import find_bags
    from carefulness_ros.ml.infer import CarefulnessClassifier
    from carefulness_ros.ml.recalibrate import extract_lab_bags, lab_transports
    from carefulness_ros.ml.store import load_model

    refuse_csv_inputs(args.bags)
    bags = find_bags(args.bags)
    if args.annotations and len(args.annotations) != len(bags):
        raise UserError(f"{len(args.annotations)} annotation files for {len(bags)} bags; give one per bag, in the "
                        "bags' order")
    for a in args.annotations or []:
        if not a.is_file():
            raise UserError(f"--annotations {a}: no such file")
    torch.set_num_threads(1)
    classifier = CarefulnessClassifier(load_model(args.model))
    trained_on = classifier.model.front_end_config
    config = resolve(args, trained_on)  # a bad --params file fails here, before any work
    warn_if_different(command, classifier.name, trained_on, config)
    report_unlabelled(command, args.annotations, bags)
    outcomes = extract_lab_bags(bags, config, args.image_topic, args.annotations, args.workers, not args.no_cache)
    for o in outcomes:
        if o.features is None:
            print(f"carefulness {command}: {o.error}", file=sys.stderr)
        elif o.features.report.partial:
            print(f"carefulness {command}: partly read: {o.features.report.summary()}", file=sys.stderr)
        elif o.features.report.notes:
            print(f"carefulness {command}: {o.path}: {'; '.join(o.features.report.notes)}", file=sys.stderr)
    bad = [o for o in outcomes if o.features is None or o.features.report.partial]
    if bad:
        raise UserError(f"{len(bad)} of {len(bags)} bags could not be read whole (first: {bad[0].path}); repair or "
                        "leave them out and run again")
    data, stats = lab_transports(outcomes, classifier)
    print(f"{len(bags)} bags: {stats.transports} annotated transports, {stats.matched} matched to a segment, "
          f"{stats.unmatched} unmatched")
    return bags, classifier, data


# an ECE this close to what a calibrated p_careful scores on as many transports is noise, not a shift to correct
NOISE_MARGIN = 1.5


def run(args: argparse.Namespace) -> int:
    from carefulness_ros.cli.errors import UsageError, UserError
    from carefulness_ros.ml.recalibrate import Calibration, calibration_record, recalibrate
    from carefulness_ros.ml.store import paths_for, save_calibrated

    if paths_for(args.out)[1].resolve() == paths_for(args.model)[1].resolve():
        raise UsageError(f"--out {args.out} is the model being calibrated; write the recalibrated model under "
                         "another name (the original stays to compare against)")
    bags, classifier, data = _lab_transports(args, "calibrate")
    model = classifier.model
    try:
        result = recalibrate(data, Calibration(model.temperature, model.bias), args.fit)
    except ValueError as err:
        raise UserError(str(err)) from err
    record = calibration_record(result, model.name, model.sha256, dict(model.card.get("calibration", {})), bags,
                                args.fit, "carefulness calibrate " + " ".join(sys.argv[2:]))
    card = save_calibrated(args.model, args.out, record)
    before, after = result.before, result.after
    print(f"calibration ({args.fit}): temperature {before.temperature:.3f} -> {after.temperature:.3f}, bias "
          f"{before.bias:+.3f} -> {after.bias:+.3f}")
    print(f"ECE (10 bins) on these {result.transports} transports ({result.careful} careful): "
          f"{result.ece_before:.3f} before, {result.ece_after:.3f} after; a perfectly calibrated p_careful scores "
          f"about {result.ece_floor:.3f} on {result.transports} transports, so differences below that are noise")
    if result.ece_before <= NOISE_MARGIN * result.ece_floor:
        print(f"carefulness calibrate: warning: the model's ECE on these transports ({result.ece_before:.3f}) is "
              f"within {NOISE_MARGIN:g}x the sampling floor ({result.ece_floor:.3f}): there is no miscalibration here "
              "to correct, and such a fit made other people's ECE worse on fresh synthetic subjects (model card, "
              "Recalibration); keep the original model unless more labelled movements show a shift", file=sys.stderr)
    if args.json and (wrote := write_json(args.json, record)):
        print(wrote)
    print(f"wrote {card} and {card.with_suffix('.safetensors').name} (the same weights and labels)")
    return 0


def run_curve(args: argparse.Namespace) -> int:
    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.eval.recalibration import SIZES, format_summary, recalibration_curve
    from carefulness_ros.ml.recalibrate import Calibration

    bags, classifier, data = _lab_transports(args, "calibration-curve")
    model = classifier.model
    try:
        curve = recalibration_curve(data, Calibration(model.temperature, model.bias), args.sizes or list(SIZES),
                                    args.draws, args.seed)
    except ValueError as err:
        raise UserError(str(err)) from err
    curve.update(model={"name": model.name, "sha256": model.sha256}, bags=[str(b) for b in bags],
                 command="carefulness calibration-curve " + " ".join(sys.argv[2:]))
    wrote = write_json(args.out, curve)
    print(format_summary(curve))
    if wrote:
        print(wrote)
    return 0
