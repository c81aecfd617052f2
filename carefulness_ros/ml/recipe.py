"""What a model is and how it is trained: the network's and the training's configuration, and the shipped recipe.

No torch here, so the command line shows these defaults without loading it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class ModelConfig:
    hidden_size: int = 32  # units per direction
    bidirectional: bool = True
    num_outputs: int = 2  # sigmoid units: careful, not careful
    members: int = 1  # networks whose logits are averaged; 1 is the paper's single network
    inputs: tuple[str, ...] = ("speed",)  # channels per sample (ml.inputs); ("speed",) is the paper's V(t)

    def __post_init__(self) -> None:
        object.__setattr__(self, "inputs", tuple(self.inputs))  # a card's JSON list

    @property
    def input_size(self) -> int:
        return len(self.inputs)

    def to_dict(self) -> dict[str, object]:
        return {**asdict(self), "inputs": list(self.inputs), "input_size": self.input_size}


# The shipped models' architecture (what `carefulness train` builds by default): five networks averaged, reading V(t)
# with its elapsed samples and path so far, and the same three relative to the person's baseline (core.baseline).
# ModelConfig() itself is the paper's single network on V(t).
SHIPPED_MODEL = ModelConfig(members=5, inputs=("speed", "elapsed", "path", "speed_rel", "elapsed_rel", "path_rel"))


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 200  # upper bound; early stopping ends training
    batch_size: int = 30
    learning_rate: float = 5e-3
    lr_decay: float = 0.97  # per epoch (exponential decay)
    patience: int = 5
    seed: int = 0
    split: str = "subject"  # subject: held-out people; random: stratified 72/8/20 over sequences
    train_fraction: float = 0.72
    val_fraction: float = 0.08
    other_weight: float = 0.5  # loss weight of a reaching/returning (NC) example relative to a transport
    others_as_nc: bool = True  # segments that detect an annotated reaching/returning movement are NC examples
    prefix_augment: bool = False  # each epoch also trains on one random prefix of every sequence
    prefix_min_fraction: float = 0.25  # shortest prefix drawn, as a fraction of the sequence
    prefix_weight: float = 0.5  # loss weight of a prefix example relative to its whole sequence
    # each epoch every training sequence is resampled in time by a factor drawn log-uniformly from
    # [1 / stretch_augment, stretch_augment], its speeds kept: the same movement over a shorter or longer path, so
    # duration alone stops telling C from NC where paths differ from the training scenario's; 1 = off
    stretch_augment: float = 1.0
    calibration: str = "validation"  # none | validation | crossfit: where the temperature is fitted (CALIBRATIONS)
    calibration_folds: int = 5  # crossfit: folds over the training and validation subjects (sequences if random)
    refit_normalization: bool = False  # with an init model: z-score with the new training data, not the model's


# The recipe the shipped models are trained with, and so `carefulness train`'s defaults: TrainConfig() itself is the
# paper's (no augmentation, the temperature fitted on the validation subjects).
SHIPPED_RECIPE = TrainConfig(prefix_augment=True, stretch_augment=1.6, calibration="crossfit")


CALIBRATIONS = {
    "none": "no temperature (p_careful is the raw ratio of the two output units)",
    "validation": "a temperature fitted on the validation transports",
    "crossfit": "a temperature fitted on out-of-fold logits: the training and validation subjects in K folds, "
                "each predicted by a model trained (as the final one) without them",
}

MAX_MEMBERS = 16  # of an ensemble
