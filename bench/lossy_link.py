"""Mission transfers over a lossy link: 200 items uploaded and read back (upload_verified) through sitl/link/relay.py.

    python bench/lossy_link.py [--autopilots px4,ardupilot] [--loss 0,0.1,0.3] [--items 200] [--dup 0.05]
                               [--reorder 0.05] [--delay-ms 20] [--speedup 1] [--seeds 1] [--real]

Each run: a fresh built-in SITL (`sitl serve` in this process, speed-up 1 by default: the vehicle's retry timers
run at their real rate) sending to a LossyRelay (loss each way, duplication, reordering, delay), the client
(`upload_verified`, a fresh Link) on the relay's far side. With ``--real`` also the real PX4 SIH / ArduCopter of
../shared/autopilots at speed 1, relay and client inside the vehicle's network namespace (PX4: the relay takes its
14540; ArduCopter: the relay connects to its TCP 5760 and forwards frame by frame). Prints one JSON object: per run
wall time, the upload's and read-back's re-sends and restarts, the link's measured round trip and loss, the
relay's counts, the machine's load.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from mavshared.errors import MissionError
from mavshared.mission_item import FRAME_GLOBAL_RELATIVE_ALT_INT, MISSION_TYPE_MISSION, MissionItem
from mission.flight.session.connect import connect
from mission.flight.session.link import mavlink
from mission.flight.transfer.verified_upload import upload_verified
from sitl.link.relay import LinkImpairment, LossyRelay

HOME = (31.2304, 121.4737, 10.0)


def waypoints(n: int) -> list[MissionItem]:
    return [
        MissionItem(
            seq=k,
            frame=FRAME_GLOBAL_RELATIVE_ALT_INT,
            command=mavlink.MAV_CMD_NAV_WAYPOINT,
            current=int(k == 0),
            autocontinue=1,
            param1=0.0,
            param2=0.5,
            param3=0.0,
            param4=math.nan,
            x=int(round((HOME[0] + 1e-5 * k) * 1e7)),
            y=int(round(HOME[1] * 1e7)),
            z=10.0 + 0.1 * k,
            mission_type=MISSION_TYPE_MISSION,
        )
        for k in range(n)
    ]


def transfer(client_url: str, flavour: str, n: int) -> dict:
    """Connect through the relay, upload_verified `n` items; wall time, reports (or the one-line error)."""
    t0 = time.monotonic()
    reports: list = []
    out: dict = {}
    try:
        link = connect(client_url, flavour=flavour, timeout_s=30.0)
    except MissionError as exc:
        return {"ok": False, "error": str(exc), "wall_s": round(time.monotonic() - t0, 2)}
    try:
        t1 = time.monotonic()
        back = upload_verified(link, waypoints(n), MISSION_TYPE_MISSION, flavour=flavour, reports=reports)
        out.update(ok=len(back) == n, transfer_wall_s=round(time.monotonic() - t1, 2))
    except MissionError as exc:
        out.update(ok=False, error=str(exc), transfer_wall_s=round(time.monotonic() - t1, 2))
    finally:
        link.close()
    out["reports"] = [
        {
            "what": r.operation,
            "wall_s": round(r.duration_s, 2),
            "sends": r.count_sends + r.item_sends,
            "resends": r.timeouts,
            "restarts": r.restarts,
            "srtt_ms": round(r.srtt_s * 1e3, 1),
            "loss_measured": round(r.loss, 3),
        }
        for r in reports
    ]
    out["resends"] = sum(r.timeouts for r in reports)
    out["restarts"] = sum(r.restarts for r in reports)
    return out


def run_builtin(flavour: str, imp: LinkImpairment, seed: int, n: int, speedup: float) -> dict:
    from sitl.server import SitlServer

    relay = LossyRelay("udp:127.0.0.1:0", "udp:127.0.0.1:0", both=imp, seed=seed).start()
    srv = SitlServer(autopilot=flavour, speedup=speedup, out=relay.listen_url, home=HOME, seed=seed)
    srv.start()
    try:
        if not srv.wait_ready(10.0):
            return {"ok": False, "error": "SITL did not start"}
        out = transfer(relay.client_url, flavour, n)
    finally:
        srv.stop()
        relay.stop()
    out["relay"] = relay.stats_dict()
    return out


def run_real(flavour: str, imp: LinkImpairment, seed: int, n: int) -> dict:
    """The real PX4 SIH (it sends to 14540 in its namespace: the relay takes 14540 there) or ArduCopter (the relay
    connects to its TCP 5760 and cuts the stream into frames); the client listens on a free UDP port behind it."""
    from harness.real_sitl import RealAutopilot, wait_heartbeat

    with RealAutopilot(flavour, speed=1) as ap:
        wait_heartbeat(ap)
        with ap.ns.entered():
            relay = LossyRelay(ap.url, "udp:127.0.0.1:0", both=imp, seed=seed)
        relay.start()
        try:
            with ap.ns.entered():
                if flavour == "ardupilot":  # armable / mission store ready only after its boot (~40 s)
                    from mission.flight.transfer.verified_upload import wait_booted

                    link = connect(relay.client_url, flavour=flavour, timeout_s=60.0)
                    wait_booted(link, 120.0)
                    link.close()
                out = transfer(relay.client_url, flavour, n)
        finally:
            relay.stop()
        out["relay"] = relay.stats_dict()
        return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--autopilots", default="px4,ardupilot")
    ap.add_argument("--loss", default="0,0.1,0.3", help="loss each way, comma-separated")
    ap.add_argument("--items", type=int, default=200)
    ap.add_argument("--dup", type=float, default=0.05)
    ap.add_argument("--reorder", type=float, default=0.05)
    ap.add_argument("--delay-ms", type=float, default=20.0)
    ap.add_argument("--jitter-ms", type=float, default=5.0)
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--seeds", type=int, default=1, help="runs per (autopilot, loss), seeds 1..N")
    ap.add_argument("--real", action="store_true", help="also the real PX4 SIH behind the relay")
    args = ap.parse_args()
    runs = []
    for loss in (float(x) for x in args.loss.split(",")):
        imp = LinkImpairment(
            loss=loss, dup=args.dup, reorder=args.reorder, delay_ms=args.delay_ms, jitter_ms=args.jitter_ms
        )
        targets = [("builtin", f) for f in args.autopilots.split(",")]
        targets += [("real", f) for f in args.autopilots.split(",")] if args.real else []
        for kind, flavour in targets:
            for seed in range(1, args.seeds + 1):
                t = time.monotonic()
                res = (
                    run_builtin(flavour, imp, seed, args.items, args.speedup)
                    if kind == "builtin"
                    else run_real(flavour, imp, seed, args.items)
                )
                runs.append(
                    {
                        "vehicle": f"{kind}-{flavour}",
                        "loss_each_way": loss,
                        "seed": seed,
                        "wall_s": round(time.monotonic() - t, 2),
                        **res,
                        "load": os.getloadavg()[0],
                    }
                )
                print(json.dumps({k: v for k, v in runs[-1].items() if k not in ("reports", "relay")}), file=sys.stderr)
    print(
        json.dumps(
            {
                "items": args.items,
                "dup": args.dup,
                "reorder": args.reorder,
                "delay_ms": args.delay_ms,
                "jitter_ms": args.jitter_ms,
                "speedup": args.speedup,
                "runs": runs,
            },
            indent=1,
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
