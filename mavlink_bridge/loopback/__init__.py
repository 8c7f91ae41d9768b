"""The simulated vehicle: a loopback autopilot on 127.0.0.1, its flight model and a faulty relay.

The vehicle side of the MAVLink mission protocol, kept apart from the ground station
(`mavlink_bridge`) the way MAVSDK splits ``mission_raw_server`` from ``mission_raw``: no module
of the ground station imports this package (``tests/test_layers.py`` checks it). It uses the
ground station's wire codec (`mavlink_bridge._mavlink`), errors and signing keys.

- `LoopbackAutopilot` (``autopilot``): a PX4- or ArduPilot-like vehicle on a real UDP socket.
- ``transfer`` and ``storage``: the sans-I/O mission servers and what each firmware keeps of an
  item; ``link``: packet counters, signing and the fault gate.
- `FlightSimulator` (``flight``): a vehicle that flies the stored mission with its firmware's
  navigator (`ArduCopterParams`, `PX4Params`: the parameters it reads).
- `FaultyRelay` (``relay``): loss, duplication, reordering, corruption and latency in between.

Names are imported on first use (PEP 562), as in `mavlink_bridge`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from missions._lazy import lazy_exports

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and IDEs
    from mavlink_bridge.loopback.autopilot import LinkCounters, LoopbackAutopilot, VehicleTimings
    from mavlink_bridge.loopback.flight import (
        ArduCopterParams,
        FlightParams,
        FlightSimulator,
        PX4Params,
    )
    from mavlink_bridge.loopback.relay import FaultSpec, FaultyRelay, RelayCounters
    from mavlink_bridge.loopback.vehicle import (
        HeartbeatState,
        MissionStore,
        StationaryVehicle,
        VehicleModel,
    )

_EXPORTS: dict[str, tuple[str, ...]] = {
    f"{__name__}.autopilot": ("LinkCounters", "LoopbackAutopilot", "VehicleTimings"),
    f"{__name__}.flight": ("ArduCopterParams", "FlightParams", "FlightSimulator", "PX4Params"),
    f"{__name__}.relay": ("FaultSpec", "FaultyRelay", "RelayCounters"),
    f"{__name__}.vehicle": ("HeartbeatState", "MissionStore", "StationaryVehicle",
                            "VehicleModel"),
}

__all__ = [
    "ArduCopterParams",
    "FaultSpec",
    "FaultyRelay",
    "FlightParams",
    "FlightSimulator",
    "HeartbeatState",
    "LinkCounters",
    "LoopbackAutopilot",
    "MissionStore",
    "PX4Params",
    "RelayCounters",
    "StationaryVehicle",
    "VehicleModel",
    "VehicleTimings",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
