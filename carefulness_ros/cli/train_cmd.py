"""`carefulness train`: sequences from bags with the live stage code, then the paper's training."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from carefulness_ros.io.extract import extract_many, find_bags


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "train", help="train the BiLSTM on bags (synthetic or your own recordings)",
        description="Extract V(t) segments from the bags with exactly the live nodes' stage code, match them to "
        "annotated transports (a segment covering >= 50% of a transport's span), and train the paper's BiLSTM "
        "(Adam, BCE, exponential LR decay, batch 30, early stopping with patience 5). Extracted sequences are "
        "cached, so retraining does not recompute optical flow.")
    p.add_argument("inputs", nargs="+", type=Path, metavar="BAG_OR_DIR", help="bags, or directories holding bags")
    p.add_argument("--annotations", nargs="+", type=Path, metavar="CSV", default=None,
                   help="one start_s,end_s,movement,label CSV per bag (default: the bag's annotation topic)")
    p.add_argument("--out", type=Path, required=True, help="model path prefix, e.g. models/my_lab")
    p.add_argument("--epochs", type=int, default=200, help="maximum epochs (early stopping ends sooner)")
    p.add_argument("--seed", type=int, default=0, help="seed of the split, initialisation and batches (default 0)")
    p.add_argument("--split", choices=("subject", "random"), default="subject",
                   help="hold out whole subjects (default) or a stratified random 72/8/20 split")
    p.add_argument("--image-topic", default=None, help="image topic (default: the bag's only image topic)")
    p.add_argument("--workers", type=int, default=2, help="processes for extraction (default 2)")
    p.add_argument("--no-cache", action="store_true", help="recompute optical flow even when cached")
    p.add_argument("--flow-method", choices=("farneback", "dis"), default="farneback",
                   help="optical flow the model is trained on; run and evaluate it with the same method")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from carefulness_ros.cli.annotate_cmd import report_unlabelled
    from carefulness_ros.cli.errors import UserError
    from carefulness_ros.ml.store import save_model
    from carefulness_ros.ml.train import TrainConfig, collect_samples, split_samples, train

    if args.epochs < 1:
        raise UserError("--epochs must be at least 1")
    torch.set_num_threads(1)
    bags = find_bags(args.inputs)
    if args.annotations and len(args.annotations) != len(bags):
        raise UserError(f"{len(args.annotations)} annotation files for {len(bags)} bags; give one per bag")
    report_unlabelled("train", args.annotations, bags)
    from carefulness_ros.core.flow import FlowConfig
    from carefulness_ros.core.pipeline import PipelineConfig

    config = PipelineConfig(flow=FlowConfig(method=args.flow_method))
    outcomes = extract_many(bags, config, topic=args.image_topic, annotations=args.annotations,
                            workers=args.workers, use_cache=not args.no_cache, desc="extract")
    failed = [o for o in outcomes if o.features is None]
    for o in failed:
        print(f"carefulness train: {o.error}", file=sys.stderr)
    if failed:
        raise UserError(f"{len(failed)} of {len(bags)} bags could not be read; fix or remove them and run again")
    features = [o.features for o in outcomes if o.features is not None]
    for f in features:
        if f.report.partial:
            print(f"carefulness train: partly read: {f.report.summary()}", file=sys.stderr)
        elif f.report.notes:
            print(f"carefulness train: {f.path}: {'; '.join(f.report.notes)}", file=sys.stderr)
    samples, stats = collect_samples(features)
    print(f"{len(bags)} bags: {stats.transports} annotated transports, {stats.matched} matched to a segment, "
          f"{stats.unmatched} unmatched; {stats.other_segments} other segments not used")
    if not samples:
        raise UserError("no annotated transport matched a segment; check the annotations (or the bag's "
                        "ground-truth topic) and that the camera sees the movements")
    train_config = TrainConfig(epochs=args.epochs, seed=args.seed, split=args.split)
    try:
        train_set, val_set, test_set = split_samples(samples, train_config)
    except ValueError as err:
        raise UserError(str(err)) from err
    counts = {name: {lab: sum(s.label == lab for s in part) for lab in ("C", "NC")}
              for name, part in (("train", train_set), ("validation", val_set), ("test", test_set))}
    print("split:", json.dumps(counts))
    result = train(train_set, val_set, test_set, train_config)
    extra = {
        "description": "BiLSTM (32 units per direction) over tangential velocity V(t) at 15 Hz",
        "training_data": {"bags": [b.name for b in bags], "sequences": counts,
                          "subjects": {"train": sorted({s.subject for s in train_set}),
                                       "validation": sorted({s.subject for s in val_set}),
                                       "test": sorted({s.subject for s in test_set})},
                          "matching": asdict(stats)},
        "training": {**asdict(train_config), "best_epoch": result.best_epoch, "epochs_run": len(result.history)},
        "features": {"flow_method": args.flow_method, "feature_rate_hz": config.flow.feature_rate_hz,
                     "image_size": [config.flow.width, config.flow.height]},
        "metrics": {"test": result.test, "final_epoch": result.history[-1]},
        "command": "carefulness train " + " ".join(sys.argv[2:]),
    }
    card = save_model(args.out, result.module, result.normalization, extra)
    test = result.test
    if test:
        print(f"held-out test: accuracy {test['accuracy']:.3f}, F1(NC) {test['f1'] or 0:.3f}, "
              f"precision {test['precision'] or 0:.3f}, recall {test['recall'] or 0:.3f}, "
              f"confusion {json.dumps(test['confusion'])}")
    print(f"wrote {card} and {card.with_suffix('.safetensors').name} (best epoch {result.best_epoch})")
    return 0
