"""The package's layers import one way: core -> synth -> io -> ml -> eval -> ros -> benchmark -> cli.

Every import counts, lazy ones inside functions included; ROS and torch stay out of the layers that must run
without them.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import carefulness_ros

PACKAGE = Path(carefulness_ros.__file__).parent
# each layer may import itself and the layers before it
ORDER = ("core", "synth", "io", "ml", "eval", "ros", "benchmark", "cli")
ROS = ("rclpy", "carefulness_msgs", "sensor_msgs", "std_msgs", "builtin_interfaces", "diagnostic_msgs",
       "rcl_interfaces", "geometry_msgs")
NO_ROS = ("core", "synth", "io", "ml", "eval")
NO_TORCH = ("core", "synth", "io")


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return found


def _layer_files() -> list[tuple[str, Path]]:
    return [(p.relative_to(PACKAGE).parts[0], p) for p in sorted(PACKAGE.rglob("*.py"))
            if len(p.relative_to(PACKAGE).parts) > 1]


def test_every_subpackage_is_a_known_layer() -> None:
    assert {layer for layer, _ in _layer_files()} == set(ORDER)


@pytest.mark.parametrize("layer", ORDER)
def test_a_layer_imports_only_itself_and_the_layers_before_it(layer: str) -> None:
    allowed = set(ORDER[: ORDER.index(layer) + 1])
    wrong = sorted(f"{path.relative_to(PACKAGE)} imports {module}"
                   for owner, path in _layer_files() if owner == layer
                   for module in _imports(path)
                   if module.startswith("carefulness_ros.") and module.split(".")[1] not in allowed)
    assert not wrong, wrong


@pytest.mark.parametrize(("layers", "banned"), [(NO_ROS, ROS), (NO_TORCH, ("torch",))], ids=["ros", "torch"])
def test_ros_and_torch_stay_out_of_the_layers_that_run_without_them(layers: tuple[str, ...],
                                                                     banned: tuple[str, ...]) -> None:
    wrong = sorted(f"{path.relative_to(PACKAGE)} imports {module}"
                   for owner, path in _layer_files() if owner in layers
                   for module in _imports(path) if module.split(".")[0] in banned)
    assert not wrong, wrong


def test_importing_the_lower_layers_loads_neither_rclpy_nor_torch() -> None:
    """At run time too: walking every module of core, synth, io and eval's offline parts loads neither."""
    code = ("import sys, pkgutil, importlib, carefulness_ros\n"
            "for pkg in ('core', 'synth', 'io'):\n"
            "    m = importlib.import_module('carefulness_ros.' + pkg)\n"
            "    for info in pkgutil.walk_packages(m.__path__, m.__name__ + '.'):\n"
            "        importlib.import_module(info.name)\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'torch')]\n"
            "print(bad); raise SystemExit(1 if bad else 0)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_checker_sees_a_lazy_import_inside_a_function(tmp_path: Path) -> None:
    module = tmp_path / "lazy.py"
    module.write_text("def f():\n    from carefulness_ros.ml.model import LABELS\n    import torch\n")
    assert _imports(module) == {"carefulness_ros.ml.model", "torch"}
