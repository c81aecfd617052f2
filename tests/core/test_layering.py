"""core, ml and io never import rclpy (so they run and test without ROS)."""

from __future__ import annotations

import subprocess
import sys


def test_core_ml_io_do_not_import_rclpy() -> None:
    code = ("import sys, pkgutil, importlib, carefulness_ros\n"
            "for pkg in ('core', 'ml', 'io', 'eval.results', 'eval.offline', 'eval.table'):\n"
            "    m = importlib.import_module('carefulness_ros.' + pkg)\n"
            "    for info in pkgutil.walk_packages(getattr(m, '__path__', []), m.__name__ + '.'):\n"
            "        importlib.import_module(info.name)\n"
            "bad = [m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.')]\n"
            "print(bad); raise SystemExit(1 if bad else 0)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_core_does_not_import_torch() -> None:
    code = ("import sys, pkgutil, importlib, carefulness_ros.core as c\n"
            "for info in pkgutil.walk_packages(c.__path__, 'carefulness_ros.core.'):\n"
            "    importlib.import_module(info.name)\n"
            "raise SystemExit(1 if 'torch' in sys.modules else 0)\n")
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 0
