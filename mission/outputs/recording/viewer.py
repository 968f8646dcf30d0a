"""Opening a recording: the native Rerun viewer on the file, detached after ``--record``, or ``mission review``'s
viewer (native or web, on loopback by default) in a process group of its own, stopped whole on Ctrl-C or SIGTERM."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import FrameType
from typing import NoReturn, TextIO

from mavshared.errors import MissionError


def has_display() -> bool:
    if sys.platform != "linux":
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def spawn_viewer(path: Path) -> bool:
    """Open the viewer on the written file, detached, without waiting. Streaming to the viewer while logging
    (rr.spawn + GrpcSink) is not used: without a working viewer the SDK's flush fails and the file would be lost
    with it. No viewer or no display: a note on stderr, and the file is still there for ``mission review``."""
    exe = shutil.which("rerun")
    if exe is None or not has_display():
        why = "no 'rerun' viewer on PATH" if exe is None else "no display"
        print(f"mission: {why}: recording written to {path} (open it with 'mission review')", file=sys.stderr)
        return False
    subprocess.Popen(
        [exe, str(path)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    return True


def viewer_command(path: Path, web: bool, bind: str, web_port: int, grpc_port: int) -> list[str]:
    """The ``rerun`` command line: the native viewer on the file, or (``web``) the web viewer and its gRPC server,
    both on ``bind`` (rerun's own default is 0.0.0.0, every interface)."""
    exe = shutil.which("rerun")
    if exe is None:
        raise MissionError("the Rerun viewer ('rerun', from rerun-sdk) is not on PATH: pip install rerun-sdk")
    if not web:
        return [exe, str(path)]
    return [
        exe,
        str(path),
        "--web-viewer",
        "--bind",
        bind,
        "--web-viewer-port",
        str(web_port),
        "--port",
        str(grpc_port),
    ]


def web_viewer_url(bind: str, web_port: int, grpc_port: int) -> str:
    """The page to open: the web viewer, told where the recording is served (its gRPC proxy)."""
    from urllib.parse import quote

    host = f"[{bind}]" if ":" in bind else bind
    return f"http://{host}:{web_port}/?url=" + quote(f"rerun+http://{host}:{grpc_port}/proxy", safe="")


def _stop_group(proc: subprocess.Popen[bytes], grace_s: float = 2.0) -> None:
    """SIGTERM to the viewer's process group (it and whatever it started), SIGKILL after ``grace_s``."""
    import signal

    for sig, wait_s in ((signal.SIGTERM, grace_s), (signal.SIGKILL, 1.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=wait_s)
            break
        except subprocess.TimeoutExpired:
            continue


def open_viewer(
    path: str | Path,
    web: bool = False,
    *,
    bind: str = "127.0.0.1",
    web_port: int = 9090,
    grpc_port: int = 9876,
    out: TextIO | None = None,
) -> None:
    """``mission review``: ``rerun FILE.rrd`` (``web``: serve the web viewer on ``bind``, loopback unless told
    otherwise, and print its URL). The viewer runs in a process group of its own, stopped whole when this process
    gets Ctrl-C or SIGTERM (rerun's web server otherwise outlives its parent). The recording's blueprint opens it
    paused at the start of the flight. Raises MissionError if the file or the viewer is missing, or there is no
    display for the native viewer."""
    import signal

    path = Path(path)
    if not path.is_file():
        raise MissionError(f"{path}: no such recording")
    if path.suffix != ".rrd":
        raise MissionError(f"{path}: not a Rerun recording (.rrd)")
    if not web and not has_display():
        raise MissionError(
            f"no display for the Rerun viewer (DISPLAY/WAYLAND_DISPLAY unset): copy {path} to a machine "
            f"with a screen and run 'mission review {path.name}', or use --web"
        )
    cmd = viewer_command(path, web, bind, web_port, grpc_port)
    out = out or sys.stdout

    class _Stop(Exception):
        pass

    def _on_signal(signum: int, _frame: FrameType | None) -> NoReturn:
        raise _Stop(signum)

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)}
    proc = None
    try:
        try:
            proc = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
                env={**os.environ, "RERUN_NO_BROWSER": "1"} if web else None,
            )
        except OSError as exc:
            raise MissionError(f"cannot start the Rerun viewer: {exc.strerror or exc}") from None
        if web:
            print(
                f"review: {web_viewer_url(bind, web_port, grpc_port)} (serving {path} on {bind}; Ctrl-C stops it)",
                file=out,
                flush=True,
            )
        code = proc.wait()
    except (_Stop, KeyboardInterrupt):
        code = 0
    finally:
        if proc is not None and proc.poll() is None:
            _stop_group(proc)
        elif proc is not None:
            _stop_group(proc, 0.5)  # the viewer is gone: its children too
        for s, h in old.items():
            signal.signal(s, h)
    if code != 0:
        raise MissionError(f"the Rerun viewer exited with code {code}")
