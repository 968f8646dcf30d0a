"""``mission upload`` / ``mission fly --sitl --json`` end to end over real UDP against the built-in SITL (in-process,
both flavours), the read-back check catching a vehicle that stored something else, a 200-item upload, the AUTO
flight of the uploaded mission (viewpoints reached, one image each at d_work), the tracking targets over the whole
inspection, and bad input. The issue's targets are asserted as stated, not loosened.
"""

from __future__ import annotations

import json
import math
import os
import signal
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from netutil import free_port, free_udp_port
from realutil import REAL_SHORT_PLAN_MAX_ERROR_M
from steadyclock import steady_flights

from harness.builtin_sitl import start_sitl
from harness.fidelity import fly_builtin
from mavshared.mission_item import FRAME_GLOBAL_RELATIVE_ALT_INT, MISSION_TYPE_MISSION, MissionItem
from mission import cli
from mission.commands.builtin_sitl import SITL_QUIET_STREAMS
from mission.config import parse_config
from mission.flight.items.build import build_mission
from mission.flight.report.flightlog import FlightLog
from mission.flight.report.mission_report import mission_report
from mission.flight.session.auto_mission import fly_mission
from mission.flight.session.connect import connect
from mission.flight.session.flight_options import DEFAULT_GAINS, FlightOptions
from mission.flight.session.link import mavlink
from mission.flight.session.sitl_process import SITL_CAMERA_PARAMS
from mission.flight.transfer.upload_set import upload_mission_set
from mission.flight.transfer.verified_upload import upload_verified
from mission.planning.pipeline import plan_mission
from mission.planning.plan_io import save_plan

REPO = Path(__file__).resolve().parents[1]
SPEEDUP = 5.0


def _config(names):
    data = yaml.safe_load((REPO / "configs" / "portal_crane.yaml").read_text())
    data["vulnerable_points"] = [p for p in data["vulnerable_points"] if p["name"] in names]
    data["route"]["order"] = list(names)
    data["route"]["optimise_order"] = False  # visited in that order, not reordered by the tour
    return parse_config(data, "short test config")


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory):
    """Two viewpoints on the boom's left side (~46 s of trajectory)."""
    d = tmp_path_factory.mktemp("plan")
    plan = plan_mission(_config(("L9", "L8")))
    save_plan(plan, d)
    return d, plan


def _run(argv, capsys):
    code = cli.main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


# ---------------------------------------------------------------------------------------------- upload
@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_mission_upload_of_a_plan_verified(plan_dir, capsys, flavour):
    d, plan = plan_dir
    srv, url = start_sitl(plan, flavour, SPEEDUP)
    try:
        code, out, err = _run(["upload", str(d), "--connect", url, "--autopilot", flavour, "--json"], capsys)
        assert code == 0, err
        summary = json.loads(out)
        assert summary["mission"]["verified"] and summary["fence"]["verified"] and summary["rally"]["verified"]
        ms = build_mission(plan, flavour=flavour)  # PX4: an arrival waypoint before each viewpoint's hold
        assert summary["mission"]["items"] == len(ms.mission)
        stored = srv.autopilot.mission_server.mission
        assert len(stored) == len(ms.mission) + (1 if flavour == "ardupilot" else 0)  # ArduPilot: home at seq 0
        assert len(srv.autopilot.mission_server.fence) == len(ms.fence)
        assert len(srv.autopilot.mission_server.rally) == 1
    finally:
        srv.stop()


def test_a_different_mission_on_the_vehicle_is_detected_by_the_read_back(plan_dir, capsys):
    """The vehicle stores something other than what it acknowledged (here: one altitude 5 m off, as a racing GCS
    or a non-atomic store would leave it): ``mission upload`` re-uploads, then fails naming the difference."""
    d, plan = plan_dir
    srv, url = start_sitl(plan, "px4", SPEEDUP)
    try:
        server = srv.autopilot.mission_server
        real_store = server._store

        def corrupting_store(mtype, items):
            items = list(items)
            if mtype == MISSION_TYPE_MISSION and len(items) > 3:
                items[3] = replace(items[3], z=items[3].z + 5.0)
            real_store(mtype, items)

        server._store = corrupting_store
        code, out, err = _run(["upload", str(d), "--connect", url], capsys)
        assert code == 1
        line = err.strip()
        assert "\n" not in line and "differs" in line and "seq 3" in line, line
    finally:
        srv.stop()


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_200_item_mission_round_trip_under_5_s_of_link_time(plan_dir, flavour):
    d, plan = plan_dir
    srv, url = start_sitl(plan, flavour, 1.0)  # real time: the link time is what it would be on a vehicle
    link = connect(url, flavour=flavour)
    try:
        items = [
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
                x=int(round((31.2304 + 1e-5 * k) * 1e7)),
                y=int(round(121.4737 * 1e7)),
                z=10.0 + 0.1 * k,
                mission_type=MISSION_TYPE_MISSION,
            )
            for k in range(200)
        ]
        sim0 = srv.sim_time_s
        back = upload_verified(link, items, MISSION_TYPE_MISSION, flavour=flavour)
        link_time_s = srv.sim_time_s - sim0
        assert len(back) == 200
        assert link_time_s < 5.0, f"{link_time_s:.2f} s of simulated link time"
    finally:
        link.close()
        srv.stop()


def test_mission_upload_of_an_exported_plan_file(plan_dir, capsys, tmp_path):
    """Crews re-upload what they exported: the QGC .plan written by mission.outputs.export."""
    export = pytest.importorskip("mission.outputs.export")
    d, plan = plan_dir
    ms = build_mission(plan)
    path = [p for p in export.write_exports(plan, ms, tmp_path, "px4") if p.suffix == ".plan"][0]
    srv, url = start_sitl(plan, "px4", SPEEDUP)
    try:
        code, out, err = _run(["upload", str(path), "--connect", url, "--json"], capsys)
        assert code == 0, err
        assert json.loads(out)["mission"]["items"] == len(ms.mission)
        assert len(srv.autopilot.mission_server.mission) == len(ms.mission)
    finally:
        srv.stop()


# ---------------------------------------------------------------------------------------------- fly
@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_mission_fly_sitl_json(plan_dir, capsys, flavour, tmp_path):
    d, plan = plan_dir
    log = tmp_path / "flight.jsonl"
    code, out, err = _run(
        ["fly", str(d), "--sitl", "--autopilot", flavour, "--speedup", str(SPEEDUP), "--json", "--log", str(log)],
        capsys,
    )
    rep = _autopilot_true(code, out, err, flavour)
    for key in ("max_x_m", "max_y_m", "max_z_m", "max_error_m", "max_yaw_error_rad"):
        assert key in rep["tracking"]
    assert {"flown_length_m", "images_captured", "viewpoints"} <= set(rep)
    assert [v["name"] for v in rep["viewpoints"]] == ["L9", "L8"]
    for v in rep["viewpoints"]:
        assert abs(v["working_distance_m"] - v["d_work_m"]) <= 0.1 * v["d_work_m"]
        # PX4: its MAVLink camera component's CAMERA_IMAGE_CAPTURED; ArduCopter: its own servo camera driver
        # (CAM1_TYPE 1, as a crew sets it) confirms by CAMERA_FEEDBACK, as the real ones do
        assert v["capture_source"] == ("image" if flavour == "px4" else "feedback")
    assert rep["images_captured"] == 2
    assert rep["flown_length_m"] == pytest.approx(rep["planned_length_m"], rel=0.15)  # PX4's estimate wanders
    flight = FlightLog.load(log)
    assert flight.of("pos")  # the log on disk
    # the client-side feedback is on by default (flight_options.DEFAULT_GAINS), logged as such, in each
    # autopilot's form: velocity on PX4 (fb), position on ArduPilot (fbp), heading on both (fbw)
    meta = next(r for r in flight.of("meta") if "position_feedback_per_s" in r)
    flown = meta["position_feedback_per_s"], meta["position_offset_gain"], meta["yaw_feedback_per_s"]
    assert flown == DEFAULT_GAINS[flavour]
    insp = [r for r in flight.of("sp") if r.get("seg") == "inspection"]
    for key, gain in zip(("fb", "fbp", "fbw"), flown):
        fed = any(np.any(np.asarray(r.get(key, 0.0)) != 0.0) for r in insp)
        assert fed == (gain > 0), (key, gain)


def _autopilot_true(code: int, out: str, err: str, flavour: str) -> dict:
    """A flight of the autopilot-true built-in SITL: flown to its end (exit 0, or 3 with its violations listed),
    tracking within what the real autopilot gives on this plan; ArduCopter reaches every viewpoint, as the real one
    does (PX4 SIH's estimate wanders 0.3-0.5 m while hovering: it misses some, as the real one does)."""
    assert code in (0, 3), err
    rep = json.loads(out)
    assert (code == 3) == bool(rep["violations"]), (code, rep["violations"])
    assert rep.get("sitl_fidelity", "autopilot") == "autopilot"
    assert rep["tracking"]["max_error_m"] <= REAL_SHORT_PLAN_MAX_ERROR_M[flavour], rep["tracking"]
    if flavour == "ardupilot":
        assert all(v["reached"] for v in rep["viewpoints"]), rep["viewpoints"]
    return rep


def test_mission_fly_sitl_json_in_wind(plan_dir, capsys, tmp_path):
    """Ideal mode (the paper's controller; SIH's 1 kg quad with PX4's gains is not the paper's vehicle):
    configs/wind_5ms.yaml, 5 m/s steady from the north-east plus gusts; the paper's target is 0.28 m."""
    d, plan = plan_dir
    code, out, err = _run(
        [
            "fly",
            str(d),
            "--sitl",
            "--sitl-fidelity",
            "ideal",
            "--wind",
            "--speedup",
            str(SPEEDUP),
            "--json",
            "--log",
            str(tmp_path / "wind.jsonl"),
        ],
        capsys,
    )
    assert code == 0, err
    rep = json.loads(out)
    assert rep["wind"] is True
    assert all(v["reached"] for v in rep["viewpoints"])
    assert rep["tracking"]["max_error_m"] <= 0.28, rep["tracking"]


def test_drag_and_wind_identified_in_wind_on_the_autopilot_true_sitl(plan_dir, capsys, tmp_path):
    """The built-in PX4 flavour (SIH's linear drag, 1 1/s) in configs/wind_5ms.yaml (5 m/s from the north-east,
    blowing to (-3.54, -3.54) m/s NED, plus gusts of 1 m/s std per axis correlated over 4 s): the identification
    finds a drag and the wind's direction beside it. Fitted on the ground velocity alone the drag read 3.43 1/s
    here; with the wind term, over nine draws of the estimate's error (seeds 0-4, and 0-3 with the draws running
    from boot): c 0.26-0.94 1/s, the wind blowing to -124 to -128 deg (true -135 deg), its speed k / c 5-23 m/s.
    The fit reads the drag low: the estimate's velocity error (0.15-0.27 m/s std) is in the regressor, an
    errors-in-variables bias over the 3 s manoeuvre; so the drag is checked for being there and not absurd, the
    wind for its direction, not its speed."""
    d, plan = plan_dir
    code, out, err = _run(
        ["fly", str(d), "--sitl", "--wind", "--speedup", str(SPEEDUP), "--json", "--log", str(tmp_path / "wind.jsonl")],
        capsys,
    )
    rep = json.loads(out)
    fit = rep["limits"]["feedforward"]["drag_fit"]
    assert 0.2 <= fit["c_per_s"] <= 1.5, fit
    north, east = fit["air_velocity_ned_m_s"]
    assert abs(math.degrees(math.atan2(east, north)) - (-135.0)) <= 30.0, fit  # blowing to the south-west
    assert all(v["reached"] for v in rep["viewpoints"]), (code, err)


def test_upload_and_fly_over_tcp_as_to_an_ardupilot_sitl(plan_dir, capsys, tmp_path):
    """ArduPilot SITL's own link is TCP (SERIAL0 on 5760): the SITL listens (tcpin), we connect with tcp:HOST:PORT,
    upload (verified), then fly offboard in GUIDED."""
    import socket

    from mission.flight.stream.setpoints import takeoff_ground_lla
    from sitl.server import SitlServer

    d, plan = plan_dir
    port = free_port(socket.SOCK_STREAM)
    with SitlServer(
        autopilot="ardupilot",
        speedup=SPEEDUP,
        out=f"tcpin:127.0.0.1:{port}",
        home=takeoff_ground_lla(plan),
        params=SITL_CAMERA_PARAMS["ardupilot"],
    ) as srv:  # a camera
        url = f"tcp:127.0.0.1:{port}"
        code, out, err = _run(["upload", str(d), "--connect", url, "--json"], capsys)
        assert code == 0, err
        assert json.loads(out)["mission"]["verified"]
        assert (
            len(srv.autopilot.mission_server.mission) == len(build_mission(plan, flavour="ardupilot").mission) + 1
        )  # + home
        code, out, err = _run(
            [
                "fly",
                str(d),
                "--connect",
                url,
                "--speedup",
                str(SPEEDUP),
                "--json",
                "--log",
                str(tmp_path / "tcp.jsonl"),
            ],
            capsys,
        )
        rep = _autopilot_true(code, out, err, "ardupilot")
        assert rep["autopilot"] == "ardupilot"


@pytest.fixture(scope="module")
def turn_plan_dir(tmp_path_factory):
    """L9 then R9: the camera turns 180 deg between the boom's two sides (yaw rate up to 0.41 rad/s)."""
    d = tmp_path_factory.mktemp("turn")
    save_plan(plan_mission(_config(("L9", "R9"))), d)
    return d


#: the paper's yardstick measures the trajectory and its controller: our client-side loop (position_feedback.py) is
#: for the real autopilots' estimates and is off here (on an exact estimate it only feeds back the telemetry's timing:
#: 7e-4 rad of yaw under two CPU burners)
PAPER_CONTROLLER_ONLY = ("--position-feedback", "0", "--position-offset", "0", "--yaw-feedback", "0")


def test_tracking_targets_over_the_whole_inspection(tmp_path):
    """Ideal mode (the paper's geometric controller, setpoints propagated; not what a real autopilot gives): the
    default crane's whole inspection (18 viewpoints), PX4 flavour, no wind: max Euclidean error <= 0.10 m and max
    yaw error <= 5e-4 rad (paper: 0.28 m, 5.1e-4 rad). Measured: 2.6 mm and 3.6e-4 rad; the yaw peak is on the short
    hop R5 -> R4 (2.3 s, jerk 6 m/s^3), not on the 180 deg turn. The SITL and the flight each in a process of its
    own, as a crew runs them (`sitl serve`, `mission fly --connect`): a timing target must not hang on what earlier
    tests left in the test process (threads, heap)."""
    d = tmp_path / "plan"
    save_plan(
        plan_mission(
            parse_config(yaml.safe_load((REPO / "configs" / "portal_crane.yaml").read_text()), "portal_crane.yaml")
        ),
        d,
    )

    def fly(k: int):
        log = tmp_path / f"f-{k}.jsonl"
        return fly_builtin(d, "px4", 6.0, fidelity="ideal", log=log, timeout_s=280, fly_args=PAPER_CONTROLLER_ONLY), log

    # a flight whose SITL was starved (a CI run: 3.7x of 6x in its worst second, beside a real PX4) read 5.1e-4 rad
    (flight,) = steady_flights(fly, 1, 6.0)
    assert flight["exit"] == 0, flight["error"]
    rep = flight["report"]
    assert len(rep["viewpoints"]) == 18 and all(v["reached"] for v in rep["viewpoints"])
    assert rep["tracking"]["max_error_m"] <= 0.10, rep["tracking"]
    assert rep["tracking"]["max_yaw_error_rad"] <= 5e-4, rep["tracking"]


def test_yaw_through_the_180_deg_turn_on_ardupilot(turn_plan_dir, tmp_path):
    """Ideal mode: the same yaw target through the camera's 180 deg turn (peak 0.41 rad/s) on the ArduPilot flavour
    (GUIDED), `sitl serve` and `mission fly --connect` each in its own process (in one process a CI run saw
    0.047 rad: the SITL thread starved by the streamer). Measured: 1.05e-4 rad, 0.7 mm."""
    flight = fly_builtin(
        turn_plan_dir,
        "ardupilot",
        SPEEDUP,
        fidelity="ideal",
        log=tmp_path / "f.jsonl",
        timeout_s=200,
        fly_args=PAPER_CONTROLLER_ONLY,
    )
    assert flight["exit"] == 0, flight["error"]
    rep = flight["report"]
    assert rep["tracking"]["max_error_m"] <= 0.10, rep["tracking"]
    assert rep["tracking"]["max_yaw_error_rad"] <= 5e-4, rep["tracking"]


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_uploaded_mission_flown_in_auto(plan_dir, flavour, tmp_path):
    """Upload (verified), then AUTO from the ground: every viewpoint reached within its acceptance radius, one image
    per viewpoint, each at a working distance within 10 % of d_work."""
    d, plan = plan_dir
    srv, url = start_sitl(plan, flavour, 8.0)
    link = connect(url, flavour=flavour)
    ms = build_mission(plan, end="land")
    try:
        upload_mission_set(link, ms, flavour)
        log = FlightLog.create(tmp_path / "mission.jsonl")
        fly_mission(link, ms, log, FlightOptions(speedup_hint=8.0, quiet_streams=SITL_QUIET_STREAMS))
        log.close()
    finally:
        link.close()
        srv.stop()
    rep = mission_report(FlightLog.load(tmp_path / "mission.jsonl"), plan)
    assert rep.images_captured == len(plan.viewpoints)
    for v in rep.viewpoints:
        assert v.reached, v
        assert v.capture_source == ("image" if flavour == "px4" else "feedback")  # as in test_mission_fly_sitl_json
        assert abs(v.working_distance_m - v.d_work_m) <= 0.1 * v.d_work_m, v
    # reported as offboard flights are: the inspection's duration, the track's distance from the mission's lines
    print(
        flavour,
        "AUTO inspection",
        rep.inspection_s,
        "s, off the lines",
        rep.line_deviation_max_m,
        rep.line_deviation_rms_m,
    )
    assert rep.inspection_s is not None and plan.after.duration_s * 0.5 < rep.inspection_s < plan.after.duration_s * 2
    assert 0.0 < rep.line_deviation_rms_m <= rep.line_deviation_max_m < plan.config.planning.safety_margin_m


def test_mission_fly_mode_auto_flies_the_uploaded_mission_and_reports_as_offboard(plan_dir, capsys, tmp_path):
    """`mission upload` then `mission fly --mode auto`: the vehicle's mission is checked against the plan, flown in
    AUTO to the end, and reported in the offboard JSON's terms (viewpoints, images, working distances); a vehicle
    holding another plan's mission is refused before arming, with one line."""
    from sitl.server import SitlServer

    d, plan = plan_dir
    from mission.flight.stream.setpoints import takeoff_ground_lla

    port = free_udp_port()
    with SitlServer(
        autopilot="px4", speedup=SPEEDUP, out=f"udp:127.0.0.1:{port}", home=takeoff_ground_lla(plan)
    ) as srv:
        url = f"udp:127.0.0.1:{port}"
        code, out, err = _run(["fly", str(d), "--connect", url, "--mode", "auto", "--json"], capsys)
        assert code == 1 and "no mission" in err and err.count("\n") == 1, err
        assert not srv.autopilot.armed
        code, out, err = _run(["upload", str(d), "--connect", url, "--end", "land"], capsys)
        assert code == 0, err
        code, out, err = _run(
            [
                "fly",
                str(d),
                "--connect",
                url,
                "--mode",
                "auto",
                "--speedup",
                str(SPEEDUP),
                "--json",
                "--log",
                str(tmp_path / "auto.jsonl"),
            ],
            capsys,
        )
        rep = json.loads(out)
        # exit 3 (a violation) only for the ground speed PX4's own estimate reads in AUTO: its velocity error (0.27 m/s
        # on the real SIH, modelled in the built-in) reads 3.3-3.6 m/s on a 3 m/s mission, as the real PX4 does
        # (README, "AUTO mission"); under two CPU burners the built-in read 3.40 once. Any other violation fails.
        assert code == 0 or (
            code == 3
            and rep["violations"]
            and all(v.startswith("over the speed limit") and "ground speed" in v for v in rep["violations"])
        ), err
        assert rep["mode"] == "auto" and rep["kind"] == "mission"
        assert rep["images_captured"] == 2 and rep["inspection_duration_s"] > 0
        # the autopilot's own setpoint (POSITION_TARGET_LOCAL_NED) told apart from the vehicle's following of it: the
        # built-in's trajectory generator plans on the checked lines (within the corridor's half-width), and the
        # vehicle follows it as PX4's estimate wanders (not exactly)
        dev = rep["line_deviation_m"]
        assert dev["autopilot_setpoint"]["max"] <= plan.config.planning.corridor_half_width_m, dev
        assert 0.0 < dev["from_autopilot_setpoint"]["rms"] <= dev["from_autopilot_setpoint"]["max"], dev
        for v in rep["viewpoints"]:
            assert v["reached"] and v["capture_source"] == "image", v
            assert abs(v["working_distance_m"] - v["d_work_m"]) <= 0.1 * v["d_work_m"], v
        # another plan's mission on the vehicle: refused, naming the difference
        other = _config(("L8", "L9"))
        from mission.planning.pipeline import plan_mission

        other_dir = tmp_path / "other"
        save_plan(plan_mission(other), other_dir)
        code, out, err = _run(["fly", str(other_dir), "--connect", url, "--mode", "auto"], capsys)
        assert code == 1 and "not this plan's" in err and err.count("\n") == 1, err
        assert not srv.autopilot.armed
        # PX4 gets its mission in AMSL, anchored at its home altitude (build_mission): flown and reported so. The
        # home the flight records is the one PX4 sets at arming, from its estimate, which sits off the vehicle by its
        # GPS noise (the PX4 flavour: as EKF2 reports it, 0.287 m vertical sigma): within 3 sigma of the anchor
        from sitl.autopilot.px4.estimate import REPORTED_POS_STD_M

        meta = FlightLog.load(tmp_path / "auto.jsonl").meta
        assert meta["altitude_anchor_amsl_m"] == pytest.approx(
            meta["mission_home"]["alt_m"], abs=3 * REPORTED_POS_STD_M[2]
        )
        # one anchored 5 m off the vehicle's home altitude: refused before arming, with one line
        from mission.commands.upload import read_home_for_upload
        from mission.flight.stream.setpoints import home_enu_of

        link = connect(url, flavour="px4")
        try:
            home = read_home_for_upload(link)
            upload_mission_set(
                link,
                build_mission(
                    plan, home_enu_m=home_enu_of(home, plan), end="land", home_alt_amsl_m=home["alt_m"] + 5.0
                ),
                "px4",
            )
        finally:
            link.close()
        code, out, err = _run(["fly", str(d), "--connect", url, "--mode", "auto"], capsys)
        assert code == 1 and "home altitude +5.0 m from its home now" in err and err.count("\n") == 1, err
        assert not srv.autopilot.armed


# ---------------------------------------------------------------------------------------------- bad input
def test_bad_input_is_one_line_and_non_zero(plan_dir, capsys, tmp_path):
    d, _ = plan_dir
    code, out, err = _run(["fly", str(tmp_path / "nope"), "--sitl"], capsys)
    assert code == 2 and err.count("\n") == 1 and "no such file" in err
    code, out, err = _run(["fly", str(d)], capsys)
    assert code == 2 and "--connect" in err and err.count("\n") == 1
    code, out, err = _run(["fly", str(d), "--sitl", "--rate", "0"], capsys)
    assert code == 2 and "--rate" in err
    code, out, err = _run(["upload", str(d), "--connect", "bogus"], capsys)
    assert code != 0 and "connection string" in err and err.count("\n") == 1
    code, out, err = _run(["fly", str(d), "--sitl", "--autopilot", "inav"], capsys)
    assert code == 2 and "--autopilot" in err
    assert not (tmp_path / "nope").exists()


def test_upload_over_a_serial_link(plan_dir, capsys):
    """A serial device (a USB autopilot, a SiK telemetry radio) as `--connect /dev/...:57600`: here a pseudo-terminal
    whose other end is bridged to the SITL's UDP port, so pymavlink's serial code (pyserial) carries the protocol."""
    import select
    import socket
    import threading

    from sitl.server import SitlServer

    d, plan = plan_dir
    sitl_port = free_udp_port()
    master, slave = os.openpty()
    stop = threading.Event()
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))

    def bridge():  # bytes from the serial side -> datagrams to the SITL, and back
        while not stop.is_set():
            ready, _, _ = select.select([master, udp], [], [], 0.05)
            if master in ready:
                udp.sendto(os.read(master, 4096), ("127.0.0.1", sitl_port))
            if udp in ready:
                os.write(master, udp.recv(65535))

    with SitlServer(autopilot="px4", speedup=SPEEDUP, out=f"udpin:127.0.0.1:{sitl_port}") as srv:
        th = threading.Thread(target=bridge, daemon=True)
        th.start()
        try:
            code, out, err = _run(["upload", str(d), "--connect", f"{os.ttyname(slave)}:57600", "--json"], capsys)
        finally:
            stop.set()
            th.join(2.0)
            udp.close()
            os.close(master)
            os.close(slave)
        assert code == 0, err
        assert json.loads(out)["mission"]["verified"]
        assert len(srv.autopilot.mission_server.mission) == len(build_mission(plan).mission)


def test_sigterm_stops_mission_fly_with_the_vehicle_holding(plan_dir, tmp_path):
    """A supervisor's SIGTERM (systemd, `kill`) stops `mission fly` as Ctrl-C does: the vehicle is commanded to hold,
    the log is kept, exit 130 with one line. The log on disk is the witness (the SITL lives in that process)."""
    import subprocess
    import sys
    import time

    d, _ = plan_dir
    log = tmp_path / "term.jsonl"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mission.cli",
            "fly",
            str(d),
            "--sitl",
            "--speedup",
            str(SPEEDUP),
            "--log",
            str(log),
            "--json",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and proc.poll() is None:  # wait on the flight's own state: the log
            if log.exists() and '"inspection scheduled"' in log.read_text():
                break
            time.sleep(0.1)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "mission: interrupted" and "Traceback" not in err
    events = [(r.get("text"), r.get("why")) for r in FlightLog.load(log).of("event")]
    assert ("hold", "interrupted (Ctrl-C or SIGTERM)") in events
    assert ("mode AUTO.LOITER confirmed", None) in events
