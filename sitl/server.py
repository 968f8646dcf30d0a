"""SitlServer: the whole SITL (physics + autopilot + MAVLink link) in a background thread.

The loop advances simulated time in fixed chunks of one control period (default 10 ms of SIM time:
read messages -> autopilot.update -> physics steps -> telemetry) and paces itself so that simulated
time runs ``speedup`` times faster than wall time. While it waits it sleeps in ``select`` on the
socket and answers incoming messages at once (with the current sim timestamp), so commands are
acknowledged promptly at any speed-up. ``speedup=math.inf`` runs as fast as the CPU allows.

A client that streams setpoints on the vehicle's clock and falls behind it (a starved process on a loaded machine:
at 5x, 10 ms of its wall time are 50 ms of the vehicle's) is waited for: the clock holds until its next setpoint,
at most ``CLIENT_WAIT_WALL_S`` once per setpoint, so a stream that stopped still meets the vehicle's failsafe.
A real vehicle runs in real time, where the client keeps up; the speed-up is the SITL's, and so is the wait.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

from sitl.autopilot.core import Autopilot, AutopilotConfig
from sitl.autopilot.external_control import ExternalTarget
from sitl.link.endpoint import MavlinkEndpoint
from sitl.vehicle_setup import DEFAULT_HOME, make_simulator

LOOP_BIN_PER_S = 10000.0  # loop-time histogram: 0.1 ms bins ...
LOOP_BINS = 1000  # ... up to 100 ms (the last bin holds everything slower)
#: the longest the clock holds for a late client's next setpoint (wall s; Autopilot.late_client_setpoint): long
#: enough for a client starved by a loaded machine (two CPU burners beside four test workers) to keep OFFBOARD,
#: short enough that a stream that stopped still meets the vehicle's failsafe
CLIENT_WAIT_WALL_S = 3.0


class LoopHistogram:
    """Wall time of each loop iteration (messages in, autopilot, physics, telemetry; not the pacing sleep) in 0.1 ms
    bins, cumulative since start: one list increment per loop, so a soak can watch it without slowing the loop
    (bench/soak.py differences two snapshots for a window's percentiles)."""

    def __init__(self):
        self.counts = [0] * LOOP_BINS

    def snapshot(self) -> list[int]:
        return list(self.counts)

    @staticmethod
    def percentile_ms(counts: list[int], q: float) -> float | None:
        """The ``q`` quantile (0..1) of a histogram (cumulative or a difference of two), in ms (the bin's upper
        edge), None if empty."""
        total = sum(counts)
        if total == 0:
            return None
        rank, run = q * total, 0
        for i, c in enumerate(counts):
            run += c
            if run >= rank and c:
                return (i + 1) * 1000.0 / LOOP_BIN_PER_S
        return LOOP_BINS * 1000.0 / LOOP_BIN_PER_S


class SitlServer:
    """In-process SITL. ``start()`` binds the link and runs the loop in a thread; ``stop()`` joins it.

    ``out``: the link URL (``udp:HOST:PORT`` = PX4 style: send there and answer any peer; ``udpin:``,
    ``tcpin:``). ``speedup``: sim seconds per wall second (``math.inf`` = as fast as possible).
    ``home``: (lat_deg, lon_deg, alt_amsl_m) of the NED origin (default: the config's optional ``home:`` block
    ``{lat_deg, lon_deg, alt_m}``, else 31.2304 N 121.4737 E 10 m as the recordings). ``ekf_ready_delay_s``: ArduPilot
    flavour refuses arming before this SIM time. ``rates_hz`` / ``params`` override the telemetry
    defaults and autopilot parameters. ``control_period_s`` is the autopilot/loop chunk in sim time.
    ``wind_path``: a wind YAML (e.g. configs/wind_5ms.yaml) instead of the vehicle config's wind.
    ``fidelity``: ``"autopilot"`` flies the flavour's autopilot-true model (PX4's or ArduCopter's controller,
    estimator and default vehicle); ``"ideal"`` the paper's geometric controller on configs/quadrotor.yaml.
    ``camera``: the PX4 flavour runs a MAVLink camera component (100, camera protocol v2) on its link, as real PX4
    with ``sitl camera`` on its onboard link (False: bare PX4, no camera). The ArduPilot flavour's camera is its own
    driver, chosen by the ``CAM1_TYPE`` parameter (0, the SITL default: none; pass ``params={"CAM1_TYPE": 1}``).
    ``signing_key``: 32 bytes: MAVLink 2 signing on the link (sitl/link/endpoint.py): everything sent is signed, only
    frames signed with this key (and the flavour's few unsigned exceptions, radio status) reach the autopilot.
    """

    def __init__(
        self,
        config_path: str | Path | None = None,
        autopilot: str = "px4",
        speedup: float = 1.0,
        out: str = "udp:127.0.0.1:14540",
        home: tuple[float, float, float] | None = None,
        *,
        seed: int = 0,
        ekf_ready_delay_s: float = 2.0,
        offboard_min_stream_s: float = 0.0,
        rates_hz: dict[str, float] | None = None,
        params: dict[str, float] | None = None,
        control_period_s: float = 0.01,
        controller_rate_hz: float | None = 250.0,
        bind_port: int = 0,
        truth_log: bool = True,
        wind_path: str | Path | None = None,
        fidelity: str = "autopilot",
        camera: bool = True,
        signing_key: bytes | None = None,
    ):
        if autopilot not in ("px4", "ardupilot"):
            raise ValueError(f"autopilot: '{autopilot}' is not px4 or ardupilot")
        if not (speedup > 0):
            raise ValueError(f"speedup: {speedup} must be > 0")
        if not (0.001 <= control_period_s <= 0.1):
            raise ValueError(f"control_period_s: {control_period_s} must be within 0.001..0.1 s")
        self.fidelity = fidelity
        self.camera = bool(camera)
        self.sim, config_home, self.model = make_simulator(
            config_path, seed, controller_rate_hz, truth_log, wind_path, autopilot, fidelity
        )
        if self.model is not None:  # the parameters the model implies, under the caller's overrides
            params = {**self.model.param_defaults, **(params or {})}
        if home is None:  # argument > config file's home: block > the recordings' home
            home = config_home or DEFAULT_HOME
        home_lla = tuple(float(v) for v in home)  # lat deg, lon deg, alt m AMSL
        if len(home_lla) != 3 or not (-90 <= home_lla[0] <= 90 and -180 <= home_lla[1] <= 180):
            raise ValueError(f"home: {home_lla} is not (lat -90..90, lon -180..180, alt)")
        self.flavour = autopilot
        self.speedup = float(speedup)
        self.out = out
        self.home = home_lla
        self.bind_port = bind_port
        self._signing_key = signing_key
        self.ap_config = AutopilotConfig(
            flavour=autopilot,
            home_lat_deg=home_lla[0],
            home_lon_deg=home_lla[1],
            home_alt_m=home_lla[2],
            ekf_ready_delay_s=ekf_ready_delay_s,
            offboard_min_stream_s=offboard_min_stream_s,
            rates_hz=rates_hz,
            params=params,
        )
        self._steps_per_chunk = max(1, int(round(control_period_s / self.sim.dt_s)))
        self.control_period_s = self._steps_per_chunk * self.sim.dt_s
        self.endpoint: MavlinkEndpoint | None = None
        self.autopilot: Autopilot | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._ready = threading.Event()
        self.error: BaseException | None = None
        self.wall_started_s: float | None = None
        self.wall_elapsed_s = 0.0
        self.sim_elapsed_s = 0.0
        self.lag_resets = 0
        self.client_waits = 0  # times the clock held for a late client (_wait_for_late_client)
        self._waited_for: ExternalTarget | None = None  # the late setpoint the clock last held for
        self.loop_hist = LoopHistogram()

    # ------------------------------------------------------------------------------------------ lifecycle
    def start(self) -> SitlServer:
        if self._thread is not None:
            return self
        self.endpoint = MavlinkEndpoint(self.out, self.flavour, bind_port=self.bind_port, signing_key=self._signing_key)
        self.autopilot = Autopilot(self.sim, self.ap_config, self.endpoint.send, self.endpoint.mav)
        if self.camera and self.flavour == "px4":
            from sitl.tools.onboard_camera import OnboardCamera

            camera = OnboardCamera(self.endpoint.dialect, self.endpoint.send_bytes, system_id=self.ap_config.system_id)
            if self.endpoint.signing is not None:  # the camera component signs as the autopilot does
                from mavshared.signing import install

                install(camera.conn.mav, self.endpoint.signing)
            self.autopilot.attach_camera(camera)
        bind = getattr(self.sim.controller, "bind_params", None)
        if bind is not None:
            bind(self.autopilot.params)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"sitl-{self.flavour}", daemon=True)
        self._thread.start()
        return self

    def wait_ready(self, timeout_s: float = 10.0) -> bool:
        """Block until the loop is running (link bound, first telemetry out)."""
        ok = self._ready.wait(timeout_s)
        if self.error is not None:
            raise RuntimeError(f"SITL loop failed: {self.error!r}") from self.error
        return ok

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None
        if self.endpoint is not None:
            self.endpoint.close()

    def __enter__(self) -> SitlServer:
        self.start()
        self.wait_ready()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # ------------------------------------------------------------------------------------------ info
    @property
    def sim_time_s(self) -> float:
        """The simulated clock (what every MAVLink timestamp is based on)."""
        return float(self.sim.t_s)

    @property
    def local_address(self) -> tuple[str, int]:
        return self.endpoint.local_address if self.endpoint is not None else ("", 0)

    @property
    def truth_log(self):
        """The simulator's TruthLog (``as_arrays()`` for the recorder)."""
        return self.sim.truth_log

    @property
    def rtf(self) -> float:
        """Measured real-time factor so far: sim seconds / wall seconds."""
        return self.sim_elapsed_s / self.wall_elapsed_s if self.wall_elapsed_s > 0 else 0.0

    # ------------------------------------------------------------------------------------------ loop
    def _pump(self) -> None:
        assert self.endpoint is not None and self.autopilot is not None  # start() makes both before the loop
        for msg in self.endpoint.poll():
            self.autopilot.handle(msg)

    def _wait_for_late_client(self) -> bool:
        """Hold the clock while the client streaming on it is late, until its next setpoint (at most
        CLIENT_WAIT_WALL_S, once per setpoint: then the stream is taken as stopped). True if it held."""
        ap, ep = self.autopilot, self.endpoint
        assert ap is not None and ep is not None  # start() makes both before the loop
        late = ap.late_client_setpoint()
        if late is None or late is self._waited_for:
            return False
        self._waited_for = late
        self.client_waits += 1
        t_end = time.perf_counter() + CLIENT_WAIT_WALL_S
        while ap.late_client_setpoint() is late and not self._stop.is_set():
            left = t_end - time.perf_counter()
            if left <= 0.0:
                break
            if ep.wait_readable(left):
                self._pump()
        return True

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # surfaced by wait_ready() / the error attribute
            self.error = exc
            self._ready.set()

    def _loop(self) -> None:
        ap, sim, ep = self.autopilot, self.sim, self.endpoint
        assert ap is not None and ep is not None  # start() makes both before the loop
        n, dt = self._steps_per_chunk, self.control_period_s
        k = self.speedup
        paced = math.isfinite(k)
        wall0 = time.perf_counter()
        sim0 = sim.t_s
        self.wall_started_s = wall0
        t_start_sim = sim.t_s
        ap.send_telemetry()
        self._ready.set()
        hist = self.loop_hist.counts
        while not self._stop.is_set():
            if paced and self._wait_for_late_client():
                wall0, sim0 = time.perf_counter(), sim.t_s  # the clock held: no burst to catch up
            t_loop = time.perf_counter()
            self._pump()
            sp = ap.update(dt)
            sim.step(sp, n)
            ap.send_telemetry()
            now = time.perf_counter()
            hist[min(int((now - t_loop) * LOOP_BIN_PER_S), LOOP_BINS - 1)] += 1
            self.wall_elapsed_s = now - wall0 if not paced else now - self.wall_started_s
            self.sim_elapsed_s = sim.t_s - t_start_sim
            if not paced:
                continue
            target = wall0 + (sim.t_s - sim0) / k
            delay = target - now
            if delay < -0.25:  # more than 250 ms behind: re-anchor instead of bursting to catch up
                wall0, sim0 = now, sim.t_s
                self.lag_resets += 1
                continue
            while delay > 0 and not self._stop.is_set():
                if ep.wait_readable(delay):
                    self._pump()
                delay = target - time.perf_counter()
