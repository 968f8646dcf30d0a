"""The ardupilot flavour's autopilot-true model (sitl/autopilot/ardupilot/model.py, issue #10): ArduCopter's GUIDED shaping and
position controller on the SITL + frame, its parameters served over MAVLink with the real binary's defaults, and a
PARAM_SET reaching the running controller.

In-process checks step the simulator directly (no wall clock); the parameter checks talk MAVLink over real UDP.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
from netutil import free_udp_port

from mavshared.mavlink import mavutil
from sitl.autopilot.ardupilot.frame import plus_frame_params
from sitl.autopilot.ardupilot.model import ArduCopterController, autopilot_model
from sitl.autopilot.param_table import AP_PARAMS
from sitl.server import SitlServer
from sitl.vehicle.dynamics import VehicleState
from sitl.vehicle.simulator import Setpoint, Simulator

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _hovering(model, alt_m: float = 5.0) -> Simulator:
    st = VehicleState(
        pos_ned_m=np.array([0.0, 0.0, -alt_m]), motor_thrust_n=np.array([model.params.weight_n / 4.0] * 4)
    )
    sim = Simulator(
        model.params,
        rate_hz=model.rate_hz,
        controller_rate_hz=model.controller_rate_hz,
        controller=model.controller,
        initial_state=st,
        truth_log=False,
    )
    sim.arm()
    return sim


def _params(**over: float) -> dict[str, float]:
    p = {k: float(v[0]) for k, v in AP_PARAMS.items()}
    p.update(over)
    return p


def _step_response(params: dict[str, float], step_n_m: float = 3.0, seconds: float = 8.0):
    """A position-only GUIDED target step north from a hover: per loop the shaped desired acceleration, the vehicle's
    position and speed."""
    model = autopilot_model()
    model.controller.bind_params(params)
    sim = _hovering(model)
    sp = Setpoint(pos_ned_m=np.array([step_n_m, 0.0, -5.0]), yaw_rad=0.0)
    acc, pos, speed = [], [], []
    for _ in range(int(seconds * model.controller_rate_hz)):
        sim.step(sp, 1)
        acc.append(model.controller.desired_ned[2][:2])
        s = sim.state
        pos.append(s.pos_ned_m.copy())
        speed.append(float(np.hypot(*s.vel_ned_m_s[:2])))
    return np.array(acc), np.array(pos), np.array(speed), sim.dt_s


def test_step_target_is_shaped_jerk_and_accel_limited():
    """ArduCopter shapes a GUIDED target step with shape_pos_vel_accel_xy: the desired acceleration changes by at most
    PSC_JERK_XY per second and stays within WPNAV_ACCEL; the vehicle arrives (overshoot under 0.15 m)."""
    p = _params()
    acc, pos, speed, dt = _step_response(p)
    jerk = np.linalg.norm(np.diff(acc, axis=0), axis=1) / dt
    assert jerk.max() <= p["PSC_JERK_XY"] + 1e-6
    assert np.linalg.norm(acc, axis=1).max() <= p["WPNAV_ACCEL"] * 0.01 + 1e-6
    assert jerk.max() > 0.9 * p["PSC_JERK_XY"]  # the limit binds on a step
    assert abs(pos[-1, 0] - 3.0) < 0.05 and pos[:, 0].max() < 3.15
    assert speed.max() < 2.5  # a shaped approach, not a 3 m position-error dash


def test_jerk_parameter_takes_effect():
    """A lower PSC_JERK_XY in the live parameter table slows the start of the same step (read every loop)."""
    fast = _step_response(_params(), seconds=1.0)
    slow = _step_response(_params(PSC_JERK_XY=1.0), seconds=1.0)
    jerk_slow = np.linalg.norm(np.diff(slow[0], axis=0), axis=1) / slow[3]
    assert jerk_slow.max() <= 1.0 + 1e-6
    assert slow[1][-1, 0] < 0.5 * fast[1][-1, 0]


def test_plus_frame_hovers_at_its_hover_throttle():
    """The default vehicle is the SITL + frame (SIM_Frame.cpp): 3 kg, each motor at 0.39 of its thrust at hover."""
    veh = plus_frame_params()
    assert veh.mass_kg == 3.0 and abs(veh.arm_length_m - 0.175) < 1e-12
    model = autopilot_model()
    assert model.params == veh and model.controller_rate_hz == 400.0
    sim = _hovering(model)
    sp = Setpoint(pos_ned_m=np.array([0.0, 0.0, -5.0]), yaw_rad=0.0)
    sim.step(sp, 2000)
    s = sim.state
    assert np.abs(s.pos_ned_m - [0.0, 0.0, -5.0]).max() < 0.01
    share = s.motor_thrust_n / veh.max_thrust_per_rotor_n
    assert np.allclose(share, 0.39, atol=0.005)


def test_config_vehicle_flown_by_arducopter_controller():
    """--config keeps our 2.5 kg inspection quad one config away, flown by ArduCopter's controller."""
    srv = SitlServer(
        os.path.join(REPO, "configs", "quadrotor.yaml"),
        autopilot="ardupilot",
        fidelity="autopilot",
        out=f"udp:127.0.0.1:{free_udp_port()}",
    )
    assert isinstance(srv.sim.controller, ArduCopterController)
    assert srv.sim.params.mass_kg == 2.5
    default = SitlServer(autopilot="ardupilot", fidelity="autopilot", out=f"udp:127.0.0.1:{free_udp_port()}")
    assert default.sim.params == plus_frame_params()


def _param(conn, name: str, timeout_s: float = 5.0):
    t_end = time.monotonic() + timeout_s
    conn.mav.param_request_read_send(1, 1, name.encode(), -1)
    while time.monotonic() < t_end:
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if m is not None and m.param_id == name:
            return m.param_value
        if m is None:
            conn.mav.param_request_read_send(1, 1, name.encode(), -1)
    raise AssertionError(f"no PARAM_VALUE for {name}")


@pytest.mark.parametrize(
    "name, value",
    [
        ("WPNAV_SPEED", 1000.0),
        ("WPNAV_ACCEL", 250.0),
        ("WPNAV_SPEED_UP", 250.0),
        ("WPNAV_SPEED_DN", 150.0),
        ("PSC_JERK_XY", 5.0),
        ("PSC_POSXY_P", 1.0),
        ("PSC_VELXY_P", 2.0),
        ("PSC_VELXY_I", 1.0),
        ("PSC_VELXY_D", 0.25),
        ("PSC_ACCZ_P", 0.5),
        ("ATC_INPUT_TC", 0.15),
        ("ATC_RAT_RLL_P", 0.135),
        ("ATC_RAT_YAW_P", 0.3),
        ("ANGLE_MAX", 3000.0),
    ],
)
def test_arducopter_params_served_with_real_defaults(ardu_server, name, value):
    _srv, conn = ardu_server
    assert math.isclose(_param(conn, name), value, rel_tol=1e-6)


def test_param_set_reaches_the_running_controller(ardu_server):
    """PARAM_SET PSC_JERK_XY over MAVLink: echoed, and the controller's jerk limit in force is the new value."""
    srv, conn = ardu_server
    assert math.isclose(srv.sim.controller.jerk_xy_m_s3, 5.0)
    conn.mav.param_set_send(1, 1, b"PSC_JERK_XY", 2.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    t_end = time.monotonic() + 5.0
    while time.monotonic() < t_end:
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if m is not None and m.param_id == "PSC_JERK_XY":
            assert math.isclose(m.param_value, 2.0)
            break
    else:
        raise AssertionError("PSC_JERK_XY not echoed")
    assert math.isclose(srv.sim.controller.jerk_xy_m_s3, 2.0)


@pytest.fixture(scope="module")
def ardu_server():
    port = free_udp_port()
    srv = SitlServer(autopilot="ardupilot", fidelity="autopilot", speedup=4.0, out=f"udp:127.0.0.1:{port}")
    srv.start()
    srv.wait_ready()
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=255, source_component=190, dialect="ardupilotmega"
    )
    yield srv, conn
    srv.stop()
    conn.close()


def test_gyro_filter_off_is_no_filter():
    """INS_GYRO_FILTER 0 is ArduPilot's "no gyro filter" (DigitalBiquadFilter passes the sample through): the model
    flies the step as with the default 20 Hz (it divided by zero before; found by bench/fuzz.py)."""
    _, pos_off, _, _ = _step_response(_params(INS_GYRO_FILTER=0.0))
    _, pos_default, _, _ = _step_response(_params())
    assert np.all(np.isfinite(pos_off))
    assert abs(pos_off[-1, 0] - 3.0) < 0.1 and np.abs(pos_off - pos_default).max() < 0.2
