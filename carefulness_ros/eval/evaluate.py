"""An evaluation run over many bags: their outcomes (offline, or bag by bag through a given runner such as the live
graph's), scored into the results `carefulness evaluate` prints and writes."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from carefulness_ros.core.front_end import FrontEndConfig, to_record
from carefulness_ros.eval.offline import BagOutcome, evaluate_offline, provisional_json
from carefulness_ros.eval.results import build_results, score_bag
from carefulness_ros.io.errors import BagError

if TYPE_CHECKING:
    from carefulness_ros.ml.infer import CarefulnessClassifier

# (bag, its annotation CSV or None) -> the bag's outcome; ros.throughros.evaluate_through_ros is one
BagRunner = Callable[[Path, Path | None], BagOutcome]


@dataclass
class EvaluationRun:
    """The results document, every bag's outcome (failed ones with their error) and whether Ctrl-C cut it short."""

    results: dict[str, Any]
    outcomes: list[BagOutcome] = field(default_factory=list)
    interrupted: bool = False

    @property
    def done(self) -> list[BagOutcome]:
        """The outcomes of the bags that could be read (partly read ones included)."""
        return [o for o in self.outcomes if not o.error]

    @property
    def incomplete(self) -> bool:
        """A bag failed, was read only in part, or was never reached: the results do not cover every bag."""
        return bool(self.results["partial"])


def evaluate_bags(bags: Sequence[Path], classifier: CarefulnessClassifier, config: FrontEndConfig,
                  topic: str | None = None, annotations: Sequence[Path] | None = None, workers: int = 2,
                  run_bag: BagRunner | None = None, params_file: Path | None = None) -> EvaluationRun:
    """Label every bag, offline (the stage code with `config` in `workers` processes) or, given `run_bag`, one bag
    at a time through it (a bag it cannot read becomes a failed outcome); then score them. Ctrl-C ends the run
    with what was finished, marked interrupted and partial."""
    outcomes: list[BagOutcome] = []
    interrupted = False
    try:
        if run_bag is None:
            outcomes = evaluate_offline(bags, classifier, config, topic, annotations, workers)
        else:
            for i, bag in enumerate(bags):
                try:
                    outcomes.append(run_bag(bag, annotations[i] if annotations else None))
                except BagError as err:
                    outcomes.append(BagOutcome(bag, error=str(err), partial=True))
    except KeyboardInterrupt as stop:
        interrupted = True
        outcomes = list(getattr(stop, "partial", outcomes))
    results = score_outcomes(outcomes, classifier, config, "offline" if run_bag is None else "through-ros",
                             params_file)
    results["partial"] = interrupted or any(o.partial for o in outcomes) or len(outcomes) < len(bags)
    return EvaluationRun(results, outcomes, interrupted)


def score_outcomes(outcomes: Sequence[BagOutcome], classifier: CarefulnessClassifier, config: FrontEndConfig,
                   mode: str, params_file: Path | None = None) -> dict[str, Any]:
    """The results document of these outcomes: the paper's figures over the bags read, the provisional labels, and
    what produced them (model, front end, mode, every bag's status)."""
    done = [o for o in outcomes if not o.error]
    per_bag = [score_bag(o.segments, o.annotations, o.origin_ns) for o in done]
    results: dict[str, Any] = dict(build_results(per_bag, any(o.annotations for o in done)))
    results["provisional"] = provisional_json(done)  # what carefulness/early_labels carries
    results["model"] = {"name": classifier.name, "sha256": classifier.model.sha256}
    results["front_end"] = {"config": to_record(config), "params_file": str(params_file) if params_file else None}
    results["mode"] = mode
    results["bags"] = [{"path": str(o.path), "error": o.error or None, "read": o.summary or None,
                        "partial": o.partial} for o in outcomes]
    results["partial"] = any(o.partial for o in outcomes)
    return results
