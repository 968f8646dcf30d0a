"""The messages that report the estimate's uncertainty, as each real autopilot sends them: PX4 ODOMETRY (EKF2's
covariance diagonals) and ESTIMATOR_STATUS (its accuracies), GPS_RAW_INT (the receiver's accuracies: PX4 SIH's
fixed ones, ArduCopter SITL's) and ArduPilot's EKF_STATUS_REPORT (EKF3's innovation test ratios). The PX4 flavour's
EKF2 model reports what the real EKF2 reports in flight (sitl/autopilot/px4/estimate.py ``reported_std_ned``), so
the built-in and the real flights are judged alike; an estimate without error (ideal fidelity) reports none of its
own (ODOMETRY and ESTIMATOR_STATUS zeros), only the receiver's accuracy."""

from __future__ import annotations

import math

from sitl.autopilot.state import AutopilotState

#: GPS_RAW_INT as the real ones send it (recordings, /work/shared/reference): fix type, eph, epv (cm), h_acc,
#: v_acc (mm), vel_acc (mm/s; ArduCopter SITL reports none: 0), satellites
PX4_SIH_GPS = (3, 70, 110, 900, 1780, 400, 10)
AP_SITL_GPS = (6, 121, 200, 300, 300, 0, 10)
#: PX4 ODOMETRY's attitude variances (rad^2; roll, pitch, yaw), as the PX4 SIH recording shows them in flight
PX4_ATTITUDE_VAR = (3e-4, 3e-4, 1e-3)
#: EKF_STATUS_REPORT in flight on ArduCopter SITL: flags, sqrt test ratios of velocity, horizontal position, height,
#: compass (the recording's typical values)
AP_EKF_STATUS = (831, 0.01, 0.005, 0.002, 0.004)


class EstimateReports(AutopilotState):
    """``_msg_odometry``, ``_msg_estimator_status``, ``_msg_gps_raw_int``, ``_msg_ekf_status_report``."""

    def _estimate_std_ned(self) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
        """(position m, velocity m/s) standard deviations per NED axis of this vehicle's estimate; None: no error."""
        est = self.sim.estimator
        if est is not None and hasattr(est, "reported_std_ned"):
            pos, vel = est.reported_std_ned()
            return tuple(pos), tuple(vel)
        n = self.sim.estimate_noise
        if n.pos_std_m > 0.0 or n.vel_std_m_s > 0.0:
            return (n.pos_std_m,) * 3, (n.vel_std_m_s,) * 3
        return None

    def _msg_odometry(self):
        if not self.ekf_ready:
            return None
        s = self._estimate()
        p, v, w = s.pos_ned_m, s.vel_ned_m_s, s.omega_frd_rad_s
        std = self._estimate_std_ned() or ((0.0,) * 3, (0.0,) * 3)
        nan = math.nan
        pose = [nan] * 21
        vel = [nan] * 21
        for k, i in enumerate((0, 6, 11)):  # the upper triangle's diagonal, row-major
            pose[i] = std[0][k] ** 2
            vel[i] = std[1][k] ** 2
        for k, i in enumerate((15, 18, 20)):
            pose[i] = PX4_ATTITUDE_VAR[k]
        return self.mav.odometry_encode(
            self.time_usec,
            1,  # MAV_FRAME_LOCAL_NED, as PX4 sends it
            1,
            float(p[0]),
            float(p[1]),
            float(p[2]),
            [float(c) for c in s.quat_wxyz],
            float(v[0]),
            float(v[1]),
            float(v[2]),
            float(w[0]),
            float(w[1]),
            float(w[2]),
            pose,
            vel,
            0,
            8,  # MAV_ESTIMATOR_TYPE_AUTOPILOT, as PX4 sends it
            0,
        )

    def _msg_estimator_status(self):
        std = self._estimate_std_ned()
        h = math.hypot(std[0][0], std[0][1]) if std else 0.0
        vz = std[0][2] if std else 0.0
        flags = 1023 if self.ekf_ready else 0  # the PX4 SIH recording's flags with a position estimate
        return self.mav.estimator_status_encode(self.time_usec, flags, 0.05, 0.03, 0.03, 0.1, 0.0, math.nan, h, vz)

    def _msg_gps_raw_int(self):
        if not self.ekf_ready:
            return self.mav.gps_raw_int_encode(0, 0, 0, 0, 0, 65535, 65535, 0, 0, 0)
        s = self._estimate()
        p, v = s.pos_ned_m, s.vel_ned_m_s
        lat, lon, alt = self.tangent_plane.ned_to_geodetic(p)
        gs = math.hypot(float(v[0]), float(v[1]))
        cog = int(round(math.degrees(math.atan2(float(v[1]), float(v[0]))) % 360.0 * 100)) % 36000
        alt_mm = int(round(alt * 1000))
        fix, eph, epv, h_acc, v_acc, vel_acc, sats = PX4_SIH_GPS if self.px4 else AP_SITL_GPS
        return self.mav.gps_raw_int_encode(
            self.time_usec,
            fix,
            int(round(lat * 1e7)),
            int(round(lon * 1e7)),
            alt_mm,
            eph,
            epv,
            int(round(gs * 100)),
            cog,
            sats,
            alt_mm,
            h_acc,
            v_acc,
            vel_acc,
            0,
            0,
        )

    def _msg_ekf_status_report(self):
        if not hasattr(self.mav, "ekf_status_report_encode"):
            return None
        flags, vel, pos_h, pos_v, mag = AP_EKF_STATUS
        if not self.ekf_ready:
            flags = 167  # the ArduCopter recording's flags before the EKF has a position
        return self.mav.ekf_status_report_encode(flags, vel, pos_h, pos_v, mag, 0.0)
