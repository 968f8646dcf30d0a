"""Planning a crane given as a mesh: the STS crane (configs/sts_crane.yaml) from its primitives, from its own 1,800-
triangle glTF export and from the same export refined to about ``--faces`` triangles, in one run; each one's wall
time of ``plan_mission`` (the file read and its trees built included) and its ratio to the primitives', the stage
timings, the viewpoints' largest offset from the primitives' and the minimum clearance, and the triangles and slack of
the planar proxy whose bounds decide most queries (docs/crane_meshes.md). Prints one JSON object.

    python bench/plan_mesh.py [--faces 200000] [--repeats 1] [--against ../main]

``--against CHECKOUT`` also plans the refined mesh with that checkout's code (another worktree, say main) and with
this one's, each in its own process, interleaved run by run so that both see the same load: the ratios of the best
wall and CPU times, and whether the two plans' viewpoints and minimum clearance agree.

Target (issue 24): a 200,000-triangle crane mesh plans in under 10 s on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from harness.crane_meshes import primitive_scene, refined_scene  # noqa: E402
from mission.config import load_config  # noqa: E402
from mission.planning.pipeline import plan_mission  # noqa: E402
from mission.planning.surfaces import clear_caches, surface_parts, surface_union  # noqa: E402

CONFIG = ROOT / "configs" / "sts_crane.yaml"


def _mesh_config(tmp: Path, scene, name: str) -> Path:
    scene.export(tmp / f"{name}.glb")
    data = yaml.safe_load(CONFIG.read_text())
    data["solids"] = [{"kind": "mesh", "name": "sts", "file": f"{name}.glb"}]
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _timed(path: Path, repeats: int) -> tuple[float, object]:
    best, plan = float("inf"), None
    for _ in range(repeats):
        clear_caches()
        t0 = time.perf_counter()
        plan = plan_mission(load_config(path))
        best = min(best, time.perf_counter() - t0)
    return best, plan


#: plans a config with the code of the checkout it runs in: wall and CPU seconds (the file read and the trees built
#: included), viewpoints, minimum clearance
_TIMED_IN = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
from mission.config import load_config
from mission.planning.pipeline import plan_mission
config = load_config(sys.argv[2])
t0, c0 = time.perf_counter(), time.process_time()
plan = plan_mission(config)
print(json.dumps({"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
                  "viewpoints": [list(map(float, v.position_enu_m)) for v in plan.viewpoints],
                  "min_clearance_m": plan.after_metrics.min_clearance_m}))
"""


def _against(path: Path, other: Path, repeats: int) -> dict[str, object]:
    runs: dict[Path, list[dict]] = {ROOT: [], other: []}
    for _ in range(repeats):
        for root in runs:
            out = subprocess.run(
                [sys.executable, "-c", _TIMED_IN, str(root), str(path)], cwd=root, capture_output=True, text=True
            )
            if out.returncode != 0:
                raise SystemExit(f"plan_mesh: --against: {root}: {out.stderr.strip().splitlines()[-1]}")
            runs[root].append(json.loads(out.stdout))
    mine, theirs = runs[ROOT], runs[other]
    best = {k: (min(r[k] for r in mine), min(r[k] for r in theirs)) for k in ("wall_s", "cpu_s")}
    offset = np.linalg.norm(np.array(mine[0]["viewpoints"]) - np.array(theirs[0]["viewpoints"]), axis=1).max()
    return {
        "checkout": str(other),
        "wall_s": round(best["wall_s"][1], 2),
        "cpu_s": round(best["cpu_s"][1], 2),
        "this_wall_s": round(best["wall_s"][0], 2),
        "this_cpu_s": round(best["cpu_s"][0], 2),
        "ratio_best_wall": round(best["wall_s"][0] / best["wall_s"][1], 3),
        "ratio_best_cpu": round(best["cpu_s"][0] / best["cpu_s"][1], 3),
        "viewpoint_offset_max_m": float(offset),
        "min_clearance_difference_m": abs(mine[0]["min_clearance_m"] - theirs[0]["min_clearance_m"]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--faces", type=int, default=200_000)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--against", type=Path, help="another checkout to plan the refined mesh with, interleaved")
    args = ap.parse_args()
    config = load_config(CONFIG)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        cases = {
            "primitives": CONFIG,
            "mesh": _mesh_config(tmp, primitive_scene(config), "mesh"),
            "mesh_refined": _mesh_config(tmp, refined_scene(config, args.faces), "refined"),
        }
        out: dict[str, object] = {"config": str(CONFIG.relative_to(ROOT)), "target_s": 10.0}
        base_s, base = _timed(CONFIG, args.repeats)
        base_vp = np.array([v.position_enu_m for v in base.viewpoints])  # type: ignore[attr-defined]
        for name, path in cases.items():
            wall_s, plan = (base_s, base) if name == "primitives" else _timed(path, args.repeats)
            vp = np.array([v.position_enu_m for v in plan.viewpoints])  # type: ignore[attr-defined]
            solid = load_config(path).solids[0]
            parts = () if name == "primitives" else surface_parts(solid, 0.0)  # type: ignore[arg-type]
            faces = sum(len(getattr(p, "faces", ())) for p in parts)
            proxy = surface_union(parts)[0].proxy() if parts else None  # type: ignore[union-attr]
            out[name] = {
                "triangles": faces,
                "wall_s": round(wall_s, 2),
                "ratio_to_primitives": round(wall_s / base_s, 2),
                "stages_ms": {k: round(v) for k, v in plan.timings_ms.items()},  # type: ignore[attr-defined]
                "viewpoint_offset_max_m": float(np.linalg.norm(vp - base_vp, axis=1).max()),
                "min_clearance_m": round(plan.after_metrics.min_clearance_m, 4),  # type: ignore[attr-defined]
                "proxy_triangles": len(proxy.faces) if proxy is not None else None,
                "proxy_slack_m": proxy.slack_m if proxy is not None else None,
            }
        if args.against is not None:
            out["against"] = _against(cases["mesh_refined"], args.against.resolve(), max(args.repeats, 1))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
