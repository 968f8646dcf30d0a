"""``sitl`` console script: run the built-in quadrotor SITL as a MAVLink vehicle until Ctrl-C.

    sitl serve [--config FILE] [--autopilot px4|ardupilot] [--speedup K|max] [--out udp:127.0.0.1:14540]
               [--home LAT,LON,ALT] [--ekf-delay S] [--seed N] [--signing-key HEX | --signing-key-file PATH]
    sitl camera --autopilot px4|ardupilot [--connect URL] [--rate HZ] [--system-id N]
    sitl relay --listen udp:HOST:P --to udp:HOST:Q [--loss F] [--dup F] [--reorder F] [--delay-ms MS] [--seed N]

``camera`` is a simulated MAVLink camera (camera protocol v2, ``sitl/tools/mavlink_camera.py``) for a vehicle without one:
by default it joins PX4's onboard camera link (udpin:127.0.0.1:14030) or ArduPilot's SERIAL1 (tcp:127.0.0.1:5762).

Bad input prints one line naming the field and exits with status 2 (no traceback).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
from pathlib import Path
from typing import NoReturn

from mavshared.errors import MissionError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2 (argparse prints usage too; keep just the cause)
        print(f"sitl: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _parse_home(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise ValueError(f"--home: '{text}' is not LAT,LON,ALT")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"--home: '{text}' has a non-numeric value") from None
    if not all(math.isfinite(v) for v in (lat, lon, alt)):
        raise ValueError(f"--home: '{text}' has a non-finite value")
    if not -90.0 <= lat <= 90.0:
        raise ValueError(f"--home: latitude {lat} outside -90..90")
    if not -180.0 <= lon <= 180.0:
        raise ValueError(f"--home: longitude {lon} outside -180..180")
    return lat, lon, alt


def _parse_speedup(text: str) -> float:
    if text.strip().lower() in ("max", "inf"):
        return math.inf
    try:
        k = float(text)
    except ValueError:
        raise ValueError(f"--speedup: '{text}' is not a number or 'max'") from None
    if not (k > 0) or math.isnan(k):
        raise ValueError(f"--speedup: {text} must be > 0")
    return k


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="sitl", description="Built-in quadrotor SITL speaking MAVLink 2 (PX4 or ArduCopter flavour).")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    s = sub.add_parser("serve", help="run the SITL until Ctrl-C")
    s.add_argument("--config", help="vehicle config YAML (default configs/quadrotor.yaml)")
    s.add_argument("--autopilot", default="px4", help="px4 (default) or ardupilot")
    s.add_argument("--speedup", default="1", help="simulated seconds per wall second, or 'max' (default 1)")
    s.add_argument(
        "--out",
        default="udp:127.0.0.1:14540",
        help="link: udp:HOST:PORT (PX4 style, default udp:127.0.0.1:14540), udpin:HOST:PORT, tcpin:HOST:PORT",
    )
    s.add_argument("--home", help="home LAT,LON,ALT (deg, deg, m AMSL; default 31.2304,121.4737,10)")
    s.add_argument("--ekf-delay", default="2", help="ArduPilot flavour: seconds of sim time before arming is allowed")
    s.add_argument("--seed", default="0", help="random seed (wind gusts, the PX4 flavour's estimate error)")
    s.add_argument(
        "--fidelity",
        default="autopilot",
        choices=("autopilot", "ideal"),
        help="autopilot: the flavour's own controller, estimator and vehicle as measured on the real "
        "autopilot; ideal: the paper's geometric controller on configs/quadrotor.yaml (experiments)",
    )
    s.add_argument(
        "--truth-log",
        metavar="FILE.npz",
        help="on stop, write the true state flown (every 5th physics "
        "step: t_s, pos_ned_m, vel_ned_m_s, quat_wxyz, thrusts) to this .npz, for the recording",
    )
    s.add_argument("--wind", help="wind YAML replacing the vehicle config's, e.g. configs/wind_5ms.yaml")
    s.add_argument(
        "--no-camera",
        action="store_true",
        help="px4: no MAVLink camera component (100) on the link (a bare PX4: captures are not answered)",
    )
    s.add_argument(
        "--stats",
        metavar="FILE.json",
        help="write the loop's health to this JSON every simulated minute "
        "and at stop: loop-time histogram (0.1 ms bins), RSS, packets in/out/bad, handler errors",
    )
    s.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="autopilot parameter at boot, e.g. CAM1_TYPE=1 (ArduPilot's own camera); repeatable",
    )
    s.add_argument(
        "--signing-key",
        metavar="HEX",
        help="MAVLink 2 signing: 32-byte key as 64 hex digits; the SITL signs what it sends and takes "
        "commands, missions, parameters and setpoints only signed with it (prefer --signing-key-file: "
        "argv is visible in ps)",
    )
    s.add_argument(
        "--signing-key-file", metavar="PATH", help="the signing key from a file: 64 hex digits, or exactly 32 raw bytes"
    )
    c = sub.add_parser("camera", help="a simulated MAVLink camera component on a vehicle's link until Ctrl-C")
    c.add_argument("--autopilot", required=True, help="px4 or ardupilot (chooses the default link)")
    c.add_argument(
        "--connect",
        help="link URL (default px4 udpin:127.0.0.1:14030, ardupilot tcp:127.0.0.1:5762): "
        "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial DEVICE[:BAUD]",
    )
    c.add_argument(
        "--rate",
        default="10",
        help="Hz of GLOBAL_POSITION_INT / ATTITUDE_QUATERNION asked of the autopilot for the geotags (default 10)",
    )
    c.add_argument("--system-id", help="the vehicle's MAVLink system id (default: from its HEARTBEAT)")
    c.add_argument(
        "--signing-key-file",
        metavar="PATH",
        help="MAVLink 2 signing with the vehicle's key (64 hex digits or 32 raw bytes in the file)",
    )
    r = sub.add_parser("relay", help="a lossy UDP relay between a vehicle and its client (sitl/link/relay.py)")
    r.add_argument("--listen", required=True, help="udp:HOST:PORT the vehicle sends to (e.g. its --out)")
    r.add_argument("--to", required=True, help="udp:HOST:PORT the client listens on")
    for name, what in (("loss", "drop"), ("dup", "duplicate"), ("reorder", "hold back (overtaken by later ones)")):
        r.add_argument(f"--{name}", type=float, default=0.0, help=f"probability to {what} a datagram, each way")
    r.add_argument("--delay-ms", type=float, default=0.0, help="delay each way (ms)")
    r.add_argument("--jitter-ms", type=float, default=0.0, help="extra uniform random delay each way (ms)")
    r.add_argument("--seed", type=int, default=0, help="random seed")
    return p


def _parse_camera_url(text: str) -> str:
    """A pymavlink link URL the camera can open, or ValueError naming --connect."""
    if text.startswith("/dev/") or text.startswith("COM"):
        dev, _, baud = text.partition(":")
        if baud and not baud.isdigit():
            raise ValueError(f"--connect: '{text}': baud '{baud}' is not an integer")
        return text
    scheme, sep, rest = text.partition(":")
    if not sep or scheme not in ("udpin", "udpout", "udp", "tcp", "tcpin"):
        raise ValueError(
            f"--connect: '{text}' is not udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a /dev serial device"
        )
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        raise ValueError(f"--connect: '{text}': expected {scheme}:HOST:PORT")
    if not port.isdigit() or not 0 < int(port) <= 65535:
        raise ValueError(f"--connect: '{text}': port '{port}' is not 1..65535")
    return text


def _bounded(name: str, text: str, kind: type, lo: float, hi: float):
    """``text`` as ``kind`` within lo..hi, or ValueError naming the option."""
    try:
        v = kind(text)
    except ValueError:
        raise ValueError(f"{name}: '{text}' is not {'an integer' if kind is int else 'a number'}") from None
    if not lo <= v <= hi:
        raise ValueError(f"{name}: {text} is outside {lo:g}..{hi:g}")
    return v


def _validate_camera(args) -> dict:
    from sitl.tools.mavlink_camera import DEFAULT_URL

    if args.autopilot not in DEFAULT_URL:
        raise ValueError(f"--autopilot: '{args.autopilot}' is not px4 or ardupilot")
    kw: dict = {"url": _parse_camera_url(args.connect) if args.connect else DEFAULT_URL[args.autopilot]}
    kw["stream_rate_hz"] = _bounded("--rate", args.rate, float, 0.5, 50.0)
    if args.system_id is not None:
        kw["system_id"] = _bounded("--system-id", args.system_id, int, 1, 255)
    if args.signing_key_file is not None:
        from mavshared.signing import read_key_file

        kw["signing_key"] = read_key_file(args.signing_key_file)
    return kw


def camera(kw: dict) -> int:
    from sitl.tools.mavlink_camera import MavlinkCamera

    def told(image) -> None:
        f = image.fix
        print(
            f"sitl camera: image {image.index} at t={f.time_boot_ms / 1000.0:.3f} s (vehicle) lat {f.lat_deg:.7f} "
            f"lon {f.lon_deg:.7f} alt {f.alt_amsl_m:.2f} m AMSL ({f.rel_alt_m:.2f} m above home)",
            flush=True,
        )

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    cam = MavlinkCamera(on_image=told, **kw)
    if not cam.connect(stop):
        print("sitl camera: stopped before the link came up", flush=True)
        return 0
    print(f"sitl camera: MAVLink camera (component 100) on {kw['url']}; Ctrl-C to stop", flush=True)
    try:
        cam.run(stop)
    except KeyboardInterrupt:
        pass
    finally:
        if cam.conn is not None:
            cam.conn.close()
    print(f"sitl camera: stopped after {len(cam.images)} images", flush=True)
    return 0


def _validate(args) -> dict:
    from sitl.link.endpoint import parse_url

    if args.autopilot not in ("px4", "ardupilot"):
        raise ValueError(f"--autopilot: '{args.autopilot}' is not px4 or ardupilot")
    kw: dict = dict(autopilot=args.autopilot, speedup=_parse_speedup(args.speedup), out=args.out)
    parse_url(args.out)  # raises EndpointError (a ValueError) naming the cause
    if args.home is not None:
        kw["home"] = _parse_home(args.home)
    try:
        kw["ekf_ready_delay_s"] = float(args.ekf_delay)
    except ValueError:
        raise ValueError(f"--ekf-delay: '{args.ekf_delay}' is not a number") from None
    if not kw["ekf_ready_delay_s"] >= 0:
        raise ValueError(f"--ekf-delay: {args.ekf_delay} must be >= 0")
    try:
        kw["seed"] = int(args.seed)
    except ValueError:
        raise ValueError(f"--seed: '{args.seed}' is not an integer") from None
    if args.config is not None:
        path = Path(args.config)
        if not path.is_file():
            raise ValueError(f"--config: {args.config}: no such file")
        kw["config_path"] = path
    kw["fidelity"] = args.fidelity
    kw["truth_log"] = args.truth_log is not None
    kw["_truth_log_path"] = Path(args.truth_log) if args.truth_log else None
    if args.wind is not None:
        if not Path(args.wind).is_file():
            raise ValueError(f"--wind: {args.wind}: no such file")
        kw["wind_path"] = Path(args.wind)
    kw["camera"] = not args.no_camera
    kw["_stats_path"] = Path(args.stats) if args.stats else None
    params: dict[str, float] = {}
    for text in args.param:
        name, sep, value = text.partition("=")
        try:
            params[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name.strip():
            raise ValueError(f"--param: '{text}' is not NAME=VALUE (a number)")
    if params:
        kw["params"] = params
    from mavshared.signing import key_from_options

    key = key_from_options(args.signing_key, args.signing_key_file, env_name=None)
    if key is not None:
        kw["signing_key"] = key
    return kw


def _write_truth_log(srv, path: Path) -> None:
    """The SITL's TruthLog as an .npz, written to a temporary name and renamed into place."""
    import numpy as np

    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **srv.truth_log.as_arrays())
    os.replace(tmp, path)


STATS_PERIOD_SIM_S = 60.0


def _rss_kb() -> int:
    """Resident set size of this process (Linux /proc/self/statm), 0 where there is none."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * (os.sysconf("SC_PAGE_SIZE") // 1024)
    except (OSError, ValueError, IndexError):
        return 0


def write_stats(srv, path: Path) -> None:
    """The loop's health as JSON (written to a temporary name and renamed: a reader never sees half a file)."""
    import json

    ep, ap = srv.endpoint, srv.autopilot
    data = {
        "sim_time_s": srv.sim_time_s,
        "wall_s": srv.wall_elapsed_s,
        "rss_kb": _rss_kb(),
        "loop_bin_ms": 0.1,
        "loop_hist": srv.loop_hist.snapshot(),
        "lag_resets": srv.lag_resets,
        "client_waits": srv.client_waits,
        "packets_in": ep.packets_in,
        "packets_out": ep.packets_out,
        "bad_packets": ep.bad_packets,
        "handler_errors": dict(ap.handler_errors),
        "running": srv.running,
    }
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)


def serve(kw: dict) -> int:
    from sitl.server import SitlServer

    truth_path = kw.pop("_truth_log_path", None)
    stats_path = kw.pop("_stats_path", None)
    srv = SitlServer(**kw)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    srv.start()
    srv.wait_ready()
    host, port = srv.local_address
    signing = ", MAVLink 2 signing on" if kw.get("signing_key") is not None else ""
    print(
        f"sitl: {kw['autopilot']} vehicle on {kw['out']} (local udp/tcp port {port}), speed-up {kw['speedup']:g}"
        f"{signing}; Ctrl-C to stop",
        flush=True,
    )
    next_stats_s = 0.0
    try:
        while not stop.wait(0.5 if stats_path is None else 0.1):
            if not srv.running:
                print(f"sitl: loop stopped: {srv.error!r}", file=sys.stderr)
                return 1
            if stats_path is not None and srv.sim_time_s >= next_stats_s:
                write_stats(srv, stats_path)
                next_stats_s = (srv.sim_time_s // STATS_PERIOD_SIM_S + 1) * STATS_PERIOD_SIM_S
    except KeyboardInterrupt:
        pass
    finally:
        srv.stop()
        if stats_path is not None:
            write_stats(srv, stats_path)
        if truth_path is not None and srv.truth_log is not None:
            _write_truth_log(srv, truth_path)
    print(f"sitl: stopped at sim time {srv.sim_time_s:.1f} s (RTF {srv.rtf:.1f})", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command not in ("serve", "camera", "relay"):
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        if args.command == "camera":
            return camera(_validate_camera(args))
        if args.command == "relay":
            from sitl.link.relay import main_relay

            return main_relay(args)
        kw = _validate(args)
        return serve(kw)
    except MissionError as exc:  # a bad signing key (the message names the option, never the key)
        print(f"sitl: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (ValueError, OSError) as exc:  # config errors (ConfigError is a ValueError), bind errors
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"sitl: {text}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
