"""The offboard streamer and flight sequences against the built-in SITL in-process over real UDP (both flavours),
plus the pure parts (clock, sources, mode codes, tracking maths).

Waits are on the autopilot's state and clock (the code under test waits that way); wall time only bounds them.
A shortened plan (two viewpoints, ~46 s of trajectory) keeps the suite fast; the full 18-viewpoint inspection is
flown by ``mission demo`` and ``python bench/stream.py --full``.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from realutil import REAL_SHORT_PLAN_MAX_ERROR_M

from harness.builtin_sitl import start_sitl
from mavshared.errors import MissionError
from mission.commands.builtin_sitl import SITL_QUIET_STREAMS
from mission.config import parse_config
from mission.flight.report.flight_report import offboard_report
from mission.flight.report.flightlog import FlightLog
from mission.flight.report.tracking import best_time_shift, flown_length, tracking_errors
from mission.flight.session.autopilot_clock import AutopilotClock
from mission.flight.session.autopilot_modes import mode_command_params, mode_name
from mission.flight.session.connect import connect
from mission.flight.session.flight_options import FlightOptions
from mission.flight.session.offboard import fly_offboard
from mission.flight.session.session import VehicleSession
from mission.flight.stream.setpoint_sources import (
    ChainSource,
    HeadingLeadSource,
    HoldSource,
    ProducerSource,
    Setpoint,
    TableSource,
    quintic_transfer,
)
from mission.planning.pipeline import plan_mission

REPO = Path(__file__).resolve().parents[1]
SPEEDUP = 5.0


def short_config(names=("L9", "L8")):
    data = yaml.safe_load((REPO / "configs" / "portal_crane.yaml").read_text())
    data["vulnerable_points"] = [p for p in data["vulnerable_points"] if p["name"] in names]
    data["route"]["order"] = list(names)
    data["route"]["optimise_order"] = False  # visited in that order, not reordered by the tour
    return parse_config(data, "short test config")


@pytest.fixture(scope="module")
def short_plan():
    return plan_mission(short_config())


# ---------------------------------------------------------------------------------------------- pure parts
def test_mode_codes_round_trip():
    for name in ("OFFBOARD", "AUTO.LOITER", "AUTO.MISSION", "AUTO.LAND", "AUTO.RTL"):
        _, main, sub = mode_command_params("px4", name)
        assert mode_name("px4", int(main) << 16 | int(sub) << 24) == name
    assert mode_name("ardupilot", 4) == "GUIDED" and mode_command_params("ardupilot", "LOITER")[1] == 5
    with pytest.raises(MissionError):
        mode_command_params("px4", "GUIDED")


def test_clock_follows_the_autopilot_rate_and_stops_with_its_telemetry():
    clock = AutopilotClock(rate_hint=1.0)
    for k in range(1000):  # 10x speed-up, 100 Hz of autopilot time, 0-2 ms of random delivery delay
        wall = k * 0.001
        clock.observe(k * 0.01, wall + 0.002 * ((k * 7919) % 10) / 10)
    assert clock.rate == pytest.approx(10.0, rel=0.05)
    t = clock.now(1.0)
    assert t == pytest.approx(10.0, abs=0.03)
    # no more telemetry: the estimate stops at most MAX_EXTRAPOLATION_S past the last timestamp
    assert clock.now(5.0) <= 9.99 + 0.05 + 1e-9


def test_clock_is_read_from_a_producer_thread_while_telemetry_arrives():
    """A ProducerSource's thread reads the vehicle's clock (session.now) while the receive loop feeds it: the read
    must not iterate the clock's samples as they change ("deque mutated during iteration" killed a producer in a
    loaded CI run, 2026-12-24)."""
    clock = AutopilotClock(rate_hint=5.0)
    clock.observe(0.0, 0.0)
    errors, stop = [], threading.Event()

    def read():
        try:
            while not stop.is_set():
                clock.now()
        except Exception as exc:  # noqa: BLE001 - the test is that there is none
            errors.append(exc)

    readers = [threading.Thread(target=read) for _ in range(2)]
    for th in readers:
        th.start()
    w0 = time.perf_counter()
    k = 0
    while time.perf_counter() - w0 < 0.5:
        k += 1
        clock.observe(k * 0.01, w0 + k * 0.002)
    stop.set()
    for th in readers:
        th.join()
    assert not errors and k > 1000


def test_sources_table_chain_and_producer_watchdog():
    t = np.linspace(0, 1, 51)
    pos = np.stack([t, 0 * t, -t], axis=1)
    table = TableSource("leg", t, pos, np.ones((51, 3)), np.zeros((51, 3)), np.zeros(51), np.zeros(51))
    assert table.setpoint_at(0.5).pos_ned_m == pytest.approx([0.5, 0.0, -0.5])
    assert table.setpoint_at(9.0).pos_ned_m == pytest.approx([1.0, 0.0, -1.0])  # holds its end
    climb = quintic_transfer("climb", [0, 0, 0], 0.0, [0, 0, -5], 1.0, v_max_m_s=1.5, a_max_m_s2=1.0)
    end = climb.setpoint_at(climb.duration_s)
    assert end.pos_ned_m == pytest.approx([0, 0, -5]) and np.allclose(end.vel_ned_m_s, 0) and end.yaw_ned_rad == 1.0
    v = np.array([climb.setpoint_at(x).vel_ned_m_s[2] for x in np.linspace(0, climb.duration_s, 200)])
    assert np.max(np.abs(v)) <= 1.5 + 1e-9
    chain = ChainSource([climb, HoldSource("settle", [0, 0, -5], 1.0, 1.0), table])
    assert chain.segment_at(climb.duration_s + 0.5)[0] == "settle"
    assert chain.segment_at(climb.duration_s + 1.25)[0] == "leg"
    prod = ProducerSource()
    sp = Setpoint(np.zeros(3), np.zeros(3), np.zeros(3), 0.0, 0.0)
    assert prod.setpoint_at(0.0) is None
    prod.push(0.0, sp)
    prod.push(0.02, sp)
    assert prod.setpoint_at(0.02) is sp and prod.setpoint_at(0.021) is None  # stalled: nothing, not the last one


def test_heading_sent_ahead_by_its_lag_and_its_yaw_acceleration():
    """HeadingLeadSource: the heading at tau + lead plus c x its yaw acceleration (the yaw rate plus c x the jerk),
    position and velocity the plan's at tau, the planned heading kept as the reference (what the log and the
    heading feedback judge against). A quintic turn of 2 rad over 10 s, c = 0.17 s^2 (PX4's)."""
    t = np.linspace(0.0, 10.0, 501)
    u = t / 10.0
    yaw = 2.0 * (10 * u**3 - 15 * u**4 + 6 * u**5)
    rate = 2.0 * 30 * u**2 * (1 - u) ** 2 / 10.0
    acc = 2.0 * 60 * u * (1 - u) * (1 - 2 * u) / 100.0
    jerk = 2.0 * 60 * (1 - 6 * u + 6 * u**2) / 1000.0
    pos = np.stack([t, 0 * t, 0 * t], axis=1)
    table = TableSource("turn", t, pos, np.ones((501, 3)), np.zeros((501, 3)), yaw, rate)
    led = HeadingLeadSource(table, lead_s=0.03, accel_s2=0.17)
    for k in (100, 150, 250, 380):
        sp, at = led.setpoint_at(t[k]), np.interp(t[k] + 0.03, t, t)
        want_yaw = np.interp(at, t, yaw) + 0.17 * np.interp(at, t, acc)
        want_rate = np.interp(at, t, rate) + 0.17 * np.interp(at, t, jerk)
        assert sp.yaw_ned_rad == pytest.approx(want_yaw, abs=2e-4)
        assert sp.yaw_rate_ned_rad_s == pytest.approx(want_rate, abs=2e-4)
        assert sp.yaw_ref_ned_rad == pytest.approx(yaw[k]) and sp.pos_ned_m == pytest.approx(pos[k])
    assert abs(led.setpoint_at(2.5).yaw_ned_rad - yaw[125]) > 0.01  # the lead is there where the turn accelerates
    assert led.setpoint_at(10.0).yaw_ned_rad == pytest.approx(2.0, abs=1e-3)  # at rest at the end: ~nothing added


def test_tracking_errors_and_time_shift():
    t = np.arange(0, 10, 0.02)
    sp = np.stack([np.sin(t), np.cos(t), 0.1 * t], axis=1)
    lag = 0.1
    flown = np.stack([np.sin(t - lag), np.cos(t - lag), 0.1 * (t - lag)], axis=1)
    raw = tracking_errors(t, flown, t, np.zeros_like(t), t, sp, np.zeros_like(t))
    assert raw.max_error_m == pytest.approx(0.1 * math.hypot(1, 0.1), rel=0.05)
    shift = best_time_shift(t, flown, t, sp)
    assert shift == pytest.approx(lag, abs=2e-3)
    fixed = tracking_errors(t, flown, t, np.zeros_like(t), t, sp, np.zeros_like(t), shift)
    assert fixed.max_error_m < 5e-3
    assert flown_length(np.array([[0, 0, 0], [3, 4, 0], [3, 4, 1.0]])) == pytest.approx(6.0)


# ---------------------------------------------------------------------------------------------- against the SITL
def _flight(plan, flavour, tmp_path, opts=None, **sitl_kw):
    srv, url = start_sitl(plan, flavour, sitl_kw.pop("speedup", SPEEDUP), **sitl_kw)
    link = connect(url, flavour=flavour, timeout_s=15.0)
    log = FlightLog.create(tmp_path / f"{flavour}.jsonl")
    texts: list[str] = []
    opts = opts or FlightOptions(speedup_hint=SPEEDUP, quiet_streams=SITL_QUIET_STREAMS)
    try:
        yield srv, link, log, texts, opts
    finally:
        log.close()
        link.close()
        srv.stop()


def test_watchdog_stops_the_stream_when_the_source_stalls_px4(short_plan, tmp_path):
    """The trajectory source stops producing 3 s into the inspection: no setpoint after that moment reaches the
    vehicle (not a re-sent last one), the flight ends with an error and the vehicle holds (AUTO.LOITER)."""
    opts = FlightOptions(speedup_hint=SPEEDUP, quiet_streams=SITL_QUIET_STREAMS, stall_after_tau_s=3.0)
    gen = _flight(short_plan, "px4", tmp_path, opts)
    srv, link, log, texts, opts = next(gen)
    try:
        with pytest.raises(MissionError, match="stalled"):
            fly_offboard(link, short_plan, log, opts, status=texts.append)
        log.flush()
        back = FlightLog.load(log.path)
        sent = back.setpoints("inspection")
        assert sent["tau_s"].max() <= 3.0 + 1e-6
        t_stall = back.event_time("stream stalled")
        last_rx = srv.autopilot._ext.t_rx_s  # the SITL's receive time of the last setpoint it got
        assert last_rx <= t_stall + 0.05, (last_rx, t_stall)
        assert srv.autopilot.mode == "AUTO.LOITER"
        # commanded by us at once, not the autopilot's own offboard-loss failsafe 1 s later
        assert back.event_time("mode AUTO.LOITER confirmed") is not None
        assert not [t for t, text in back.events() if text.startswith("hold failed")]
        # the HEARTBEAT that confirms it comes at 1 Hz, so its time depends on the phase: the ACK of our mode
        # command is what shows it was sent at once
        acks = [r["t"] for r in back.of("ack") if r["cmd"] == 176 and r["result"] == 0 and r["t"] > t_stall]
        assert acks and acks[0] < t_stall + 0.5, (acks, t_stall)
        # and nothing more arrives while the vehicle holds
        sim_then = srv.sim_time_s
        session = VehicleSession(link, FlightLog.create(None), speedup_hint=SPEEDUP)
        session.wait(lambda: srv.sim_time_s > sim_then + 2.0, 10.0, "2 s of autopilot time")
        assert srv.autopilot._ext.t_rx_s == last_rx
        assert srv.autopilot.armed and not srv.autopilot.landed
    finally:
        gen.close()


def test_producer_thread_that_stops_stops_the_stream(short_plan, tmp_path):
    """A live producer (thread) pushing setpoints 0.5 s ahead of the autopilot clock, then stopping: the session
    stops sending within one period of the producer's last sample (MAVSDK would re-send the last one forever).
    The producer reads the clock the session streams on (``s.now()``), as a live planner in the product would: the
    simulator's own time can fall behind it on a loaded machine (it waits for a starved client), and a producer
    keyed to that stalled the stream once in CI."""
    gen = _flight(short_plan, "px4", tmp_path)
    srv, link, log, texts, opts = next(gen)
    try:
        s = VehicleSession(link, log, speedup_hint=SPEEDUP)
        s.request_streams()
        s.wait(lambda: s.clock.started and s.state.pos_ned_m is not None, 10.0, "telemetry")
        src = ProducerSource("live")
        stop = threading.Event()
        t0 = s.now()
        p0 = s.state.pos_ned_m.copy()

        def produce():
            k = 0
            while not stop.is_set():
                now = s.now()
                while now is not None and k * 0.02 <= now - t0 + 0.5:
                    src.push(k * 0.02, Setpoint(p0, np.zeros(3), np.zeros(3), 0.0, 0.0))
                    k += 1
                time.sleep(0.001)

        th = threading.Thread(target=produce, daemon=True)
        th.start()
        s.start_stream(src, t0)
        s.wait(lambda: s.stream_age_s() > 1.5, 10.0, "1.5 s of streaming")
        stop.set()
        th.join()
        horizon = src.horizon_s
        s.wait(lambda: s.stalled_at_s is not None, 5.0, "the watchdog", raise_on_stall=False)
        log.flush()
        sent = FlightLog.load(log.path).setpoints("live")
        assert sent["tau_s"].max() <= horizon + 1e-9
        n = s.sent
        s.wait_for_s(1.0, raise_on_stall=False)
        assert s.sent == n  # nothing re-sent
    finally:
        gen.close()


def test_refuses_to_fly_when_home_is_far_from_the_take_off_point(short_plan, tmp_path):
    far = replace(short_plan, start_enu_m=short_plan.start_enu_m + np.array([60.0, 0.0, 0.0]))
    gen = _flight(short_plan, "px4", tmp_path)
    srv, link, log, texts, opts = next(gen)
    try:
        with pytest.raises(MissionError, match=r"home is 60\.\d m from the plan's take-off point"):
            fly_offboard(link, far, log, opts)
        assert not srv.autopilot.armed
        log.flush()
        assert not FlightLog.load(log.path).setpoints()["t_s"].size  # nothing streamed
    finally:
        gen.close()


def test_lost_link_stops_the_flight_and_keeps_the_log(short_plan, tmp_path):
    """The SITL (the vehicle's link) goes silent 5 s into the inspection: the flight ends with a one-line link-lost
    error within the link timeout, and the log on disk has everything up to then."""
    gen = _flight(short_plan, "px4", tmp_path)
    srv, link, log, texts, opts = next(gen)
    try:

        def kill_at_20_s():  # the vehicle side: watches its own clock, then stops (no fixed sleep)
            # 40 s: in the inspection, after the limits read (5 s, the SITL lacks some), the climb and the
            # feedforward's identification manoeuvre (8 s)
            while srv.sim_time_s < 40.0:
                time.sleep(0.01)
            srv.stop()

        killer = threading.Thread(target=kill_at_20_s, daemon=True)
        killer.start()
        t = time.monotonic()
        with pytest.raises(MissionError, match="link lost"):
            fly_offboard(link, short_plan, log, opts)
        assert time.monotonic() - t < 60.0
        log.close()
        back = FlightLog.load(log.path)
        assert back.setpoints("inspection")["t_s"].size > 0 and back.of("pos")
        assert any(r.get("text") == "link lost" for r in back.of("event"))
    finally:
        gen.close()


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_ctrl_c_holds_the_vehicle_and_keeps_the_log(short_plan, tmp_path, flavour):
    """Ctrl-C 10 s into the inspection: the stream stops and the vehicle holds where it is (PX4 AUTO.LOITER;
    ArduPilot a zero-velocity setpoint, then LOITER: not the last velocity for GUID_TIMEOUT)."""
    import _thread
    import signal

    # a test run started as a background job of a non-interactive shell inherits SIGINT ignored, and then
    # interrupt_main() does nothing: give this test Python's own Ctrl-C handler, as an interactive run has
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    gen = _flight(short_plan, flavour, tmp_path)
    srv, link, log, texts, opts = next(gen)
    try:

        def interrupt_in_flight():  # watches the vehicle's clock, no fixed sleep
            while not (srv.autopilot.mode in ("OFFBOARD", "GUIDED") and srv.sim_time_s > 25.0):
                time.sleep(0.01)
            _thread.interrupt_main()

        threading.Thread(target=interrupt_in_flight, daemon=True).start()
        with pytest.raises(KeyboardInterrupt):
            fly_offboard(link, short_plan, log, opts)
        log.close()
        assert srv.autopilot.mode == ("AUTO.LOITER" if flavour == "px4" else "LOITER")
        assert srv.autopilot.armed and not srv.autopilot.landed
        if flavour == "ardupilot":
            assert srv.autopilot._ext is not None and np.allclose(srv.autopilot._ext.vel, 0.0)
        back = FlightLog.load(log.path)
        assert any(r.get("text") == "hold" and "Ctrl-C" in r.get("why", "") for r in back.of("event"))
        assert back.of("pos") and back.setpoints()["t_s"].size
    finally:
        gen.close()
        signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize("flavour", ["ardupilot"])  # PX4: tests/test_flight_cli.py flies it through the CLI
def test_offboard_flight_tracks_the_trajectory(short_plan, tmp_path, flavour):
    """Whole short inspection flown with our streamer; the log on disk gives the report. ArduPilot waits for its
    position estimate (6 s of autopilot time) with the refusal shown, then NAV_TAKEOFF, then the stream. Each
    setpoint reaches the vehicle ahead of the moment it is for by the autopilot's default ``send_ahead_s`` (30 ms,
    flight_options.SEND_AHEAD_S), as the SITL's receive times show."""
    from mission.flight.session.flight_options import SEND_AHEAD_S

    ahead = SEND_AHEAD_S[flavour]
    assert ahead > 0.0
    opts = FlightOptions(speedup_hint=SPEEDUP, quiet_streams=SITL_QUIET_STREAMS)  # send_ahead_s: the default
    # 12 s: past the vehicle-limit read (5 s here: the SITL lacks three of the parameters), so arming waits
    gen = _flight(short_plan, flavour, tmp_path, opts, ekf_ready_delay_s=12.0 if flavour == "ardupilot" else 2.0)
    srv, link, log, texts, opts = next(gen)
    early_s: list[float] = []  # the moment a setpoint is for, minus when the SITL received it (vehicle s)

    def progress(p):
        ext = srv.autopilot._ext
        if ext is not None and p["tau_s"] > 1.0:
            early_s.append(ext.t_ref_s - ext.t_rx_s)

    try:
        result = fly_offboard(link, short_plan, log, opts, status=texts.append, progress=progress)
    finally:
        gen.close()
    assert len(early_s) > 10 and abs(float(np.median(early_s)) - ahead) <= 0.015, (ahead, np.median(early_s))
    assert result.completed and not srv.autopilot.armed and srv.autopilot.landed
    if flavour == "ardupilot":
        assert any("Need Position Estimate" in t for t in texts), texts
    back = FlightLog.load(tmp_path / f"{flavour}.jsonl")
    modes = [r["name"] for r in back.of("mode")]
    assert ("OFFBOARD" if flavour == "px4" else "GUIDED") in modes
    sp = back.setpoints("inspection")
    assert np.allclose(sp["vel_ned_m_s"][-1], 0.0, atol=1e-4) and np.allclose(sp["acc_ned_m_s2"][-1], 0.0, atol=1e-4)
    end = back.setpoints("end")  # then zero-velocity setpoints until LAND is confirmed
    assert len(end["t_s"]) > 10 and not np.any(end["vel_ned_m_s"]) and not np.any(end["acc_ned_m_s2"])
    rep = offboard_report(back, short_plan)
    assert all(v.reached for v in rep.viewpoints)
    assert rep.tracking.max_error_m <= REAL_SHORT_PLAN_MAX_ERROR_M[flavour], rep.tracking  # as the real ArduCopter
    # the flight's timeline is the vehicle's: every setpoint on the grid of the estimate's stamps (whole periods
    # after a LOCAL_POSITION_NED), and the inspection starts at the first of them from the moment the feedforward
    # scheduled, FIT_MARGIN_S after its last window, not whenever the client had its fits ready
    period = 1.0 / opts.rate_hz
    pos_t = back.positions_ned()[0]
    stamps = np.array([r["t"] for r in back.of("sp")])
    phase = np.mod(stamps - pos_t[len(pos_t) // 2] + period / 2, period) - period / 2
    assert np.abs(phase).max() < 1e-6, np.abs(phase).max()
    ff = next(r["feedforward"] for r in back.of("meta") if "feedforward" in r)
    t_insp = next(r["t_inspection_s"] for r in back.of("event") if r.get("text") == "inspection scheduled")
    start = t_insp - opts.settle_s
    assert ff["next_segment_at_s"] - 1e-6 <= start < ff["next_segment_at_s"] + period, (start, ff)
    first_settle = min(r["t"] for r in back.of("sp") if r.get("seg") == "settle" and r["t"] >= start - 1e-6)
    assert abs(first_settle - start) < 1e-6


def test_the_sitl_waits_for_a_starved_client(short_plan, tmp_path):
    """On a loaded machine the streamer's process can get no CPU for a while: here it sleeps 0.6 s of wall time in
    the inspection (3 s of the vehicle's at 5x), reading and sending nothing. The SITL holds its clock for the
    client's next setpoint (sitl.server CLIENT_WAIT_WALL_S): the stream has no gap on the vehicle's clock beyond
    the period + sitl.autopilot.external_control.CLIENT_LATE_S (+ a control period, + the 50 ms the client's clock may run
    past its newest telemetry, + the 30 ms its setpoints are sent ahead), the vehicle stays in OFFBOARD and the flight tracks as unstarved (without the
    wait: a 1.7 s gap in the stream on the vehicle's clock)."""
    from mission.flight.session.flight_options import SEND_AHEAD_S
    from sitl.autopilot.external_control import CLIENT_LATE_S

    gen = _flight(short_plan, "px4", tmp_path)
    srv, link, log, texts, opts = next(gen)
    starved = []

    def progress(p):
        if p["tau_s"] > 10.0 and not starved:
            starved.append(srv.sim_time_s)
            time.sleep(0.6)  # the starvation itself (what is waited on is the vehicle's clock, below)

    try:
        result = fly_offboard(link, short_plan, log, opts, status=texts.append, progress=progress)
    finally:
        gen.close()
    assert starved and result.completed
    back = FlightLog.load(tmp_path / "px4.jsonl")
    t = back.setpoints("inspection")["t_s"]
    gap_s = np.diff(t).max()
    # + the send-ahead: the first setpoint after the wait is stamped that far past the client's clock (CI,
    # 2026-12-24: 0.16 s = 0.02 + 0.05 + 0.01 + 0.05 + 0.03, with the client's clock at its 50 ms cap)
    ahead_s = SEND_AHEAD_S["px4"] if opts.send_ahead_s is None else opts.send_ahead_s
    assert gap_s < 1.0 / opts.rate_hz + CLIENT_LATE_S + srv.control_period_s + 0.05 + ahead_s + 1e-3, gap_s
    t_flown = back.event_time("inspection flown")
    assert [r["name"] for r in back.of("mode") if t[0] < r["t"] < t_flown] == [], "left OFFBOARD"
    rep = offboard_report(back, short_plan)
    assert rep.tracking.max_error_m <= REAL_SHORT_PLAN_MAX_ERROR_M["px4"], rep.tracking
    assert srv.client_waits >= 1


def test_home_anchor_ignores_gps_altitude_error():
    """Relative altitudes and the local frame are measured from where the vehicle sits: a HOME_POSITION whose GPS
    altitude is 7 m off must not move the mission's altitudes, only its horizontal position counts."""
    from mavshared.frames import enu_to_geodetic
    from mission.config import load_config
    from mission.flight.items.build import build_mission
    from mission.flight.stream.setpoints import home_altitude_discrepancy_m, home_enu_of, takeoff_ground_enu_m
    from mission.planning.pipeline import plan_mission

    plan = plan_mission(load_config(REPO / "configs" / "portal_crane.yaml"))
    site = plan.config.site
    ground = takeoff_ground_enu_m(plan)
    lat, lon, alt = enu_to_geodetic(
        ground + [3.0, -4.0, 7.0], site.latitude_deg, site.longitude_deg, site.ground_altitude_amsl_m
    )
    home = {"lat_deg": float(lat), "lon_deg": float(lon), "alt_m": float(alt)}
    anchor = home_enu_of(home, plan)
    np.testing.assert_allclose(anchor, ground + [3.0, -4.0, 0.0], atol=1e-6)
    assert home_altitude_discrepancy_m(home, plan) == pytest.approx(7.0, abs=1e-3)  # ENU up vs AMSL: curvature
    exact = build_mission(plan)
    moved = build_mission(plan, home_enu_m=anchor)
    assert [round(a.z, 6) for a in exact.mission] == [round(b.z, 6) for b in moved.mission]


def test_fence_contains_a_displaced_home():
    """A vehicle armed up to max_home_offset_m (20 m) from the take-off point must be inside its inclusion fence,
    and the climb from there is clearance-checked like the rest of the mission."""
    from mission.config import load_config
    from mission.flight.items.build import build_mission, fence_polygon_enu_m
    from mission.flight.stream.setpoints import takeoff_ground_enu_m
    from mission.planning.pipeline import plan_mission

    plan = plan_mission(load_config(REPO / "configs" / "portal_crane.yaml"))
    home = takeoff_ground_enu_m(plan) + np.array([-19.0, 6.0, 0.0])
    poly = fence_polygon_enu_m(plan, 10.0, home)
    edges = np.roll(poly, -1, axis=0) - poly
    rel = home[:2] - poly
    cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
    assert (cross > 0).all()  # counter-clockwise polygon: strictly left of every edge = inside
    assert len(build_mission(plan, home_enu_m=home).fence) == len(poly)
