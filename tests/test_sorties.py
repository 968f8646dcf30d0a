"""Battery sorties: the energy model against hand-computed cases, a plan that fits left as it is, a plan that does
not split into the fewest sorties that each fit (their energy measured again on their own trajectories), and the
commands' ``--sortie``."""

import math

import numpy as np
import pytest

from mavshared.errors import ConfigError
from mavshared.mavlink import mavutil
from mission.cli import main
from mission.config import Battery, PowerModel, load_config
from mission.flight.items.build import build_mission, fence_polygon_enu_m
from mission.planning.energy import takeoff_landing_energy_j, trajectory_energy_j
from mission.planning.pipeline import hover, plan_mission
from mission.planning.plan_io import load_plan, save_plan
from mission.planning.sorties import plan_sorties
from mission.planning.trajectory import PiecewisePolynomial

CMD = mavutil.mavlink
G = 9.80665
MODEL = PowerModel()


def _straight(velocity_enu_m_s, duration_s: float) -> PiecewisePolynomial:
    """A constant-velocity piece from the origin: p(t) = v t (no acceleration)."""
    coeffs = np.zeros((1, 8, 3))
    coeffs[0, 1] = velocity_enu_m_s
    return PiecewisePolynomial(coeffs, np.array([duration_s]))


def test_hover_for_t_seconds_takes_the_hover_power_times_t():
    e = trajectory_energy_j(hover(np.array([3.0, -2.0, 20.0]), 123.4), MODEL)
    assert e == pytest.approx(MODEL.hover_power_w * 123.4, rel=1e-9)


def test_a_climb_adds_m_g_h_over_the_efficiency_and_a_descent_nothing_by_default():
    t, vz = 40.0, 1.5  # 60 m up at 1.5 m/s
    climb = trajectory_energy_j(_straight([0.0, 0.0, vz], t), MODEL)
    assert climb == pytest.approx(MODEL.hover_power_w * t + MODEL.mass_kg * G * vz * t / MODEL.climb_efficiency)
    descent = trajectory_energy_j(_straight([0.0, 0.0, -vz], t), MODEL)
    assert descent == pytest.approx(MODEL.hover_power_w * t)
    # with a recovery share r a descent saves r m g h
    saving = MODEL.model_copy(update={"descent_recovery": 0.5})
    assert trajectory_energy_j(_straight([0.0, 0.0, -vz], t), saving) == pytest.approx(
        MODEL.hover_power_w * t - 0.5 * MODEL.mass_kg * G * vz * t
    )
    # the take-off (5 m up at 2.5 m/s) and the landing (down at 1.5 m/s) of every sortie
    h = 5.0
    assert takeoff_landing_energy_j(h, 2.5, 1.5, MODEL) == pytest.approx(
        MODEL.hover_power_w * (h / 2.5 + h / 1.5) + MODEL.mass_kg * G * h / MODEL.climb_efficiency
    )


def test_forward_flight_follows_zeng_2019_eq_12():
    """Level flight at V = 6 m/s, by hand from Zeng, Xu, Zhang 2019 eq. (12) with P0 = 0.35 P_hover, Pi = 0.65
    P_hover: profile 108.5 (1 + 3 36 / 75^2) = 110.58 W, induced 201.5 sqrt(sqrt(1 + 1296 / 9604) - 36 / 98) =
    201.5 sqrt(1.06533 - 0.36735) = 168.34 W, parasite 0.5 1.225 0.04 216 = 5.29 W: 284.21 W."""
    e = trajectory_energy_j(_straight([6.0, 0.0, 0.0], 10.0), MODEL)
    assert e / 10.0 == pytest.approx(284.21, abs=0.05)


def test_a_battery_gives_one_capacity():
    assert Battery(endurance_s=900).sortie_energy_j == pytest.approx(900 * 310.0 * 0.75)
    assert Battery(usable_energy_wh=100, reserve=0.3).sortie_energy_j == pytest.approx(100 * 3600 * 0.7)
    from mission.config import parse_config

    data = load_config("configs/portal_crane.yaml").model_dump(mode="json")
    data["vehicle"]["battery"] = {"usable_energy_wh": 80, "endurance_s": 900}
    with pytest.raises(ConfigError) as exc:
        parse_config(data, "crane.yaml")
    assert "vehicle.battery" in str(exc.value) and "\n" not in str(exc.value)


@pytest.fixture(scope="module")
def fitting(tmp_path_factory):
    """The default crane, which fits its 15-minute battery, planned and saved."""
    out = tmp_path_factory.mktemp("fits") / "plan"
    plan = plan_sorties(load_config("configs/portal_crane.yaml"))
    save_plan(plan, out)
    return plan, out


def test_a_plan_that_fits_stays_one_sortie_and_unchanged(fitting):
    plan, _ = fitting
    config = plan.config
    assert config.vehicle.battery is not None
    without = plan_mission(config.model_copy(update={"vehicle": config.vehicle.model_copy(update={"battery": None})}))
    assert plan.sorties == [] and plan.split is None and plan.energy is not None and plan.energy.fits
    np.testing.assert_array_equal(plan.after.coeffs, without.after.coeffs)
    np.testing.assert_array_equal(plan.after.durations_s, without.after.durations_s)
    assert [v.name for v in plan.viewpoints] == [v.name for v in without.viewpoints]
    assert plan.after_metrics == without.after_metrics


def test_sortie_of_a_plan_of_one_is_one_or_none(fitting, tmp_path, capsys):
    _, out = fitting
    err = _error(["upload", str(out), "--connect", "udp:127.0.0.1:9", "--sortie", "2"], capsys)
    assert err == "mission: error: --sortie 2: the plan has one sortie: --sortie 1, or none"
    assert main(["export", str(out), "--out", str(tmp_path / "m.plan"), "--sortie", "1"]) == 0
    assert [p.name for p in tmp_path.iterdir()] == ["m.plan"]
    capsys.readouterr()


def _portal_on_a_small_battery():
    """The default crane on a 4-minute battery (its tour takes about 4 minutes of hover's energy and the take-offs)."""
    config = load_config("configs/portal_crane.yaml")
    vehicle = config.vehicle.model_copy(update={"battery": Battery(endurance_s=240)})
    return config.model_copy(update={"vehicle": vehicle})


@pytest.fixture(scope="module")
def split_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("split") / "plan"
    save_plan(plan_sorties(_portal_on_a_small_battery()), out)
    return out


def _error(argv, capsys) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    return err


def test_split_sortie_errors_are_one_line(split_dir, capsys):
    n = len(load_plan(split_dir).sorties)
    assert n >= 2
    url = ["--connect", "udp:127.0.0.1:9"]  # refused before any link: nothing listens there
    assert (
        _error(["upload", str(split_dir), *url], capsys)
        == f"mission: error: plan has {n} sorties: give --sortie 1..{n}"
    )
    assert _error(["fly", str(split_dir), "--sitl"], capsys).endswith(f"give --sortie 1..{n}")
    for k in (0, n + 1):
        assert _error(["upload", str(split_dir), *url, "--sortie", str(k)], capsys).endswith(f"1..{n}")
        assert _error(["export", str(split_dir), "--out", "x.plan", "--sortie", str(k)], capsys).endswith(f"1..{n}")


def test_split_plan_exports_one_file_per_sortie(split_dir, tmp_path, capsys):
    from mission.outputs.export import load_mission_file

    n = len(load_plan(split_dir).sorties)
    assert main(["export", str(split_dir), "--out", str(tmp_path / "mission.plan")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"mission_sortie{k}.plan" for k in range(1, n + 1)]
    assert main(["export", str(split_dir), "--out", str(tmp_path / "two.waypoints"), "--sortie", "2"]) == 0
    items = load_mission_file(tmp_path / "two.waypoints").mission
    assert any(it.command == CMD.MAV_CMD_NAV_TAKEOFF for it in items)
    # the HTML report: a row per sortie
    assert main(["report", str(split_dir), "--out", str(tmp_path / "r.html")]) == 0
    page = (tmp_path / "r.html").read_text()
    table = page[page.index("<h2>Sorties</h2>") :].split("</table>")[0]
    assert table.count("<tr>") == n + 1  # the header and one row each
    capsys.readouterr()


def _check_sorties(plan, config):
    """Every viewpoint in exactly one sortie; each sortie from the take-off point back to it, its energy measured on
    its own trajectory within what the battery gives less the reserve; its mission items from take-off to a landing
    at the take-off point."""
    battery = config.vehicle.battery
    names = sorted(p.name for p in config.vulnerable_points)
    assert sorted(v.name for s in plan.sorties for v in s.viewpoints) == names
    veh = config.vehicle
    overhead = takeoff_landing_energy_j(config.route.takeoff_altitude_m, veh.climb_m_s, veh.descent_m_s, battery.power)
    for s in plan.sorties:
        np.testing.assert_allclose(s.after.evaluate(0.0)[0], plan.start_enu_m, atol=1e-6)
        np.testing.assert_allclose(s.after.evaluate(s.after.duration_s)[0], plan.start_enu_m, atol=1e-6)
        needed = trajectory_energy_j(s.after, battery.power, sample_s=0.005) + overhead
        assert needed <= battery.energy_j * (1 - battery.reserve)
        mission = build_mission(s, end="land", flavour="ardupilot").mission
        nav = [
            it
            for it in mission
            if it.command in (CMD.MAV_CMD_NAV_TAKEOFF, CMD.MAV_CMD_NAV_WAYPOINT, CMD.MAV_CMD_NAV_LAND)
        ]
        assert nav[0].command == CMD.MAV_CMD_NAV_TAKEOFF and nav[-1].command == CMD.MAV_CMD_NAV_LAND
        assert (nav[-1].x, nav[-1].y) == (nav[0].x, nav[0].y)  # down where it went up
        # PX4 keeps at most 64 fence vertices (dataman.h DM_KEY_FENCE_POINTS_MAX); the trajectory 10 m inside them
        fence = fence_polygon_enu_m(s, 10.0)
        assert len(fence) <= 64
        edge = np.roll(fence, -1, axis=0) - fence
        inward = np.stack([-edge[:, 1], edge[:, 0]], axis=1) / np.linalg.norm(edge, axis=1)[:, None]
        track = s.after.evaluate(np.linspace(0.0, s.after.duration_s, 2000))[:, :2]
        inside_m = ((track[:, None, :] - fence[None]) * inward[None]).sum(axis=2).min(axis=1)
        assert inside_m.min() >= 10.0 - 1e-6
    # the fewest: no fewer sorties carry the single tour's energy (sorties.py's lower bound)
    lower = math.ceil(plan.energy.needed_j / (battery.energy_j * (1 - battery.reserve)))
    return lower


def test_split_into_the_fewest_sorties_that_fit(split_dir):
    plan = load_plan(split_dir)
    lower = _check_sorties(plan, plan.config)
    assert plan.split is not None and plan.split.lower_bound == lower
    assert len(plan.sorties) == lower


def test_split_of_sixty_points_on_a_fifteen_minute_battery():
    config = load_config("configs/sts_crane_60.yaml")
    assert len(config.vulnerable_points) == 60
    assert config.vehicle.battery.endurance_s == 900 and config.vehicle.battery.reserve == 0.25
    plan = plan_sorties(config)
    assert not plan.energy.fits
    lower = _check_sorties(plan, config)
    assert len(plan.sorties) == lower == plan.split.lower_bound


def test_a_battery_too_small_for_one_viewpoint_is_one_line_and_writes_nothing(tmp_path, capsys):
    import yaml

    data = load_config("configs/portal_crane.yaml").model_dump(mode="json")
    data["vehicle"]["battery"] = {"endurance_s": 30}  # 22.5 s of hover to spend: no viewpoint is that near
    (tmp_path / "crane.yaml").write_text(yaml.safe_dump(data))
    err = _error(["plan", str(tmp_path / "crane.yaml"), "--out", str(tmp_path / "plan")], capsys)
    assert err.startswith("mission: error: vehicle.battery: viewpoint ") and "alone takes" in err
    assert not (tmp_path / "plan").exists()
