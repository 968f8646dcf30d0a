"""ArduCopter's boot as the real SITL goes through it (AP_BOOT_REAL_S, scaled to ``ekf_ready_delay_s``): booting,
the RC mode switch's first reading, the EKF origin, the EKF using GPS (armable). PX4 (SIH) is ready at once."""

from __future__ import annotations

from sitl.autopilot.state import AutopilotState
from sitl.link.statustext import SEV_INFO

# ArduCopter's boot as measured on the real 90700977c5 SITL with a client connected from power-on (time_boot_ms, s;
# docs/sitl.md "ArduCopter boot"): HEARTBEAT system_status MAV_STATE_BOOT and MISSION_COUNT answered NO_SPACE until
# "boot_end", where init_ardupilot() leaves the mode at STABILIZE; the RC mode switch's first reading ("rc_switch",
# RC_Channels::read_mode_switch: FLTMODE6 = 0 STABILIZE from copter.parm for the SITL's RC5) puts it back there
# whatever a GCS set before; the EKF origin (GPS_GLOBAL_ORIGIN, HOME_POSITION) at "origin"; "EKF3 IMU0 is using GPS"
# (armable in GUIDED) at "ready". The built-in SITL keeps the same fractions of its ekf_ready_delay_s.
AP_BOOT_REAL_S = {"boot_end": 2.451, "rc_switch": 2.642, "origin": 19.942, "ready": 41.341}
AP_FLTMODE_ON_RC = "STABILIZE"


class ArduCopterBoot(AutopilotState):
    """The boot phases of `sitl.autopilot.core.Autopilot` (``_ap_boot_done``, ``_ekf_announced``)."""

    @property
    def ekf_ready(self) -> bool:
        return self.px4 or self.t_s >= self.cfg.ekf_ready_delay_s

    def ap_boot_phase_s(self, phase: str) -> float:
        """SIM time of an ArduCopter boot phase (AP_BOOT_REAL_S scaled to ``ekf_ready_delay_s``)."""
        return self.cfg.ekf_ready_delay_s * AP_BOOT_REAL_S[phase] / AP_BOOT_REAL_S["ready"]

    @property
    def booting(self) -> bool:
        """ArduCopter before init_ardupilot() has finished (HEARTBEAT MAV_STATE_BOOT); PX4: never."""
        return not self.px4 and self.t_s < self.ap_boot_phase_s("boot_end")

    @property
    def origin_set(self) -> bool:
        """The EKF origin (and home) exist: PX4 at once (SIH), ArduCopter from its "origin" boot phase."""
        return self.px4 or self.t_s >= self.ap_boot_phase_s("origin")

    def _ap_boot_step(self) -> None:
        """ArduCopter's boot phases (AP_BOOT_REAL_S): each once, when its time has come."""
        now, done = self.t_s, self._ap_boot_done
        if "boot_end" not in done and now >= self.ap_boot_phase_s("boot_end"):
            done.add("boot_end")
            if self.mode != "STABILIZE":  # a mode set while booting does not survive init (real: GUIDED at 0 s)
                self._set_mode("STABILIZE")
            self._statustext("ArduPilot Ready", SEV_INFO)
        if "rc_switch" not in done and now >= self.ap_boot_phase_s("rc_switch"):
            done.add("rc_switch")
            if self.mode != AP_FLTMODE_ON_RC:  # real: GUIDED accepted at 2.451 s, STABILIZE at 2.642 s
                self._event("RC mode switch")
                self._set_mode(AP_FLTMODE_ON_RC)
        if "origin" not in done and self.origin_set:
            done.add("origin")
            self._statustext("EKF3 IMU0 origin set")
            self.send(self._msg_gps_global_origin())
            self.send(self._msg_home_position())

    def _announce_ekf_ready(self) -> None:
        """ArduCopter: "EKF3 IMU0 is using GPS", once, with the origin and home again."""
        if not self._ekf_announced and self.ekf_ready:
            self._ekf_announced = True
            self._statustext("EKF3 IMU0 is using GPS")
            self.send(self._msg_gps_global_origin())
            self.send(self._msg_home_position())
