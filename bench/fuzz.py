"""Fuzzing the built-in SITL and ``mission``'s link (issue #12): malformed and hostile MAVLink, zero crashes and hangs.

    python bench/fuzz.py [--frames 100000] [--client-frames 100000] [--rate 2000] [--speedup 5] [--seed 1]

SITL side: ``--frames`` frames (sitl/tools/fuzz.py: random bytes, corrupted and truncated MAVLink 1/2 frames, valid frames
of every message the SITL acts on with random and edge field values, PARAM_SET of its own parameters (PX4
flavour), unknown ids), split over the PX4 and ArduPilot
flavours on UDP and TCP, at ``sitl serve`` in its own process, flying (taken off first) while our client's link
beats; after each run the health check (HEARTBEAT, PARAM_REQUEST_READ, a 3-item mission upload read back, clock at
its speed-up). Client side: ``--client-frames`` frames from a fake vehicle (valid HEARTBEAT, then the fuzz,
answering nothing) at ``mission upload``, ``mission fly`` and the mission download, each of which must end with one
error line in bounded time; and ``mission upload`` with the built-in SITL beside a noise source, which must succeed.
Prints one JSON object: per side frames sent, crashes, hangs, wall time, frames/s, and each run.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import socket
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fuzz_campaigns import SitlUnderTest, client_download, fuzz_sitl, run_client

from mission.flight.session.sitl_process import free_port

COMBOS = (("px4", "udp"), ("px4", "tcp"), ("ardupilot", "udp"), ("ardupilot", "tcp"))


def sitl_side(frames: int, rate_hz: float, speedup: float, seed: int, per_run: int, param_names: bool | None) -> dict:
    runs, t0, left = [], time.monotonic(), frames
    for i, (flavour, transport) in enumerate(itertools.cycle(COMBOS)):
        if left <= 0:
            break
        n = min(per_run, left)
        r = fuzz_sitl(flavour, transport, n, seed + i, speedup=speedup, rate_hz=rate_hz, real_param_names=param_names)
        left -= r.frames
        runs.append(r.as_dict())
    return _summary(runs, time.monotonic() - t0)


def client_side(frames: int, rate_hz: float, speedup: float, seed: int, plan: Path) -> dict:
    runs, t0, left = [], time.monotonic(), frames
    for i in itertools.count():
        if left <= 0:
            break
        kind = ("upload", "fly", "download", "upload_beside_sitl")[i % 4]
        s = seed + 1000 + i
        port = free_port(socket.SOCK_DGRAM)
        url = f"udp:127.0.0.1:{port}"
        if kind == "download":
            r = client_download(s, rate_hz=rate_hz, max_frames=left)
        elif kind == "upload_beside_sitl":
            sitl = SitlUnderTest("px4", "udp", speedup, client_port=port).start()
            try:
                r = run_client(
                    ["upload", str(plan), "--connect", url],
                    port,
                    s,
                    spoof=False,
                    rate_hz=rate_hz,
                    vehicle=sitl,
                    max_frames=left,
                    expect_ok=True,
                )
            finally:
                sitl.stop()
            r.command = kind
        else:
            argv = [kind, str(plan), "--connect", url] + (["--json"] if kind == "fly" else [])
            r = run_client(argv, port, s, rate_hz=rate_hz, max_frames=left)
        left -= r.frames
        d = r.as_dict()
        d["stderr_lines"] = d["stderr_lines"][-2:]
        runs.append(d)
    return _summary(runs, time.monotonic() - t0)


def _summary(runs: list[dict], wall_s: float) -> dict:
    sent = sum(r["frames"] for r in runs)
    return {
        "frames_sent": sent,
        "crashes": sum(bool(r["crashed"]) for r in runs),
        "hangs": sum(bool(r["hung"]) for r in runs),
        "failed_checks": sum(bool(r.get("problems")) or r.get("ok") is False for r in runs),
        "handler_errors": sum(sum(r.get("handler_errors", {}).values()) for r in runs),
        "wall_s": round(wall_s, 1),
        "frames_per_s": round(sent / wall_s, 1) if wall_s > 0 else None,
        "runs": runs,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100000, help="frames at the SITL (default 100000)")
    ap.add_argument("--client-frames", type=int, default=100000, help="frames at the client (default 100000)")
    ap.add_argument("--per-run", type=int, default=25000, help="SITL frames per sitl serve run (default 25000)")
    ap.add_argument("--rate", type=float, default=2000.0, help="frames per second sent (default 2000)")
    ap.add_argument("--speedup", type=float, default=5.0, help="the SITL's speed-up (default 5)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--ardupilot-param-names",
        action="store_true",
        help="PARAM_SET with the ArduPilot flavour's own parameter names too (default: PX4's only; "
        "known to stop the ArduPilot flavour's loop)",
    )
    ap.add_argument("--plan", help="plan directory for the client runs (default: the default crane, planned now)")
    args = ap.parse_args()
    if args.plan:
        plan = Path(args.plan)
    else:
        from mission.config import load_config
        from mission.planning.pipeline import plan_mission
        from mission.planning.plan_io import save_plan

        plan = Path(tempfile.mkdtemp(prefix="bench-fuzz-")) / "plan"
        save_plan(plan_mission(load_config(REPO / "configs" / "portal_crane.yaml")), plan)
    load0 = os.getloadavg()
    out = {
        "seed": args.seed,
        "rate_hz": args.rate,
        "speedup": args.speedup,
        "ardupilot_param_names": args.ardupilot_param_names,
    }
    if args.frames > 0:
        out["sitl"] = sitl_side(
            args.frames, args.rate, args.speedup, args.seed, args.per_run, True if args.ardupilot_param_names else None
        )
    if args.client_frames > 0:
        out["client"] = client_side(args.client_frames, args.rate, args.speedup, args.seed, plan)
    out["load_before"], out["load_after"] = [round(v, 2) for v in load0], [round(v, 2) for v in os.getloadavg()]
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
