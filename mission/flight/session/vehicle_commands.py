"""Commanding the autopilot within a session: COMMAND_LONG and its ACK, the telemetry streams requested, a mode set
and confirmed from the HEARTBEAT, arming in one mode (retried while not ready, reason shown), parameters, home,
images asked for again. A mixin of VehicleSession (mission/flight/session/session.py): every wait keeps the stream going."""

from __future__ import annotations

from mavshared.errors import MissionError
from mission.flight.session.autopilot_modes import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    RESULT_NAMES,
    mode_command_params,
)
from mission.flight.session.link import mavlink
from mission.flight.session.session_base import SessionBase
from mission.flight.session.telemetry import LinkLost
from mission.flight.stream.setpoint_stream import StreamStalled

#: telemetry we need, message id -> rate Hz (ArduPilot streams nothing unless asked; PX4 accepts the same requests).
STREAM_RATES_HZ = {32: 50.0, 30: 50.0, 33: 10.0, 242: 1.0, 1: 2.0, 42: 2.0, 245: 2.0, 2: 1.0}
_REQUIRED_STREAMS = (32, 30)  # LOCAL_POSITION_NED, ATTITUDE: no flight without them
#: the estimate's uncertainty, per flavour (the report judges speed and proximity with it: report/uncertainty.py):
#: PX4 ODOMETRY (331, its covariances; 30 Hz by default on the onboard link, fewer are enough), ESTIMATOR_STATUS
#: (230) and GPS_RAW_INT (24); ArduPilot GPS_RAW_INT and EKF_STATUS_REPORT (193; it sends no ODOMETRY unasked)
UNCERTAINTY_STREAMS_HZ = {"px4": {331: 5.0, 230: 1.0, 24: 2.0}, "ardupilot": {24: 2.0, 193: 2.0}}
#: a mission in AUTO also: the autopilot's own setpoint, POSITION_TARGET_LOCAL_NED (85): the path it plans between
#: the items, which the AUTO report measures apart from the vehicle's tracking of it (telemetry.py ``tgt``)
MISSION_STREAMS_HZ = {85: 10.0}


class ModeRefused(MissionError):
    """DO_SET_MODE answered with something else than ACCEPTED (``result``: MAV_RESULT)."""

    def __init__(self, message: str, result: int):
        super().__init__(message)
        self.result = result


class VehicleCommands(SessionBase):
    """VehicleSession's commands to the autopilot (uses the session's link, log, state, clock and wait)."""

    def send_command(
        self, command: int, *params: float, confirmation: int = 0, target_component: int | None = None
    ) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        tc = self.link.target_component if target_component is None else target_component
        self.link.send(self.link.mav.command_long_encode(self.link.target_system, tc, command, confirmation, *p))

    def command(self, command: int, *params: float, timeout_s: float = 1.5, retries: int = 3) -> int:
        """COMMAND_LONG and its COMMAND_ACK result (re-sent with an incremented confirmation on silence)."""
        for attempt in range(retries + 1):
            n0 = len(self._acks)
            self.send_command(command, *params, confirmation=attempt)

            def acked():
                for c, r, _ in self._acks[n0:]:
                    if c == command and r != 5:  # 5 IN_PROGRESS: wait for the final one
                        return (r,)
                return None

            try:
                return self.wait(acked, timeout_s, f"COMMAND_ACK of command {command}")[0]
            except (StreamStalled, LinkLost):  # not a lost ACK: retrying cannot help
                raise
            except MissionError:
                continue
        raise MissionError(f"no COMMAND_ACK for command {command} after {retries + 1} attempts")

    def request_streams(self, rates_hz: dict[int, float] | None = None) -> None:
        """SET_MESSAGE_INTERVAL for every message the flight needs (default: ``STREAM_RATES_HZ`` and the flavour's
        ``UNCERTAINTY_STREAMS_HZ``); the ACKs are checked (the required ones must pass)."""
        if rates_hz is None:
            rates_hz = {**STREAM_RATES_HZ, **UNCERTAINTY_STREAMS_HZ.get(self.flavour, {})}
        for msg_id, hz in rates_hz.items():
            result = self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), 1e6 / hz)
            if result != MAV_RESULT_ACCEPTED:
                if msg_id in _REQUIRED_STREAMS:
                    raise MissionError(
                        f"the autopilot refused to stream message {msg_id} at {hz:g} Hz "
                        f"(SET_MESSAGE_INTERVAL {RESULT_NAMES.get(result, result)})"
                    )
                self.log.record("event", self._t(), text=f"stream {msg_id} refused ({result})")

    def set_mode(self, name: str, timeout_s: float = 4.0, attempts: int = 3) -> None:
        """DO_SET_MODE, then the HEARTBEAT must show ``name`` (ArduPilot reset a mode set right after boot)."""
        for _ in range(attempts):
            p = mode_command_params(self.flavour, name, self.state.armed)
            n_text = self._n_text
            result = self.command(mavlink.MAV_CMD_DO_SET_MODE, *p)
            if result != MAV_RESULT_ACCEPTED:
                self.wait_for_s(0.05)  # the reason (STATUSTEXT) may follow the ACK
                why = self.state.last_text if self._n_text > n_text else ""
                raise ModeRefused(
                    f"mode {name} refused by the autopilot ({RESULT_NAMES.get(result, result)})"
                    + (f": {why}" if why else ""),
                    result,
                )
            try:
                self.wait(lambda: self.state.mode == name, timeout_s, f"HEARTBEAT in mode {name}")
                self.log.record("event", self._t(), text=f"mode {name} confirmed")
                return
            except (StreamStalled, LinkLost):  # not a lost ACK: retrying cannot help
                raise
            except MissionError:
                continue
        raise MissionError(f"mode {name}: accepted but the HEARTBEAT still shows {self.state.mode}")

    def arm_in(self, mode: str, timeout_s: float = 180.0) -> None:
        """Arm in ``mode`` and in no other: the mode is set (and confirmed from the HEARTBEAT) before every attempt,
        and confirmed again once armed; armed in another mode (ArduCopter's RC mode switch is read once after boot
        and can put it back in STABILIZE between our GUIDED and our arming), it is disarmed at once and we start over.
        Refusals while the autopilot is not ready (result 1 or 4, for the mode or for arming) are retried once per
        second of autopilot time with its reason shown, until ``timeout_s``."""
        t_start = self.clock.now()
        shown = ""
        while True:
            now = self.clock.now()
            if t_start is not None and now is not None and now - t_start > timeout_s:
                raise MissionError(
                    f"not armed in {mode} after {timeout_s:g} s of autopilot time: "
                    f"{shown or self.state.last_text or 'no reason given'}"
                )
            reason = None
            if self.state.mode != mode:
                try:
                    self.set_mode(mode)
                except ModeRefused as exc:
                    if exc.result not in (MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_FAILED):
                        raise
                    reason = str(exc)
            if reason is None:
                result = self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
                if result == MAV_RESULT_ACCEPTED:
                    self.wait(lambda: self.state.armed, 3.0, "HEARTBEAT armed")
                    # the HEARTBEATs after arming say in which mode it armed: give the RC switch time to show
                    self.wait_for_s(0.3)
                    if self.state.armed and self.state.mode == mode:
                        self.log.record("event", self._t(), text=f"armed in {mode}")
                        return
                    if self.state.armed:
                        what = f"armed in {self.state.mode} instead of {mode}: disarmed at once"
                        self.status(what)
                        self.log.record("event", self._t(), text=what)
                        self.disarm_on_ground()
                    continue
                if result not in (MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_FAILED):
                    raise MissionError(
                        f"arming refused ({RESULT_NAMES.get(result, result)}): "
                        f"{self.state.last_text or 'no reason given'}"
                    )
                reason = self.state.last_text or RESULT_NAMES.get(result, str(result))
            if reason != shown:
                self.status(f"waiting for the autopilot to be ready to arm in {mode}: {reason}")
                shown = reason
            self.wait_for_s(1.0)

    def camera_image_count(self, timeout_s: float = 1.0) -> int | None:
        """How many images the vehicle's MAVLink camera has taken (CAMERA_CAPTURE_STATUS.image_count, asked for
        with MAV_CMD_REQUEST_MESSAGE 262); None without a camera component or without its answer in ``timeout_s``
        of autopilot time."""
        if self.camera_component is None:
            return None
        n0 = self.state.camera_status_received
        self.send_command(mavlink.MAV_CMD_REQUEST_MESSAGE, 262.0, target_component=self.camera_component)
        try:
            self.wait(lambda: self.state.camera_status_received > n0, timeout_s, "CAMERA_CAPTURE_STATUS")
        except (StreamStalled, LinkLost):
            raise
        except MissionError:
            return None
        return self.state.camera_image_count

    def note_first_image(self) -> None:
        """Before a flight's first capture: the index its first image will have (the camera's image count now),
        so that recover_images knows the flight's images even when the first one's record is lost."""
        self._first_image_index = self.camera_image_count()
        self.log.record(
            "meta", self._t(), camera_component=self.camera_component, first_image_index=self._first_image_index
        )

    def recover_images(self, expected: int, timeout_s: float = 2.0, attempts: int = 3) -> int:
        """Ask a MAVLink camera again for the images it took that never reached us (a datagram lost on a radio or a
        busy host): the camera protocol numbers images (image_index from 0, the next one is image_count) and answers
        MAV_CMD_REQUEST_MESSAGE (CAMERA_IMAGE_CAPTURED, param2 = index) with the image's record. The flight's images
        are the indices from the camera's count before its first capture (note_first_image) to its count now; where
        the camera does not say, from the lowest index seen up to ``expected`` of them. Each is asked for up to
        ``attempts`` times, ``timeout_s`` of autopilot time apart (the request or its answer can be lost as the
        record was; one try of 1 s lost the answer on a loaded machine, real PX4 at speed 5). Returns how many came
        back (their records are timed when they were taken: TelemetryReceiver._image_time)."""
        if self.camera_component is None or self.state.image_captured >= expected:
            return 0
        if self.state.camera_feedback and not self.state.image_captured:
            return 0  # the autopilot's own camera driver took them (CAMERA_FEEDBACK), not the MAVLink camera
        seen = sorted(i for c, i in self._images_seen if c == self.camera_component)
        first = self._first_image_index
        end = self.camera_image_count()
        if first is None or end is None:
            first = seen[0] if seen else 0
            end = first + expected
        missing = [i for i in range(first, end) if i not in seen]
        before = self.state.image_captured
        for index in missing:
            self._images_asked.add((self.camera_component, index))
            for attempt in range(attempts):
                self.log.record("event", self._t(), text="image re-requested", index=index, attempt=attempt + 1)
                self.send_command(
                    mavlink.MAV_CMD_REQUEST_MESSAGE, 263.0, float(index), target_component=self.camera_component
                )
                try:
                    self.wait(
                        lambda: (self.camera_component, index) in self._images_seen, timeout_s, f"image {index} again"
                    )
                    break
                except (StreamStalled, LinkLost):
                    raise
                except MissionError:  # not (yet): ask again; in the end the report says which viewpoint lacks one
                    pass
        return self.state.image_captured - before

    def require_mode(self, mode: str, before: str) -> None:
        """Raise (after disarming, if armed on the ground) unless the HEARTBEAT shows ``mode`` and armed."""
        if self.state.mode == mode and self.state.armed:
            return
        what = (
            f"before {before}: the autopilot is in {self.state.mode} "
            f"({'armed' if self.state.armed else 'disarmed'}), not armed in {mode}"
        )
        if self.state.armed:
            self.disarm_on_ground()
        raise MissionError(what + (f": {self.state.last_text}" if self.state.last_text else ""))

    def disarm(self) -> int:
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)

    def read_params(self, names, timeout_s: float = 10.0) -> dict[str, float]:
        """PARAM_REQUEST_READ by name (param_index -1) for each of ``names``, re-requested every 1 s of autopilot
        time until all have answered or ``timeout_s`` passed; returns the ones that answered. Read through the
        session's own poll loop, so a running setpoint stream never pauses."""
        want = [str(n) for n in names]
        for n in want:
            self.params.pop(n, None)
        t_end = None
        t_next: list[float | None] = [None]

        def done() -> bool:
            nonlocal t_end
            now = self.clock.now() or 0.0
            if t_end is None:
                t_end = now + timeout_s
            missing = [n for n in want if n not in self.params]
            if not missing or now >= t_end:
                return True
            if t_next[0] is None or now >= t_next[0]:
                for n in missing:
                    self.link.send(
                        self.link.mav.param_request_read_encode(
                            self.link.target_system, self.link.target_component, n.encode(), -1
                        )
                    )
                t_next[0] = now + 1.0
            return False

        self.wait(done, timeout_s + 2.0, "PARAM_VALUE answers")
        got = {n: self.params[n] for n in want if n in self.params}
        self.log.record("meta", self._t(), params=got)
        return got

    def disarm_on_ground(self) -> None:
        """Disarm a vehicle that has not taken off, and wait for the HEARTBEAT to show it (best effort, logged)."""
        result = self.disarm()
        try:
            self.wait(lambda: not self.state.armed, 3.0, "HEARTBEAT disarmed")
            self.log.record("event", self._t(), text="disarmed on the ground")
        except MissionError as exc:
            self.log.record("event", self._t(), text=f"disarm failed ({RESULT_NAMES.get(result, result)}): {exc}")

    def on_ground(self) -> bool:
        """EXTENDED_SYS_STATE says landed (MAV_LANDED_STATE_ON_GROUND)."""
        return self.state.landed_state == 1

    def read_home(self, timeout_s: float = 60.0) -> dict:
        """HOME_POSITION (requested with MAV_CMD_REQUEST_MESSAGE once per second of autopilot time, newest copy):
        a vehicle that just booted sets its home only once its position estimate is good."""
        self.state.home = None
        t_start = self.clock.now()
        while True:
            self.send_command(mavlink.MAV_CMD_REQUEST_MESSAGE, 242.0)
            try:
                home = self.wait(lambda: self.state.home, 1.0, "HOME_POSITION")
            except (StreamStalled, LinkLost):
                raise
            except MissionError:
                now = self.clock.now()
                if t_start is None or now is None or now - t_start < timeout_s:
                    if t_start is None:
                        t_start = now
                    continue
                raise MissionError(
                    f"no HOME_POSITION after {timeout_s:g} s of autopilot time (no position estimate "
                    f"yet?){': ' + self.state.last_text if self.state.last_text else ''}"
                ) from None
            self.log.record("meta", self._t(), home=home)
            return home
