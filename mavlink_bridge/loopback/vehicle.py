"""The vehicle-model plug-in of the loopback autopilot.

The loopback autopilot (`mavlink_bridge.loopback`) speaks the MAVLink mission protocol; what
the aircraft *does* (arming, modes, flying the mission) is a separate, pluggable model so that a
simulated flight can be added without touching the protocol code. The contract is small:

- the autopilot owns a `MissionStore`; the model reads it and may move the current item with
  `MissionStore.set_current`, but never writes items (uploads are the autopilot's job);
- every ``HEARTBEAT`` the autopilot sends takes its ``base_mode`` / ``custom_mode`` /
  ``system_status`` from `VehicleModel.heartbeat_state`;
- ``COMMAND_LONG`` / ``COMMAND_INT`` (except ``MAV_CMD_DO_SET_MISSION_CURRENT``, which the
  autopilot handles itself) and ``SET_MODE`` go to the model first; a model returns the
  ``MAV_RESULT`` to acknowledge with, or ``None`` for "not mine" (the autopilot then answers
  ``MAV_RESULT_UNSUPPORTED``, or handles the few commands it knows, such as
  ``MAV_CMD_REQUEST_MESSAGE``);
- `VehicleModel.tick` is called from the autopilot's thread at a fixed rate with the autopilot's
  clock; the pymavlink messages it returns are sent to the ground station with the autopilot's
  system / component id (and signed if the autopilot signs).

All callbacks run on the autopilot's single thread, so a model needs no locking of its own as
long as only the autopilot calls it. `MissionStore` is thread-safe because tests read it from
other threads.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

from mavlink_bridge.errors import BridgeValueError
from missions.items import MissionItem, MissionType
from missions.mission import HomePosition

__all__ = [
    "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED",
    "MAV_MODE_FLAG_SAFETY_ARMED",
    "MAV_STATE_ACTIVE",
    "MAV_STATE_STANDBY",
    "HeartbeatState",
    "MissionStore",
    "StationaryVehicle",
    "VehicleModel",
]

# The few MAVLink enum values a model needs, spelled here so models need not import pymavlink.
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4

_STORED_TYPES = (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)


@dataclass(frozen=True, kw_only=True)
class HeartbeatState:
    """What the autopilot's ``HEARTBEAT`` reports about the aircraft.

    Attributes
    ----------
    base_mode : int
        ``MAV_MODE_FLAG`` bits (128 = armed, 1 = custom mode enabled).
    custom_mode : int
        Autopilot-specific mode: PX4 packs ``main_mode << 16 | sub_mode << 24``; ArduCopter
        uses its mode number (0 STABILIZE, 3 AUTO, 4 GUIDED, 5 LOITER, 6 RTL, 9 LAND).
    system_status : int
        ``MAV_STATE`` (3 standby on the ground, 4 active in the air).
    """

    base_mode: int = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    custom_mode: int = 0
    system_status: int = MAV_STATE_STANDBY

    def __post_init__(self) -> None:
        for name, high in (("base_mode", 255), ("custom_mode", 2**32 - 1), ("system_status", 255)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= high:
                raise BridgeValueError(f"HeartbeatState.{name}={value!r}"
                                       f" is not an int in [0, {high}]")

    @property
    def armed(self) -> bool:
        """Whether ``MAV_MODE_FLAG_SAFETY_ARMED`` is set."""
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)


class MissionStore:
    """The missions a vehicle holds, one item tuple per ``MAV_MISSION_TYPE``, and the current item.

    Models and tests get this read view (plus `set_current`); the autopilot's transfer code
    writes through a private subclass. Every write bumps `version` of that mission type, so a
    model can notice a new upload (PX4 restarts at item 0 when a new mission arrives).

    Thread-safe: each call takes a lock and returns immutable values.
    """

    def __init__(self, *, marks_current: bool = True) -> None:
        self._lock = threading.RLock()
        # What a download returns, per type. Mission items carry ``current = 1`` on the current
        # item when `marks_current` (PX4 does; ArduPilot only while a mission runs).
        self._items: dict[int, tuple[MissionItem, ...]] = {int(t): () for t in _STORED_TYPES}
        self._versions: dict[int, int] = {int(t): 0 for t in _STORED_TYPES}
        self._current = 0
        self._marks_current = marks_current

    @staticmethod
    def _check_type(mission_type: int) -> int:
        if mission_type not in (0, 1, 2):
            raise BridgeValueError(
                f"mission_type must be 0 (mission), 1 (fence) or 2 (rally), got {mission_type!r}"
            )
        return int(mission_type)

    def stored(self, mission_type: int = MissionType.MISSION) -> tuple[MissionItem, ...]:
        """The stored items of `mission_type`, numbered from 0, exactly as a download returns them.

        (Except that an ArduPilot download replaces item 0 by the vehicle's home at that moment.)
        """
        with self._lock:
            return self._items[self._check_type(mission_type)]

    def count(self, mission_type: int = MissionType.MISSION) -> int:
        """Number of stored items of `mission_type`."""
        return len(self.stored(mission_type))

    def version(self, mission_type: int = MissionType.MISSION) -> int:
        """A counter that changes whenever items of `mission_type` are written or cleared."""
        with self._lock:
            return self._versions[self._check_type(mission_type)]

    @property
    def current_seq(self) -> int:
        """The current mission item (what ``MISSION_CURRENT.seq`` reports)."""
        with self._lock:
            return self._current

    def set_current(self, seq: int) -> bool:
        """Make `seq` the current mission item; False (and no change) if there is no such item."""
        with self._lock:
            if isinstance(seq, bool) or not isinstance(seq, int):
                return False
            if not 0 <= seq < len(self._items[MissionType.MISSION]):
                return False
            self._current = seq
            self._flag_current()
            return True

    def _flag_current(self) -> None:
        # Caller holds the lock. Rebuilds the mission tuple only when a flag changes.
        if not self._marks_current:
            return
        items = self._items[MissionType.MISSION]
        if any(item.current != (item.seq == self._current) for item in items):
            self._items[MissionType.MISSION] = tuple(
                replace(item, current=int(item.seq == self._current)) for item in items
            )


@runtime_checkable
class VehicleModel(Protocol):
    """What the loopback autopilot asks of the aircraft it pretends to be.

    All methods are called from the autopilot's thread. Implementations must not block.
    """

    def heartbeat_state(self) -> HeartbeatState:
        """Modes and status for the next ``HEARTBEAT``."""
        ...

    def home(self) -> HomePosition:
        """The vehicle's home (ArduPilot reports it as mission item 0)."""
        ...

    def on_command(
        self, command: int, params: Sequence[float], missions: MissionStore
    ) -> int | None:
        """Handle a ``COMMAND_LONG`` / ``COMMAND_INT``.

        Parameters
        ----------
        command : int
            ``MAV_CMD``.
        params : sequence of 7 floats
            ``param1..param7``. For ``COMMAND_INT`` params 5 and 6 are the integer ``x`` / ``y``
            (degrees * 1e7) as floats (exact) and param 7 is ``z``.
        missions : MissionStore

        Returns
        -------
        int or None
            ``MAV_RESULT`` for the ``COMMAND_ACK``, or None if the model does not handle it.
        """
        ...

    def on_set_mode(self, base_mode: int, custom_mode: int, missions: MissionStore) -> int | None:
        """Handle a ``SET_MODE`` message; the ``MAV_RESULT`` to acknowledge (as command 176)."""
        ...

    def tick(self, now_s: float, missions: MissionStore) -> list:
        """Advance the model to `now_s` (autopilot clock) and return messages to send.

        Returns
        -------
        list of pymavlink ``MAVLink_message``
            Sent in order with the autopilot's ids, e.g. ``GLOBAL_POSITION_INT``,
            ``MISSION_ITEM_REACHED``. An empty list is fine.
        """
        ...


class StationaryVehicle:
    """The default model: on the ground, disarmed, handles no commands.

    Mission current-item changes are handled by the autopilot itself, so this model only reports
    its heartbeat state and home.

    Parameters
    ----------
    home : HomePosition, optional
        Reported as item 0 of an ArduPilot download. Default 0/0/0, which is what ArduPilot
        reports before GPS has set home.
    custom_mode : int
        Reported in the heartbeat (0 = ArduCopter STABILIZE; for PX4 use e.g.
        ``(4 << 16) | (3 << 24)`` for AUTO.LOITER / "Hold").
    """

    def __init__(self, *, home: HomePosition | None = None, custom_mode: int = 0) -> None:
        self._home = home or HomePosition(lat_deg=0.0, lon_deg=0.0, alt_amsl_m=0.0)
        self._state = HeartbeatState(
            base_mode=MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            custom_mode=custom_mode,
            system_status=MAV_STATE_STANDBY,
        )

    def heartbeat_state(self) -> HeartbeatState:
        return self._state

    def home(self) -> HomePosition:
        return self._home

    def on_command(
        self, command: int, params: Sequence[float], missions: MissionStore
    ) -> int | None:
        return None

    def on_set_mode(self, base_mode: int, custom_mode: int, missions: MissionStore) -> int | None:
        return None

    def tick(self, now_s: float, missions: MissionStore) -> list:
        return []
