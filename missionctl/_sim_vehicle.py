"""A loopback autopilot with a simulated flight, behind a fault relay when asked (``sim``).

Part of `missionctl.pipeline`; see there.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import planner
from mavlink_bridge.errors import (
    BridgeValueError,
    LinkError,
)
from mavlink_bridge.loopback.flight import FlightParams, FlightSimulator
from mavlink_bridge.signing import load_key
from missionctl._plan_files import load_scenario_map
from missions import (
    HomePosition,
)
from missions.firmware import PARAM_REAL32, PX4, profile_of
from missions.scenario import (
    Scenario,
    is_site_map,
    load_scenario,
    resolve_scenario,
)

if TYPE_CHECKING:
    from mavlink_bridge.loopback.relay import FaultyRelay

# ---------------------------------------------------------------------------------------------
# The simulated vehicle


@dataclass(frozen=True, kw_only=True)
class SimulatorOptions:
    """What ``missionctl sim`` runs (see the CLI help for each field).

    The link fields (`profile`, the faults, `seed`, `signing_key`, `capacity`) left None
    come from the ``link`` section of the scenario given as `scenario_or_map`, else from the
    defaults (px4, no faults, seed 0, unsigned, the profile's capacity).
    """

    listen: str = "127.0.0.1:14550"
    profile: str | None = None
    loss: float | None = None
    dup: float | None = None
    reorder: float | None = None
    corrupt: float | None = None
    latency_ms: float | None = None
    seed: int | None = None
    signing_key: str | bytes | None = None
    capacity: int | None = None
    scenario_or_map: str | None = None
    time_scale: float = 1.0
    cruise_speed_m_s: float = 5.0
    max_accel_m_s2: float = 3.0

    def resolved(self, scenario: Scenario | None) -> SimulatorOptions:
        """These options with every None filled from `scenario` (if any) or the default."""
        from_file = scenario if scenario is not None and scenario.source is not None else None
        link = from_file.link if from_file is not None else None
        values: dict[str, Any] = {}
        for name, default in (("loss", 0.0), ("dup", 0.0), ("reorder", 0.0), ("corrupt", 0.0),
                              ("latency_ms", 0.0), ("seed", 0), ("signing_key", None),
                              ("capacity", None)):
            mine = getattr(self, name)
            values[name] = mine if mine is not None else (
                getattr(link, name) if link is not None else default
            )
        profile = self.profile or (from_file.profile if from_file is not None else PX4.name)
        return replace(self, profile=profile, **values)

    @property
    def has_faults(self) -> bool:
        return any(v for v in (self.loss, self.dup, self.reorder, self.corrupt,
                               self.latency_ms))


def split_listen(listen: str) -> tuple[str, int]:
    """``"HOST:PORT"`` -> ``(host, port)``; port 0 means any free port.

    Raises
    ------
    BridgeValueError
        Not HOST:PORT with a port in 0..65535.
    """
    host, sep, port = listen.rpartition(":")
    if not sep or not host:
        raise BridgeValueError(f"listen address must be HOST:PORT, got {listen!r}")
    try:
        number = int(port)
    except ValueError:
        raise BridgeValueError(f"listen port must be a number, got {port!r}") from None
    if not 0 <= number <= 65535:
        raise BridgeValueError(f"listen port {number} is outside 0..65535")
    return host, number


# Where the simulated vehicle stands when nothing places it: PX4 SITL's own default home
# (Zurich). A vehicle, not a mission: missions always need an origin (see require_origin).
SIM_DEFAULT_HOME = HomePosition(lat_deg=47.397742, lon_deg=8.545594, alt_amsl_m=0.0)


def _sim_home(scenario_or_map: str | None) -> tuple[HomePosition, Scenario | None]:
    """Home for the simulated vehicle: a scenario's start cell, or a map's centre cell (a map
    without an origin is placed with its south-west corner at `SIM_DEFAULT_HOME`)."""
    if scenario_or_map is None:
        return SIM_DEFAULT_HOME, None
    path = Path(scenario_or_map)
    if path.suffix.lower() in (".yaml", ".yml") and not _looks_like_ros_map(path):
        scenario = load_scenario(resolve_scenario(path))
    elif path.is_file() and not is_site_map(path):
        grid = planner.load_map(path)
        scenario = Scenario(name=path.stem, map_path=path.resolve(),
                            start=(grid.width // 2, grid.height // 2),
                            goals=((grid.width // 2, grid.height // 2),))
    else:
        scenario = load_scenario(resolve_scenario(scenario_or_map))
    if not scenario.georef.has_origin and not is_site_map(scenario.map_path):
        scenario = replace(scenario, georef=replace(
            scenario.georef, origin_lat_deg=SIM_DEFAULT_HOME.lat_deg,
            origin_lon_deg=SIM_DEFAULT_HOME.lon_deg,
        ))
    # A site scenario's lat/lon start is its home; a grid's start cell is placed by georef.
    loaded = load_scenario_map(scenario)
    cell, _ = loaded.scenario.route_cells()
    lat, lon = loaded.georef.cell_to_geodetic([cell])
    return HomePosition(lat_deg=float(lat[0]), lon_deg=float(lon[0]),
                        alt_amsl_m=scenario.georef.home_alt_amsl_m), scenario


def _looks_like_ros_map(path: Path) -> bool:
    try:
        head = path.read_text(encoding="utf-8", errors="replace")[:4096]
    except OSError:
        return False
    return "image:" in head and "resolution:" in head


def boot_params(profile: str, vehicle: FlightSimulator) -> dict[str, float]:
    """The autopilot's parameter values at boot for `vehicle`: the navigator's parameters
    that the firmware's table holds (``WPNAV_SPEED`` / ``WPNAV_RADIUS`` / ...,
    ``MPC_XY_CRUISE`` / ``NAV_ACC_RAD`` / ...), in its names and units, so that what a ground
    station reads is what the flight model flies with."""
    table = profile_of(profile).params.defaults
    values = vehicle.navigator_params.to_params()
    return {name: value if table[name][0] == PARAM_REAL32 else round(value)
            for name, value in values.items() if name in table}  # fmt: skip


class SimulatedVehicle:
    """A loopback autopilot with a flight simulator, optionally behind a fault relay.

    The autopilot boots with the simulator's navigator parameters (`boot_params`) and hands
    its table to the simulator at start and after every PARAM_SET
    (`FlightSimulator.set_vehicle_params`): a ground station that sets ``WPNAV_RADIUS`` or
    ``MPC_XY_CRUISE`` changes how the vehicle flies, as on the real firmwares.
    """

    def __init__(self, *, profile: str, listen: str, vehicle: FlightSimulator,
                 signing_key: bytes | None, capacity: int | None, faults: dict | None,
                 heartbeat_hz: float = 1.0) -> None:
        from mavlink_bridge.loopback import LoopbackAutopilot

        host, port = split_listen(listen)
        self._relay: FaultyRelay | None = None
        inner = f"{host}:{port}" if not faults else "127.0.0.1:0"
        self.autopilot = LoopbackAutopilot(
            profile,
            inner,
            vehicle=vehicle,
            signing_key=signing_key,
            capacity=capacity,
            heartbeat_hz=heartbeat_hz,
            params=boot_params(profile, vehicle),
            on_params=vehicle.set_vehicle_params,
        )
        self._faults = faults
        self._listen = (host, port)

    def start(self) -> None:
        host, port = self._listen
        try:
            self.autopilot.start()
            if self._faults:
                from mavlink_bridge.loopback.relay import FaultyRelay

                relay = FaultyRelay(
                    listen=f"{host}:{port}",
                    forward_to=f"127.0.0.1:{self.autopilot.port}",
                    **self._faults,
                )
                self._relay = relay
                relay.start()
        except OSError as exc:
            # The one boundary where socket errors become ours: a busy port, a bad address.
            self.stop()
            raise LinkError(f"cannot listen on udp {host}:{port}: {exc.strerror or exc}",
                            url=f"udpin:{host}:{port}") from exc

    @property
    def port(self) -> int:
        return self._relay.port if self._relay is not None else self.autopilot.port

    @property
    def host(self) -> str:
        return self._listen[0]

    def stop(self) -> None:
        if self._relay is not None:
            self._relay.stop()
            self._relay = None
        self.autopilot.stop()

    def __enter__(self) -> SimulatedVehicle:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def fault_kwargs(loss, dup, reorder, corrupt, latency_ms, seed) -> dict | None:
    if not any(v > 0 for v in (loss, dup, reorder, corrupt, latency_ms)):
        return None
    return {
        "loss": loss,
        "dup": dup,
        "reorder": reorder,
        "corrupt": corrupt,
        "delay_ms": latency_ms,
        "seed": seed,
    }


def run_simulator(
    options: SimulatorOptions,
    *,
    stop: threading.Event,
    on_ready: Callable[[str], None] | None = None,
    on_ready_info: Callable[[dict], None] | None = None,
) -> None:
    """Run a loopback autopilot with a simulated vehicle until `stop` is set.

    `on_ready` receives one line saying where it listens (with the real port when the
    requested one was 0), once it answers; `on_ready_info` the same as data (``listen``,
    ``host``, ``port``, ``connect``, ``profile``, ``home``, ``faults``, ``signing``:
    what ``missionctl sim --json`` prints).
    """
    home, scenario = _sim_home(options.scenario_or_map)
    options = options.resolved(scenario)
    profile = options.profile
    assert profile is not None  # resolved() fills it
    drone = scenario.drone if scenario is not None and scenario.source is not None else None
    simulator = FlightSimulator(
        home=home,
        params=FlightParams(
            profile=profile,
            cruise_speed_m_s=drone.cruise_speed_m_s if drone else options.cruise_speed_m_s,
            max_accel_m_s2=drone.max_accel_m_s2 if drone else options.max_accel_m_s2,
            time_scale=options.time_scale,
        ),
    )
    key = load_key(options.signing_key) if options.signing_key is not None else None
    faults = fault_kwargs(options.loss, options.dup, options.reorder, options.corrupt,
                           options.latency_ms, options.seed)
    vehicle = SimulatedVehicle(profile=profile, listen=options.listen, vehicle=simulator,
                       signing_key=key, capacity=options.capacity, faults=faults)
    with vehicle:
        if on_ready_info is not None:
            on_ready_info({
                "listen": f"{vehicle.host}:{vehicle.port}",
                "host": vehicle.host,
                "port": vehicle.port,
                "connect": f"udpout:{vehicle.host}:{vehicle.port}",
                "profile": options.profile,
                "home": {"lat_deg": home.lat_deg, "lon_deg": home.lon_deg,
                         "alt_amsl_m": home.alt_amsl_m},
                "faults": faults,
                "signing": key is not None,
            })
        if on_ready is not None:
            extras = []
            if faults:
                extras.append(
                    "faults " + ", ".join(f"{k}={v:g}" for k, v in faults.items() if v)
                )
            if key is not None:
                extras.append("signing required")
            suffix = f" ({'; '.join(extras)})" if extras else ""
            on_ready(
                f"missionctl sim: {options.profile} autopilot listening on udp "
                f"{vehicle.host}:{vehicle.port}, home {home.lat_deg:.7f}, {home.lon_deg:.7f}"
                f"{suffix}; connect with udpout:{vehicle.host}:{vehicle.port}"
            )
        # Wake up regularly: signal handlers run in the main thread between waits.
        while not stop.wait(0.2):
            pass
