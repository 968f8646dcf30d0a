"""The suite runs in parallel xdist workers (pyproject's addopts: ``-n 4 --dist loadgroup``): most of its tests wait
on a vehicle's clock, a boot or a link, not on the CPU (a serial run kept 2 cores at a load of ~0.5), and the
built-in SITL holds its clock for a client that falls behind (docs/sitl.md), so a busy machine slows them down
without changing what they measure.

The real autopilots do not wait: a real PX4 SIH or ArduCopter at speed-up 5 runs on while its client is starved,
and their tracking, drag identification and upload timing then degrade (seen with 3 workers at a load of 5: real
ArduCopter 0.35 m against its 0.3 m bound, no drag identified on PX4). So the tests that boot one are kept apart:
one xdist group per autopilot (``real-px4``, ``real-ardupilot``), at most one real vehicle of each kind at a time,
as in a serial run, and what runs in a vehicle's network runs at a higher priority (``CRANE_REAL_NICE`` below). That also keeps the tests that share a boot or a flight (test_real_upload's ``vehicle``
fixture, test_real_tracking's ``_FLIGHTS``) on one worker, so it is made once. The long tests are handed out first
(``SLOW_FIRST``), so that no worker is left with one at the end.
"""

import os

import pytest

import mavshared.mavlink  # noqa: F401  (MAVLINK20 before a test module's own pymavlink import: mavwp's loader)

# the real vehicles and the clients run in their networks at a higher priority (harness.real_sitl.nice_prefix): under two
# CPU burners (#12) real PX4 flights gave 1.5-3.4 m and 0.37-0.53 rad of yaw error (0.7-1.1 m, 0.02 rad unloaded)
os.environ.setdefault("CRANE_REAL_NICE", "-10")

#: tests of 25 s or more in a serial run (its --durations), longest first; the rest keep their order
SLOW_FIRST = (
    "test_real_tracking.py::test_built_in_sitl_predicts_the_real_autopilot[px4]",
    "test_flight_cli.py::test_tracking_targets_over_the_whole_inspection",
    "test_position_feedback.py::test_px4_flavour_tracks_closer_with_position_feedback",
    "test_demo_seeds.py::test_the_spread_over_seeds_of_the_demos_flights",
    "test_second_crane.py::test_a_part_of_the_sts_crane_is_flown",
    "test_cranes.py::test_a_part_of_the_slewed_portal_is_flown",
)
#: node id prefixes of the tests marked ``slow`` and so left out of the fast loop (``-m "not real and not slow"``):
#: those of 7 s or more of wall time with 4 workers on 2 cores (``--durations=0`` of the fast loop), most of them
#: full flights on the built-in SITL. The real-autopilot tests are marked ``real`` by their modules' ``pytestmark``
SLOW: tuple[str, ...] = (
    "test_meshes.py::test_sts_from_a_noisy_scan_keeps_the_margin_to_the_true_steel",
    "test_meshes.py::test_sts_from_its_mesh_plans_the_same_viewpoints_and_clearance",
    "test_meshes.py::test_mesh_parts_keep_their_names",
    "test_meshes.py::test_fine_mesh_plans_as_its_full_evaluation",
    "test_meshes.py::test_report_views_draw_a_mesh_as_its_triangles",
    "test_meshes.py::test_usual_defects_are_repaired_or_accepted_and_said",
    "test_planning.py::test_cli_plan_json",
    "test_fuzz.py::test_sitl_serve_survives_fuzz_while_flying[px4-udp]",
    "test_camera_check.py::test_a_vehicle_with_its_camera_driver_says_how_it_takes_the_images",
    "test_camera_check.py::test_a_vehicle_without_a_camera_is_refused_before_it_arms[ardupilot-auto-True-None-CAM1_TYPE]",
    "test_camera_check.py::test_no_camera_flies_without_asking_for_images_or_judging_them",
    "test_cranes.py::test_a_part_of_the_slewed_portal_is_flown",
    "test_cranes.py::test_each_type_plans_collision_free_and_sees_every_point[sts",
    "test_cranes.py::test_the_plan_keeps_the_pose_and_the_preflight_says_how_to_park",
    "test_feedback_kick.py::test_the_default_feedback_settles_after_a_kick_on_the_built_in_sitl[ardupilot]",
    "test_feedback_kick.py::test_the_default_feedback_settles_after_a_kick_on_the_built_in_sitl[px4]",
    "test_fence_flight.py::test_a_setpoint_outside_the_fence_is_never_sent",
    "test_fence_flight.py::test_ardupilot_ignores_the_fence_unless_enabled[builtin]",
    "test_fence_flight.py::test_ardupilot_returns_on_a_breach_when_enabled[builtin]",
    "test_fence_flight.py::test_px4_holds_just_inside_where_it_left_the_fence[builtin]",
    "test_flight_cli.py::test_drag_and_wind_identified_in_wind_on_the_autopilot_true_sitl",
    "test_flythrough.py::test_a_fly_through_is_flown_with_one_image_at_each_viewpoint",
    "test_flythrough_auto.py::test_a_fly_through_is_flown_in_auto_with_one_image_per_viewpoint",
    "test_flight_cli.py::test_mission_fly_mode_auto_flies_the_uploaded_mission_and_reports_as_offboard",
    "test_flight_cli.py::test_mission_fly_sitl_json[ardupilot]",
    "test_flight_cli.py::test_mission_fly_sitl_json[px4]",
    "test_flight_cli.py::test_mission_fly_sitl_json_in_wind",
    "test_flight_cli.py::test_sigterm_stops_mission_fly_with_the_vehicle_holding",
    "test_flight_cli.py::test_tracking_targets_over_the_whole_inspection",
    "test_flight_cli.py::test_upload_and_fly_over_tcp_as_to_an_ardupilot_sitl",
    "test_flight_cli.py::test_uploaded_mission_flown_in_auto[ardupilot]",
    "test_flight_cli.py::test_uploaded_mission_flown_in_auto[px4]",
    "test_flight_cli.py::test_yaw_through_the_180_deg_turn_on_ardupilot",
    "test_flight_offboard.py::test_lost_link_stops_the_flight_and_keeps_the_log",
    "test_flight_offboard.py::test_offboard_flight_tracks_the_trajectory[ardupilot]",
    "test_flight_offboard.py::test_the_sitl_waits_for_a_starved_client",
    "test_flight_offboard.py::test_watchdog_stops_the_stream_when_the_source_stalls_px4",
    "test_fuzz.py::test_health_check_calls_a_clock_held_past_its_allowance_a_hang",
    "test_fuzz.py::test_mission_against_a_fuzzing_vehicle_fails_with_one_line[fly]",
    "test_image_recovery.py::test_an_image_lost_in_auto_is_recovered_and_judged_at_its_viewpoint",
    "test_lossy_link.py::test_60_items_verified_through_loss_duplication_and_reordering",
    "test_lossy_link.py::test_link_back_after_loss_leaves_the_vehicle_in_its_failsafe",
    "test_position_feedback.py::test_px4_flavour_tracks_closer_with_position_feedback",
    "test_record.py::test_real_offboard_flight_recorded",
    "test_second_crane.py::test_a_part_of_the_sts_crane_is_flown",
    "test_signing.py::test_mission_upload_and_fly_signed_and_refused_without_the_key",
    "test_sitl_ardupilot_pymavlink.py::test_ardupilot_guided_streams_timeout_land",
    "test_sitl_ardupilot_pymavlink.py::test_ardupilot_mission_start_from_ground[NAV_RETURN_TO_LAUNCH]",
    "test_sitl_px4_mavsdk.py::test_mavsdk_recorded_mission_from_ground_with_rtl",
    "test_sitl_px4_mavsdk.py::test_mavsdk_takeoff_mission_offboard_circle_land",
    "test_sitl_px4_mavsdk.py::test_px4_command_results_as_commander_gives_them",
    "test_sitl_px4_mavsdk.py::test_px4_global_int_offboard_then_rtl",
    "test_sorties.py::test_split_",
    "test_demo_seeds.py::test_the_spread_over_seeds_of_the_demos_flights",
    "test_uncertainty_judging.py::",  # every test judges the module's built-in flight (~20 s) or flies its own
)
REAL_FLAVOURS = {"px4": "px4", "ardupilot": "ardupilot", "arducopter": "ardupilot"}
#: tests that fly the built-in SITL as a prediction and must not share the machine with a real PX4 SIH: its threads
#: are SCHED_FIFO and preempt everything else (in a CI run the built-in ArduCopter beside one ran at 2.0-2.9x in its
#: worst second instead of 5x; the ideal-mode crane flight 3.9-5.3x of 6x in four tries; the SITL's own pacing
#: check 0.80-0.85x of 4x in all three of its seconds, 2026-12-24). In PX4's group they run
#: when no real PX4 does (the fidelity test then flies its own real ArduCopter)
AWAY_FROM_REAL_PX4 = (
    "test_real_tracking.py::test_built_in_sitl_predicts_the_real_autopilot[ardupilot]",
    "test_flight_cli.py::test_tracking_targets_over_the_whole_inspection",
    "test_sitl_endpoint.py::test_speedup_paces_sim_time",
)


def _real_autopilot(item) -> str | None:
    """px4 / ardupilot if ``item`` boots that real autopilot (tests/test_real_*.py, test_fence_flight's ``real``
    target), named in its parameters or its name; else None."""
    module = item.path.name
    params = getattr(getattr(item, "callspec", None), "params", {})
    if not (module.startswith("test_real_") or (module == "test_fence_flight.py" and "real" in item.name)):
        return None
    words = [str(v) for v in params.values()] + item.originalname.split("_")
    for word in words:
        for key, flavour in REAL_FLAVOURS.items():
            if word.startswith(key):
                return flavour
    return None


def _slow_rank(nodeid: str) -> int:
    for rank, prefix in enumerate(SLOW_FIRST):
        if nodeid.startswith("tests/" + prefix):
            return rank
    return len(SLOW_FIRST)


@pytest.hookimpl(tryfirst=True)  # before pytest's -m selection
def pytest_collection_modifyitems(config, items):
    for item in items:
        flavour = _real_autopilot(item)
        if flavour is not None:  # test_fence_flight's real target: its module also flies the built-in
            item.add_marker(pytest.mark.real)
        if any(item.nodeid.startswith("tests/" + prefix) for prefix in SLOW):
            item.add_marker(pytest.mark.slow)
        if any(item.nodeid == "tests/" + nodeid for nodeid in AWAY_FROM_REAL_PX4):
            flavour = "px4"
        if flavour is not None:
            item.add_marker(pytest.mark.xdist_group(f"real-{flavour}"))
    items.sort(key=lambda item: _slow_rank(item.nodeid))  # stable: the same order on every worker
