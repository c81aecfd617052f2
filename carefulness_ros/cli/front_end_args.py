"""The front-end options every command that runs the front end takes (--front-end, --params, --flow-method)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from carefulness_ros.core.front_end import FrontEndConfig

PARAMS_HELP = ("ROS 2 parameter file (NODE: ros__parameters: ..., or /** for every node), the same file 'run' gives "
               "the nodes; its front-end parameters (flow.*, region.*, segmentation.*, early.*) override {base}. A "
               "parameter the nodes would refuse is an error (exit 2)")


def add_front_end_arguments(p: argparse.ArgumentParser, base: str, preset_help: str | None = None) -> None:
    """--front-end (when `preset_help` is given), --params and --flow-method; `base` says what --params overrides."""
    from carefulness_ros.core.front_end import PRESETS

    if preset_help is not None:
        p.add_argument("--front-end", choices=PRESETS, default=None, metavar="NAME",
                       help=f"named front end ({', '.join(PRESETS)}; paper is the paper's rule) {preset_help}")
    p.add_argument("--params", type=Path, default=None, metavar="FILE", help=PARAMS_HELP.format(base=base))
    p.add_argument("--flow-method", choices=("farneback", "dis"), default=None,
                   help="optical flow to compute (default: the front end's, farneback unless the --params file or "
                   "the model says otherwise); also picks the shipped model trained on it when --model is not given")


def resolve(args: argparse.Namespace, base: FrontEndConfig, namespace: str | None = None) -> FrontEndConfig:
    """The front end of this run: `base`, or --front-end's preset, then --params and --flow-method over it; a
    parameter file the nodes would refuse is a usage error (exit 2)."""
    from carefulness_ros.cli.errors import UsageError
    from carefulness_ros.core.front_end import preset
    from carefulness_ros.io.params_file import ParamsFileError, resolve_front_end

    if getattr(args, "front_end", None):
        base = preset(args.front_end, base.flow.method)
    try:
        return resolve_front_end(base, args.params, args.flow_method, namespace)
    except ParamsFileError as err:
        raise UsageError(f"--params {err}") from None


def warn_if_different(command: str, model_name: str, model: FrontEndConfig, run: FrontEndConfig) -> bool:
    """One line on stderr naming every front-end parameter the run sets differently from the model's training."""
    from carefulness_ros.core.front_end import differences_line

    line = differences_line(model, run)
    if line:
        print(f"carefulness {command}: warning: model {model_name} was trained on another front-end configuration: "
              f"{line}; expect poor labels (pass the model's parameters, or train one on these)", file=sys.stderr)
    return bool(line)
