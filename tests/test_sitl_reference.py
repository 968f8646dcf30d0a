"""sitl/vehicle/reference.py: the controller's reference rebuilt from a stream of timestamped setpoints (feedforward
estimates, Taylor propagation, the stamp rule), and what it buys in closed loop against holding each setpoint."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.reference_flights import figure_eight_period_s, figure_eight_reference, state_on_reference
from sitl.vehicle.dynamics import QuadrotorParams, yaw_from_quat
from sitl.vehicle.reference import (
    HORIZON_S,
    MAX_SAMPLE_DT_S,
    STAMP_TOLERANCE_S,
    FeedforwardEstimator,
    PropagatedReference,
    setpoint_time_s,
    stamp_on_clock,
)
from sitl.vehicle.simulator import Setpoint, Simulator


def test_feedforward_is_exact_for_a_quadratic_acceleration_on_an_uneven_grid():
    c0, c1, c2 = np.array([0.3, -1.0, 0.2]), np.array([0.5, 0.25, -0.1]), np.array([-0.2, 0.4, 0.05])
    acc = lambda t: c0 + c1 * t + c2 * t * t  # noqa: E731
    rate = lambda t: 0.1 - 0.3 * t + 0.7 * t * t  # noqa: E731
    est = FeedforwardEstimator()
    times = [1.000, 1.020, 1.037, 1.061]
    out = [est.push(t, acc(t), rate(t)) for t in times]
    assert out[0] == (None, None, None) and out[1] == (None, None, None)  # three samples needed
    for t, (jerk, snap, yaw_acc) in zip(times[2:], out[2:]):
        np.testing.assert_allclose(jerk, c1 + 2 * c2 * t, atol=1e-9)
        np.testing.assert_allclose(snap, 2 * c2, atol=1e-7)
        assert yaw_acc == pytest.approx(-0.3 + 1.4 * t, abs=1e-9)


def test_feedforward_gives_nothing_across_a_gap_a_step_or_a_masked_field():
    est = FeedforwardEstimator()
    for t in (0.0, 0.02, 0.04):
        est.push(t, [0.0, 0.0, 0.0], 0.0)
    # a gap in the stream: start over
    assert est.push(0.04 + MAX_SAMPLE_DT_S + 0.01, [0.0, 0.0, 0.0], 0.0) == (None, None, None)
    est.reset()
    for t in (0.0, 0.02):
        est.push(t, [0.0, 0.0, 0.0], 0.0)
    # a 0.6 m/s^2 step is a new target, not a smooth trajectory: the samples before it are forgotten, so there is
    # no feedforward at the step nor on the next sample (whose window would still straddle it)
    assert est.push(0.04, [0.6, 0.0, 0.0], 0.0) == (None, None, None)
    assert est.push(0.06, [0.6, 0.0, 0.0], 0.0) == (None, None, None)
    jerk, snap, yaw_acc = est.push(0.08, [0.6, 0.0, 0.0], 0.0)
    np.testing.assert_allclose(jerk, 0.0, atol=1e-9)
    np.testing.assert_allclose(snap, 0.0, atol=1e-6)
    # a yaw-rate step (MAVSDK's yaw-rate control) at 20 Hz: never a yaw-acceleration spike
    est.reset()
    out = [est.push(k * 0.05, None, 0.0 if k < 3 else 0.5)[2] for k in range(6)]
    assert out[:5] == [None, None, 0.0, None, None] and out[5] == pytest.approx(0.0)
    est.reset()
    for t in (0.0, 0.02):
        est.push(t, [0.0, 0.0, 0.0], None)
    jerk, snap, yaw_acc = est.push(0.04, [0.0, math.nan, 0.0], None)  # acceleration masked on one axis
    assert jerk is None and yaw_acc is None


def test_setpoint_time_is_its_stamp_only_on_the_autopilot_clock():
    assert stamp_on_clock(12_340, 12.345) and not stamp_on_clock(12_600, 12.345)
    assert setpoint_time_s(12_340, 12.345) == 12.34
    assert setpoint_time_s(int((12.345 + STAMP_TOLERANCE_S + 0.01) * 1000), 12.345) == 12.345
    assert setpoint_time_s(0, 12.345) == 12.345  # senders that leave time_boot_ms at 0


def _cubic_setpoint(t_ref: float, coast_s: float) -> Setpoint:
    return Setpoint(
        pos_ned_m=np.array([1.0, 2.0, -5.0]),
        vel_ned_m_s=np.array([0.5, -1.0, 0.0]),
        acc_ned_m_s2=np.array([0.2, 0.0, 0.1]),
        yaw_rad=0.3,
        yaw_rate_rad_s=0.4,
        jerk_ned_m_s3=np.array([-0.6, 0.3, 0.0]),
        yaw_acc_rad_s2=-0.5,
        t_ref_s=t_ref,
        horizon_s=HORIZON_S,
        coast_s=coast_s,
    )


def _taylor(sp: Setpoint, tau: float):
    p = sp.pos_ned_m + sp.vel_ned_m_s * tau + sp.acc_ned_m_s2 * tau**2 / 2 + sp.jerk_ned_m_s3 * tau**3 / 6
    v = sp.vel_ned_m_s + sp.acc_ned_m_s2 * tau + sp.jerk_ned_m_s3 * tau**2 / 2
    yaw = sp.yaw_rad + sp.yaw_rate_rad_s * tau + sp.yaw_acc_rad_s2 * tau**2 / 2
    return p, v, yaw


def test_propagation_is_the_taylor_polynomial_within_the_horizon_then_holds():
    sp = _cubic_setpoint(10.0, 0.0)
    ref = PropagatedReference(sp)
    for tau in (-0.03, 0.0, 0.013, 0.05, HORIZON_S):
        r = ref.at(10.0 + tau)
        p, v, yaw = _taylor(sp, tau)
        np.testing.assert_allclose(r.pos_ned_m, p, atol=1e-12)
        np.testing.assert_allclose(r.vel_ned_m_s, v, atol=1e-12)
        assert r.yaw_rad == pytest.approx(yaw, abs=1e-12)
        assert r.yaw_rate_rad_s == pytest.approx(0.4 - 0.5 * tau, abs=1e-12)
    # past the horizon a stale setpoint is held (PX4: until the offboard-loss failsafe), without the estimated
    # feedforward (the reference no longer moves); its velocity and yaw rate stay, as a held PX4 setpoint's do
    late = ref.at(10.0 + 5.0)
    np.testing.assert_allclose(late.pos_ned_m, ref.at(10.0 + HORIZON_S).pos_ned_m, atol=1e-12)
    assert late.jerk_ned_m_s3 is None and late.snap_ned_m_s4 is None and late.yaw_acc_rad_s2 is None


def test_coasting_continues_at_constant_acceleration_for_coast_s_then_holds():
    sp = _cubic_setpoint(0.0, 3.0)  # ArduCopter: GUID_TIMEOUT 3 s
    ref = PropagatedReference(sp)
    h = ref.at(HORIZON_S)
    r = ref.at(HORIZON_S + 2.0)
    np.testing.assert_allclose(
        r.pos_ned_m, h.pos_ned_m + np.array(h.vel_ned_m_s) * 2.0 + np.array(h.acc_ned_m_s2) * 2.0, atol=1e-12
    )  # a d^2/2 with d = 2
    assert r.jerk_ned_m_s3 is None and r.yaw_acc_rad_s2 is None  # constant acceleration: no higher feedforward
    np.testing.assert_allclose(ref.at(HORIZON_S + 30.0).pos_ned_m, ref.at(HORIZON_S + 3.0).pos_ned_m, atol=1e-12)


def test_propagation_keeps_masked_fields_masked():
    sp = Setpoint(
        pos_ned_m=np.array([0.0, math.nan, -3.0]),
        vel_ned_m_s=np.array([1.0, math.nan, 0.0]),
        yaw_rate_rad_s=0.2,
        t_ref_s=0.0,
        horizon_s=HORIZON_S,
    )
    r = PropagatedReference(sp).at(0.05)
    assert r.pos_ned_m[0] == pytest.approx(0.05) and math.isnan(r.pos_ned_m[1]) and r.pos_ned_m[2] == -3.0
    assert math.isnan(r.vel_ned_m_s[1]) and r.acc_ned_m_s2 is None and r.yaw_rad is None
    assert r.yaw_rate_rad_s == pytest.approx(0.2)
    still = PropagatedReference(Setpoint(pos_ned_m=np.array([1.0, 2.0, -3.0]), t_ref_s=0.0, horizon_s=HORIZON_S))
    np.testing.assert_allclose(still.at(0.07).pos_ned_m, [1.0, 2.0, -3.0])  # a position-only setpoint stays put


def _fly_sampled_figure_eight(propagate: bool, rate_hz: float = 50.0):
    """The figure-eight as a MAVLink stream would carry it (pos, vel, acc, yaw, yaw rate at rate_hz; no jerk, snap
    or yaw acceleration), the vehicle seeing each sample from its time on. Returns (max pos error, max yaw error)."""
    p = QuadrotorParams()
    sim = Simulator(p, initial_state=state_on_reference(p, figure_eight_reference(0.0)), controller_rate_hz=250.0)
    sim.arm()
    est = FeedforwardEstimator()
    period = 1.0 / rate_hz
    steps = int(round(period / sim.dt_s))
    e_pos, e_yaw = [], []
    for k in range(int(figure_eight_period_s() * rate_hz)):
        t_k = k * period
        full = figure_eight_reference(t_k)
        jerk, snap, yaw_acc = est.push(t_k, full.acc_ned_m_s2, full.yaw_rate_rad_s)
        sp = Setpoint(
            pos_ned_m=full.pos_ned_m,
            vel_ned_m_s=full.vel_ned_m_s,
            acc_ned_m_s2=full.acc_ned_m_s2,
            yaw_rad=full.yaw_rad,
            yaw_rate_rad_s=full.yaw_rate_rad_s,
        )
        if propagate:
            sp = Setpoint(
                pos_ned_m=sp.pos_ned_m,
                vel_ned_m_s=sp.vel_ned_m_s,
                acc_ned_m_s2=sp.acc_ned_m_s2,
                yaw_rad=sp.yaw_rad,
                yaw_rate_rad_s=sp.yaw_rate_rad_s,
                jerk_ned_m_s3=jerk,
                snap_ned_m_s4=snap,
                yaw_acc_rad_s2=yaw_acc,
                t_ref_s=t_k,
                horizon_s=HORIZON_S,
            )
        for _ in range(steps):
            sim.step(sp, 1)
            ref = figure_eight_reference(sim.t_s)
            s = sim._s
            e_pos.append(math.dist(s[0:3], ref.pos_ned_m))
            e_yaw.append(abs(math.remainder(yaw_from_quat(s[6:10]) - ref.yaw_rad, math.tau)))
    skip = int(0.2 / sim.dt_s)  # the first 0.2 s: the estimator's first samples
    return max(e_pos[skip:]), max(e_yaw[skip:])


def test_a_50_hz_stream_is_tracked_like_the_continuous_reference_only_when_propagated():
    """Held setpoints lag half a period and miss the body-rate feedforward; propagated ones track within 5 mm and
    2e-4 rad on the 3.5 m/s figure-eight (the continuous reference: 0.3 mm, 1.2e-5 rad, test_sitl_vehicle)."""
    pos_prop, yaw_prop = _fly_sampled_figure_eight(True)
    pos_held, yaw_held = _fly_sampled_figure_eight(False)
    assert pos_prop < 0.005 and yaw_prop < 2e-4, (pos_prop, yaw_prop)
    assert pos_held > 5 * pos_prop and yaw_held > 5 * yaw_prop, (pos_held, yaw_held)


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_autopilot_times_each_setpoint_and_estimates_feedforward_only_from_on_clock_stamps(flavour):
    """The autopilot side (sitl/autopilot/external_control.py): a setpoint stamped 50 ms before it arrived still gets its full
    100 ms of polynomial after arrival; ArduCopter coasts until GUID_TIMEOUT after arrival; stamps off the clock
    (MAVSDK's, or 0) give receive times and no feedforward."""
    from mavshared.mavlink import common as mavlink
    from sitl.autopilot.core import Autopilot, AutopilotConfig

    ap = Autopilot(
        Simulator(QuadrotorParams()),
        AutopilotConfig(flavour=flavour),
        lambda m: None,
        mavlink.MAVLink(None, srcSystem=1, srcComponent=1),
    )
    if not ap.px4:
        ap.mode = "GUIDED"  # ArduCopter takes targets only in GUIDED
    ap.sim.step(None, 500)  # t = 1.0 s
    for k in range(3):  # a smooth stream on the autopilot's clock (arrival quantised as in the SITL's loop)
        t_stamp = 0.91 + 0.02 * k
        ap._accept_external(
            0, [0.0, 0.0, -5.0], [1.0, 0.0, 0.0], [0.1 * k, 0.0, 0.0], 0.0, 0.05 * k, int(round(t_stamp * 1000))
        )
    ext = ap._ext
    assert ext.t_ref_s == pytest.approx(0.95) and ext.t_rx_s == pytest.approx(1.0)
    np.testing.assert_allclose(ext.jerk, [5.0, 0.0, 0.0], atol=1e-9)  # 0.1 m/s^2 per 20 ms
    assert ext.yaw_acc == pytest.approx(2.5)
    sp = ap._propagated(ext, None if ap.px4 else ap.p("GUID_TIMEOUT"))
    assert sp.t_ref_s + sp.horizon_s == pytest.approx(1.0 + HORIZON_S)  # from arrival, not from the stamp
    assert sp.t_ref_s + sp.horizon_s + sp.coast_s == pytest.approx(1.0 + (HORIZON_S if ap.px4 else 3.0))
    for k in range(3):  # the same stream with time_boot_ms = 0: receive times, no feedforward
        ap._accept_external(0, [0.0, 0.0, -5.0], [1.0, 0.0, 0.0], [0.1 * k, 0.0, 0.0], 0.0, 0.05 * k, 0)
    assert ap._ext.t_ref_s == pytest.approx(1.0) and ap._ext.jerk is None and ap._ext.yaw_acc is None
