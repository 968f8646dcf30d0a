"""What a flight prints as it goes and when it is done: the progress line (segment, distance flown, time left) and the
tracking table."""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from mission.flight.report.violations import judging_summary


class FlightProgress:
    """tqdm bar over the trajectory: segment (next viewpoint), distance flown, time left (simulated and wall)."""

    def __init__(self, plan, enabled: bool):
        self.plan = plan
        self.bar = None
        self.last_pos: np.ndarray | None = None
        self.dist_m = 0.0
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(
                total=round(plan.after.duration_s, 1),
                unit="s",
                file=sys.stderr,
                leave=False,
                disable=None,
                bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s {postfix}",
            )
        self.t_wall0 = time.perf_counter()
        self.tau0 = None

    def __call__(self, info: dict) -> None:
        if self.bar is None:
            return
        tau, dur = info["tau_s"], info["duration_s"]
        pos = info.get("pos_ned_m")
        if pos is not None and tau >= 0:
            if self.last_pos is not None:
                self.dist_m += float(np.linalg.norm(np.asarray(pos) - self.last_pos))
            self.last_pos = np.asarray(pos, dtype=float)
        if tau < 0:
            seg = "take-off"
        else:
            times = np.asarray(self.plan.viewpoint_times_s)
            k = int(np.searchsorted(times, tau, side="right"))
            hold = self.plan.hold_s
            if k > 0 and tau < times[k - 1] + hold:
                seg = f"capture {self.plan.viewpoints[k - 1].name} ({k}/{len(times)})"
            elif k < len(times):
                seg = f"-> {self.plan.viewpoints[k].name} ({k + 1}/{len(times)})"
            else:
                seg = "-> take-off point"
        if self.tau0 is None and tau >= 0:
            self.tau0, self.t_wall0 = tau, time.perf_counter()
        left = max(0.0, dur - max(tau, 0.0))
        self.bar.n = round(min(max(tau, 0.0), dur), 1)
        self.bar.set_postfix_str(f"{seg}, flown {self.dist_m:.0f} m, {left:.0f} s left", refresh=False)
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def length_decimals(report) -> int:
    """Decimals a length of ``report`` (from the vehicle's estimate) is printed with: the decade of the estimate's own
    sigma (0.22 m -> 1: 0.1 m), which the flight does not determine better; 3 (mm) without one (an estimate that
    reports no uncertainty, the ideal SITL's)."""
    sigma = (report.judging.get("proximity") or {}).get("sigma_m")
    if not sigma or not math.isfinite(sigma) or sigma <= 0.0:
        return 3
    return max(0, -math.floor(math.log10(sigma)))


def format_tracking(report) -> str:
    """The flight report as text: tracking (raw / time-shifted), A* deviation, length, per-viewpoint table. Lengths
    from the estimate to its sigma's decade (``length_decimals``, said in the last line), the AUTO inspection to the
    second (MISSION_CURRENT at 2 Hz bounds it), d_work as planned."""
    n = length_decimals(report)
    m = f"{{:.{n}f}}"
    lines = []
    tr, ts = report.tracking, report.tracking_shifted
    if tr is not None:
        lines.append(f"{'Tracking error (ENU)':32}{'raw':>12}{'shift removed':>15}")
        for key, label, fmt in (
            ("max_x_m", "max |x| (east)/m", m),
            ("max_y_m", "max |y| (north)/m", m),
            ("max_z_m", "max |z| (up)/m", m),
            ("max_error_m", "max Euclidean/m", m),
            ("rms_error_m", "RMS Euclidean/m", m),
            ("max_yaw_error_rad", "max |yaw|/rad", "{:.1e}"),
            ("time_shift_s", "time shift/s", "{:+.2f}"),
        ):
            lines.append(f"{label:32}{fmt.format(getattr(tr, key)):>12}{fmt.format(getattr(ts, key)):>15}")
        lines.append(
            f"{'A* path deviation mean/max/m':32}{m.format(report.astar_deviation_mean_m):>12}"
            f"{m.format(report.astar_deviation_max_m):>15}"
        )
    planned = f" (planned {report.planned_length_m:.1f} m)" if report.planned_length_m is not None else ""
    closest = (
        "" if report.closest_to_crane_m is None else f", closest to the crane {m.format(report.closest_to_crane_m)} m"
    )
    lines.append(
        f"flown length {report.flown_length_m:.{n}f} m{planned}, images captured {report.images_captured}{closest}"
    )
    if report.inspection_s is not None:  # AUTO
        dev = (
            ""
            if report.line_deviation_max_m is None
            else f", off the mission's lines max {m.format(report.line_deviation_max_m)} m, RMS "
            f"{m.format(report.line_deviation_rms_m)} m"
        )
        if report.setpoint_line_deviation_max_m is not None:  # the firmware's own path, and the track from it
            dev += (
                f" (the autopilot's own setpoint: max {m.format(report.setpoint_line_deviation_max_m)} m, RMS "
                f"{m.format(report.setpoint_line_deviation_rms_m)} m; the track from it: max "
                f"{m.format(report.off_setpoint_max_m)} m, RMS {m.format(report.off_setpoint_rms_m)} m)"
            )
        lines.append(f"inspection {report.inspection_s:.0f} s{dev}")
    lines.append(
        f"{'viewpoint':10}{'reached':>9}{'closest/m':>11}{'d at capture/m':>16}{'d_work/m':>10}{'error':>8}  source"
    )
    for v in report.viewpoints:
        wd = "-" if v.working_distance_m is None else m.format(v.working_distance_m)
        err = "-" if v.working_distance_m is None else f"{round(100 * (v.working_distance_m / v.d_work_m - 1)):+d}%"
        lines.append(
            f"{v.name:10}{'yes' if v.reached else 'NO':>9}{m.format(v.min_distance_m):>11}{wd:>16}"
            f"{v.d_work_m:>10.3f}{err:>8}  {v.capture_source}"
        )
    lines += [f"VIOLATION: {v}" for v in report.violations] or ["violations: none"]
    if report.judging:
        lines.append(f"judged with the estimate's uncertainty: {judging_summary(report.judging)}")
    if n < 3:
        lines.append(
            f"lengths to {10.0**-n:g} m, the decade of the estimate's sigma (the flight does not determine them "
            "better; --json keeps them to 0.1 mm)"
        )
    return "\n".join(lines)
