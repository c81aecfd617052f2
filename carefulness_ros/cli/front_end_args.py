"""--params FILE for every command that runs the front end: read, combined with --front-end, compared with a model's."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from carefulness_ros.core.pipeline import PipelineConfig

PARAMS_HELP = ("ROS 2 parameter file (node: ros__parameters: ..., /** for every node), the same file 'run' gives "
               "the nodes; its front-end parameters (flow.*, region.*, segmentation.*) {base}, and --flow-method "
               "overrides its flow.method. A parameter the nodes would refuse is an error (exit 2)")


def add_params_argument(p: argparse.ArgumentParser, base: str) -> None:
    p.add_argument("--params", type=Path, default=None, metavar="FILE", help=PARAMS_HELP.format(base=base))


def read_params(path: Path | None, base: PipelineConfig, namespace: str | None = None) -> PipelineConfig:
    """`base` with the file's front-end parameters; a file the nodes would refuse is a usage error (exit 2)."""
    if path is None:
        return base
    from carefulness_ros.cli.errors import UsageError
    from carefulness_ros.io.params_file import ParamsFileError, read_pipeline_config

    try:
        return read_pipeline_config(path, base, namespace)
    except ParamsFileError as err:
        raise UsageError(f"--params {err}") from None


def with_flow_method(config: PipelineConfig, flow_method: str | None) -> PipelineConfig:
    import dataclasses

    if flow_method is None or flow_method == config.flow.method:
        return config
    return dataclasses.replace(config, flow=dataclasses.replace(config.flow, method=flow_method))


def _text(value: Any) -> str:
    return ("true" if value else "false") if isinstance(value, bool) else str(value)


def differences_line(model: PipelineConfig, run: PipelineConfig) -> str:
    """'flow.method dis (model) vs farneback (this run), ...', or '' when they agree."""
    from carefulness_ros.io.params_file import differences

    diffs = differences(model, run)
    if not diffs:
        return ""
    first, *rest = diffs
    return ", ".join([f"{first[0]} {_text(first[1])} (model) vs {_text(first[2])} (this run)",
                      *(f"{name} {_text(a)} vs {_text(b)}" for name, a, b in rest)])


def warn_if_different(command: str, model_name: str, model: PipelineConfig, run: PipelineConfig) -> bool:
    """One line on stderr naming every front-end parameter the run sets differently from the model's training."""
    line = differences_line(model, run)
    if line:
        print(f"carefulness {command}: warning: model {model_name} was trained on another front-end configuration: "
              f"{line}; expect poor labels (pass the model's parameters, or train one on these)", file=sys.stderr)
    return bool(line)
