"""The px4 flavour's autopilot-true model (sitl/autopilot/px4/model.py, issue #10): PX4 v1.16's offboard cascade on SIH's
default quadrotor behaves as the real PX4 SIH does (docs/sitl.md, "PX4 flavour: what it reproduces").

In-process flights on the truth (no estimator) are deterministic; the MAVLink tests use a real SITL on loopback.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from netutil import free_udp_port

from mavshared.mavlink import mavutil
from sitl.autopilot.param_table import PX4_PARAMS, default_values
from sitl.autopilot.px4.estimate import Ekf2Estimate
from sitl.autopilot.px4.frame import sih_quadrotor
from sitl.autopilot.px4.model import Px4Controller, autopilot_model
from sitl.server import SitlServer
from sitl.vehicle.dynamics import VehicleState
from sitl.vehicle.simulator import Setpoint, Simulator


def _hovering_sim(params: dict[str, float] | None = None, altitude_m: float = 20.0) -> Simulator:
    """The PX4 model on the truth (estimator off), hovering at ``altitude_m``, the controller bound to
    ``params`` (default: PX4_PARAMS' defaults)."""
    m = autopilot_model()
    ctrl: Px4Controller = m.controller
    ctrl.bind_params(params if params is not None else default_values("px4"))
    st = VehicleState(pos_ned_m=np.array([0.0, 0.0, -altitude_m]), motor_thrust_n=np.full(4, m.params.weight_n / 4))
    sim = Simulator(
        m.params, rate_hz=m.rate_hz, controller_rate_hz=m.controller_rate_hz, controller=ctrl, initial_state=st
    )
    sim.arm()
    sim.step(Setpoint(pos_ned_m=np.array([0.0, 0.0, -altitude_m]), yaw_rad=0.0), int(3 * sim.rate_hz))
    return sim


def _fly_ramp(sim: Simulator, vel_ned_m_s, duration_s: float, *, acc_ff: bool = True) -> list[tuple]:
    """Setpoints at 50 Hz (held as received) along a constant-velocity ramp from the current position; returns
    (t, setpoint position, true position, true velocity) at each."""
    p0 = np.array(sim.state.pos_ned_m)
    v = np.array(vel_ned_m_s, float)
    out = []
    t0 = sim.t_s
    for k in range(int(duration_s * 50)):
        t = k / 50.0
        sp = Setpoint(pos_ned_m=p0 + v * t, vel_ned_m_s=v, acc_ned_m_s2=np.zeros(3) if acc_ff else None, yaw_rad=0.0)
        sim.step(sp, int(sim.rate_hz / 50))
        s = sim.state
        out.append((sim.t_s - t0, p0 + v * (t + 0.02), s.pos_ned_m.copy(), s.vel_ned_m_s.copy()))
    return out


def test_sih_default_vehicle_and_config_vehicle():
    v = sih_quadrotor()
    assert (v.mass_kg, v.max_thrust_per_rotor_n, v.drag_coeff_frd_n_per_m_s) == (1.0, 5.0, (1.0, 1.0, 1.0))
    assert v.inertia_kg_m2 == (0.025, 0.025, 0.03) and v.angular_drag_n_m_s_per_rad == 0.025
    # roll lever of each rotor = SIH_L_ROLL 0.2 m; yaw torque Q_MAX 0.1 N m at T_MAX 5 N
    assert abs(v.arm_length_m * math.sqrt(0.5) - 0.2) < 1e-12 and abs(v.yaw_torque_coeff_m * 5.0 - 0.1) < 1e-12
    assert autopilot_model().params == v
    other = autopilot_model(vehicle=v.__class__()).params  # the 2.5 kg inspection quad, one --config away
    assert other.mass_kg == 2.5
    assert autopilot_model().param_defaults == {"SIM_SP_PROPAGATE": 0}


def test_descent_faster_than_mpc_z_vel_max_dn_lags():
    """The plan descends at 2.6 m/s; PX4 clamps the velocity setpoint at MPC_Z_VEL_MAX_DN 1.5 m/s, so the
    vehicle falls behind by ~1.1 m per second (4.35 m on the real one's 2.6 m/s crane leg)."""
    sim = _hovering_sim()
    rec = _fly_ramp(sim, (0.0, 0.0, 2.6), 3.0)
    t, sp, pos, vel = rec[-1]
    assert vel[2] < 1.5 + 0.05, vel
    assert sp[2] - pos[2] > 2.5, (sp, pos)  # > (2.6 - 1.5) * 3 s - start-up
    # and a descent within the limit is tracked
    sim = _hovering_sim()
    t, sp, pos, vel = _fly_ramp(sim, (0.0, 0.0, 1.2), 3.0)[-1]
    assert abs(sp[2] - pos[2]) < 0.5, (sp, pos)


def test_param_set_of_the_limit_reaches_the_controller():
    """bind_params: the controller reads the live table, so raising MPC_Z_VEL_MAX_DN lets the descent through."""
    params = default_values("px4")
    sim = _hovering_sim(params)
    params["MPC_Z_VEL_MAX_DN"] = 3.0
    t, sp, pos, vel = _fly_ramp(sim, (0.0, 0.0, 2.6), 3.0)[-1]
    assert vel[2] > 2.3 and abs(sp[2] - pos[2]) < 1.0, (vel, sp, pos)


def test_sih_drag_lag_without_feedforward():
    """SIH's linear drag (SIH_KDV 1 N s/m on 1 kg: 3 m/s^2 at 3 m/s) is not in PX4's feedforward: at a steady
    3 m/s the velocity PID (MPC_XY_VEL_P_ACC 1.8, I 0.4) and position P (0.95) run behind by ~1-2 m for seconds
    (1.5-1.9 m at 2.5-3 m/s on the real one); the integrator catches up only slowly."""
    sim = _hovering_sim()
    rec = _fly_ramp(sim, (3.0, 0.0, 0.0), 6.0)
    lags = [sp[0] - pos[0] for t, sp, pos, vel in rec]
    assert max(lags) > 1.4, max(lags)  # 1.84 m here; the geometric controller: 1.06 m
    assert lags[-1] < max(lags)  # the integrator winds up against the drag
    # with the drag fed forward (acc = KDV v / m), the lag is small
    sim = _hovering_sim()
    p0 = np.array(sim.state.pos_ned_m)
    worst = 0.0
    for k in range(300):
        t = k / 50.0
        sp = Setpoint(
            pos_ned_m=p0 + np.array([3.0 * t, 0, 0]),
            vel_ned_m_s=np.array([3.0, 0, 0]),
            acc_ned_m_s2=np.array([3.0, 0, 0]),
            yaw_rad=0.0,
        )
        sim.step(sp, 10)
        if t > 2.0:
            worst = max(worst, abs(p0[0] + 3.0 * (t + 0.02) - sim.state.pos_ned_m[0]))
    assert worst < 0.5 * max(lags), worst


def test_ekf2_estimate_statistics_ground_and_seed():
    """The estimate in flight: a velocity error of the fitted std (Gauss-Markov), a position error that is that
    velocity error integrated and pulled back by GPS (std sigma_b tau_gps sqrt(tau_b / (tau_b + tau_gps))) plus the
    smoothed GPS noise, changing smoothly (the real estimate's error against the setpoint: 0.1-0.2 m/s); at rest on
    the ground the velocity error dies out; reproducible by seed; attitude and rates are the truth's."""
    est = Ekf2Estimate(seed=3)
    s = [0.0] * 17
    s[2], s[6] = -10.0, 1.0  # airborne
    est.reset(0.0, s)
    n = 250 * 1500
    xs = np.empty((n, 6))
    for k in range(n):
        est.step(k / 250.0, s)
        xs[k] = [a - b for a, b in zip(est.latest[0:6], s[0:6])]
    assert est.latest[6:17] == s[6:17]
    vel_std = xs[:, 3:6].std(0)
    for got, want in zip(vel_std, est.vel_bias_std_m_s):
        assert 0.7 * want < got < 1.3 * want, (vel_std, est.vel_bias_std_m_s)
    pos_std = xs[:, 0:3].std(0)
    for i, got in enumerate(pos_std):
        sb, tb, tg = est.vel_bias_std_m_s[i], est.vel_bias_tau_s[i], est.gps_tau_s[i]
        want = math.sqrt((sb * tg) ** 2 * tb / (tb + tg) + est.pos_std_m[i] ** 2)
        assert 0.7 * want < got < 1.3 * want, (i, got, want)
    rate = np.diff(xs[::5, 0:3], axis=0).std(0) / 0.02  # at the 50 Hz of LOCAL_POSITION_NED
    assert (rate < 0.5).all(), rate
    s[2] = 0.0  # landed: the velocity error decays
    for _ in range(500):
        est.step(0.0, s)
    assert max(abs(est.latest[3 + i]) for i in range(3)) < 0.02, est.latest[3:6]
    runs = []
    for _ in range(2):
        e = Ekf2Estimate(seed=3)
        e.reset(0.0, s)
        e.step(0.0, s)
        runs.append(e.latest)
    assert runs[0] == runs[1]


def _gcs(port: int):
    return mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=245, source_component=190, dialect="common"
    )


def _param(gcs, name: str, wall_timeout_s: float = 5.0):
    t_end = time.monotonic() + wall_timeout_s
    while time.monotonic() < t_end:
        while gcs.recv_match(blocking=False) is not None:
            pass
        gcs.mav.param_request_read_send(1, 1, name.encode(), -1)
        m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        while m is not None and m.param_id != name:
            m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if m is not None:
            return m
    raise AssertionError(f"no PARAM_VALUE for {name}")


def test_mpc_params_over_param_protocol_and_param_set_binds():
    """The autopilot-fidelity SITL serves MPC_*/MC_* with the real binary's defaults (our client's read_params
    finds the vehicle's limits), and a PARAM_SET lands in the table the controller flies with."""
    port = free_udp_port()
    srv = SitlServer(autopilot="px4", speedup=5.0, out=f"udp:127.0.0.1:{port}", fidelity="autopilot")
    gcs = _gcs(port)
    try:
        srv.start()
        assert srv.wait_ready(10.0)
        for name, want in (
            ("MPC_Z_VEL_MAX_DN", 1.5),
            ("MPC_XY_VEL_MAX", 12.0),
            ("MPC_XY_P", 0.95),
            ("MC_ROLL_P", 4.0),
            ("MPC_TILTMAX_AIR", 45.0),
            ("SIM_SP_PROPAGATE", 0.0),
        ):
            m = _param(gcs, name)
            value = m.param_value
            if PX4_PARAMS[name][1]:  # PX4 encodes ints bytewise
                import struct

                value = struct.unpack("<i", struct.pack("<f", value))[0]
            assert abs(value - want) < 1e-6, (name, value)
        gcs.mav.param_set_send(1, 1, b"MPC_XY_P", 0.5, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        t_end = time.monotonic() + 5.0
        while srv.autopilot.params["MPC_XY_P"] != 0.5 and time.monotonic() < t_end:
            gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        assert srv.sim.controller._params is srv.autopilot.params
        assert srv.sim.controller._params["MPC_XY_P"] == 0.5
    finally:
        srv.stop()
        gcs.close()


@pytest.mark.parametrize("fidelity", ["ideal"])
def test_ideal_fidelity_keeps_the_geometric_controller(fidelity):
    from sitl.vehicle.controller import GeometricController

    srv = SitlServer(autopilot="px4", speedup=5.0, out=f"udp:127.0.0.1:{free_udp_port()}", fidelity=fidelity)
    assert isinstance(srv.sim.controller, GeometricController) and srv.sim.estimator is None


def test_the_estimate_draws_start_at_take_off():
    """A flight's estimate error does not depend on how long the vehicle sat on the ground, disarmed or armed (the
    wall time its client took to connect, upload and start): the draws restart at each arming from the seed
    (Ekf2Estimate.on_arm) and nothing is drawn on the ground, where the velocity error dies out. So two vehicles of
    one seed that waited 2 s and 60 s before arming, and 0.1 s and 5 s armed on the ground, take off with the same
    error and fly the same one, to the bit; and it is a real error. The flight before does not matter either."""
    ground = [0.0] * 17
    ground[6] = 1.0
    air = list(ground)
    air[2] = -10.0
    runs = []
    for wait_steps, armed_steps in ((500, 25), (15_000, 1_250)):
        est = Ekf2Estimate(seed=5)
        est.reset(0.0, ground)
        for _ in range(wait_steps):
            est.step(0.0, ground)
        est.on_arm()
        for _ in range(armed_steps):
            est.step(0.0, ground)
        vel, pos = [], []
        for _ in range(250 * 30):
            est.step(0.0, air)
            vel.append(est.vel_error_ned_m_s[:])
            pos.append(est.offset_ned_m[:])
        runs.append((np.array(vel), np.array(pos)))
    (v1, p1), (v2, p2) = runs
    assert np.abs(v1).max() > 0.05 and np.abs(p1).max() > 0.05  # a real error
    assert np.abs(v1 - v2).max() < 1e-12 and np.abs(p1 - p2).max() < 1e-12
    # nor on how the flight before ended: on the ground the GPS noise relaxes to its boot value, so after 10 s and
    # 25 s first flights and 40 s on the ground, the second flights' errors agree within 0.1 mm (the first ones'
    # ends were decimetres apart)
    second = []
    for first_steps in (250 * 10, 250 * 25):
        est = Ekf2Estimate(seed=5)
        est.reset(0.0, ground)
        est.on_arm()
        for _ in range(first_steps):
            est.step(0.0, air)
        ended = est.offset_ned_m[:]
        for _ in range(250 * 40):
            est.step(0.0, ground)
        est.on_arm()
        pos = []
        for _ in range(250 * 20):
            est.step(0.0, air)
            pos.append(est.offset_ned_m[:])
        second.append((np.array(ended), np.array(pos)))
    (e1, q1), (e2, q2) = second
    assert np.abs(e1 - e2).max() > 0.05 and np.abs(q1 - q2).max() < 1e-4, (e1, e2, np.abs(q1 - q2).max())


def test_hover_estimate_wanders_from_the_setpoint_as_on_the_real_one():
    """Hovering 60 s at a fixed setpoint, the estimate (what LOCAL_POSITION_NED reports) is off it by 0.25-0.5 m on
    average (real PX4 SIH, session 3: 0.34-0.38 m) and the truth by more (the controller flies EKF2's velocity
    error); the ideal SITL hovers on the millimetre."""
    m = autopilot_model(seed=1)
    st = VehicleState(pos_ned_m=np.array([0.0, 0.0, -10.0]), motor_thrust_n=np.full(4, m.params.weight_n / 4))
    sim = Simulator(
        m.params,
        rate_hz=m.rate_hz,
        controller_rate_hz=m.controller_rate_hz,
        controller=m.controller,
        estimator=m.estimator,
        initial_state=st,
    )
    sim.arm()
    sp = Setpoint(pos_ned_m=np.array([0.0, 0.0, -10.0]), yaw_rad=0.0)
    sim.step(sp, int(5 * sim.rate_hz))
    est, tru = [], []
    for _ in range(60 * 50):
        sim.step(sp, int(sim.rate_hz / 50))
        est.append(np.linalg.norm(sim.estimate().pos_ned_m - sp.pos_ned_m))
        tru.append(np.linalg.norm(sim.state.pos_ned_m - sp.pos_ned_m))
    assert 0.15 < np.mean(est) < 0.7, np.mean(est)
    assert np.mean(tru) > np.mean(est)
