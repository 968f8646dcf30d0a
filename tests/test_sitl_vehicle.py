"""SITL vehicle: dynamics (eqs. 3-4), geometric controller (eqs. 5-6), ground, wind, config."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml

from harness.reference_flights import figure_eight_period_s, figure_eight_reference, state_on_reference
from sitl.vehicle.config import DEFAULT_CONFIG_PATH, VehicleConfigError, load_vehicle_config, parse_vehicle_config
from sitl.vehicle.controller import ControllerGains, GeometricController
from sitl.vehicle.dynamics import (
    DynamicsConstants,
    QuadrotorParams,
    VehicleState,
    quat_to_rot,
    rk4_step,
    yaw_from_quat,
)
from sitl.vehicle.simulator import Setpoint, Simulator, TruthLog
from sitl.vehicle.wind import WindModel, WindParams

P = QuadrotorParams()


def hover_state(pos_ned_m, yaw_rad: float = 0.0) -> VehicleState:
    return VehicleState(
        pos_ned_m=np.array(pos_ned_m, float),
        quat_wxyz=np.array([math.cos(yaw_rad / 2), 0, 0, math.sin(yaw_rad / 2)]),
        motor_thrust_n=np.full(4, P.weight_n / 4),
    )


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


# -- dynamics ------------------------------------------------------------------------------------


def test_free_fall_matches_half_g_t_squared():
    p = dataclasses.replace(P, drag_coeff_frd_n_per_m_s=(0.0, 0.0, 0.0))
    sim = Simulator(p, initial_state=VehicleState(pos_ned_m=np.array([0.0, 0.0, -200.0])))
    sim.step(None, 1500)  # disarmed: zero thrust, 3 s
    t = sim.t_s
    assert t == pytest.approx(3.0)
    assert sim.state.pos_ned_m[2] == pytest.approx(-200.0 + 0.5 * p.gravity_m_s2 * t * t, abs=1e-9)
    assert sim.state.vel_ned_m_s[2] == pytest.approx(p.gravity_m_s2 * t, abs=1e-9)


def test_state_read_from_another_thread_pairs_time_and_state_consistently():
    """The SITL loop steps the simulator on its own thread while tests and the server read ``sim.state``: every
    read must pair a time with the state at that time (here free fall without drag: z = z0 + g t^2 / 2)."""
    import threading

    p = dataclasses.replace(P, drag_coeff_frd_n_per_m_s=(0.0, 0.0, 0.0))
    sim = Simulator(p, initial_state=VehicleState(pos_ned_m=np.array([0.0, 0.0, -2000.0])))
    done = threading.Event()
    reads: list[tuple[float, float]] = []

    def reader():
        while not done.is_set():
            st = sim.state
            reads.append((st.t_s, float(st.pos_ned_m[2])))

    th = threading.Thread(target=reader)
    th.start()
    try:
        for _ in range(400):  # 8 s in 10 ms chunks, as the server's loop does
            sim.step(None, 5)
    finally:
        done.set()
        th.join()
    t, z = np.array(reads).T
    assert len(reads) > 100 and t.max() > 1.0
    np.testing.assert_allclose(z, -2000.0 + 0.5 * p.gravity_m_s2 * t * t, atol=1e-8)


def test_torque_free_rotation_conserves_energy_momentum_and_quat_norm():
    p = dataclasses.replace(P, inertia_kg_m2=(0.02, 0.03, 0.05))
    c = DynamicsConstants(p)
    j = np.array(p.inertia_kg_m2)
    st = VehicleState(pos_ned_m=np.array([0.0, 0.0, -100.0]), omega_frd_rad_s=np.array([1.0, 2.0, 3.0]))
    s = st.to_list()

    def invariants(s):
        w = np.array(s[10:13])
        r = quat_to_rot(s[6:10])
        return 0.5 * w @ (j * w), r @ (j * w)

    e0, l0 = invariants(s)
    for _ in range(2000):  # 4 s, zero thrust
        s = rk4_step(s, [0.0] * 4, (0.0, 0.0, 0.0), 0.002, c)
    e1, l1 = invariants(s)
    assert e1 == pytest.approx(e0, rel=1e-7)
    np.testing.assert_allclose(l1, l0, atol=1e-7)
    assert np.linalg.norm(s[6:10]) == pytest.approx(1.0, abs=1e-12)
    assert np.linalg.norm(s[10:13]) != pytest.approx(np.linalg.norm([1, 2, 3]), abs=1e-3)  # it does tumble


def test_mixer_signs_match_frd_conventions():
    m = P.mixer_matrix()
    # motor 1 front-right up -> roll left (negative), pitch up (positive), CCW rotor -> +yaw
    f = np.array([1.0, 0.0, 0.0, 0.0])
    T, tx, ty, tz = m @ f
    assert T == 1.0 and tx < 0 and ty > 0 and tz > 0
    np.testing.assert_allclose(m @ np.full(4, 2.0), [8.0, 0.0, 0.0, 0.0], atol=1e-12)


# -- ground --------------------------------------------------------------------------------------


def test_disarmed_stays_on_ground_even_with_a_climb_setpoint():
    sim = Simulator(P)
    sim.step(Setpoint(pos_ned_m=np.array([0.0, 0.0, -10.0])), 1000)
    assert sim.on_ground and sim.state.pos_ned_m[2] == 0.0
    np.testing.assert_array_equal(sim.last_thrusts_n, 0.0)


def test_armed_idle_stays_on_ground():
    sim = Simulator(P)
    sim.arm()
    sim.step(None, 1000)
    assert sim.on_ground
    np.testing.assert_array_equal(sim.state.pos_ned_m, 0.0)
    assert 0.0 < sim.last_thrusts_n.sum() < P.weight_n


def test_takeoff_land_and_stay_without_bounce():
    sim = Simulator(P, truth_log=True)
    sim.arm()
    sim.step(Setpoint(pos_ned_m=np.array([0.0, 0.0, -3.0]), yaw_rad=0.0), 3000)
    assert not sim.on_ground and sim.state.pos_ned_m[2] == pytest.approx(-3.0, abs=0.05)
    # descend at 1 m/s (pure velocity control), touch down, keep pushing down 3 s
    n0 = len(sim.truth_log)
    sim.step(Setpoint(vel_ned_m_s=np.array([0.0, 0.0, 1.0])), 3000 + 1500)
    z = sim.truth_log.as_arrays()["pos_ned_m"][n0:, 2]
    touch = int(np.argmax(z >= 0.0))
    assert z[touch] == 0.0
    assert np.all(z[touch:] == 0.0), "bounced after touch-down"
    assert sim.on_ground
    np.testing.assert_array_equal(sim.state.vel_ned_m_s, 0.0)
    sim.disarm()
    sim.step(None, 500)
    assert sim.on_ground and sim.state.pos_ned_m[2] == 0.0


# -- controller ----------------------------------------------------------------------------------


def test_hover_holds_position_within_5cm():
    sim = Simulator(P)
    sim.arm()
    target = np.array([1.0, -2.0, -5.0])
    sim.step(Setpoint(pos_ned_m=target, yaw_rad=0.3), 4000)  # take off and settle, 8 s
    err = []
    for _ in range(200):  # then 2 s
        sim.step(Setpoint(pos_ned_m=target, yaw_rad=0.3), 5)
        err.append(np.linalg.norm(sim.state.pos_ned_m - target))
    assert max(err) < 0.05
    assert abs(wrap(sim.state.yaw_ned_rad - 0.3)) < 1e-3
    at = sim.last_attitude_target  # for ATTITUDE_TARGET: level at yaw 0.3, thrust = weight
    assert yaw_from_quat(at.quat_wxyz) == pytest.approx(0.3, abs=1e-6)
    assert at.thrust_n == pytest.approx(P.weight_n, rel=0.01)
    assert at.thrust_normalized == pytest.approx(P.weight_n / P.max_total_thrust_n, rel=0.01)
    sim.disarm()
    sim.step(None)
    assert sim.last_attitude_target.thrust_n == 0.0


def test_step_response_2m_north_1m_up_is_stable_with_small_overshoot():
    sim = Simulator(P, initial_state=hover_state([0.0, 0.0, -5.0]), truth_log=True)
    sim.arm()
    target = np.array([2.0, 0.0, -6.0])
    sim.step(Setpoint(pos_ned_m=target, yaw_rad=0.0), 3000)  # 6 s
    log = sim.truth_log.as_arrays()
    pos, t = log["pos_ned_m"], log["t_s"]
    assert pos[:, 0].max() < 2.0 + 0.1  # < 5 % overshoot
    assert pos[:, 2].min() > -6.0 - 0.05
    settled = t >= 3.0
    assert np.all(np.linalg.norm(pos[settled] - target, axis=1) < 0.05)


def test_30m_step_respects_tilt_and_speed_limits_and_arrives():
    g = ControllerGains()
    sim = Simulator(P, initial_state=hover_state([0.0, 0.0, -10.0]), truth_log=TruthLog(every_n_steps=5))
    sim.arm()
    sim.step(Setpoint(pos_ned_m=np.array([30.0, 0.0, -10.0])), 7500)  # 15 s
    log = sim.truth_log.as_arrays()
    tilt = np.degrees(np.arccos([quat_to_rot(q)[2, 2] for q in log["quat_wxyz"]]))
    assert tilt.max() <= math.degrees(P.max_tilt_rad) + 1.0
    assert np.linalg.norm(log["vel_ned_m_s"][:, :2], axis=1).max() < g.max_vel_correction_xy_m_s + 0.5
    assert np.linalg.norm(sim.state.pos_ned_m - [30.0, 0.0, -10.0]) < 0.05


def test_motor_saturation_respected_and_roll_pitch_before_yaw():
    # huge demand: 20 m up and a half turn at once
    sim = Simulator(P, initial_state=hover_state([0.0, 0.0, -10.0]), truth_log=True)
    sim.arm()
    sim.step(Setpoint(pos_ned_m=np.array([5.0, 5.0, -30.0]), yaw_rad=3.0), 1000)
    f = sim.truth_log.as_arrays()["motor_thrust_n"]
    assert f.min() >= 0.0 and f.max() <= P.max_thrust_per_rotor_n + 1e-12
    assert f.max() > 0.99 * P.max_thrust_per_rotor_n  # it did saturate
    # mixer: roll torque kept exactly while the yaw torque is cut
    ctrl = GeometricController(P)
    m = P.mixer_matrix()
    out = m @ np.array(ctrl.mix(30.0, 1.0, 0.0, 5.0))
    assert out[1] == pytest.approx(1.0) and out[0] == pytest.approx(30.0)
    assert 0.0 <= out[3] < 5.0
    assert min(ctrl.mix(30.0, 1.0, 0.0, 5.0)) >= -1e-12


def test_partial_setpoints_velocity_control_and_yaw_hold():
    sim = Simulator(P, initial_state=hover_state([0.0, 0.0, -10.0], yaw_rad=0.7))
    sim.arm()
    sp = Setpoint(vel_ned_m_s=np.array([2.0, -1.0, 0.0]))  # no position, no yaw
    sim.step(sp, 2500)
    np.testing.assert_allclose(sim.state.vel_ned_m_s, [2.0, -1.0, 0.0], atol=0.01)
    assert abs(wrap(sim.state.yaw_ned_rad - 0.7)) < 1e-3
    # yaw rate only: yaw integrates
    sim.step(Setpoint(vel_ned_m_s=np.zeros(3), yaw_rate_rad_s=0.5), 1000)
    assert wrap(sim.state.yaw_ned_rad - 0.7) == pytest.approx(1.0, abs=0.03)
    # NaN axis = ignored (hold altitude by position, fly north by velocity)
    sim.step(Setpoint(pos_ned_m=np.array([np.nan, np.nan, -12.0]), vel_ned_m_s=np.array([1.0, 0.0, np.nan])), 2500)
    assert sim.state.pos_ned_m[2] == pytest.approx(-12.0, abs=0.02)
    assert sim.state.vel_ned_m_s[0] == pytest.approx(1.0, abs=0.01)


def _track_figure_eight(wind: WindParams | None, **sim_kw):
    """One lap of the 3.5 m/s figure-eight, reference fed in-process every step."""
    ref0 = figure_eight_reference(0.0)
    sim = Simulator(P, wind, initial_state=state_on_reference(P, ref0), **sim_kw)
    sim.arm()
    n = int(figure_eight_period_s() / sim.dt_s)
    e_pos = np.empty(n)
    e_yaw = np.empty(n)
    v_max = 0.0
    for k in range(n):
        sim.step(figure_eight_reference(sim.t_s))
        r = figure_eight_reference(sim.t_s)
        s = sim._s
        e_pos[k] = math.dist(s[0:3], r.pos_ned_m)
        e_yaw[k] = abs(wrap(yaw_from_quat(s[6:10]) - r.yaw_rad))
        v_max = max(v_max, math.hypot(*s[3:6]))
    return e_pos, e_yaw, v_max


def test_figure_eight_3p5_m_s_with_drag_no_wind_within_5cm_and_1e4_rad():
    """Yaw = 0.5 rad * sin(w t), a slow sinusoid (not tangent); drag model on (compensated)."""
    e_pos, e_yaw, v_max = _track_figure_eight(None)
    assert v_max == pytest.approx(3.5, abs=0.02)
    assert e_pos.max() < 0.05
    assert e_yaw.max() < 1e-4


def test_figure_eight_in_5_m_s_wind_with_gusts_within_paper_028m():
    cfg = load_vehicle_config(wind_path=DEFAULT_CONFIG_PATH.parent / "wind_5ms.yaml")
    e_pos, e_yaw, _ = _track_figure_eight(cfg.wind, controller_rate_hz=250.0)
    assert e_pos.max() <= 0.28
    assert e_yaw.max() < 0.01


def test_drag_compensation_matters():
    e_on, _, _ = _track_figure_eight(None, controller_rate_hz=250.0)
    e_off, _, _ = _track_figure_eight(None, gains=ControllerGains(drag_compensation=False), controller_rate_hz=250.0)
    assert e_off.max() > 5 * e_on.max()


# -- wind / config -------------------------------------------------------------------------------


def test_gusts_have_configured_std_and_are_seeded():
    wp = WindParams(steady_ned_m_s=(3.0, 4.0, 0.0), gust_std_ned_m_s=(1.0, 0.5, 0.0), gust_length_scale_m=5.0)
    a = WindModel(wp, 0.002, seed=3)
    b = WindModel(wp, 0.002, seed=3)
    w = np.array([a.step() for _ in range(100_000)])
    assert [b.step() for _ in range(3)] == [tuple(x) for x in w[:3]]
    np.testing.assert_allclose(w.mean(axis=0), [3.0, 4.0, 0.0], atol=0.35)
    assert w[:, 0].std() == pytest.approx(1.0, rel=0.3)
    assert w[:, 2].std() == 0.0


def test_config_loads_and_bad_field_is_one_line_value_error():
    cfg = load_vehicle_config()
    assert cfg.params.mass_kg == 2.5 and cfg.rate_hz == 500
    data = yaml.safe_load(DEFAULT_CONFIG_PATH.read_text())
    data["vehicle"]["mass_kgs"] = 2.0
    with pytest.raises(ValueError, match=r"vehicle\.mass_kgs") as exc:
        parse_vehicle_config(data, "q.yaml")
    assert isinstance(exc.value, VehicleConfigError) and "\n" not in str(exc.value)
    data = yaml.safe_load(DEFAULT_CONFIG_PATH.read_text())
    data["controller"]["kp_xy_s2"] = -1
    with pytest.raises(ValueError, match=r"controller\.kp_xy_s2"):
        parse_vehicle_config(data, "q.yaml")


def test_estimate_noise_is_configurable_and_controller_still_holds():
    from sitl.vehicle.simulator import EstimateNoise

    sim = Simulator(
        P,
        initial_state=hover_state([0.0, 0.0, -5.0]),
        estimate_noise=EstimateNoise(pos_std_m=0.01, vel_std_m_s=0.02, att_std_rad=0.002, gyro_std_rad_s=0.005),
        seed=4,
    )
    assert np.array_equal(Simulator(P).estimate().pos_ned_m, np.zeros(3))  # default: no noise
    sim.arm()
    sim.step(Setpoint(pos_ned_m=np.array([0.0, 0.0, -5.0]), yaw_rad=0.0), 1000)
    d = np.array([sim.estimate().pos_ned_m - sim.state.pos_ned_m for _ in range(400)])
    assert d.std() == pytest.approx(0.01, rel=0.2)
    assert np.linalg.norm(sim.state.pos_ned_m - [0.0, 0.0, -5.0]) < 0.02


def test_hover_in_5_m_s_wind_with_gusts_within_5cm_thanks_to_integrator():
    wind = load_vehicle_config(wind_path=DEFAULT_CONFIG_PATH.parent / "wind_5ms.yaml").wind
    target = np.array([0.0, 0.0, -8.0])
    sim = Simulator(P, wind, initial_state=hover_state(target), controller_rate_hz=250.0)
    sim.arm()
    sp = Setpoint(pos_ned_m=target, yaw_rad=0.0)
    sim.step(sp, 2500)  # settle 5 s
    err = []
    for _ in range(500):  # 5 s
        sim.step(sp, 5)
        err.append(np.linalg.norm(sim.state.pos_ned_m - target))
    assert max(err) < 0.05
