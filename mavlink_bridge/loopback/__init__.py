"""The simulated vehicle: a loopback autopilot on 127.0.0.1, its flight model and a faulty relay.

The vehicle side of the MAVLink mission protocol, kept apart from the ground station
(`mavlink_bridge`) the way MAVSDK splits ``mission_raw_server`` from ``mission_raw``: no module
of the ground station imports this package (``tests/test_layers.py`` checks it). It uses the
ground station's wire codec (`mavlink_bridge._mavlink`), errors and signing keys.

- `LoopbackAutopilot` (``autopilot``): a PX4- or ArduPilot-like vehicle on a real UDP socket.
- ``transfer`` and ``storage``: the sans-I/O mission servers and what each firmware keeps of an
  item; ``link``: packet counters, signing and the fault gate.
- `FlightSimulator` (``flight``): a point-mass vehicle that flies the stored mission.
- `FaultyRelay` (``relay``): loss, duplication, reordering, corruption and latency in between.

Names are imported on first use (PEP 562), as in `mavlink_bridge`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and IDEs
    from mavlink_bridge.loopback.autopilot import LinkCounters, LoopbackAutopilot, VehicleTimings
    from mavlink_bridge.loopback.flight import FlightParams, FlightSimulator
    from mavlink_bridge.loopback.relay import FaultSpec, FaultyRelay, RelayCounters
    from mavlink_bridge.loopback.vehicle import (
        HeartbeatState,
        MissionStore,
        StationaryVehicle,
        VehicleModel,
    )

_EXPORTS: dict[str, tuple[str, ...]] = {
    "autopilot": ("LinkCounters", "LoopbackAutopilot", "VehicleTimings"),
    "flight": ("FlightParams", "FlightSimulator"),
    "relay": ("FaultSpec", "FaultyRelay", "RelayCounters"),
    "vehicle": ("HeartbeatState", "MissionStore", "StationaryVehicle", "VehicleModel"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = [
    "FaultSpec",
    "FaultyRelay",
    "FlightParams",
    "FlightSimulator",
    "HeartbeatState",
    "LinkCounters",
    "LoopbackAutopilot",
    "MissionStore",
    "RelayCounters",
    "StationaryVehicle",
    "VehicleModel",
    "VehicleTimings",
]


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later lookups are plain module attributes
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
