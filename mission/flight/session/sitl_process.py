"""The built-in SITL in a process of its own (``sitl serve``), as ``mission fly --sitl`` and ``mission demo`` fly it.

Why not a thread in this process: the SITL's physics and our setpoint streamer would share one interpreter lock, and
on a loaded machine the streamer then starves while the simulation runs on (a CI run lost offboard that way, issue
#12); in two processes each gets its own core, as a real autopilot and its ground station do.
"""

from __future__ import annotations

import math
import os
import selectors
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mavshared.errors import MissionError

REPO = Path(__file__).resolve().parents[3]
#: the built-in SITL's vehicle has a camera, set up as a crew would (docs/field_guide.md): ArduCopter's own servo
#: camera driver (CAM1_TYPE 1, confirmed by CAMERA_FEEDBACK); the PX4 flavour runs its MAVLink camera component itself
SITL_CAMERA_PARAMS: dict[str, dict[str, float]] = {"ardupilot": {"CAM1_TYPE": 1}}


def project_env() -> dict:
    """This environment with the project first on PYTHONPATH: what a ``python -m mission|sitl`` child runs with."""
    return {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port on 127.0.0.1 that the OS just handed out (UDP by default; socket.SOCK_STREAM for TCP)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_port() -> int:
    return free_port(socket.SOCK_DGRAM)


class SitlProcess:
    """``sitl serve`` started with ``start()`` (returns once it is serving), stopped with ``stop()`` (SIGTERM: it
    stops its loop and, with ``truth_log``, writes the true state it flew to that .npz). ``url`` is the connection
    string for ``mission``: the SITL sends to that UDP port on loopback and answers whoever talks to it."""

    def __init__(
        self,
        flavour: str,
        speedup: float,
        home_lla: tuple[float, float, float],
        *,
        fidelity: str = "autopilot",
        wind_path: Path | None = None,
        truth_log: Path | None = None,
        params: dict[str, float] | None = None,
        seed: int = 0,
        start_timeout_s: float = 30.0,
        stats: Path | None = None,
        signing_key: bytes | None = None,
        argv_prefix: tuple[str, ...] = (),
        camera: bool = True,
    ):
        """``argv_prefix``: run the SITL under it (e.g. ``nice -n -10``); ``camera`` False: the PX4 flavour without
        its MAVLink camera component (a bare PX4)."""
        if not (speedup > 0) or not math.isfinite(speedup):
            raise MissionError(f"--speedup: {speedup} must be a finite number > 0", exit_code=2)
        self.port = free_udp_port()
        self.url = f"udp:127.0.0.1:{self.port}"
        lat, lon, alt = home_lla
        self.argv = [
            *argv_prefix,
            sys.executable,
            "-m",
            "sitl.cli",
            "serve",
            "--autopilot",
            flavour,
            "--fidelity",
            fidelity,
            "--speedup",
            f"{speedup:g}",
            "--out",
            self.url,
            "--home",
            f"{lat!r},{lon!r},{alt!r}",
            "--seed",
            str(int(seed)),
        ]
        # absolute: sitl serve runs in the project's folder, not in the caller's
        if wind_path is not None:
            self.argv += ["--wind", str(Path(wind_path).resolve())]
        if truth_log is not None:
            truth_log = Path(truth_log).resolve()
            self.argv += ["--truth-log", str(truth_log)]
        if stats is not None:  # the loop's health every simulated minute (bench/soak.py)
            self.argv += ["--stats", str(Path(stats).resolve())]
        for name, value in (params or {}).items():
            self.argv += ["--param", f"{name}={value:g}"]
        if not camera:
            self.argv.append("--no-camera")
        self.truth_log = truth_log
        self._signing_key = signing_key  # handed over in a private file (--signing-key-file), never in argv
        self._key_dir: tempfile.TemporaryDirectory | None = None
        self.start_timeout_s = start_timeout_s
        self.proc: subprocess.Popen[str] | None = None

    def start(self) -> SitlProcess:
        env = project_env()
        argv = list(self.argv)
        if self._signing_key is not None:
            self._key_dir = tempfile.TemporaryDirectory(prefix="sitl-key-")  # 0700
            key_path = Path(self._key_dir.name) / "key"
            fd = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "wb") as fh:
                fh.write(self._signing_key)
            argv += ["--signing-key-file", str(key_path)]
        # stderr to a file, not a pipe: a pipe nobody reads would block the SITL once 64 KiB of warnings filled it
        self._stderr = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=self._stderr, text=True, cwd=REPO, env=env)
        stdout = self.proc.stdout
        assert stdout is not None  # stdout=PIPE
        sel = selectors.DefaultSelector()
        sel.register(stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + self.start_timeout_s
        while time.monotonic() < deadline:
            if sel.select(timeout=0.2):
                line = stdout.readline()
                if line.startswith("sitl:") and "vehicle on" in line:
                    self._drop_key_file()  # read at start-up: no copy left on disk
                    return self
                if not line and self.proc.poll() is not None:
                    break
            elif self.proc.poll() is not None:
                break
        exited = self.proc.poll() is not None
        self.stop()
        self._stderr.seek(0)
        err = self._stderr.read().strip().splitlines()
        why = "exited" if exited else f"did not start within {self.start_timeout_s:g} s"
        raise MissionError(f"the built-in SITL {why}" + (f": {err[-1]}" if err else ""))

    def _drop_key_file(self) -> None:
        if self._key_dir is not None:
            self._key_dir.cleanup()
            self._key_dir = None

    def stop(self, timeout_s: float = 20.0) -> None:
        """SIGTERM and wait (the truth log is written on the way out)."""
        self._drop_key_file()
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        if self.proc.stdout is not None:  # stdout=PIPE: always
            self.proc.stdout.close()

    def __enter__(self) -> SitlProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
