"""Remake the screenshots of docs/review.md: the demo's recording in the real Rerun viewer and its HTML reports in
headless Chromium.

    python docs/review_screenshots.py [--demo DIR] [--out docs/review]

DIR is a `mission demo --out DIR` (made first if DIR/demo.rrd is missing; ~5 min). The recording is remade from
DIR's flight logs with the current code (the motor thrusts read back from DIR/demo.rrd: the demo keeps its SITL
truth log nowhere else). Needs `rerun` (rerun-sdk), Xvfb and Mesa's software Vulkan (apt-get install xvfb
mesa-vulkan-drivers), and chromium for the reports; PNGs are shrunk to <= 1600 px wide with Pillow when it is there.
The viewer's window stays black under Xvfb; `--screenshot-to` renders the picture itself. The web viewer, as
`mission review --web` serves it, is shot in its light theme through Playwright driving the same chromium
(`pip install -e ".[review]"`; skipped with a word when Playwright is missing).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _shrink(png: Path, width: int = 1600) -> None:
    try:
        from PIL import Image
    except ImportError:
        return
    im = Image.open(png)
    if im.width > width:
        im = im.resize((width, round(im.height * width / im.width)), Image.LANCZOS)
    im.convert("RGB").quantize(colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE).save(
        png, optimize=True
    )


def _xvfb() -> tuple[subprocess.Popen | None, str]:
    if os.environ.get("DISPLAY"):
        return None, os.environ["DISPLAY"]
    exe = shutil.which("Xvfb")
    if exe is None:
        sys.exit("review_screenshots: no DISPLAY and no Xvfb (apt-get install xvfb mesa-vulkan-drivers)")
    display = ":97"
    # a screen twice the window: the pointer starts at the screen's centre, outside the 1600x1000 window at its
    # corner, so no hover tooltip lands in the picture
    proc = subprocess.Popen(
        [exe, display, "-screen", "0", "3400x2200x24"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    return proc, display


def viewer_shot(rrd: Path, png: Path, display: str, blueprint: Path | None = None) -> None:
    cmd = [
        shutil.which("rerun") or "rerun",
        "--renderer",
        "vulkan",
        "--window-size",
        "1600x1000",
        "--screenshot-to",
        str(png),
        str(rrd),
    ] + ([str(blueprint)] if blueprint else [])
    subprocess.run(
        cmd,
        env={**os.environ, "DISPLAY": display},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=300,
        check=True,
    )
    _shrink(png)


def page_shot(html: Path, png: Path, height: int, clip: tuple[int, int] | None = None) -> None:
    exe = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)
    if exe is None:
        print("review_screenshots: no chromium: HTML screenshots skipped", file=sys.stderr)
        return
    subprocess.run(
        [
            exe,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            f"--window-size=1100,{height}",
            f"--screenshot={png}",
            html.resolve().as_uri(),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=120,
        check=True,
    )
    if clip is not None:
        from PIL import Image

        Image.open(png).crop((0, clip[0], 1100, clip[1])).save(png)
    _shrink(png, 1100)


def _stable_screenshot(page, png: Path, timeout_s: float = 180.0, every_s: float = 5.0) -> bool:
    """Screenshot ``page`` into ``png`` once two in a row are the same picture (the web viewer has streamed the
    recording and drawn it; software rendering takes tens of seconds). False if it never settled."""
    import time

    last, t_end = None, time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        page.wait_for_timeout(every_s * 1000)
        shot = page.screenshot(path=str(png), timeout=120_000)  # software rendering: one frame can take a minute
        if shot == last:
            return True
        last = shot
    return False


def web_viewer_shot(rrd: Path, png: Path) -> None:
    """``mission review --web RRD`` on free loopback ports, its printed URL opened in headless chromium (Playwright)
    in the viewer's light theme (``&theme=light``), screenshot once settled; then the review is stopped."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print(
            "review_screenshots: no playwright (pip install -e '.[review]'): web viewer screenshot skipped",
            file=sys.stderr,
        )
        return
    exe = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)
    if exe is None:
        print("review_screenshots: no chromium: web viewer screenshot skipped", file=sys.stderr)
        return
    import socket

    from mission.flight.session.sitl_process import free_port

    cmd = [
        sys.executable,
        "-m",
        "mission",
        "review",
        "--web",
        str(rrd),
        "--web-port",
        str(free_port(socket.SOCK_STREAM)),
        "--grpc-port",
        str(free_port(socket.SOCK_STREAM)),
    ]
    review = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=ROOT)
    try:
        line = review.stdout.readline()
        if not line.startswith("review: http://127.0.0.1:"):
            raise SystemExit(f"review_screenshots: mission review --web printed {line!r}")
        url = line.split()[1] + "&theme=light"
        with sync_playwright() as pw:
            browser = pw.chromium.launch(
                executable_path=exe,
                args=[
                    "--no-sandbox",
                    "--use-angle=swiftshader",
                    "--enable-unsafe-swiftshader",
                    "--no-first-run",
                    "--disable-background-networking",
                    "--disable-component-update",
                    "--disable-sync",
                ],
            )
            page = browser.new_page(viewport={"width": 1600, "height": 1000})
            page.goto(url)
            if not _stable_screenshot(page, png):
                print("review_screenshots: the web viewer never settled; last picture kept", file=sys.stderr)
            browser.close()
    finally:
        review.terminate()
        review.wait(10)
    _shrink(png)


def truncated(log_path: Path, t_end_s: float):
    """The flight log up to autopilot time ``t_end_s``: a recording of it ends there, and the viewer, following,
    puts its time cursor there (the blueprint cannot place the cursor)."""
    from mission.flight.report.flightlog import FlightLog

    log = FlightLog.load(log_path)
    log.records = [r for r in log.records if r.get("t") is None or r["t"] <= t_end_s]
    return log


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demo", type=Path, default=Path("/tmp/review-demo"))
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "review")
    args = ap.parse_args(argv)
    from mission.outputs.flight_series import thrusts_from_recording
    from mission.outputs.recording.record import record_demo
    from mission.outputs.report import write_report
    from mission.planning.plan_io import load_plan

    demo, out = args.demo, args.out
    out.mkdir(parents=True, exist_ok=True)
    if not (demo / "demo.rrd").is_file():
        subprocess.run([sys.executable, "-m", "mission", "demo", "--out", str(demo), "--speedup", "2"], check=True)
    plan = load_plan(demo / "plan")
    logs = {"offboard": demo / "flight_offboard.jsonl", "mission": demo / "flight_mission.jsonl"}
    truth = thrusts_from_recording(demo / "demo.rrd")
    xvfb, display = _xvfb()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            rrd = record_demo(plan, tmp / "demo.rrd", logs, truth)
            # 1. the default view, as `mission review` opens it: paused at the start of the flight
            viewer_shot(rrd, out / "recording_default.png", display)
            # 2. mid-flight: the offboard flight up to 40 s into its inspection, the cursor there (following)
            from mission.outputs.flight_series import inspection_start_s

            t_mid = inspection_start_s(truncated(logs["offboard"], 1e9)) + 40.0
            mid = record_demo(
                plan,
                tmp / "mid.rrd",
                {"offboard": truncated(logs["offboard"], t_mid)},
                {k: v[truth["t_s"] <= t_mid] for k, v in truth.items()},
                play_state="following",
                until_s=t_mid,
            )
            viewer_shot(mid, out / "recording_midflight.png", display)
            # 3. the web viewer as `mission review --web` serves the default recording, in the light theme
            web_viewer_shot(rrd, out / "recording_web_light.png")
        for kind in ("offboard", "mission"):
            html = write_report(
                demo / "plan",
                Path(tempfile.gettempdir()) / f"review_report_{kind}.html",
                flight_log=logs[kind],
                truth=demo / "demo.rrd",
            )
            page_shot(html, out / f"report_{kind}_views.png", 1300, (150, 1300))
            page_shot(html, out / f"report_{kind}_figures.png", 3300, (1290, 3300))
    finally:
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait()
    for png in sorted(out.glob("*.png")):
        print(f"{png} {png.stat().st_size // 1024} KB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
