"""What MAVLink 2 signing costs the built-in SITL (#12). Prints one JSON object.

    python bench/signing.py [--seconds 8] [--repeats 2] [--autopilot px4|ardupilot]

* ``rtf``: real-time factor of the whole SITL (``SitlServer``, speed-up max, its telemetry read by a listener on
  loopback), unsigned and signed, alternated ``--repeats`` times (the machine's load moves both alike); frames per
  simulated second.
* ``pack_us``: time to pack one LOCAL_POSITION_NED frame, unsigned and signed (pymavlink + mavshared/signing.py).
* ``check_us``: time to parse one signed frame with the spec-order check (mavshared/signing.py check_signature).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import secrets
import socket
import sys
import time
import timeit

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from mavshared.mavlink import common
from mavshared.signing import ClockedSigning, install
from sitl.server import SitlServer


def _rtf(flavour: str, key: bytes | None, seconds: float) -> tuple[float, float]:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    srv = SitlServer(autopilot=flavour, speedup=math.inf, out=f"udp:127.0.0.1:{rx.getsockname()[1]}", signing_key=key)
    srv.start()
    srv.wait_ready()
    frames, t0, s0 = 0, time.perf_counter(), srv.sim_time_s
    try:
        while time.perf_counter() - t0 < seconds:
            try:
                while True:
                    rx.recv(65535)
                    frames += 1
            except BlockingIOError:
                time.sleep(0.01)
        sim = srv.sim_time_s - s0
        return sim / (time.perf_counter() - t0), frames / sim
    finally:
        srv.stop()
        rx.close()


def _codec_us(n: int = 20000) -> dict:
    key = secrets.token_bytes(32)
    enc = common.MAVLink(None)
    msg = enc.local_position_ned_encode(1, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)
    plain = timeit.timeit(lambda: msg.pack(enc), number=n) / n
    install(enc, ClockedSigning(key))
    signed = timeit.timeit(lambda: msg.pack(enc), number=n) / n
    frames = [msg.pack(enc) for _ in range(n)]  # each its own timestamp: none is a replay
    parser = common.MAVLink(None)
    parser.robust_parsing = True
    install(parser, ClockedSigning(key, sign_outgoing=False))
    it = iter(frames)
    check = timeit.timeit(lambda: parser.parse_buffer(next(it)), number=n) / n
    assert parser.signing.goodsig_count == n
    return {
        "pack_us": {"unsigned": round(plain * 1e6, 2), "signed": round(signed * 1e6, 2)},
        "check_us": round(check * 1e6, 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0, help="wall seconds per SITL run (default 8)")
    ap.add_argument("--repeats", type=int, default=2, help="unsigned/signed pairs (default 2)")
    ap.add_argument("--autopilot", default="px4", choices=("px4", "ardupilot"))
    args = ap.parse_args()
    rtf: dict = {"unsigned": [], "signed": [], "frames_per_sim_s": []}
    for _ in range(args.repeats):
        for name, key in (("unsigned", None), ("signed", secrets.token_bytes(32))):
            r, fps = _rtf(args.autopilot, key, args.seconds)
            rtf[name].append(round(r, 1))
            rtf["frames_per_sim_s"].append(round(fps))
    print(
        json.dumps(
            {
                "autopilot": args.autopilot,
                "rtf": rtf,
                **_codec_us(),
                "load_avg": [round(x, 2) for x in os.getloadavg()],
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
