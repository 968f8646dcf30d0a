"""The real autopilots in software-in-the-loop: PX4 (SIH) and ArduCopter SITL binaries, each in a private network.

``../shared/autopilots`` (README there) holds both, built from their public sources. This module starts them the way
their ``run`` scripts do, each inside its own network namespace with loopback only, so that:

- ArduCopter, which listens on all interfaces (TCP 5760/5762/5763), is never reachable from outside the machine;
- parallel tests and benches use the default ports (PX4 udp 14540, ArduCopter tcp 5760) without colliding;
- a client joins the vehicle's network either as a subprocess (``Namespace.popen``/``run``: ``nsenter --net``) or,
  for a socket opened in this process, inside ``Namespace.entered()`` (``setns`` on the calling thread: a socket
  stays in the namespace it was created in).

The PX4 folder's ``bin/px4-*`` command aliases are symlinks in PX4's build; a copy that flattened them into small
text files ("px4") cannot run its start-up script (``px4-param: Permission denied``). ``stage_px4`` builds a
runnable tree of symlinks beside it in a writable cache (the binary and ``etc/`` are used in place, read-only).

Time on these vehicles is their ``time_boot_ms``: at ``--speed K`` PX4 runs about 0.9 K x real time, ArduCopter K x.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

CLONE_NEWNET = 0x40000000
PX4 = "px4"
ARDUPILOT = "ardupilot"
#: where each vehicle talks MAVLink inside its namespace (the product's ``--connect`` URL)
CONNECT_URL = {PX4: "udp:127.0.0.1:14540", ARDUPILOT: "tcp:127.0.0.1:5760"}
#: PX4's onboard link (px4-rc.mavlink: ``-o 14030 -u 14280``): a MAVLink camera listens on 14030, sends to 14280
PX4_ONBOARD_CAMERA_PORTS = (14030, 14280)
#: ArduCopter's SERIAL1 (a second MAVLink port: a companion or MAVLink camera connects there)
ARDUPILOT_SERIAL1_URL = "tcp:127.0.0.1:5762"
#: vehicle state and the staged PX4 tree (``$CRANE_REAL_STATE`` overrides): outside /tmp, which PX4 runs without
STATE_DIR_DEFAULT = "/var/tmp/crane-real"


def nice_prefix() -> list[str]:
    """``nice -n N`` for everything run in a vehicle's network (the vehicle, the clients started there) when
    ``$CRANE_REAL_NICE`` is N (e.g. -10, as the test suite sets it; unset: nothing). A real vehicle at a speed-up runs
    on while it or its client is starved, unlike the built-in SITL, which waits for a late client: on a busy machine
    (the suite's workers, CPU burners) the priority gives both the CPU a vehicle and its ground station each have."""
    nice = _real_nice()
    return [] if nice is None else ["nice", "-n", str(nice)]


def _real_nice() -> int | None:
    value = os.environ.get("CRANE_REAL_NICE", "").strip()
    if not value:
        return None
    try:
        return int(value)
    except ValueError:
        raise ValueError(f"CRANE_REAL_NICE: {value!r} is not an integer (a nice value, e.g. -10)") from None


@contextlib.contextmanager
def client_priority(realtime: bool = False):
    """The calling thread, and the threads it starts (a link's heartbeat), at ``$CRANE_REAL_NICE``'s priority while
    in the body: what ``nice_prefix`` gives the processes in a vehicle's network, for a client of a real vehicle
    that runs in this process (a test's link). Under two CPU burners the real ArduCopter's 200-item upload took
    10.4-13.9 s of its clock with our client at the default priority (2.7-4.7 s unloaded).

    ``realtime``: also SCHED_RR (priority 1) where allowed, for a client whose every reply the vehicle waits for
    (a mission transfer): a woken nice -10 thread can still wait milliseconds for a CPU that the vehicles and the
    suite's other workers hold, and each wall millisecond is five of a vehicle's at speed-up 5 (the 200-item
    upload read 11.1-11.6 s of ArduCopter's clock in three of nine burner runs, 2026-12-23/24). A ground station on its own
    computer has none of that wait. The thread blocks in ``select`` between messages, and Linux caps real-time
    threads at 95 % of a CPU (sched_rt_runtime_us), so it cannot lock the machine."""
    nice = _real_nice()
    if nice is None:
        yield
        return
    tid = threading.get_native_id()
    before = os.getpriority(os.PRIO_PROCESS, tid)
    os.setpriority(os.PRIO_PROCESS, tid, nice)
    rt = False
    if realtime:
        try:
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(1))
            rt = True
        except (PermissionError, OSError, AttributeError):
            pass  # not allowed here (not root, a container without CAP_SYS_NICE): the nice value alone
    try:
        yield
    finally:
        if rt:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.setpriority(os.PRIO_PROCESS, tid, before)


class RealAutopilotUnavailable(RuntimeError):
    """The real autopilot binaries (or what running them needs: unshare, nsenter, ip) are not on this machine."""


def autopilots_dir() -> Path | None:
    """``$CRANE_AUTOPILOTS``, else ``shared/autopilots`` beside the project root (``../shared/autopilots``)."""
    env = os.environ.get("CRANE_AUTOPILOTS")
    candidates = [Path(env)] if env else []
    root = Path(__file__).resolve().parents[1]
    candidates += [root.parent / "shared" / "autopilots", Path.cwd().parent / "shared" / "autopilots"]
    for c in candidates:
        if (c / "px4-sih" / "bin" / "px4").exists() or (c / "arducopter" / "arducopter").exists():
            return c
    return None


def unavailable_reason(flavour: str) -> str | None:
    """None if ``flavour``'s real SITL can run here, else why not (one line, for a skip or an error)."""
    root = autopilots_dir()
    if root is None:
        return "no real autopilots: ../shared/autopilots (or $CRANE_AUTOPILOTS) is absent"
    exe = root / ("px4-sih/bin/px4" if flavour == PX4 else "arducopter/arducopter")
    if not exe.exists():
        return f"{exe} is absent"
    for tool in ("unshare", "nsenter", "ip"):
        if shutil.which(tool) is None:
            return f"{tool} is not installed (util-linux / iproute2): needed for a private network namespace"
    if os.geteuid() != 0:
        return "a private network namespace needs root (unshare -n)"
    state = Path(os.environ.get("CRANE_REAL_STATE", STATE_DIR_DEFAULT))
    if flavour == PX4 and (state == Path("/tmp") or _under_tmp(state)):
        return (
            f"CRANE_REAL_STATE={state} is under /tmp, which PX4 runs without (a private /tmp): use a folder outside it"
        )
    return None


def stage_px4(root: Path | None = None, cache: Path | None = None) -> Path:
    """A runnable PX4 SIH tree: ``run``, ``etc`` and ``bin/px4`` linked to the originals, ``bin/px4-*`` as symlinks
    to ``px4`` (what PX4's build makes them). Returns the folder holding ``run``.

    PX4 runs with a private ``/tmp`` (``RealAutopilot.start``), where nothing of the real ``/tmp`` is seen: the
    links go to the originals with every link on the way resolved (a checkout under ``/tmp`` reaches
    ``../shared`` through ``/tmp``), and originals that are themselves under ``/tmp`` are copied (4 MB)."""
    root = root or autopilots_dir()
    if root is None:
        raise RealAutopilotUnavailable(unavailable_reason(PX4) or "no PX4")
    src = (root / "px4-sih").resolve()
    cache = cache or _state_dir() / "px4-sih"
    stamp = cache / ".source"
    if stamp.exists() and stamp.read_text() == str(src) and _runnable_without_tmp(cache):
        return cache
    place = shutil.copy2 if _under_tmp(src) else os.symlink
    tmp = Path(tempfile.mkdtemp(prefix=".px4stage-", dir=cache.parent))
    (tmp / "bin").mkdir()
    if _under_tmp(src):
        shutil.copytree(src / "etc", tmp / "etc", symlinks=False)
    else:
        (tmp / "etc").symlink_to(src / "etc")
    place(src / "run", tmp / "run")
    for f in (src / "bin").iterdir():
        link = tmp / "bin" / f.name
        if f.name.startswith("px4-") and f.stat().st_size < 64 and f.read_text(errors="replace").strip() == "px4":
            link.symlink_to("px4")
        else:
            place(f, link)
    (tmp / ".source").write_text(str(src))
    shutil.rmtree(cache, ignore_errors=True)
    try:
        tmp.rename(cache)
    except OSError:  # another process staged it meanwhile
        shutil.rmtree(tmp, ignore_errors=True)
    return cache


def _under_tmp(path: Path) -> bool:
    """Whether ``path`` (links resolved) is inside ``/tmp``, which PX4's private ``/tmp`` hides."""
    return Path("/tmp") in path.resolve().parents


def _runnable_without_tmp(stage: Path) -> bool:
    """Whether a staged tree reaches nothing through ``/tmp`` (a stage made from a checkout under ``/tmp`` by a
    version that linked without resolving cannot run)."""
    return (stage / "bin" / "px4").exists() and not any(_under_tmp(stage / name) for name in ("run", "etc", "bin/px4"))


def _state_dir() -> Path:
    """Where vehicles keep their state and the staged PX4 tree: outside /tmp (PX4 gets a private /tmp)."""
    d = Path(os.environ.get("CRANE_REAL_STATE", STATE_DIR_DEFAULT))
    d.mkdir(parents=True, exist_ok=True)
    return d


# ---------------------------------------------------------------------------------------------- network namespace
class Namespace:
    """A private network namespace with loopback up, held open by a sleeping process until ``close``."""

    def __init__(self) -> None:
        self._holder = subprocess.Popen(
            ["unshare", "-n", "sh", "-c", "ip link set lo up && echo ready && exec sleep 1000000"],
            stdout=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        line = self._holder.stdout.readline()
        if line.strip() != b"ready":
            self._holder.kill()
            raise RealAutopilotUnavailable("unshare -n failed: no private network namespace")
        self.pid = self._holder.pid
        self.netns_path = f"/proc/{self.pid}/ns/net"

    def command(self, argv: list[str]) -> list[str]:
        """``argv`` run inside this namespace (at ``$CRANE_REAL_NICE``'s priority: ``nice_prefix``)."""
        return ["nsenter", f"--net={self.netns_path}", "--", *nice_prefix(), *argv]

    def popen(self, argv: list[str], **kw) -> subprocess.Popen:
        return subprocess.Popen(self.command(argv), **kw)

    def run(self, argv: list[str], **kw) -> subprocess.CompletedProcess:
        return subprocess.run(self.command(argv), **kw)

    @contextlib.contextmanager
    def entered(self):
        """Run the body with this thread in the namespace (sockets created here stay in it)."""
        libc = ctypes.CDLL(None, use_errno=True)
        own = os.open(f"/proc/self/task/{threading.get_native_id()}/ns/net", os.O_RDONLY)
        target = os.open(self.netns_path, os.O_RDONLY)
        try:
            if libc.setns(target, CLONE_NEWNET) != 0:
                raise OSError(ctypes.get_errno(), "setns into the vehicle's network namespace failed")
            try:
                yield self
            finally:
                libc.setns(own, CLONE_NEWNET)
        finally:
            os.close(own)
            os.close(target)

    def close(self) -> None:
        if self._holder.poll() is None:
            self._holder.kill()
            self._holder.wait()

    def __enter__(self) -> Namespace:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------- the vehicles
@dataclass
class RealAutopilot:
    """One real SITL vehicle, started in its own namespace (``ns``) from ``../shared/autopilots``.

    ``params``: parameters set at boot (``NAME=VALUE`` of the run scripts); ``speed``: the SITL speed-up."""

    flavour: str
    speed: float = 5.0
    params: dict[str, float] = field(default_factory=dict)
    home: tuple[float, float, float] = (31.2304, 121.4737, 10.0)
    workdir: Path | None = None
    keep: bool = False  # keep a working folder made here (logs, parameters) after stop
    ns: Namespace | None = None
    proc: subprocess.Popen | None = None
    console_path: Path | None = None

    @property
    def url(self) -> str:
        return CONNECT_URL[self.flavour]

    def start(self) -> RealAutopilot:
        """Boot the vehicle (once: a started one is returned as it is, never a second vehicle in its namespace)."""
        if self.alive():
            return self
        why = unavailable_reason(self.flavour)
        if why:
            raise RealAutopilotUnavailable(why)
        root = autopilots_dir()
        # not under /tmp: PX4 gets a private /tmp (below), which would hide its working folder
        self._made_workdir = self.workdir is None
        self.workdir = Path(self.workdir or tempfile.mkdtemp(prefix=f"real-{self.flavour}-", dir=_state_dir()))
        if self.flavour == PX4 and Path(tempfile.gettempdir()) in self.workdir.resolve().parents:
            raise ValueError(f"workdir {self.workdir}: PX4 runs with a private /tmp; use a folder outside it")
        self.workdir.mkdir(parents=True, exist_ok=True)
        lat, lon, alt = self.home
        if self.flavour == PX4:
            run = stage_px4(root) / "run"
            argv = [str(run), "--home", f"{lat},{lon},{alt}"]
        else:
            run = root / "arducopter" / "run"
            argv = [str(run), "--home", f"{lat},{lon},{alt},0"]
        argv += ["--speed", f"{self.speed:g}", "--workdir", str(self.workdir / "vehicle")]
        argv += [f"{k}={v:g}" if isinstance(v, (int, float)) else f"{k}={v}" for k, v in self.params.items()]
        if self.flavour == PX4:
            # PX4 takes its instance lock and command socket at fixed paths (/tmp/px4_lock-N, /tmp/px4-sock-N): a
            # private /tmp of its own lets several PX4s run side by side, each in its own network, as instance 0
            argv = [
                "unshare",
                "-m",
                "--propagation",
                "private",
                "sh",
                "-c",
                'mount -t tmpfs -o size=16m tmpfs /tmp && exec "$0" "$@"',
                *argv,
            ]
        self.ns = self.ns or Namespace()
        self.console_path = self.workdir / "console.log"
        console = open(self.console_path, "wb")
        try:
            self.proc = self.ns.popen(
                argv, stdout=console, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True
            )
        finally:
            console.close()
        return self

    def console(self) -> str:
        try:
            return self.console_path.read_text(errors="replace") if self.console_path else ""
        except OSError:
            return ""

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        if self.ns is not None:
            self.ns.close()
        if getattr(self, "_made_workdir", False) and not self.keep and self.workdir is not None:
            shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self) -> RealAutopilot:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def wait_heartbeat(ap: RealAutopilot, timeout_wall_s: float = 60.0) -> None:
    """Wait (wall time) until the vehicle answers on its MAVLink port; raise with its console tail if it died.

    ArduCopter boots only once a client is connected to 5760, so this connects (TCP) and leaves it to the next client:
    ArduCopter keeps running when that first client goes away."""
    from mavshared.mavlink import mavutil

    deadline = time.monotonic() + timeout_wall_s
    with ap.ns.entered():
        conn = None
        while conn is None:
            try:
                # retries=0: one quiet attempt per round, as sitl/tools/mavlink_camera.py's connect (pymavlink's own TCP
                # retries print "[Errno 111] Connection refused sleeping" on stdout, into a bench's JSON)
                conn = mavutil.mavlink_connection(
                    ap.url, source_system=254, source_component=190, autoreconnect=False, retries=0
                )
            except OSError:
                if time.monotonic() > deadline or not ap.alive():
                    raise RuntimeError(f"{ap.flavour}: MAVLink port never opened:\n{ap.console()[-2000:]}") from None
                time.sleep(0.2)
    try:
        while time.monotonic() < deadline:
            if not ap.alive():
                raise RuntimeError(f"{ap.flavour} exited:\n{ap.console()[-2000:]}")
            msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if msg is not None and msg.autopilot != 8:  # MAV_AUTOPILOT_INVALID: a GCS or another component
                return
        raise RuntimeError(f"{ap.flavour}: no HEARTBEAT in {timeout_wall_s:g} s:\n{ap.console()[-2000:]}")
    finally:
        conn.close()
