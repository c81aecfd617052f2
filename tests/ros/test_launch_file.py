"""launch_scripts/carefulness.launch.py starts the graph `carefulness run` starts (launcher.live_graph).

`launch` and `launch_ros` are not on pip, so the file runs here against stand-ins of the four classes it uses,
which record what it asked for; the real ROS launch was not run.
"""

from __future__ import annotations

import importlib.util
import inspect
import sys
import types
from pathlib import Path
from typing import Any

import pytest

from carefulness_ros.ros.graph import NODES, executable, module
from carefulness_ros.ros.launcher import GraphOptions, live_graph
from tests.conftest import REPO

if sys.version_info >= (3, 11):
    import tomllib
else:  # colcon-core (the dev extra) brings tomli there
    import tomli as tomllib

LAUNCH_FILE = REPO / "launch_scripts" / "carefulness.launch.py"
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())


class Recorded:
    """A stand-in action: keeps the arguments it was built with."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration(Recorded):
    def perform(self, context: Any) -> str:
        return context.launch_configurations[self.args[0]]


def _stand_ins() -> dict[str, types.ModuleType]:
    modules = {name: types.ModuleType(name) for name in ("launch", "launch.actions", "launch.substitutions",
                                                          "launch_ros", "launch_ros.actions")}
    modules["launch"].LaunchDescription = type("LaunchDescription", (Recorded,), {})  # type: ignore[attr-defined]
    modules["launch.actions"].DeclareLaunchArgument = type("DeclareLaunchArgument", (Recorded,), {})  # type: ignore[attr-defined]
    modules["launch.actions"].OpaqueFunction = type("OpaqueFunction", (Recorded,), {})  # type: ignore[attr-defined]
    modules["launch.substitutions"].LaunchConfiguration = LaunchConfiguration  # type: ignore[attr-defined]
    modules["launch_ros.actions"].Node = type("Node", (Recorded,), {})  # type: ignore[attr-defined]
    return modules


@pytest.fixture()
def launch(monkeypatch: pytest.MonkeyPatch) -> Any:
    """The launch description the file generates, with its declared arguments' defaults."""
    for name, stand_in in _stand_ins().items():
        monkeypatch.setitem(sys.modules, name, stand_in)
    spec = importlib.util.spec_from_file_location("carefulness_launch", LAUNCH_FILE)
    assert spec is not None and spec.loader is not None
    launch_module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_module)
    return launch_module.generate_launch_description()


def _declared(description: Any) -> dict[str, str]:
    return {a.args[0]: a.kwargs["default_value"] for a in description.args[0] if "default_value" in a.kwargs}


def _started(description: Any, **arguments: str) -> list[tuple[Any, ...]]:
    """What the nodes the file starts with `name:=value` arguments are given, node by node."""
    values = {**_declared(description), **arguments}
    context = types.SimpleNamespace(launch_configurations=values)
    (opaque,) = [a for a in description.args[0] if "function" in a.kwargs]
    out = []
    for node in opaque.kwargs["function"](context):
        k = node.kwargs
        assert k["package"] == "carefulness_ros"
        files = [p for p in k["parameters"] if isinstance(p, str)]
        given = {n: ("true" if v is True else str(v))
                 for p in k["parameters"] if isinstance(p, dict) for n, v in p.items()}
        level = k["ros_arguments"][1] if k["ros_arguments"] else None
        out.append((k["name"], k["executable"], k["namespace"] or "", files, given, list(k["remappings"]), level))
    return out


def _launcher(options: GraphOptions) -> list[tuple[Any, ...]]:
    """The same, for the nodes `carefulness run` starts with these options."""
    return [(n, executable(n), options.namespace, [options.params_file] if options.params_file else [],
             {**({"use_sim_time": "true"} if options.use_sim_time else {}), **dict(options.node_params.get(n, []))},
             list(options.remaps), options.log_level) for n in options.nodes]


CASES = [
    {},
    {"namespace": "/robot1", "params_file": "robot.yaml", "image_topic": "/head_camera/image_raw",
     "image_transport": "compressed", "camera_reliability": "reliable", "model": "models/my_lab",
     "use_sim_time": "true", "source": "synthetic", "log_level": "debug"},
    {"source": "bag", "bag": "bags/sample", "image_transport": "raw"},
]


@pytest.mark.parametrize("arguments", CASES)
def test_the_launch_file_starts_the_graph_run_starts(launch: Any, arguments: dict[str, str]) -> None:
    values: dict[str, Any] = {k: (v == "true" if k == "use_sim_time" else v) for k, v in arguments.items()}
    options = live_graph(**values)
    assert _started(launch, **arguments) == _launcher(options)


def test_its_arguments_are_the_live_graphs_options_with_the_same_defaults(launch: Any) -> None:
    declared = _declared(launch)
    defaults = {name: p.default for name, p in inspect.signature(live_graph).parameters.items()}
    assert set(declared) == set(defaults)
    text = {None: "", False: "false"}
    assert declared == {name: text.get(value, value) for name, value in defaults.items()}
    assert all(a.kwargs.get("description") for a in launch.args[0] if "default_value" in a.kwargs)


def test_its_executables_are_the_packages_console_scripts(launch: Any) -> None:
    scripts = PYPROJECT["project"]["scripts"]
    started = _started(launch, source="synthetic")
    assert {name for name, *_ in started} == set(NODES)
    for name, exe, *_ in started:
        assert scripts[exe] == f"{module(name)}:main"


@pytest.mark.parametrize(("arguments", "says"), [
    ({"image_transport": "auto"}, "image_transport:=auto is not one of raw, compressed"),
    ({"source": "bag"}, "source:=bag needs bag:=PATH"),
    ({"use_sim_time": "yes"}, "use_sim_time:=yes is not one of true, false"),
])
def test_a_bad_argument_is_one_sentence(launch: Any, arguments: dict[str, str], says: str) -> None:
    with pytest.raises(ValueError, match=says):
        _started(launch, **arguments)


def test_the_launch_file_is_installed_where_ros2_launch_finds_it() -> None:
    data_files = PYPROJECT["tool"]["setuptools"]["data-files"]
    assert any(Path(LAUNCH_FILE.relative_to(REPO)).match(pattern)
               for pattern in data_files["share/carefulness_ros/launch"])
