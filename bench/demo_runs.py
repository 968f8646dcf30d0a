"""`mission demo` run N times from this checkout (the same seed): which of its printed figures and which of its
report.json's values differ between the runs.

    python bench/demo_runs.py [--runs 3] [--keep DIR] [--compare DIR ...]

Each run is a fresh `python -m mission demo --out DIR/run<k>` (its own built-in SITL process, seed 0, speed-up 6).
Printed figures: every number of every printed line, line by line, except the lines about wall time ("wall",
"finished in"); a figure differs if any run prints it otherwise than the first. report.json: every leaf except
``timings`` and wall-time keys. ``--compare DIR ...`` compares runs kept before (their ``run<k>.txt`` and
``run<k>/report.json``) without flying. Prints one JSON object: the counts, and each differing printed line with
its figures per run.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WALL = re.compile(r"wall|finished in")
NUMBER = re.compile(r"[-+]?\d+\.?\d*(?:e[-+]?\d+)?")


def printed_figures(text: str) -> list[tuple[str, list[str]]]:
    """(line, its numbers) of every printed line that is not about wall time."""
    return [(line, NUMBER.findall(line)) for line in text.splitlines() if not WALL.search(line)]


def json_leaves(obj, prefix: str = ""):
    """(path, value) of every leaf, without the wall-time ones."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k != "timings" and "wall" not in k:
                yield from json_leaves(v, f"{prefix}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from json_leaves(v, f"{prefix}[{i}]")
    else:
        yield prefix, obj


def compare(runs: list[Path]) -> dict:
    texts = [printed_figures(Path(f"{r}.txt").read_text()) for r in runs]
    n_figures = sum(len(nums) for _, nums in texts[0])
    differing: dict[str, list[str]] = {}
    n_diff = 0
    for rows in zip(*texts):
        per_run = [nums for _, nums in rows]
        diff = sum(1 for col in itertools.zip_longest(*per_run) if len(set(col)) > 1)
        if diff:
            n_diff += diff
            differing[rows[0][0].strip()] = [line.strip() for line, _ in rows[1:]]
    leaves = [dict(json_leaves(json.loads((r / "report.json").read_text()))) for r in runs]
    keys = set().union(*leaves)
    json_diff = sorted(k for k in keys if len({json.dumps(d.get(k)) for d in leaves}) > 1)
    return {
        "runs": [str(r) for r in runs],
        "printed_figures": n_figures,
        "printed_figures_differing": n_diff,
        "report_json_values": len(leaves[0]),
        "report_json_values_differing": len(json_diff),
        "differing_lines": differing,
        "report_json_differing_keys": json_diff[:200],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--keep", help="run into this directory (default: a temporary one, kept)")
    ap.add_argument("--compare", nargs="+", help="compare these kept runs (DIR/run<k>) without flying")
    args = ap.parse_args()
    if args.compare:
        print(json.dumps(compare([Path(r) for r in args.compare]), indent=1))
        return 0
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="demo-runs-"))
    work.mkdir(parents=True, exist_ok=True)
    runs = []
    for k in range(1, args.runs + 1):
        out = work / f"run{k}"
        r = subprocess.run(
            [sys.executable, "-m", "mission", "demo", "--out", str(out)],
            cwd=REPO,
            capture_output=True,
            text=True,
            env={**os.environ, "PYTHONPATH": str(REPO)},
        )
        Path(f"{out}.txt").write_text(r.stdout + r.stderr)
        if r.returncode != 0:
            print(json.dumps({"run": str(out), "exit": r.returncode, "error": r.stderr[-500:]}), file=sys.stderr)
            return 1
        runs.append(out)
    print(json.dumps(compare(runs), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
