"""The repository as a ROS 2 package: its manifests, where the shipped models are found, a wheel installed away from
the checkout, and a colcon workspace holding the repository."""

from __future__ import annotations

import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from carefulness_ros.ml import shipped
from carefulness_ros.ml.errors import ModelError

if sys.version_info >= (3, 11):
    import tomllib
else:  # colcon-core (the dev extra) brings tomli there
    import tomli as tomllib

REPO = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
SCRIPTS = sorted(PYPROJECT["project"]["scripts"])
READY = "ready; it expects"  # the classifier's line once its model is loaded


def _parse(manifest: Path) -> Any:
    from catkin_pkg.package import parse_package

    warnings: list[str] = []
    package = parse_package(str(manifest), warnings=warnings)  # validates, as colcon and rosdep do
    assert warnings == []
    return package


def test_both_manifests_are_valid_and_agree_with_pyproject() -> None:
    ros = _parse(REPO / "package.xml")
    msgs = _parse(REPO / "msg_schemas" / "package.xml")
    assert (ros.name, ros.package_format, ros.get_build_type()) == ("carefulness_ros", 3, "ament_python")
    assert (msgs.name, msgs.package_format, msgs.get_build_type()) == ("carefulness_msgs", 3, "ament_cmake")
    assert ros.version == msgs.version == PYPROJECT["project"]["version"]
    assert "carefulness_msgs" in {d.name for d in ros.exec_depends}
    assert "rosidl_interface_packages" in {g.name for g in msgs.member_of_groups}
    assert (REPO / "resource" / "carefulness_ros").is_file()  # the ament index marker is named after the package


def test_models_come_from_the_checkout_first() -> None:
    # the checkout wins over an installed copy (an editable install copies none: setuptools skips data files)
    assert shipped.model_dirs()[0] == REPO / "models"
    assert shipped.DEFAULT_MODEL == shipped.model_for(None, None) == REPO / "models" / "carefulness_bilstm"
    assert shipped.SHIPPED_MODELS == {"farneback": REPO / "models" / "carefulness_bilstm",
                                      "dis": REPO / "models" / "carefulness_bilstm_dis"}


def _ship(directory: Path) -> Path:
    directory.mkdir(parents=True)
    for name in shipped.MODEL_NAMES.values():
        for suffix in (".json", ".safetensors"):
            (directory / (name + suffix)).write_bytes(b"")
    return directory


@pytest.mark.parametrize("site", ["lib/python3.11/site-packages", "lib/python3.12/dist-packages", "."],
                         ids=["venv-or-colcon", "debian", "pip-target"])
def test_an_installed_package_finds_the_share_directory_of_its_prefix(tmp_path: Path, site: str) -> None:
    module = tmp_path / "prefix" / site / "carefulness_ros" / "ml" / "shipped.py"
    share = _ship(tmp_path / "prefix" / "share" / "carefulness_ros" / "models")
    dirs = shipped.model_dirs(module, ament_prefix_path="")
    assert dirs == [module.parents[2] / "models", share]
    assert shipped.shipped_model("dis", dirs) == share / "carefulness_bilstm_dis"


def test_ament_prefixes_count_only_when_their_index_holds_the_package(tmp_path: Path) -> None:
    module = tmp_path / "elsewhere" / "carefulness_ros" / "ml" / "shipped.py"
    unregistered = tmp_path / "unregistered"
    _ship(unregistered / "share" / "carefulness_ros" / "models")
    registered = tmp_path / "registered"
    share = _ship(registered / "share" / "carefulness_ros" / "models")
    marker = registered / "share" / "ament_index" / "resource_index" / "packages" / "carefulness_ros"
    marker.parent.mkdir(parents=True)
    marker.write_bytes(b"")
    dirs = shipped.model_dirs(module, ament_prefix_path=os.pathsep.join([str(unregistered), "", str(registered)]))
    assert dirs == [module.parents[2] / "models", share]
    assert shipped.shipped_model("farneback", dirs) == share / "carefulness_bilstm"


def test_a_missing_shipped_model_is_one_sentence_naming_where_it_looked(tmp_path: Path) -> None:
    dirs = [tmp_path / "checkout" / "models", _ship(tmp_path / "prefix" / "share" / "carefulness_ros" / "models")]
    (dirs[1] / "carefulness_bilstm.safetensors").unlink()
    with pytest.raises(ModelError) as err:
        shipped.shipped_model("farneback", dirs)
    message = str(err.value)
    assert "\n" not in message and "carefulness_bilstm is in none of" in message
    assert all(str(d) in message for d in dirs)


def _tree_copy(dst: Path) -> Path:
    """The files of the work tree that git would ship (tracked or new, not ignored), copied to `dst`."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                            capture_output=True, check=True).stdout
    for name in filter(None, listed.split(b"\0")):
        src = REPO / os.fsdecode(name)
        if src.is_file():  # a tracked file deleted in the work tree is not shipped
            (dst / os.fsdecode(name)).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / os.fsdecode(name))
    return dst


def _run_until_the_classifier_is_ready(argv: list[str], env: dict[str, str], cwd: Path) -> str:
    """Start the graph, stop it (SIGTERM) once the classifier has loaded its model; its output, checked."""
    proc = subprocess.Popen([*argv, "run", "--source", "synthetic", "--duration", "120"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env, cwd=cwd)
    assert proc.stdout is not None
    lines: queue.Queue[str | None] = queue.Queue()
    stdout = proc.stdout

    def read() -> None:
        for line in stdout:
            lines.put(line)
        lines.put(None)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    out: list[str] = []
    deadline = time.monotonic() + 90
    try:
        while not any(READY in line for line in out):
            line = lines.get(timeout=max(0.1, deadline - time.monotonic()))
            if line is None:
                break
            out.append(line)
    except queue.Empty:
        pass
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=15)
        reader.join(timeout=5)
    while not lines.empty():
        out.append(lines.get() or "")
    text = "".join(out)
    assert any(READY in line for line in out), text
    assert proc.returncode == 0 and "Traceback" not in text, text
    return text


def _env(**changes: str | None) -> dict[str, str]:
    env = {**os.environ, "PATH": f"{VENV_BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    for key, value in changes.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env


@pytest.mark.slow
@pytest.mark.ros
def test_a_wheel_installed_away_from_the_checkout_finds_its_models_and_runs(tmp_path: Path) -> None:
    source = _tree_copy(tmp_path / "source")  # building in the checkout would leave build/ there
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "wheel"), str(source)],
                   check=True, capture_output=True)
    (wheel,) = (tmp_path / "wheel").glob("carefulness_ros-*.whl")
    site = tmp_path / "site"
    subprocess.run([*pip, "install", "--no-deps", "--no-compile", "--target", str(site), str(wheel)], check=True,
                   capture_output=True)
    assert sorted(p.name for p in (site / "bin").iterdir()) == SCRIPTS
    assert (site / "share" / "ament_index" / "resource_index" / "packages" / "carefulness_ros").is_file()
    assert (site / "share" / "carefulness_ros" / "package.xml").is_file()

    # PYTHONPATH comes before the venv's editable finder; no AMENT_PREFIX_PATH, so the prefix rule must find them
    env = _env(PYTHONPATH=str(site), AMENT_PREFIX_PATH=None)
    probe = subprocess.run([sys.executable, "-c", "import carefulness_ros.ml.shipped as s; "
                            "print(s.__file__); print(s.DEFAULT_MODEL); print(s.SHIPPED_MODELS['dis'])"],
                           env=env, cwd=tmp_path, capture_output=True, text=True, check=True)
    module, default, dis = map(Path, probe.stdout.split())
    assert module.is_relative_to(site)
    models = site / "share" / "carefulness_ros" / "models"
    assert (default, dis) == (models / "carefulness_bilstm", models / "carefulness_bilstm_dis")
    _run_until_the_classifier_is_ready([str(site / "bin" / "carefulness")], env, tmp_path)


def _colcon(ws: Path, *args: str) -> str:
    colcon = VENV_BIN / "colcon"
    assert colcon.is_file(), f"{colcon} is missing: install the dev extra (pip install -e '.[dev]')"
    # the pip-installed ROS is the underlay, exactly as launch_scripts/build_interfaces.sh configures it
    env = _env(CMAKE_PREFIX_PATH=sys.prefix, AMENT_PREFIX_PATH=sys.prefix)
    result = subprocess.run([str(colcon), *args], cwd=ws, env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    return result.stdout


def _sourced(ws: Path, *argv: str) -> subprocess.CompletedProcess[str]:
    """`argv` run in a shell that sourced the workspace's setup script, as a user does before `ros2 run`."""
    script = f'. "{ws / "install" / "setup.sh"}" && exec "$@"'
    return subprocess.run(["bash", "-c", script, "bash", *argv], cwd=ws, env=_env(AMENT_PREFIX_PATH=None),
                          capture_output=True, text=True, check=True)


_WHERE = ("from ament_index_python.packages import get_package_prefix as prefix; import carefulness_msgs.msg, "
          "carefulness_ros.ml.shipped as s; print(prefix('carefulness_ros')); print(prefix('carefulness_msgs')); "
          "print(carefulness_msgs.msg.__file__); print(s.__file__); print(s.DEFAULT_MODEL)")


@pytest.mark.slow
@pytest.mark.ros
def test_colcon_builds_a_workspace_holding_the_repository_and_ros2_run_finds_the_nodes(tmp_path: Path) -> None:
    ws = tmp_path / "ws"
    _tree_copy(ws / "src" / "carefulness_ros")
    # colcon stops descending at a package, so msg_schemas/ inside the repository is found only through a link
    assert _colcon(ws, "list", "--names-only").split() == ["carefulness_ros"]
    (ws / "src" / "carefulness_msgs").symlink_to(Path("carefulness_ros") / "msg_schemas")
    assert _colcon(ws, "list", "--names-only", "--topological-order").split() == ["carefulness_msgs",
                                                                                  "carefulness_ros"]
    assert "carefulness_msgs" in _colcon(ws, "info", "carefulness_ros").split("run:")[1].split("\n")[0].split()
    from catkin_pkg.packages import find_packages  # rosdep's crawler sees both through the link too

    assert sorted(p.name for p in find_packages(str(ws / "src")).values()) == ["carefulness_msgs", "carefulness_ros"]

    _colcon(ws, "build", "--cmake-args", f"-DPython3_EXECUTABLE={sys.executable}", "-DPython3_FIND_VIRTUALENV=ONLY",
            "-DBUILD_TESTING=OFF")
    install = ws / "install"
    share = install / "carefulness_ros" / "share"
    assert (share / "ament_index" / "resource_index" / "packages" / "carefulness_ros").is_file()
    assert (share / "carefulness_ros" / "package.xml").is_file()
    assert sorted(p.name for p in (install / "carefulness_ros" / "lib" / "carefulness_ros").iterdir()) == SCRIPTS
    msgs_index = install / "carefulness_msgs" / "share" / "ament_index" / "resource_index"
    assert (msgs_index / "rosidl_interfaces" / "carefulness_msgs").is_file()

    ros_prefix, msgs_prefix, msgs_module, module, model = map(Path, _sourced(ws, sys.executable, "-c", _WHERE)
                                                               .stdout.split())
    assert (ros_prefix, msgs_prefix) == (install / "carefulness_ros", install / "carefulness_msgs")
    assert msgs_module.is_relative_to(msgs_prefix) and module.is_relative_to(ros_prefix)
    assert model == share / "carefulness_ros" / "models" / "carefulness_bilstm"
    # `ros2 run carefulness_ros carefulness` is <prefix of the package>/lib/carefulness_ros/carefulness
    script = f'. "{install / "setup.sh"}" && exec "$@"'
    _run_until_the_classifier_is_ready(["bash", "-c", script, "bash", str(ros_prefix / "lib" / "carefulness_ros" /
                                                                          "carefulness")], _env(), ws)

    # --symlink-install (setup.py develop in colcon's build directory) runs the sources and their models
    _colcon(ws, "build", "--symlink-install", "--packages-select", "carefulness_ros")
    *_, module, model = map(Path, _sourced(ws, sys.executable, "-c", _WHERE).stdout.split())
    checkout = (ws / "src" / "carefulness_ros").resolve()
    assert module.resolve().is_relative_to(checkout)
    assert model == checkout / "models" / "carefulness_bilstm"
