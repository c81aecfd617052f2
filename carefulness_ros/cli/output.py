"""`--json FILE` on every command: the JSON written whole or not at all, `-` for standard output."""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path
from typing import Any

JSON_HELP = "write the {what} as JSON to FILE ('-': standard output{instead}) (default: no JSON)"


def add_json_option(p: Any, what: str, instead: str = "") -> None:
    """--json FILE, the same on every command; `instead` names what '-' replaces on standard output."""
    p.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help=JSON_HELP.format(what=what, instead=f", instead of {instead}" if instead else ""))


def finite(obj: Any) -> Any:
    """`obj` with NaN and infinities as None (JSON has neither)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    return obj


def write_json(path: Path, data: Any) -> str:
    """Write `data` to `path` through a temporary file beside it (an interrupted write leaves no half file), or to
    standard output for '-'; returns the line to print ('' for standard output)."""
    text = json.dumps(finite(data), indent=2) + "\n"
    if str(path) == "-":
        sys.stdout.write(text)
        return ""
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(f".{path.name}.partial")
    try:
        part.write_text(text)
        os.replace(part, path)
    finally:
        part.unlink(missing_ok=True)
    return f"wrote {path}"
