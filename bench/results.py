"""Run the benchmarks (or read their saved JSON) and write docs/results.md: every figure with its date, machine,
commit and the command that measures it, grouped by subject.

    python bench/results.py [--only NAME,NAME] [--no-real] [--save DIR] [--read DIR] [--out docs/results.md]
    python bench/results.py --list

Each run is saved as DIR/NAME.json (default bench/results/): {"meta": {date, machine, commit, command, wall, load},
"result": the command's JSON}. The page is written from every saved run in DIR, so ``--only NAME`` refreshes one
entry and keeps the others; ``--read DIR`` only writes the page. Benches that boot the real autopilots
(../shared/autopilots) are marked ``real`` and skipped with ``--no-real`` or when those are absent.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.results_figures import EXTRACTORS, flatten  # noqa: E402

PY = "python3"


@dataclasses.dataclass(frozen=True)
class Bench:
    name: str  # the page's anchor and the saved file's name
    subject: str
    title: str
    argv: tuple[str, ...]  # {plan} = a plan of the default crane, {tmp} = a fresh directory
    real: bool = False
    json_file: str | None = None  # read this file under {tmp} instead of stdout (mission demo's report.json)
    pytest: bool = False  # a pytest run: its summary line is the result


MISSION = (PY, "-m", "mission")
BENCHES: tuple[Bench, ...] = (
    Bench("plan-portal", "Planning", "Default crane (configs/portal_crane.yaml), before / after correction + corridor",
          (*MISSION, "plan", "configs/portal_crane.yaml", "--out", "{tmp}", "--json")),
    Bench("plan-experiments", "Planning", "Default crane, the paper's five experiments (take-off points, orders)",
          (*MISSION, "plan", "configs/portal_crane.yaml", "--out", "{tmp}", "--experiments", "5", "--json")),
    Bench("plan-sts", "Planning", "Second crane type (configs/sts_crane.yaml, ship-to-shore gantry)",
          (*MISSION, "plan", "configs/sts_crane.yaml", "--out", "{tmp}", "--json")),
    Bench("plan-portal-jib-parametric", "Planning", "Parametric portal jib crane, slewed 120 deg, boom at 45 deg "
          "(configs/portal_jib_parametric.yaml)",
          (*MISSION, "plan", "configs/portal_jib_parametric.yaml", "--out", "{tmp}", "--json")),
    Bench("plan-sts-parametric", "Planning", "Parametric STS crane, boom raised to 45 deg, spreader at 30 m "
          "(configs/sts_parametric.yaml)", (*MISSION, "plan", "configs/sts_parametric.yaml", "--out", "{tmp}", "--json")),
    Bench("plan-rtg-parametric", "Planning", "Parametric RTG, trolley at 5 m, spreader at 10 m "
          "(configs/rtg_parametric.yaml)", (*MISSION, "plan", "configs/rtg_parametric.yaml", "--out", "{tmp}", "--json")),
    Bench("plan-sts60", "Planning", "The STS crane with 60 points on a 15-minute battery (configs/sts_crane_60.yaml): "
          "its sorties", (*MISSION, "plan", "configs/sts_crane_60.yaml", "--out", "{tmp}", "--json")),
    Bench("plan-speed", "Planning", "`mission plan` wall time and stage timings", (PY, "bench/plan.py")),
    Bench("plan-mesh", "Planning", "The STS crane planned from its primitives, its 1,800-triangle glTF and that mesh "
          "refined to about 200,000 triangles", (PY, "bench/plan_mesh.py")),
    Bench("minsnap", "Planning", "Minimum snap and corridor QP solve times (peers when the bench extra is installed)",
          (PY, "bench/minsnap.py")),
    Bench("crew-files", "Field outputs", "What each crew tool's loader keeps of our .plan / .waypoints, both cranes "
          "x PX4 / ArduPilot, and the clearance of the kept path", (PY, "bench/crew_files.py")),
    Bench("demo", "Flight on the built-in SITL", "`mission demo`: PX4 flavour, autopilot-true, offboard then AUTO",
          (*MISSION, "demo", "--out", "{tmp}"), json_file="report.json"),
    Bench("demo-seeds", "Flight on the built-in SITL", "`mission demo --seeds 3`: the spread of the demo's figures "
          "over the built-in's seeds 0-2", (*MISSION, "demo", "--seeds", "3", "--out", "{tmp}"),
          json_file="seeds.json"),
    Bench("flythrough", "Flight on the built-in SITL", "Capture on the move against the hover, default crane, "
          "PX4 flavour, offboard (`planning.capture`)", (PY, "bench/flythrough.py")),
    Bench("flythrough-ardupilot", "Flight on the built-in SITL", "Capture on the move against the hover, default "
          "crane, ArduPilot flavour, offboard", (PY, "bench/flythrough.py", "--autopilot", "ardupilot")),
    Bench("flythrough-auto", "Flight on the built-in SITL", "Capture on the move against the hover in AUTO, default "
          "crane, PX4 flavour (mission/flight/items/passes.py)", (PY, "bench/flythrough_auto.py")),
    Bench("flythrough-auto-ardupilot", "Flight on the built-in SITL", "Capture on the move against the hover in "
          "AUTO, default crane, ArduPilot flavour", (PY, "bench/flythrough_auto.py", "--autopilot", "ardupilot")),
    Bench("flythrough-auto-real", "Real autopilots", "Capture on the move against the hover in AUTO, default crane, "
          "real PX4 SIH", (PY, "bench/flythrough_auto.py", "--real"), real=True),
    Bench("flythrough-auto-real-ardupilot", "Real autopilots", "Capture on the move against the hover in AUTO, "
          "default crane, real ArduCopter", (PY, "bench/flythrough_auto.py", "--real", "--autopilot", "ardupilot"),
          real=True),
    Bench("fly-ardupilot", "Flight on the built-in SITL", "ArduPilot flavour, autopilot-true, offboard (GUIDED)",
          (*MISSION, "fly", "{plan}", "--sitl", "--autopilot", "ardupilot", "--json")),
    Bench("fly-wind", "Flight on the built-in SITL", "PX4 flavour, autopilot-true, 5 m/s wind + gusts",
          (*MISSION, "fly", "{plan}", "--sitl", "--wind", "--json")),
    Bench("fly-ideal", "Flight on the built-in SITL", "Ideal mode (the paper's controller; not a real autopilot)",
          (*MISSION, "fly", "{plan}", "--sitl", "--sitl-fidelity", "ideal", "--json")),
    Bench("sitl", "Built-in SITL", "Physics, controller and whole-SITL real-time factors; tracking of the ideal "
          "controller", (PY, "bench/sitl.py")),
    Bench("stream", "Built-in SITL", "Setpoint stream at 50 Hz, speed-up 1", (PY, "bench/stream.py")),
    Bench("signing", "Links and robustness", "MAVLink 2 signing: SITL real-time factor, pack and check times",
          (PY, "bench/signing.py")),
    Bench("lossy-link", "Links and robustness", "200 items up and read back through a lossy relay",
          (PY, "bench/lossy_link.py")),
    Bench("fuzz", "Links and robustness", "Fuzzing the built-in SITL and the client", (PY, "bench/fuzz.py")),
    Bench("soak", "Links and robustness", "One hour of simulated flight on `sitl serve`",
          (PY, "bench/soak.py", "--speedup", "8")),
    Bench("real-autopilots", "Real autopilots", "Full crane on the real PX4 SIH and ArduCopter SITL, offboard and AUTO",
          (PY, "bench/real_autopilots.py"), real=True),
    Bench("real-autopilots-sts", "Real autopilots", "The STS crane (configs/sts_crane.yaml) on the real PX4 SIH and "
          "ArduCopter SITL, offboard and AUTO", (PY, "bench/real_autopilots.py", "--config", "configs/sts_crane.yaml"),
          real=True),
    Bench("sitl-fidelity", "Real autopilots", "Built-in SITL against the real autopilots, same plans",
          (PY, "bench/sitl_fidelity.py"), real=True),
    Bench("sitl-fidelity-auto", "Real autopilots", "Built-in SITL against the real autopilots in AUTO: both cranes' "
          "whole missions as a crew flies them (harness/fidelity_auto.py)",
          (PY, "bench/sitl_fidelity.py", "--mode", "auto"), real=True),
    Bench("fence-breach", "Real autopilots", "A vehicle streamed across its geofence", (PY, "bench/fence_breach.py"),
          real=True),
    Bench("tests-fast", "Tests", "The fast loop (no real autopilots, no slow tests)",
          (PY, "-m", "pytest", "-q", "-m", "not real and not slow", "-p", "no:cacheprovider"), pytest=True),
)  # fmt: skip
SUBJECTS = tuple(dict.fromkeys(b.subject for b in BENCHES))


def machine() -> dict:
    """CPU model, cores and python of this machine (the figures depend on all three)."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": model, "cores": os.cpu_count(), "python": platform.python_version()}


def commit() -> str:
    """The checkout's short commit, ``+dirty`` when tracked files differ from it."""

    def git(*a: str) -> str:
        return subprocess.run(["git", *a], cwd=REPO, capture_output=True, text=True).stdout.strip()

    head = git("rev-parse", "--short", "HEAD") or "unknown"
    return head + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else "")


def pytest_summary(text: str) -> dict:
    """pytest's last line ("516 passed, 2 skipped in 98.1s") as counts and seconds."""
    line = next((ln for ln in reversed(text.splitlines()) if re.search(r" in [\d.]+s", ln)), "")
    out: dict = {k: int(n) for n, k in re.findall(r"(\d+) (passed|failed|skipped|errors?|deselected)", line)}
    m = re.search(r" in ([\d.]+)s", line)
    out["seconds"] = float(m.group(1)) if m else None
    out["summary"] = line.strip("= ")
    out["slowest"] = re.findall(r"^([\d.]+s (?:call|setup|teardown) +\S+)$", text, flags=re.M)[:10]
    return out


def run(bench: Bench, plan_dir: Path) -> dict:
    """Run one bench from the repository root; its JSON and how it was measured."""
    with tempfile.TemporaryDirectory(prefix=f"results-{bench.name}-") as tmp:
        argv = [a.replace("{tmp}", tmp).replace("{plan}", str(plan_dir)) for a in bench.argv]
        shown = " ".join(a.replace("{tmp}", "OUT").replace("{plan}", "PLAN") for a in bench.argv)
        exe = [sys.executable if a == PY else a for a in argv]
        measured_commit = commit()  # the code the run measures, not whatever is checked out when it ends
        load0, t0 = os.getloadavg(), time.perf_counter()
        started = datetime.datetime.now(datetime.UTC)
        proc = subprocess.run(exe, cwd=REPO, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if bench.pytest:
            result = pytest_summary(proc.stdout)
        else:
            try:
                src = (Path(tmp) / bench.json_file).read_text() if bench.json_file else proc.stdout
                result = json.loads(src)
            except (OSError, json.JSONDecodeError):
                tail = (proc.stderr.strip() or proc.stdout.strip()).splitlines()[-1:] or ["no output"]
                result = {"error": f"exit {proc.returncode}: {tail[0][:300]}"}
    meta = {
        "date": started.strftime("%Y-%m-%d %H:%M UTC"),
        "machine": machine(),
        "commit": measured_commit,
        "command": shown,
        "exit": proc.returncode,
        "wall_s": round(wall, 1),
        "load_1min": [round(load0[0], 2), round(os.getloadavg()[0], 2)],
    }
    return {"meta": meta, "result": result}


def figures(bench: Bench, result: dict) -> list[tuple[str, str]]:
    """(figure, value) rows: the bench's own extractor, else every numeric leaf of its JSON."""
    if isinstance(result.get("error"), str):  # the run gave no JSON (a pytest run's count is "error": N)
        return [("error", result["error"])]
    extract: Callable[[dict], list[tuple[str, str]]] | None = EXTRACTORS.get(bench.name)
    if extract is not None:
        try:
            return extract(result)
        except (KeyError, TypeError, IndexError, ValueError, ZeroDivisionError) as exc:
            return [("unreadable", f"{type(exc).__name__}: {exc}")] + flatten(result)[:30]
    return flatten(result)[:40]


def cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render(saved: dict[str, dict]) -> str:
    """docs/results.md from the saved runs: one section per subject, one table per bench."""
    lines = [
        "# Measured results",
        "",
        "Generated by `python bench/results.py` from the runs saved in `bench/results/`; do not edit by hand.",
        "Each entry: the command (run from the repository root), when and where it ran, the commit, the machine's",
        "1-minute load average before and after (the machine may be shared: loaded runs are slower), and its figures.",
        "Run `python bench/results.py --only NAME` to measure one entry again.",
        "",
    ]
    for subject in SUBJECTS:
        lines += [f"## {subject}", ""]
        for bench in (b for b in BENCHES if b.subject == subject):
            lines += [
                f"### {bench.name}",
                "",
                bench.title + ("; needs the real autopilots." if bench.real else "."),
                "",
            ]
            entry = saved.get(bench.name)
            if entry is None:
                lines += [
                    f"Not measured yet: `{' '.join(bench.argv).replace('{tmp}', 'OUT').replace('{plan}', 'PLAN')}`.",
                    "",
                ]
                continue
            m, mc = entry["meta"], entry["meta"]["machine"]
            lines += [
                f"`{m['command']}`",
                "",
                f"{m['date']}, commit {m['commit']}, {mc['cpu']} ({mc['cores']} cores), Python {mc['python']}; "
                f"exit {m['exit']}, {m['wall_s']} s wall, load {m['load_1min'][0]} -> {m['load_1min'][1]}.",
                "",
                "| figure | value |",
                "| --- | --- |",
            ]
            lines += [f"| {cell(k)} | {cell(v)} |" for k, v in figures(bench, entry["result"])]
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="comma-separated bench names (default: all)")
    ap.add_argument("--no-real", action="store_true", help="skip the benches that boot the real autopilots")
    ap.add_argument("--save", type=Path, default=REPO / "bench" / "results", help="where runs are saved")
    ap.add_argument("--read", type=Path, metavar="DIR", help="write the page from DIR's saved runs; run nothing")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "results.md")
    ap.add_argument("--list", action="store_true", help="list the benches and exit")
    a = ap.parse_args(argv)
    names = {b.name for b in BENCHES}
    if a.list:
        for b in BENCHES:
            print(f"{b.name:18} {'real ' if b.real else ''}{b.subject}: {b.title}")
        return 0
    only = [n.strip() for n in a.only.split(",")] if a.only else None
    unknown = sorted(set(only or ()) - names)
    if unknown:
        print(f"results: --only: no bench named {', '.join(unknown)} (see --list)", file=sys.stderr)
        return 2
    folder = a.read or a.save
    if a.read is None:
        from harness.real_sitl import unavailable_reason

        folder.mkdir(parents=True, exist_ok=True)
        chosen = [b for b in BENCHES if only is None or b.name in only]
        with tempfile.TemporaryDirectory(prefix="results-plan-") as plan_dir:
            planned = False
            for bench in chosen:
                why = (a.no_real and "--no-real") or unavailable_reason("px4") if bench.real else None
                if why:
                    print(f"results: {bench.name} skipped: {why}", file=sys.stderr)
                    continue
                if "{plan}" in bench.argv and not planned:
                    subprocess.run([sys.executable, "-m", "mission", "plan", "configs/portal_crane.yaml", "--out",
                                    plan_dir], cwd=REPO, check=True, capture_output=True)  # fmt: skip
                    planned = True
                print(f"results: {bench.name}: {' '.join(bench.argv)}", file=sys.stderr, flush=True)
                entry = run(bench, Path(plan_dir))
                (folder / f"{bench.name}.json").write_text(json.dumps(entry, indent=1) + "\n")
                print(
                    f"results: {bench.name}: exit {entry['meta']['exit']}, {entry['meta']['wall_s']} s", file=sys.stderr
                )
    elif not folder.is_dir():
        print(f"results: --read: {folder} is not a directory", file=sys.stderr)
        return 2
    saved = {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json")) if p.stem in names}
    text = render(saved)
    tmp = a.out.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(a.out)  # never half-written
    print(f"results: wrote {a.out} ({len(saved)} of {len(BENCHES)} benches measured)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
