"""DJI WPML export (``mission export --format kmz``) read back as the spec reads it (tests/wpml_spec.py).

Both cranes, each drone, both height modes: the KMZ passes the spec's tables; every viewpoint's position within
5 cm of the plan (back to ENU through ``mavshared.frames`` and the EGM96 geoid), heading and gimbal pitch within 1 deg
of the aim at its vulnerable point from the position read back, one takePhoto per viewpoint with the point's name
as file suffix, after a hover of the plan's hold; the straight lines between the placemarks (and the climb and the
landing below the first and last) clear the crane by the safety margin (``CraneScene.signed_distance``).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from wpml_spec import check_kmz, read_waylines

from mavshared.errors import MissionError
from mavshared.frames import geodetic_to_enu
from mission.config import load_config
from mission.flight.stream.setpoints import takeoff_ground_enu_m
from mission.geoid import undulation_m
from mission.outputs.dji_wpml.kmz import kmz_bytes, write_kmz
from mission.outputs.dji_wpml.products import DRONES, drone_and_payload
from mission.outputs.dji_wpml.wayline import build_wayline
from mission.planning.pipeline import plan_mission
from mission.planning.plan_io import save_plan
from mission.planning.scene import CraneScene

ROOT = Path(__file__).resolve().parents[1]
POSITION_TOL_M = 0.05
ANGLE_TOL_DEG = 1.0


@pytest.fixture(scope="module", params=["portal_crane.yaml", "sts_crane.yaml"])
def planned(request):
    return plan_mission(load_config(ROOT / "configs" / request.param))


def read_back_enu(plan, wl, point) -> np.ndarray:
    """A placemark back to ENU about the site: horizontal through pymap3d, the height by executeHeightMode."""
    s = plan.config.site
    if wl.height_mode == "relativeToStartPoint":
        up = point.height_m + takeoff_ground_enu_m(plan)[2]
    else:
        assert wl.height_mode == "WGS84"
        up = point.height_m - float(undulation_m(point.lat_deg, point.lon_deg)) - s.ground_altitude_amsl_m
    e, n, _ = geodetic_to_enu(
        np.array([point.lat_deg, point.lon_deg, s.ground_altitude_amsl_m + up]),
        s.latitude_deg,
        s.longitude_deg,
        s.ground_altitude_amsl_m,
    )
    return np.array([e, n, up])


def angle_diff_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


@pytest.mark.parametrize("height_mode", ["relative", "wgs84"])
@pytest.mark.parametrize("drone", sorted(DRONES))
def test_kmz_as_the_spec_reads_it(planned, drone, height_mode):
    plan = planned
    d, p = drone_and_payload(drone)
    data = kmz_bytes(build_wayline(plan, d, p, height_mode), created_ms=0)
    assert check_kmz(data, d.max_speed_m_s) == []
    wl = read_waylines(data)
    assert wl.drone == (d.enum_value, d.sub_enum_value) and wl.payload == p.enum_value
    assert wl.finish_action == "autoLand"
    assert {pt.turn_mode for pt in wl.points} == {"toPointAndStopWithDiscontinuityCurvature"}
    assert {pt.speed_m_s for pt in wl.points} == {plan.config.vehicle.max_speed_m_s}

    photos = [(pt, params) for pt in wl.points for func, params in pt.actions if func == "takePhoto"]
    assert sorted(params["fileSuffix"] for _, params in photos) == sorted(v.name for v in plan.viewpoints)
    worst = {"position_m": 0.0, "heading_deg": 0.0, "pitch_deg": 0.0}
    for vp in plan.viewpoints:
        (pt,) = [pt for pt, params in photos if params["fileSuffix"] == vp.name]
        funcs = [f for f, _ in pt.actions]
        assert funcs == ["gimbalRotate", "hover", "takePhoto"]
        gimbal, hover = pt.actions[0][1], pt.actions[1][1]
        assert {a["trigger"] for _, a in pt.actions} == {"reachPoint"}
        assert float(hover["hoverTime"]) == pytest.approx(plan.config.planning.hold_s)
        assert gimbal["gimbalPitchRotateEnable"] == "1" and gimbal["gimbalRotateMode"] == "absoluteAngle"
        pos = read_back_enu(plan, wl, pt)
        aim = vp.target_enu_m - pos
        heading = math.degrees(math.atan2(aim[0], aim[1]))  # compass: from north, clockwise
        pitch = math.degrees(math.atan2(aim[2], math.hypot(aim[0], aim[1])))
        assert pt.heading_mode == "smoothTransition"
        worst["position_m"] = max(worst["position_m"], float(np.linalg.norm(pos - vp.position_enu_m)))
        worst["heading_deg"] = max(worst["heading_deg"], angle_diff_deg(pt.heading_deg, heading))
        worst["pitch_deg"] = max(worst["pitch_deg"], abs(float(gimbal["gimbalPitchRotateAngle"]) - pitch))
    print(f"{plan.config.name} {drone} {height_mode}: worst {worst}")
    assert worst["position_m"] < POSITION_TOL_M
    assert worst["heading_deg"] < ANGLE_TOL_DEG and worst["pitch_deg"] < ANGLE_TOL_DEG

    # the straight path flown: up from the take-off point, the placemarks in index order, down below the last
    scene = CraneScene.from_config(plan.config)
    path = np.array([read_back_enu(plan, wl, pt) for pt in wl.points])
    ground = takeoff_ground_enu_m(plan)
    path = np.vstack([ground, path, [path[-1, 0], path[-1, 1], ground[2]]])
    samples = []
    for a, b in zip(path[:-1], path[1:]):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / 0.05)) + 1)
        samples.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    clearance = float(scene.signed_distance(np.vstack(samples)).min())
    print(f"  straight lines: closest {clearance:.3f} m (margin {plan.config.planning.safety_margin_m} m)")
    assert clearance >= plan.config.planning.safety_margin_m


def test_template_and_waylines_place_the_same_waypoints(planned):
    """template.kml (what the apps edit) and waylines.wpml (what flies) agree: same placemarks and heights."""
    import io
    import xml.etree.ElementTree as ET
    import zipfile

    from wpml_spec import KML, WPML

    d, p = drone_and_payload("m30t")
    w = build_wayline(planned, d, p, "wgs84")
    with zipfile.ZipFile(io.BytesIO(kmz_bytes(w))) as z:
        tpl = ET.fromstring(z.read("wpmz/template.kml")).find(KML + "Document")
        exe = ET.fromstring(z.read("wpmz/waylines.wpml")).find(KML + "Document")
    assert tpl.findtext(f"{KML}Folder/{WPML}waylineCoordinateSysParam/{WPML}heightMode") == "EGM96"
    t_pm, e_pm = tpl.findall(f"{KML}Folder/{KML}Placemark"), exe.findall(f"{KML}Folder/{KML}Placemark")
    assert len(t_pm) == len(e_pm) == len(w.points)
    for a, b in zip(t_pm, e_pm):
        assert a.findtext(f"{KML}Point/{KML}coordinates") == b.findtext(f"{KML}Point/{KML}coordinates")
        assert float(a.findtext(WPML + "ellipsoidHeight")) == pytest.approx(float(b.findtext(WPML + "executeHeight")))
        lon, lat = (float(v) for v in a.findtext(f"{KML}Point/{KML}coordinates").split(","))
        egm96 = float(a.findtext(WPML + "height"))
        assert float(a.findtext(WPML + "ellipsoidHeight")) - egm96 == pytest.approx(
            float(undulation_m(lat, lon)), abs=1.5e-3
        )  # mm in the file


def test_a_viewpoint_beyond_the_gimbal_range_is_refused(planned, tmp_path):
    """A point 40 deg above its viewpoint: the M30's gimbal reaches +45 deg, the H20T's +30 deg."""
    vp = planned.viewpoints[2]
    up = np.array([*(vp.target_enu_m - vp.position_enu_m)[:2], 0.0])
    up[2] = np.linalg.norm(up) * math.tan(math.radians(40.0))
    viewpoints = list(planned.viewpoints)
    viewpoints[2] = replace(vp, target_enu_m=vp.position_enu_m + up)
    steep = replace(planned, viewpoints=viewpoints)
    out = tmp_path / "steep.kmz"
    _, w = write_kmz(steep, out, "m30")
    assert out.exists() and any(pt.shot and pt.shot.gimbal_pitch_deg == pytest.approx(40.0) for pt in w.points)
    out.unlink()
    with pytest.raises(
        MissionError, match=rf"viewpoint {vp.name}: gimbal pitch \+40.0 deg .* Zenmuse H20T's \[-120, 30\]"
    ):
        write_kmz(steep, out, "m300", "h20t")
    assert not out.exists() and list(tmp_path.iterdir()) == []


def run_export(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mission", "export", *map(str, args)], capture_output=True, text=True, timeout=120
    )


def test_cli_writes_the_kmz_and_refuses_bad_input_in_one_line(planned, tmp_path, capsys):
    from mission.cli import main

    plan_dir = tmp_path / "plan"
    save_plan(planned, plan_dir)
    out = tmp_path / "crane.kmz"
    assert main(["export", str(plan_dir), "--out", str(out), "--drone", "m350", "--height-mode", "wgs84"]) == 0
    printed = capsys.readouterr().out  # the format from the suffix
    assert printed.startswith(f"kmz: {out} (Matrice 350 RTK, Zenmuse H30T; ") and "WGS84 ellipsoidal" in printed
    assert check_kmz(out.read_bytes(), DRONES["m350"].max_speed_m_s) == []
    before = out.read_bytes()
    for args, expect in (
        (("--drone", "m400"), "--drone: 'm400' is not one of m30, m30t, m300, m350"),
        (("--drone", "m30", "--payload", "h20t"), "--payload: 'h20t' does not fit the Matrice 30 (it carries m30)"),
        ((), "--drone: required with --format kmz (m30, m30t, m300 or m350)"),
        (("--drone", "m300", "--height-mode", "amsl"), "--height-mode: 'amsl' is not one of relative, wgs84"),
    ):
        assert main(["export", str(plan_dir), "--format", "kmz", "--out", str(out), *args]) == 2
        assert capsys.readouterr().err.splitlines() == [f"mission: error: {expect}"]
        assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crane.kmz", "plan"]
    data = json.loads((plan_dir / "plan.json").read_text())
    data["viewpoints"][0]["target_enu_m"][2] += 100.0  # straight up from its viewpoint: beyond every gimbal
    (plan_dir / "plan.json").write_text(json.dumps(data))
    r = run_export(plan_dir, "--format", "kmz", "--out", tmp_path / "new.kmz", "--drone", "m30t")  # the real CLI
    assert r.returncode == 1 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert f"viewpoint {planned.viewpoints[0].name}: gimbal pitch +" in r.stderr and "[-120, 45] deg" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crane.kmz", "plan"]


def _rezip(data: bytes, path: str, edit) -> bytes:
    import io
    import zipfile

    src, buf = zipfile.ZipFile(io.BytesIO(data)), io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name in src.namelist():
            body = src.read(name)
            z.writestr(name, edit(body.decode()).encode() if name == path else body)
    return buf.getvalue()


def test_the_spec_checker_catches_what_the_spec_forbids(planned):
    d, p = drone_and_payload("m30")
    data = kmz_bytes(build_wayline(planned, d, p))
    wpml, tpl = "wpmz/waylines.wpml", "wpmz/template.kml"
    for path, edit, expect in (
        (
            wpml,
            lambda t: t.replace("toPointAndStopWith", "fly", 1),
            "Waylines.wpml: Placemark 0: wpml:waypointTurnMode",
        ),
        (wpml, lambda t: t.replace("<wpml:droneSubEnumValue>0</wpml:droneSubEnumValue>", ""), "droneSubEnumValue is"),
        (
            wpml,
            lambda t: t.replace("<wpml:hoverTime>3</wpml:hoverTime>", "<wpml:hoverTime>0</wpml:hoverTime>", 1),
            "hoverTime 0.0 outside (0",
        ),
        (
            wpml,
            lambda t: t.replace("<wpml:index>1</wpml:index>", "<wpml:index>2</wpml:index>"),
            "wpml:index 2: must increase",
        ),
        (
            wpml,
            lambda t: t.replace("<wpml:executeHeightMode>relativeToStartPoint<", "<wpml:executeHeightMode>AMSL<"),
            "executeHeightMode 'AMSL'",
        ),
        (
            tpl,
            lambda t: t.replace("<wpml:takeOffSecurityHeight>5<", "<wpml:takeOffSecurityHeight>1<"),
            "Template.kml: missionConfig: wpml:takeOffSecurityHeight 1.0 outside [1.2",
        ),
        (
            tpl,
            lambda t: t.replace("<wpml:waypointSpeed>3<", "<wpml:waypointSpeed>30<", 1),
            "wpml:waypointSpeed 30.0 outside (0, 23.0]",
        ),
    ):
        errors = check_kmz(_rezip(data, path, edit), d.max_speed_m_s)
        assert any(expect in e for e in errors), (expect, errors)
    gone = _rezip(data, wpml, lambda t: t)
    assert check_kmz(gone, d.max_speed_m_s) == []  # the rezip itself changes nothing
