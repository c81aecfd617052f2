"""Model files: weights in safetensors (no code can run on load) plus a JSON card, validated on load."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from carefulness_ros.core.baseline import Baseline, BaselineConfig, MovementBaseline
from carefulness_ros.core.errors import ConfigError
from carefulness_ros.ml.calibration import MAX_BIAS, MAX_TEMPERATURE, MIN_TEMPERATURE
from carefulness_ros.ml.errors import ModelError
from carefulness_ros.ml.inputs import INPUTS, needs_baseline
from carefulness_ros.ml.model import LABELS, Network, Normalization, build_network
from carefulness_ros.ml.recipe import MAX_MEMBERS, ModelConfig

if TYPE_CHECKING:
    from carefulness_ros.core.front_end import FrontEndConfig

FORMAT = "carefulness_ros.bilstm/1"
MAX_MODEL_BYTES = 16 * 1024 * 1024  # the paper's network is ~40 kB; anything this big is not ours


@dataclass(frozen=True)
class BaselineModel:
    """How a model that reads the person's baseline estimates it (core.baseline), and the prior it starts from."""

    config: BaselineConfig
    prior: Baseline

    def to_record(self) -> dict[str, Any]:
        return {**self.config.to_record(), "prior": self.prior.to_record()}

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> BaselineModel:
        return cls(BaselineConfig.from_record(record), Baseline.from_record(record["prior"]))

    def stage(self) -> MovementBaseline:
        return MovementBaseline(self.prior, self.config)


@dataclass(frozen=True)
class LoadedModel:
    module: Network
    normalization: Normalization
    name: str
    sha256: str
    card: dict[str, Any]
    temperature: float = 1.0  # of the output logits, fitted on the validation split (cards without it: 1)
    bias: float = 0.0  # added to the log-odds of careful by `carefulness calibrate` (cards without it: 0)
    baseline: BaselineModel | None = None  # the card's `baseline`: for a model whose inputs read it

    @property
    def short_hash(self) -> str:
        return self.sha256[:16]

    @property
    def flow_method(self) -> str:
        """The optical-flow method its training features were computed with."""
        return self.front_end_config.flow.method

    @property
    def front_end_config(self) -> FrontEndConfig:
        """The whole front-end configuration its training features came from (the card's features.front_end;
        older cards: the preset, flow method and pipeline they record)."""
        from carefulness_ros.core.front_end import from_record

        return from_record(self.card.get("features", {}))


def paths_for(path: Path) -> tuple[Path, Path]:
    """(weights, card) for a model given as NAME, NAME.safetensors or NAME.json."""
    base = path.with_suffix("") if path.suffix in (".safetensors", ".json") else path
    return base.with_name(base.name + ".safetensors"), base.with_name(base.name + ".json")


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def save_model(path: Path, module: Network, normalization: Normalization,
               extra: dict[str, Any]) -> Path:
    """Write NAME.safetensors and NAME.json; returns the card path."""
    weights, card_path = paths_for(path)
    weights.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().contiguous().cpu() for k, v in module.state_dict().items()}
    save_file(tensors, str(weights), metadata={"format": FORMAT})
    card = {
        "format": FORMAT,
        "name": weights.stem,
        "labels": list(LABELS),
        "config": module.config.to_dict(),
        "normalization": normalization.to_dict(),
        "weights": weights.name,
        "sha256": file_sha256(weights),
        **extra,
    }
    card_path.write_text(json.dumps(card, indent=2, sort_keys=False) + "\n")
    return card_path


def _fail(path: Path, problem: str) -> ModelError:
    return ModelError(f"model {path}: {problem}; retrain it with 'carefulness train' or use the shipped "
                      "model carefulness_bilstm (leave --model out)")


def load_model(path: Path) -> LoadedModel:
    """Load and validate a model; ModelError with one sentence on any problem."""
    weights, card_path = paths_for(path)
    if not card_path.is_file() or not weights.is_file():
        missing = card_path if not card_path.is_file() else weights
        raise _fail(path, f"{missing.name} is missing")
    if weights.stat().st_size > MAX_MODEL_BYTES or card_path.stat().st_size > MAX_MODEL_BYTES:
        raise _fail(path, "file is implausibly large for this network")
    try:
        card = json.loads(card_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise _fail(path, f"{card_path.name} is not valid JSON ({err})") from err
    if not isinstance(card, dict) or card.get("format") != FORMAT:
        raise _fail(path, f"{card_path.name} is not a {FORMAT} model card")
    if card.get("labels") != list(LABELS):
        raise _fail(path, f"labels {card.get('labels')} are not {list(LABELS)}")
    digest = file_sha256(weights)
    if card.get("sha256") != digest:
        raise _fail(path, "the weights do not match the sha256 in the card (damaged or swapped file)")
    try:
        fields = dict(card["config"])
        input_size = int(fields.pop("input_size", 1))  # derived from the inputs; cards before them: V(t) only
        config = ModelConfig(**fields)
        normalization = Normalization(card["normalization"]["mean"], card["normalization"]["std"])
    except (KeyError, TypeError, ValueError) as err:
        raise _fail(path, f"the card's config or normalization is malformed ({err})") from err
    if not 1 <= config.members <= MAX_MEMBERS:
        raise _fail(path, f"the card's ensemble has {config.members} members, not 1 to {MAX_MEMBERS}")
    unknown = [name for name in config.inputs if name not in INPUTS]
    if unknown or not config.inputs or input_size != config.input_size:
        raise _fail(path, f"the card's inputs {list(config.inputs)} are not {input_size} of {', '.join(INPUTS)}")
    if len(normalization.mean) != config.input_size or len(normalization.std) != config.input_size:
        raise _fail(path, f"the card's normalization does not have one mean and std per input ({config.input_size})")
    pairs = zip(normalization.mean, normalization.std, strict=True)
    if not all(math.isfinite(m) and math.isfinite(s) and s > 0 for m, s in pairs):
        raise _fail(path, "the card's normalization is not finite and positive")
    temperature, bias = _calibration(path, card)
    baseline = _baseline(path, card, config)
    try:
        tensors = load_file(str(weights))
    except (SafetensorError, OSError, ValueError) as err:
        raise _fail(path, f"{weights.name} is not a readable safetensors file ({err})") from err
    module = build_network(config)
    expected = module.state_dict()
    if set(tensors) != set(expected):
        raise _fail(path, "the weights do not belong to the network described by the card")
    for key, tensor in tensors.items():
        if tuple(tensor.shape) != tuple(expected[key].shape) or tensor.dtype != expected[key].dtype:
            raise _fail(path, f"tensor {key} has shape {tuple(tensor.shape)}, the card's network needs "
                        f"{tuple(expected[key].shape)}")
        if not torch.isfinite(tensor).all():
            raise _fail(path, f"tensor {key} holds non-finite values")
    module.load_state_dict(tensors)
    module.eval()
    loaded = LoadedModel(module, normalization, str(card.get("name", weights.stem)), digest, card,
                         temperature, bias, baseline)
    try:
        loaded.front_end_config  # noqa: B018 - checked once here, so later uses cannot fail
    except (AttributeError, TypeError, ValueError) as err:
        raise _fail(path, f"the card's front-end configuration (features) is malformed ({err})") from err
    return loaded


def _baseline(path: Path, card: dict[str, Any], config: ModelConfig) -> BaselineModel | None:
    """The card's baseline (configuration and prior); required exactly when the inputs read it."""
    record = card.get("baseline")
    if not needs_baseline(config.inputs):
        return None
    if not isinstance(record, dict):
        raise _fail(path, f"the card's inputs {list(config.inputs)} read the person's baseline but the card has none")
    try:
        return BaselineModel.from_record(record)
    except (KeyError, TypeError, ValueError, ConfigError) as err:
        raise _fail(path, f"the card's baseline is malformed ({err})") from err


def _calibration(path: Path, card: dict[str, Any]) -> tuple[float, float]:
    """The card's calibration temperature and bias; models trained before calibration have none and use 1 and 0,
    models calibrated before the bias use 0."""
    calibration = card.get("calibration", {})
    if not isinstance(calibration, dict):
        raise _fail(path, "the card's calibration is not an object")
    values = []
    for name, default, lo, hi in (("temperature", 1.0, MIN_TEMPERATURE, MAX_TEMPERATURE),
                                  ("bias", 0.0, -MAX_BIAS, MAX_BIAS)):
        try:
            value = float(calibration.get(name, default))
        except (TypeError, ValueError) as err:
            raise _fail(path, f"the card's calibration {name} is not a number ({err})") from err
        if not (math.isfinite(value) and lo <= value <= hi):
            raise _fail(path, f"the card's calibration {name} {value} is outside [{lo}, {hi}]")
        values.append(value)
    return values[0], values[1]


def save_calibrated(source: Path, out: Path, calibration: dict[str, Any]) -> Path:
    """Write the model at `source` with the card's calibration replaced (and renamed after `out`) as `out`: the
    weights are copied byte for byte, so the SHA-256 stays. Both files go through a temporary directory beside
    `out` and the card comes last, so an interrupted write leaves no model that loads. Returns the card path."""
    import os
    import shutil
    import tempfile

    weights, card_path = paths_for(source)
    out_weights, out_card = paths_for(out)
    card = json.loads(card_path.read_text())
    card.update(name=out_weights.stem, weights=out_weights.name, calibration=calibration)
    out_card.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_card.parent, prefix=f".{out_card.stem}.") as tmp:
        staged_weights, staged_card = Path(tmp) / out_weights.name, Path(tmp) / out_card.name
        shutil.copyfile(weights, staged_weights)
        staged_card.write_text(json.dumps(card, indent=2, sort_keys=False) + "\n")
        os.replace(staged_weights, out_weights)
        os.replace(staged_card, out_card)
    return out_card
