"""Digest of what a user relies on: the segments and labels (final and provisional) of the named front ends.

    python tests/tools/frontend_digest.py OUT.json NAME=BAG_DIR [NAME=BAG_DIR ...]

runs `carefulness evaluate` offline with a model (--model; the digests in tests/data were recorded with
tests/data/digest_model, the shipped model of that time) on every bag set, once per front end in FRONT_ENDS,
and writes one sha256 per (set, front end) over every segment's bag, bounds, label and p_careful (rounded to
1e-6) and every provisional label; with --check FILE it compares with a digest written before and exits 1 on
a difference. tests/test_frontend_digest.py runs it on small sets; the whole G1+G2 and variation sets are
checked by hand (see tests/data/README.md).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

FRONT_ENDS = ("default", "paper")


def evaluate(bags: Path, front_end: str, workers: int, model: Path) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "eval.json"
        cmd = [sys.executable, "-m", "carefulness_ros.cli", "evaluate", str(bags), "--front-end", front_end,
               "--json", str(out), "--workers", str(workers), "--model", str(model)]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed:\n{done.stderr}")
        return json.loads(out.read_text())


def records(result: dict) -> list[str]:
    """One line per segment and per provisional label, in a stable order."""
    lines = [f"S {Path(s['bag']).name} {s['start_s']:.6f} {s['end_s']:.6f} {s['label']} {s['p_careful']:.6f}"
             for s in result["segments"]]
    lines += [f"P {Path(p['bag']).name} {p['start_s']:.6f} {p['elapsed_s']:.6f} {p['status']} {p['label']} "
              f"{p['p_careful']:.6f}" for p in result.get("provisional", [])]
    return sorted(lines)


def digest(sets: dict[str, Path], workers: int, model: Path) -> dict[str, dict[str, object]]:
    out: dict[str, dict[str, object]] = {}
    for name, bags in sets.items():
        for front_end in FRONT_ENDS:
            lines = records(evaluate(bags, front_end, workers, model))
            out[f"{name}/{front_end}"] = {
                "sha256": hashlib.sha256("\n".join(lines).encode()).hexdigest(),
                "segments": sum(line.startswith("S ") for line in lines),
                "provisional": sum(line.startswith("P ") for line in lines)}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", type=Path, help="digest JSON to write")
    parser.add_argument("sets", nargs="+", metavar="NAME=BAG_DIR", help="bag sets to evaluate")
    parser.add_argument("--check", type=Path, default=None, help="digest to compare with (exit 1 on a difference)")
    parser.add_argument("--workers", type=int, default=2, help="evaluate --workers (default 2)")
    parser.add_argument("--model", type=Path, default=Path(__file__).resolve().parents[1] / "data" / "digest_model",
                        help="the model to label with (default: tests/data/digest_model, the digests' own)")
    args = parser.parse_args()
    sets = {name: Path(path) for name, _, path in (s.partition("=") for s in args.sets)}
    result = digest(sets, args.workers, args.model)
    args.out.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    if args.check is not None:
        before = json.loads(args.check.read_text())
        changed = [k for k in result if before.get(k) != result[k]]
        for k in changed:
            print(f"{k}: {before.get(k)} before, {result[k]} now")
        return 1 if changed else 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
