"""Where the shipped models are, by the optical-flow method their features were computed with (no torch)."""

from __future__ import annotations

import os
from pathlib import Path

from carefulness_ros.ml.errors import ModelError

PACKAGE = "carefulness_ros"
MODEL_NAMES = {"farneback": "carefulness_bilstm", "dis": "carefulness_bilstm_dis"}
SHARE_MODELS = Path("share") / PACKAGE / "models"  # below an install prefix: pip's data files and colcon's install
AMENT_MARKER = Path("share") / "ament_index" / "resource_index" / "packages" / PACKAGE

# Looked up on first use, so the environment (AMENT_PREFIX_PATH) counts as it is then, not at import.
DEFAULT_MODEL: Path  # the shipped model for Farnebäck features
SHIPPED_MODELS: dict[str, Path]  # flow method -> model path prefix


def model_dirs(module_file: Path | None = None, ament_prefix_path: str | None = None) -> list[Path]:
    """Where shipped models are looked for, in this order: the checkout this module runs from (editable or
    development use), the share directory of the prefix it is installed in (pip, pip --target, colcon), then that of
    every prefix on AMENT_PREFIX_PATH that holds carefulness_ros in its ament index."""
    package_dir = (module_file or Path(__file__)).resolve().parents[1]
    dirs = [package_dir.parent / "models"]
    # site-packages/carefulness_ros -> <prefix>/lib/pythonX.Y/site-packages; pip --target puts share/ beside it
    dirs += [prefix / SHARE_MODELS for prefix in package_dir.parents if (prefix / SHARE_MODELS).is_dir()][:1]
    prefixes = os.environ.get("AMENT_PREFIX_PATH", "") if ament_prefix_path is None else ament_prefix_path
    dirs += [Path(p) / SHARE_MODELS for p in prefixes.split(os.pathsep) if p and (Path(p) / AMENT_MARKER).is_file()]
    return list(dict.fromkeys(dirs))


def _holds(directory: Path, name: str) -> bool:
    return (directory / f"{name}.json").is_file() and (directory / f"{name}.safetensors").is_file()


def shipped_model(flow_method: str = "farneback", dirs: list[Path] | None = None) -> Path:
    """The shipped model trained on `flow_method` features (a path prefix); ModelError saying where it looked."""
    if flow_method not in MODEL_NAMES:
        raise ModelError(f"no shipped model for flow method {flow_method!r}; choose one of {sorted(MODEL_NAMES)}")
    name = MODEL_NAMES[flow_method]
    candidates = model_dirs() if dirs is None else dirs
    for directory in candidates:
        if _holds(directory, name):
            return directory / name
    raise ModelError(f"the shipped model {name} is in none of {', '.join(map(str, candidates))}; reinstall "
                     f"carefulness_ros (pip install . or colcon build) or give a trained model's path")


def model_for(flow_method: str | None, model: Path | None) -> Path:
    """The model to use: the one given, else the shipped model trained on `flow_method` features."""
    return model if model is not None else shipped_model(flow_method or "farneback")


def _found_or_first(flow_method: str) -> Path:
    # Modules import DEFAULT_MODEL that also serve `--model PATH`, so it does not raise: a missing model is left to
    # load_model, which names the file it lacks; model_for() and shipped_model() say everywhere they looked.
    try:
        return shipped_model(flow_method)
    except ModelError:
        return model_dirs()[0] / MODEL_NAMES[flow_method]


def __getattr__(name: str) -> object:
    if name == "DEFAULT_MODEL":
        return _found_or_first("farneback")
    if name == "SHIPPED_MODELS":
        return {method: _found_or_first(method) for method in MODEL_NAMES}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
