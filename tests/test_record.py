"""Rerun recordings read back with rerun-sdk 0.41's ``rr.chunk.RrdReader(path).stream()`` (the old ``rr.dataframe``
module is gone): the named entities exist, with the right number of points/rows, on the ``sim_time`` timeline.

The flight log is a real ``mission.flight.report.flightlog.FlightLog`` filled with records of the kinds the flight stage
writes (meta home, "inspection scheduled", pos, sp, cam), from the plan plus a known offset, so the expected
tracking error is known; the truth log is a real ``sitl.vehicle.simulator.TruthLog``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from mavshared.errors import MissionError
from mavshared.frames import enu_to_geodetic, enu_to_ned
from mission.config import load_config
from mission.outputs.recording.layout import camera_rotation
from mission.outputs.recording.record import record_demo, record_plan
from mission.outputs.recording.viewer import open_viewer
from mission.planning.pipeline import plan_mission
from mission.planning.scene import CraneScene

ROOT = Path(__file__).resolve().parents[1]
OFFSET_ENU_M = np.array([0.05, -0.02, 0.03])  # the synthetic flight flies this far from its setpoints
T_INSPECTION_S = 12.0


@pytest.fixture(scope="module")
def plan():
    return plan_mission(load_config(ROOT / "configs" / "portal_crane.yaml"))


def read_rrd(path: Path) -> dict[str, list]:
    """entity path -> its chunks' record batches (recording store only)."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        out[str(chunk.entity_path)].append((chunk.timeline_names, chunk.to_record_batch()))
    return out


def view_names(path: Path) -> list[str]:
    """The names (titles) of the views in the recording's blueprint."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    names = []
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        for col in batch.schema.names:
            if col.endswith(":display_name"):
                names += [n for row in batch.column(col).to_pylist() for n in (row or [])]
    return names


def tracking_error_m(path: Path, entities: dict) -> np.ndarray:
    """The offboard tracking-error plot's values in metres, by the unit its title gives ("(m)" or "(mm)")."""
    (title,) = [n for n in view_names(path) if n.startswith("Offboard tracking error")]
    unit = title.rsplit("(", 1)[1].rstrip(")")
    assert unit in ("m", "mm"), title
    values = np.array(column(entities, "/plots/tracking_error/offboard", "Scalars:scalars")).ravel()
    return values / (1000.0 if unit == "mm" else 1.0)


def column(entities: dict, path: str, component: str) -> list:
    """All values of ``component`` logged at ``path`` (row by row)."""
    rows = []
    for _, batch in entities[path]:
        if component in batch.schema.names:
            rows += batch.column(component).to_pylist()
    assert rows, f"{path}: no {component}"
    return rows


def first_time_s(batch, timeline: str) -> float:
    """First value of a duration timeline in seconds, read as integer nanoseconds: pyarrow's conversion to
    datetime.timedelta refuses durations that are not whole microseconds unless pandas is installed."""
    import pyarrow as pa

    return batch.column(timeline).cast(pa.int64())[0].as_py() / 1e9


def synthetic_flight(plan):
    from mission.flight.report.flightlog import FlightLog

    log = FlightLog.create(None)
    home_enu = plan.start_enu_m - np.array([0.0, 0.0, plan.config.route.takeoff_altitude_m])
    home_local = np.array([0.1, -0.2, 0.0])
    log.record("meta", None, flavour="px4", what="offboard")
    log.record("meta", 1.0, home_enu_m=home_enu, home_local_ned_m=home_local)
    log.record("event", 2.0, text="inspection scheduled", t_inspection_s=T_INSPECTION_S)
    tau = np.arange(0.0, plan.after.duration_s, 0.1)
    pos = plan.after.evaluate(tau)
    local = enu_to_ned(pos - home_enu) + home_local
    for tk, p in zip(tau, local):
        log.record("sp", T_INSPECTION_S + tk, tau=tk, seg="inspection", p=p, v=[0, 0, 0], a=[0, 0, 0], yaw=0.0)
    flown = enu_to_ned(pos + OFFSET_ENU_M - home_enu) + home_local
    for tk, p in zip(tau, flown):
        log.record("pos", T_INSPECTION_S + tk + 0.05, p=p, v=[0, 0, 0])
    s = plan.config.site
    for vp, tv in zip(plan.viewpoints, plan.viewpoint_times_s):
        lla = enu_to_geodetic(vp.position_enu_m, s.latitude_deg, s.longitude_deg, s.ground_altitude_amsl_m)
        log.record(
            "cam", T_INSPECTION_S + tv + 1.0, lla=lla, rel=float(vp.position_enu_m[2] - home_enu[2]), idx=0, ok=1
        )
    return log, len(tau)


def truth_log(n: int = 500):
    from sitl.vehicle.dynamics import STATE_LEN
    from sitl.vehicle.simulator import TruthLog

    log = TruthLog()
    for k in range(n):
        s = [0.0] * STATE_LEN
        s[2] = -5.0
        s[6] = 1.0  # quaternion w
        s[13:17] = [3.0 + 0.01 * k, 3.1, 3.2, 3.3]
        log.append(0.01 * k, s)
    return log


def test_camera_rotation_looks_at_the_target_for_one_camera_or_a_track():
    """Columns right, down, forward (RDF) in ENU: forward at the target, down towards the ground for a level view,
    orthonormal and right-handed; a track's (N, 3) positions in one call equal the calls one by one; the identity
    where the camera sits on its target (a vehicle's recorded track, mission/outputs/recording/record.py)."""
    rng = np.random.default_rng(7)
    pos, tgt = rng.normal(size=(40, 3)) * 10, rng.normal(size=(40, 3)) * 10
    tgt[4] = pos[4]
    tgt[9] = pos[9] + [0.0, 0.0, -5.0]  # straight down
    rot = camera_rotation(pos, tgt)
    assert rot.shape == (40, 3, 3)
    for k in range(40):
        assert np.allclose(camera_rotation(pos[k], tgt[k]), rot[k])
    assert np.allclose(rot[4], np.eye(3))
    assert np.allclose(np.einsum("nji,njk->nik", rot, rot), np.eye(3)) and np.allclose(np.linalg.det(rot), 1.0)
    ahead = np.delete(np.arange(40), 4)
    f = (tgt - pos)[ahead] / np.linalg.norm((tgt - pos)[ahead], axis=1, keepdims=True)
    assert np.allclose(rot[ahead, :, 2], f)
    level = camera_rotation(np.zeros(3), np.array([0.0, 10.0, 0.0]))  # looking north
    assert np.allclose(level[:, 0], [1, 0, 0]) and np.allclose(level[:, 1], [0, 0, -1])  # right east, down down


def test_plan_recording_entities(plan, tmp_path):
    out = record_plan(plan, tmp_path / "plan.rrd")
    assert out.is_file() and sorted(p.name for p in tmp_path.iterdir()) == ["plan.rrd"]
    ents = read_rrd(out)
    scene = CraneScene.from_config(plan.config)
    assert column(ents, "/world", "ViewCoordinates:xyz")
    (boxes,) = column(ents, "/world/crane/boxes", "Boxes3D:centers")
    assert len(boxes) == scene.num_boxes
    assert np.allclose(boxes, scene.box_center_enu_m, atol=1e-4)
    assert len(column(ents, "/world/crane/boxes", "Boxes3D:quaternions")[0]) == scene.num_boxes
    (cyl,) = column(ents, "/world/crane/cylinders", "Cylinders3D:lengths")
    assert len(cyl) == len(scene.cyl_radius_m) and np.allclose(cyl, scene.cyl_length_m, atol=1e-4)
    ((astar,),) = column(ents, "/world/path/astar", "LineStrips3D:strips")
    assert np.allclose(astar, plan.astar_path_enu_m, atol=1e-4)
    ((corrected,),) = column(ents, "/world/path/corrected", "LineStrips3D:strips")
    assert len(corrected) == len(plan.corrected_path_enu_m)
    (corridors,) = column(ents, "/world/corridors", "Boxes3D:half_sizes")
    assert len(corridors) == sum(len(c) for c in plan.corridors)
    n = len(np.arange(0.0, plan.after.duration_s, 0.1)) + 1
    ((after,),) = column(ents, "/world/trajectory/after", "LineStrips3D:strips")
    assert len(after) == n  # one strip in one colour (the planned colour of the plots' legends)
    (speed,) = column(ents, "/world/trajectory/after_speed", "LineStrips3D:strips")
    assert len(speed) == n - 1 and all(len(s) == 2 for s in speed)
    (colors,) = column(ents, "/world/trajectory/after_speed", "LineStrips3D:colors")
    assert len(colors) == n - 1 and len(set(colors)) > 5  # coloured by speed
    targets = (
        column(ents, "/world/targets/L", "Points3D:positions")[0]
        + column(ents, "/world/targets/R", "Points3D:positions")[0]
    )
    assert len(targets) == len(plan.viewpoints)
    for vp in plan.viewpoints:
        (d,) = column(ents, f"/world/cameras/{vp.name}", "Pinhole:image_plane_distance")
        assert d == pytest.approx([vp.working_distance_m], rel=1e-6)
        (t,) = column(ents, f"/world/cameras/{vp.name}", "Transform3D:translation")
        assert np.allclose(t, vp.position_enu_m, atol=1e-4)
    for path in (
        "/plots/deviation/after",
        "/plots/deviation/before",
        "/plots/working_distance/planned",
        "/world/trajectory/vehicle",
        "/world/trajectory/vehicle/camera",
    ):
        assert any("sim_time" in names for names, _ in ents[path]), path
    assert len(column(ents, "/plots/deviation/after", "Scalars:scalars")) == n
    dev = np.array(column(ents, "/plots/deviation/after", "Scalars:scalars")).ravel()
    assert dev.max() == pytest.approx(plan.after_metrics.max_deviation_m, abs=0.05)  # same measure, coarser samples
    from rerun.chunk import RrdReader

    assert RrdReader(out).blueprints(), "no blueprint in the recording"


def test_demo_recording_with_flight_and_truth(plan, tmp_path):
    log, n_pos = synthetic_flight(plan)
    truth = truth_log()
    out = record_demo(plan, tmp_path / "demo.rrd", flight_logs={"offboard": log}, truth_log=truth)
    ents = read_rrd(out)
    ((track,),) = column(ents, "/world/flights/offboard/track", "LineStrips3D:strips")
    assert len(track) == n_pos
    tau = np.arange(0.0, plan.after.duration_s, 0.1)
    assert np.abs(np.array(track) - (plan.after.evaluate(tau) + OFFSET_ENU_M)).max() < 1e-3  # frames undone
    err = tracking_error_m(out, ents)
    assert "Offboard tracking error |flown - setpoint| (m)" in view_names(out)  # up to ~0.2 m: in m
    # 0.05 s late on a trajectory of <= 3 m/s: |offset| +- 0.15 m
    assert len(err) > 0.9 * n_pos and abs(np.median(err) - np.linalg.norm(OFFSET_ENU_M)) < 0.05
    caps = column(ents, "/world/flights/offboard/captures", "Points3D:positions")[0]
    assert len(caps) == len(plan.viewpoints)
    at_cap = np.array(column(ents, "/plots/working_distance/offboard_at_capture", "Scalars:scalars")).ravel()
    expected = [np.linalg.norm(v.position_enu_m + OFFSET_ENU_M - v.target_enu_m) for v in plan.viewpoints]
    assert np.allclose(at_cap, expected, atol=0.01)  # the flown camera position, not the planned one
    for k in range(1, 5):
        thrust = column(ents, f"/plots/thrust/m{k}", "Scalars:scalars")
        assert len(thrust) == len(truth)
    assert np.allclose(np.array(column(ents, "/plots/thrust/m2", "Scalars:scalars")).ravel(), 3.1)
    assert "/world/flights/truth/track" in ents
    # a vehicle that moves with the time cursor: its position at 10 Hz on sim_time, its camera frustum below it
    moves = column(ents, "/world/flights/offboard/vehicle", "Transform3D:translation")
    assert len(moves) >= 0.9 * plan.after.duration_s * 10
    assert len(column(ents, "/world/flights/offboard/vehicle/camera", "Transform3D:mat3x3")) == len(moves)
    # the flown track in the offboard colour, not the planned one
    (flown_color,) = column(ents, "/world/flights/offboard/track", "LineStrips3D:colors")
    (planned_color,) = column(ents, "/world/trajectory/after", "LineStrips3D:colors")
    assert flown_color != planned_color
    # the plan is shifted to the inspection start: the first planned sample sits at T_INSPECTION_S
    (names, batch), *_ = [c for c in ents["/plots/deviation/after"] if "sim_time" in c[0]]
    assert abs(first_time_s(batch, "sim_time") - T_INSPECTION_S) < 1e-6


def test_thrusts_read_back_keep_each_motor_in_time_order(tmp_path):
    """A motor logged with fewer samples than motor 1 is put on motor 1's times with its thrusts in time order."""
    import rerun as rr

    from mission.outputs.flight_series import thrusts_from_recording
    from mission.outputs.recording.columns import log_scalars

    t = np.arange(6.0)
    path = tmp_path / "thrust.rrd"
    rec = rr.RecordingStream("thrust_test", make_default=False, make_thread_default=False)
    rec.save(path)
    for k in (1, 3, 4):
        log_scalars(rec, f"plots/thrust/m{k}", t, np.full(len(t), float(k)))
    log_scalars(rec, "plots/thrust/m2", t[::2], np.array([3.0, 1.0, 2.0]))
    rec.flush()
    rec.disconnect()
    thrust = thrusts_from_recording(path)["motor_thrust_n"]
    assert np.allclose(thrust[:, 1], np.interp(t, t[::2], [3.0, 1.0, 2.0]))
    assert np.allclose(thrust[:, [0, 2, 3]], [1.0, 3.0, 4.0])


def test_voxels_optional(plan, tmp_path):
    ents = read_rrd(record_plan(plan, tmp_path / "v.rrd", voxels=True))
    (vox,) = column(ents, "/world/voxels", "Points3D:positions")
    assert len(vox) > 100
    assert "/world/voxels" not in read_rrd(record_plan(plan, tmp_path / "nv.rrd"))


def test_bad_path_raises_and_writes_nothing(plan, tmp_path):
    with pytest.raises(MissionError, match=r"\.rrd"):
        record_plan(plan, tmp_path / "plan.txt")
    assert list(tmp_path.iterdir()) == []


def test_review_without_display_is_one_line_error(tmp_path, plan, monkeypatch):
    rrd = record_plan(plan, tmp_path / "p.rrd")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(MissionError, match="no display"):
        open_viewer(rrd)
    with pytest.raises(MissionError, match="no such recording"):
        open_viewer(tmp_path / "missing.rrd")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run(
        [sys.executable, "-m", "mission", "review", str(rrd)], capture_output=True, text=True, timeout=60, env=env
    )
    assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1 and "no display" in r.stderr


def svg_blocks(text: str) -> list[str]:
    """The top-level <svg>...</svg> elements of an HTML page (nested <svg> counted)."""
    import re

    out, depth, start = [], 0, 0
    for m in re.finditer(r"<svg\b|</svg>", text):
        if m.group() != "</svg>":
            start = m.start() if depth == 0 else start
            depth += 1
        else:
            depth -= 1
            if depth == 0:
                out.append(text[start : m.end()])
    return out


def test_report_html_self_contained(plan, tmp_path):
    """`mission report`: plan views, deviation, and with a flight log the tracking-error figure and tables."""
    import xml.etree.ElementTree as ET

    from mission.flight.report.flightlog import FlightLog
    from mission.outputs.report import write_report
    from mission.planning.plan_io import save_plan

    save_plan(plan, tmp_path / "plan")
    synthetic, _ = synthetic_flight(plan)
    log = FlightLog.create(tmp_path / "flight.jsonl")
    for r in synthetic.records:
        log.record(r["k"], r["t"], **{k: v for k, v in r.items() if k not in ("k", "t")})
    log.close()
    for args in ((tmp_path / "plan", tmp_path / "a.html"), (tmp_path / "flight.jsonl", tmp_path / "b.html")):
        kw = {"plan_path": tmp_path / "plan"} if "flight" in str(args[0]) else {"flight_log": None}
        text = write_report(*args, **kw).read_text()
        svgs = svg_blocks(text)
        for svg in svgs:
            ET.fromstring(svg)  # well-formed
        assert "src=" not in text and "href=" not in text  # nothing external
        assert "Average deviation distance" in text and all(f"<td>{v.name}</td>" in text for v in plan.viewpoints)
        if "b.html" in str(args[1]):
            assert len(svgs) == 4 and "Tracking error" in text
        else:
            assert len(svgs) == 3
    r = subprocess.run(
        [sys.executable, "-m", "mission", "report", str(tmp_path / "flight.jsonl"), "--out", str(tmp_path / "c.html")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode != 0 and "--plan" in r.stderr and not (tmp_path / "c.html").exists()


@pytest.mark.timeout(300)  # the flight waits on the vehicle's clock: longer on a loaded machine
def test_real_offboard_flight_recorded(tmp_path):
    """The whole loop on the built-in SITL (PX4 flavour, real UDP, 5x) on a two-viewpoint plan: the flight stage's
    fly_offboard writes its FlightLog, the SITL its TruthLog; the recording's tracking error is the flight report's
    (same definition), and the report made afterwards from the log and the plan on disk is the live one (the flight
    re-times the legs over the vehicle's own limits: the log says which)."""
    import socket

    from realutil import plan_short

    from mission.planning.plan_io import load_plan

    offboard = pytest.importorskip("mission.flight.session.offboard")
    flight_report = pytest.importorskip("mission.flight.report.flight_report")
    from mission.flight.report.flightlog import FlightLog
    from mission.flight.session.connect import connect
    from mission.flight.session.flight_options import FlightOptions
    from sitl.server import SitlServer

    plan = load_plan(plan_short(tmp_path, ("L9", "R9")))
    s = plan.config.site
    lat, lon, _ = enu_to_geodetic(plan.start_enu_m, s.latitude_deg, s.longitude_deg, s.ground_altitude_amsl_m)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    speedup = 5.0  # the SITL shares this process (its GIL) with the streamer: 10x starved it on a busy suite run
    with SitlServer(
        autopilot="px4",
        speedup=speedup,
        out=f"udpin:127.0.0.1:{port}",
        home=(float(lat), float(lon), s.ground_altitude_amsl_m),
    ) as srv:
        link = connect(f"udpout:127.0.0.1:{port}", timeout_s=5.0)
        try:
            with FlightLog.create(tmp_path / "flight.jsonl") as log:
                result = offboard.fly_offboard(link, plan, log, FlightOptions(speedup_hint=speedup, wait_landed=False))
        finally:
            link.close()
        truth = srv.truth_log.as_arrays()
    assert result.completed
    out = record_demo(plan, tmp_path / "demo.rrd", flight_logs={"offboard": log}, truth_log=truth)
    log = FlightLog.load(tmp_path / "flight.jsonl")  # (the flight may keep its records on disk only)
    ents = read_rrd(out)
    ((track,),) = column(ents, "/world/flights/offboard/track", "LineStrips3D:strips")
    assert len(track) == len(log.of("pos"))
    err = tracking_error_m(out, ents)
    report = flight_report.offboard_report(log, plan)
    assert log.meta["limits"]["retimed"]  # the case the report from the log must get right
    live = flight_report.offboard_report(log, result.flown_plan)
    assert report.viewpoints == live.viewpoints and all(v.reached for v in report.viewpoints), report.viewpoints
    assert err.max() == pytest.approx(report.tracking.max_error_m, abs=1e-3)
    assert err.max() < plan.config.planning.safety_margin_m
    for k in range(1, 5):
        assert len(column(ents, f"/plots/thrust/m{k}", "Scalars:scalars")) == len(truth["t_s"])
    (names, batch), *_ = [c for c in ents["/plots/deviation/after"] if "sim_time" in c[0]]
    assert first_time_s(batch, "sim_time") == pytest.approx(result.inspection_t0_s, abs=0.05)


def test_spawn_without_display_still_writes(plan, tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = record_plan(plan, tmp_path / "s.rrd", spawn=True)
    assert out.is_file() and "mission review" in capsys.readouterr().err


def test_mission_flight_window_by_mission_current(plan):
    """AUTO flights: the distance to the planned path is taken from the end of the take-off item to the start of
    the RTL item (the RTL climb is the autopilot's, not the plan's)."""
    from mission.flight.report.flightlog import FlightLog
    from mission.outputs.flight_series import inspection_window

    log = FlightLog.create(None)
    log.record("meta", 0.0, seq_offset=1, n_items=10)
    for t, seq in ((1.0, 1), (5.0, 2), (9.0, 9), (20.0, 10)):
        log.record("cur", t, seq=seq)
    t = np.arange(0.0, 30.0, 1.0)
    mask = inspection_window(plan, log, t, np.zeros((len(t), 3)))
    assert t[mask][0] == 5.0 and t[mask][-1] == 20.0
    # PX4: DO_CHANGE_SPEED (seq 0) before the take-off (seq 1): the inspection starts at seq 2
    log = FlightLog.create(None)
    log.record("meta", 0.0, seq_offset=0, n_items=10, takeoff_seq=1)
    for t_s, seq in ((1.0, 0), (2.0, 1), (6.0, 2), (18.0, 9)):
        log.record("cur", t_s, seq=seq)
    mask = inspection_window(plan, log, t, np.zeros((len(t), 3)))
    assert t[mask][0] == 6.0 and t[mask][-1] == 18.0


def test_recording_colours_labels_and_blueprint(plan, tmp_path):
    """#13: planned, offboard and AUTO in distinct colours; labels off by default except one per crane part group
    (L/R pairs share one); no camera axis arrows; a blueprint with the plots over the whole timeline."""
    from rerun.chunk import RrdReader

    from mission.outputs.recording.layout import COLORS_RGB, MOTOR_COLORS, part_group

    log, _ = synthetic_flight(plan)
    out = record_demo(plan, tmp_path / "demo.rrd", flight_logs={"offboard": log}, truth_log=truth_log())
    ents = read_rrd(out)
    (off,) = column(ents, "/world/flights/offboard/track", "LineStrips3D:colors")
    (planned,) = column(ents, "/world/trajectory/after", "LineStrips3D:colors")
    assert off != planned and len({tuple(c) for c in COLORS_RGB.values()}) == len(COLORS_RGB)
    assert len(set(MOTOR_COLORS)) == 4
    assert column(ents, "/world/crane/boxes", "Boxes3D:show_labels") == [[False]]
    assert column(ents, "/world/viewpoints/L", "Points3D:show_labels") == [[False]]
    (names,) = column(ents, "/world/labels/crane", "Points3D:labels")
    assert "portal leg" in names and not any("left" in n or "right" in n for n in names)
    assert part_group("A-frame front leg left") == part_group("A-frame front leg right") == "A-frame front leg"
    for vp in plan.viewpoints[:2]:
        assert column(ents, f"/world/cameras/{vp.name}", "TransformAxes3D:axis_length") in ([0.0], [[0.0]])
    bp = RrdReader(out).blueprints()
    assert bp


def test_review_web_on_loopback_prints_url_and_stops_on_sigterm(plan, tmp_path):
    """`mission review --web`: the URL printed, every listener on 127.0.0.1, nothing left 3 s after SIGTERM."""
    import re
    import signal
    import socket
    import time

    from netutil import free_port

    rrd = record_plan(plan, tmp_path / "p.rrd")
    web, grpc = free_port(socket.SOCK_STREAM), free_port(socket.SOCK_STREAM)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mission",
            "review",
            "--web",
            str(rrd),
            "--web-port",
            str(web),
            "--grpc-port",
            str(grpc),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
    )
    try:
        line = proc.stdout.readline()
        assert re.search(rf"http://127\.0\.0\.1:{web}/\?url=rerun%2Bhttp%3A%2F%2F127\.0\.0\.1%3A{grpc}", line), line
        deadline = time.monotonic() + 30
        listening = []
        while time.monotonic() < deadline:
            listening = listeners({web, grpc})
            if {p for _, p in listening} == {web, grpc}:  # both ports (one may have two sockets before the other)
                break
            time.sleep(0.2)
        assert {p for _, p in listening} == {web, grpc} and all(a == "127.0.0.1" for a, _ in listening), listening
        group = os.getpgid(proc.pid)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=3) == 0
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and group_alive(group):
            time.sleep(0.1)
        assert not group_alive(group) and not listeners({web, grpc})
    finally:
        if proc.poll() is None:  # a failed assertion: let it stop its viewer as it does on SIGTERM, then kill
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)


def listeners(ports: set[int]) -> list[tuple[str, int]]:
    """(address, port) of the TCP listeners on ``ports``, from /proc/net/tcp (IPv4)."""
    out = []
    with open("/proc/net/tcp") as f:
        for row in f.read().splitlines()[1:]:
            local, state = row.split()[1], row.split()[3]
            addr, port = local.split(":")
            if state == "0A" and int(port, 16) in ports:
                out.append((".".join(str(int(addr[i : i + 2], 16)) for i in (6, 4, 2, 0)), int(port, 16)))
    return out


def group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False


def test_report_axes_scale_with_their_data():
    """#13: a tracking error of millimetres is plotted and tabled in mm, ticks with the decimals their step needs,
    never "-0"; labels of coincident points merged and no two labels overlapping."""
    from mission.outputs.report_figures import tracking_figure
    from mission.outputs.report_svg import nice_ticks, place_labels, tick_labels
    from mission.outputs.units import fmt_length

    t = np.linspace(0.0, 10.0, 200)
    err = np.column_stack([0.003 * np.sin(t), -0.002 * np.cos(t), 0.001 * np.sin(2 * t)])
    svg = tracking_figure(t, err, "Fig. 12")
    assert "error (mm)" in svg and "max |e| 3.0 mm" in svg and ">-0<" not in svg and ">0.00<" not in svg
    assert tick_labels(nice_ticks(-0.0035, 0.0035)) == ["-0.002", "0.000", "0.002"]  # not 0.00 / 0 / -0.00
    assert fmt_length(-0.00001) == "0.0 mm" and fmt_length(0.0551) == "55.1 mm" and fmt_length(0.29) == "0.290 m"
    pts = [
        (100.0, 100.0, "L4", "#000"),
        (101.0, 100.5, "R4", "#000"),
        (112.0, 100.0, "L5", "#000"),
        (120.0, 101.0, "L6", "#000"),
        (100.0, 108.0, "L7", "#000"),
    ]
    placed = place_labels(pts)
    assert [p[3] for p in placed] == ["L4/R4", "L5", "L6", "L7"]
    boxes = []
    for x, y, anchor, text, _ in placed:
        w = 0.6 * 9 * len(text)
        x0 = x if anchor == "start" else x - w
        boxes.append((x0, y - 8, x0 + w, y + 2))
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]), (a, b)
