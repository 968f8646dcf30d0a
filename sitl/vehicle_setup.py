"""The vehicle a SitlServer runs, built from its options: the quadrotor.yaml, the home, the fidelity (the ideal
flavour's simulator or an autopilot-true model), wind."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

DEFAULT_HOME = (31.2304, 121.4737, 10.0)  # as both reference recordings
#: "autopilot": the flavour's autopilot-true model; "ideal": the paper's controller
FIDELITIES = ("autopilot", "ideal")


def parse_home_block(block, source: str) -> tuple[float, float, float]:
    """``home: {lat_deg, lon_deg, alt_m}`` from the vehicle YAML (the SITL's own key, taken out before the vehicle
    config's strict schema, sitl/vehicle/config.py, reads the file)."""
    if not isinstance(block, dict) or set(block) - {"lat_deg", "lon_deg", "alt_m"}:
        raise ValueError(f"{source}: home: expected a mapping with lat_deg, lon_deg, alt_m")
    try:
        lat, lon, alt = (float(block.get(k, d)) for k, d in zip(("lat_deg", "lon_deg", "alt_m"), DEFAULT_HOME))
    except (TypeError, ValueError):
        raise ValueError(f"{source}: home: lat_deg, lon_deg and alt_m must be numbers") from None
    if not (-90.0 <= lat <= 90.0):
        raise ValueError(f"{source}: home.lat_deg: {lat} outside -90..90")
    if not (-180.0 <= lon <= 180.0):
        raise ValueError(f"{source}: home.lon_deg: {lon} outside -180..180")
    if not math.isfinite(alt):
        raise ValueError(f"{source}: home.alt_m: {alt} is not finite")
    return lat, lon, alt


def read_vehicle_yaml(path: Path):
    """(VehicleConfig, home or None) of a vehicle YAML; its optional ``home:`` block is taken out first."""
    import yaml

    from sitl.vehicle.config import parse_vehicle_config

    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ValueError(f"{path}: cannot read config ({exc.strerror or exc})") from None
    except yaml.YAMLError:
        raise ValueError(f"{path}: not valid YAML") from None
    home = None
    if isinstance(data, dict) and "home" in data:
        data = dict(data)
        home = parse_home_block(data.pop("home"), str(path))
    return parse_vehicle_config(data, str(path)), home


def flavour_model(flavour: str, vehicle, seed: int):
    """The flavour's autopilot-true model (sitl/autopilot/px4/model.py, sitl/autopilot/ardupilot/model.py) for ``vehicle``
    (QuadrotorParams, None = the flavour's own default vehicle)."""
    if flavour == "px4":
        from sitl.autopilot.px4.model import autopilot_model
    else:
        from sitl.autopilot.ardupilot.model import autopilot_model
    return autopilot_model(vehicle, seed=seed)


def make_simulator(
    config_path: str | Path | None,
    seed: int,
    controller_rate_hz: float | None,
    truth_log: bool,
    wind_path: str | Path | None = None,
    flavour: str = "px4",
    fidelity: str = "autopilot",
):
    """(Simulator, home or None, AutopilotModel or None).

    ``fidelity="autopilot"``: the flavour's autopilot-true model; its vehicle is the flavour's default unless
    ``config_path`` names a vehicle YAML, whose vehicle constants (not its controller section) are then flown by
    the autopilot's controller. ``"ideal"``: configs/quadrotor.yaml (or ``config_path``) with the paper's geometric
    controller. An optional top-level ``home:`` block in the YAML sets the home position; ``wind_path`` (a wind
    YAML such as configs/wind_5ms.yaml) replaces its wind."""
    from sitl.vehicle.simulator import Simulator, TruthLog

    if fidelity not in FIDELITIES:
        raise ValueError(f"fidelity: '{fidelity}' is not one of {', '.join(FIDELITIES)}")
    if fidelity == "autopilot":
        return make_autopilot_simulator(config_path, seed, truth_log, wind_path, flavour)

    from sitl.vehicle.config import DEFAULT_CONFIG_PATH

    log = TruthLog(every_n_steps=5) if truth_log else None
    path = Path(config_path) if config_path is not None else DEFAULT_CONFIG_PATH
    if config_path is not None or path.exists():
        cfg, home = read_vehicle_yaml(path)
        if wind_path is not None:
            from sitl.vehicle.config import load_wind

            cfg.wind = load_wind(wind_path)
        kw: dict[str, Any] = dict(seed=seed, truth_log=log)
        if cfg.controller_rate_hz is None and controller_rate_hz is not None:
            kw["controller_rate_hz"] = controller_rate_hz
        return cfg.make_simulator(**kw), home, None
    from sitl.vehicle.config import load_wind
    from sitl.vehicle.dynamics import QuadrotorParams

    wind = None if wind_path is None else load_wind(wind_path)
    return (
        Simulator(QuadrotorParams(), wind, seed=seed, controller_rate_hz=controller_rate_hz, truth_log=log),
        None,
        None,
    )


def make_autopilot_simulator(config_path, seed: int, truth_log: bool, wind_path, flavour: str):
    from sitl.vehicle.config import load_wind
    from sitl.vehicle.simulator import Simulator, TruthLog

    vehicle, wind, home = None, None, None
    if config_path is not None:
        cfg, home = read_vehicle_yaml(Path(config_path))
        vehicle, wind = cfg.params, cfg.wind
    if wind_path is not None:
        wind = load_wind(wind_path)
    model = flavour_model(flavour, vehicle, seed)
    sim = Simulator(
        model.params,
        wind,
        rate_hz=model.rate_hz,
        seed=seed,
        controller_rate_hz=model.controller_rate_hz,
        truth_log=TruthLog(every_n_steps=5) if truth_log else None,
        controller=model.controller,
        estimator=model.estimator,
    )
    return sim, home, model
