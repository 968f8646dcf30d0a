"""Planning a crane given as a mesh: the STS crane (configs/sts_crane.yaml) from its primitives, from its own 1,800-
triangle glTF export and from the same export refined to about ``--faces`` triangles, in one run; each one's wall
time of ``plan_mission`` (the file read and its trees built included) and its ratio to the primitives', the stage
timings, the viewpoints' largest offset from the primitives' and the minimum clearance. Prints one JSON object.

    python bench/plan_mesh.py [--faces 200000] [--repeats 1]

Target (issue 24): a 200,000-triangle crane mesh plans in under 10 s on 2 cores.
"""

from __future__ import annotations

import argparse
import json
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
from mission.planning.surfaces import clear_caches, surface_parts  # noqa: E402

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--faces", type=int, default=200_000)
    ap.add_argument("--repeats", type=int, default=1)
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
            faces = 0 if name == "primitives" else sum(len(getattr(p, "faces", ())) for p in surface_parts(solid, 0.0))
            out[name] = {
                "triangles": faces,
                "wall_s": round(wall_s, 2),
                "ratio_to_primitives": round(wall_s / base_s, 2),
                "stages_ms": {k: round(v) for k, v in plan.timings_ms.items()},  # type: ignore[attr-defined]
                "viewpoint_offset_max_m": float(np.linalg.norm(vp - base_vp, axis=1).max()),
                "min_clearance_m": round(plan.after_metrics.min_clearance_m, 4),  # type: ignore[attr-defined]
            }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
