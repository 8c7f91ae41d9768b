"""Errors raised by `mavlink_bridge`.

Tree::

    BridgeError
    ├── LinkError(ConnectionError)        cannot open, closed, or no heartbeat in time: url,
    │   │                                 timeout_s, reason (`LINK_REASONS`)
    │   ├── ConnectionStringError         not a connection string (also a BridgeValueError)
    │   ├── WrongSystemError              heartbeats came, but not from the expected system id
    │   └── SigningError                  only badly signed / unsigned packets arrived
    │       └── SigningKeyError           the key itself is malformed (also a BridgeValueError)
    ├── BridgeValueError(ValueError)      a bad argument (items misnumbered, seq out of range)
    ├── VehicleDataError(ValueError)      the vehicle sent a value no item can hold (inf, out of
    │                                     range): message, field, value, seq
    ├── TransferTimeout(TimeoutError)     a protocol step got no answer: step, seq, retries
    │   └── FinalAckLost                  ArduPilot took every item but its final ACK was lost
    ├── TransferCancelled                 the caller cancelled; MISSION_ACK CANCELLED was sent
    ├── MissionProtocolError              the vehicle broke the protocol (early ACCEPTED, bad seq)
    ├── MissionRejected                   a MISSION_ACK with an error: result code and name, seq
    │   ├── MissionResultError            1  MAV_MISSION_ERROR
    │   ├── UnsupportedFrameError         2  MAV_MISSION_UNSUPPORTED_FRAME
    │   ├── UnsupportedCommandError       3  MAV_MISSION_UNSUPPORTED
    │   ├── MissionNoSpace                4  MAV_MISSION_NO_SPACE: capacity if the vehicle said it
    │   │   └── VehicleNotReady           4  ArduPilot just after boot ("Only 0 items")
    │   ├── InvalidMissionItem            5  MAV_MISSION_INVALID
    │   │   └── InvalidParamError         6..12 MAV_MISSION_INVALID_PARAM1..7: param index
    │   ├── InvalidSequenceError          13 MAV_MISSION_INVALID_SEQUENCE
    │   ├── MissionDenied                 14 MAV_MISSION_DENIED
    │   └── MissionCancelledByVehicle     15 MAV_MISSION_OPERATION_CANCELLED
    ├── CommandRejected                   COMMAND_ACK error: command, MAV_RESULT code/name
    ├── VerificationError(ValueError)     readback differs: seq, field, sent, read
    ├── MissionFarFromHome                the plan is far from where the vehicle is: distance
    └── FlightCheckError                  a simulated flight did not finish, or flew closer to an
                                          obstacle than the drone radius: clearance, radius, where

`mission_error_for` is the one place a ``MAV_MISSION_RESULT`` becomes an exception.
"""

from __future__ import annotations

from mavlink_bridge._mavlink import mavlink

__all__ = [
    "LINK_REASONS",
    "BridgeError",
    "BridgeValueError",
    "CommandRejected",
    "ConnectionStringError",
    "FinalAckLost",
    "FlightCheckError",
    "InvalidMissionItem",
    "InvalidParamError",
    "InvalidSequenceError",
    "LinkError",
    "MissionCancelledByVehicle",
    "MissionDenied",
    "MissionFarFromHome",
    "MissionNoSpace",
    "MissionProtocolError",
    "MissionRejected",
    "MissionResultError",
    "SigningError",
    "SigningKeyError",
    "TransferCancelled",
    "TransferTimeout",
    "UnsupportedCommandError",
    "UnsupportedFrameError",
    "VehicleDataError",
    "VehicleNotReady",
    "VerificationError",
    "WrongSystemError",
    "command_result_name",
    "mission_error_for",
    "mission_result_name",
    "mission_type_name",
]

_MISSION_TYPE_NAMES = {0: "mission", 1: "fence", 2: "rally", 255: "all"}


def mission_type_name(mission_type: int) -> str:
    """``"mission"`` / ``"fence"`` / ``"rally"`` / ``"all"`` (or the number)."""
    return _MISSION_TYPE_NAMES.get(int(mission_type), str(mission_type))


def mission_result_name(result: int) -> str:
    """The ``MAV_MISSION_RESULT`` name for `result` (``"MAV_MISSION_NO_SPACE"``)."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(int(result))
    return entry.name if entry is not None else f"MAV_MISSION_RESULT_{int(result)}"


def command_result_name(result: int) -> str:
    """The ``MAV_RESULT`` name for `result` (``"MAV_RESULT_UNSUPPORTED"``)."""
    entry = mavlink.enums["MAV_RESULT"].get(int(result))
    return entry.name if entry is not None else f"MAV_RESULT_{int(result)}"


class BridgeError(Exception):
    """Root of every error `mavlink_bridge` raises."""


class BridgeValueError(BridgeError, ValueError):
    """An argument the bridge cannot use (items not numbered 0.., a negative seq, ...)."""


# Why a link failed, as `LinkError.reason`: what an operator checks first differs for each.
LINK_REASONS = (
    "bad_address",  # not a connection string (ConnectionStringError)
    "name_not_resolved",  # DNS / hosts lookup of the host failed
    "refused",  # TCP: nobody listens on that port
    "no_device",  # serial: no such device file
    "device_error",  # serial: the device exists but cannot be opened (permissions, busy)
    "open_failed",  # any other error while opening
    "peer_closed",  # TCP: the peer accepted, then closed or reset the connection
    "io_error",  # a send / receive failed on an open link
    "no_heartbeat",  # the link is open, but no autopilot heartbeat arrived in time
    "wrong_system",  # heartbeats came, not from --target-system
    "signing",  # only packets failing the signature check arrived
)


class LinkError(BridgeError, ConnectionError):
    """The link cannot be opened, was closed by the peer, or nothing answered on it.

    Attributes
    ----------
    url : str or None
        The connection string (``udpin:0.0.0.0:14550``).
    timeout_s : float or None
        How long we waited.
    reason : str or None
        One of `LINK_REASONS` (``"refused"``, ``"peer_closed"``, ...), None when unknown.
    """

    def __init__(
        self,
        message: str,
        *,
        url: str | None = None,
        timeout_s: float | None = None,
        reason: str | None = None,
    ) -> None:
        self.url = url
        self.timeout_s = timeout_s
        self.reason = reason
        super().__init__(message)


class ConnectionStringError(LinkError, BridgeValueError):
    """The connection string is malformed: a bad argument, not a link failure."""

    def __init__(self, message: str, *, url: str | None = None) -> None:
        super().__init__(message, url=url, reason="bad_address")


class WrongSystemError(LinkError):
    """Heartbeats arrived, but none from the system we were told to talk to.

    Attributes
    ----------
    expected_system : int
    seen_systems : tuple of int
        Autopilot system ids that did send heartbeats.
    """

    def __init__(
        self,
        message: str,
        *,
        expected_system: int,
        seen_systems: tuple[int, ...] = (),
        url: str | None = None,
        timeout_s: float | None = None,
    ) -> None:
        self.expected_system = expected_system
        self.seen_systems = tuple(seen_systems)
        super().__init__(message, url=url, timeout_s=timeout_s, reason="wrong_system")


class SigningError(LinkError):
    """A signing key is malformed, or packets failed the signature check.

    Attributes
    ----------
    bad_signatures : int
        Packets dropped because their signature did not verify (wrong key?).
    unsigned_rejected : int
        Unsigned packets dropped because unsigned traffic is not allowed.
    """

    def __init__(
        self,
        message: str,
        *,
        bad_signatures: int = 0,
        unsigned_rejected: int = 0,
        url: str | None = None,
        timeout_s: float | None = None,
    ) -> None:
        self.bad_signatures = bad_signatures
        self.unsigned_rejected = unsigned_rejected
        super().__init__(message, url=url, timeout_s=timeout_s, reason="signing")


class SigningKeyError(SigningError, BridgeValueError):
    """A signing key that is not 32 bytes, or a key file that cannot be read: bad input."""


class VehicleDataError(BridgeError, ValueError):
    """A value the vehicle sent is non-finite or out of range for its field.

    Checked where messages become our data (`mavlink_bridge._mavlink.item_from_message`), so
    a vehicle or a spoofer sending ``inf`` is a link/vehicle problem, never a crash.

    Attributes
    ----------
    message_type : str
        ``"MISSION_ITEM_INT"``, ``"MISSION_ITEM"``, ...
    field : str
        The message field (``"param1"``, ``"x"``, ``"z"``, ``"frame"``).
    value : object
        What arrived.
    seq : int or None
        The item's seq, when the message has one.
    """

    def __init__(
        self, message: str, *, message_type: str, field: str, value: object, seq: int | None
    ) -> None:
        self.message_type = message_type
        self.field = field
        self.value = value
        self.seq = seq
        super().__init__(message)


class TransferTimeout(BridgeError, TimeoutError):
    """A protocol step got no answer after every retry.

    Attributes
    ----------
    operation : str
        ``"upload"``, ``"download"``, ``"clear"``, ``"set_current"``.
    step : str
        What we were waiting for (``"MISSION_REQUEST for seq 3 or MISSION_ACK"``).
    seq : int or None
        The item the step was about.
    retries : int
        Retransmissions spent on this step.
    mission_type : int
    heard_s_ago : float or None
        How long before the timeout the vehicle last sent anything (a HEARTBEAT, say); None
        if it sent nothing during the operation. A recent value means the link is alive and
        the vehicle is simply no longer in the transfer.
    """

    def __init__(
        self,
        message: str,
        *,
        operation: str,
        step: str,
        seq: int | None = None,
        retries: int = 0,
        mission_type: int = 0,
        heard_s_ago: float | None = None,
    ) -> None:
        self.operation = operation
        self.step = step
        self.seq = seq
        self.retries = retries
        self.mission_type = mission_type
        self.heard_s_ago = heard_s_ago
        super().__init__(message)


class FinalAckLost(TransferTimeout):
    """Every item was sent and requested, but the vehicle's final ACK never arrived.

    ArduPilot answers our repeat of the last item with ``MAV_MISSION_ERROR`` once its upload
    has ended, so it will not repeat the ACK. The plan is probably stored, but only a readback
    can prove it (`MissionClient.upload` with ``verify=True`` does that).
    """


class TransferCancelled(BridgeError):
    """The caller cancelled the transfer; the vehicle was told with MISSION_ACK CANCELLED.

    Attributes
    ----------
    operation : str
    done, total : int
        Progress when it was cancelled.
    mission_type : int
    """

    def __init__(
        self, message: str, *, operation: str, done: int, total: int, mission_type: int = 0
    ) -> None:
        self.operation = operation
        self.done = done
        self.total = total
        self.mission_type = mission_type
        super().__init__(message)


class MissionProtocolError(BridgeError):
    """The vehicle did something the mission protocol does not allow.

    Examples: ``MISSION_ACK ACCEPTED`` before every item was requested, a request for a seq
    beyond the count. The upload is not trusted.

    Attributes
    ----------
    operation : str
    seq : int or None
    mission_type : int
    """

    def __init__(
        self, message: str, *, operation: str, seq: int | None = None, mission_type: int = 0
    ) -> None:
        self.operation = operation
        self.seq = seq
        self.mission_type = mission_type
        super().__init__(message)


class MissionRejected(BridgeError):
    """The vehicle ended a mission operation with an error ``MISSION_ACK``.

    Attributes
    ----------
    result : int
        The ``MAV_MISSION_RESULT`` code.
    result_name : str
        Its name (``"MAV_MISSION_INVALID_PARAM1"``).
    operation : str
    seq : int or None
        The item the vehicle was answering, when known (the last item we sent).
    mission_type : int
    """

    def __init__(
        self,
        message: str | None = None,
        *,
        result: int,
        operation: str = "upload",
        seq: int | None = None,
        mission_type: int = 0,
    ) -> None:
        self.result = int(result)
        self.result_name = mission_result_name(result)
        self.operation = operation
        self.seq = seq
        self.mission_type = int(mission_type)
        self.vehicle_text: str | None = None
        if message is None:
            at = f" at item {seq}" if seq is not None else ""
            message = (
                f"vehicle rejected the {mission_type_name(mission_type)} {operation}{at}: "
                f"{self.result_name} ({self.result})"
            )
        super().__init__(message)


class MissionResultError(MissionRejected):
    """``MAV_MISSION_ERROR``: unspecified error (PX4 also uses it for "busy")."""


class UnsupportedFrameError(MissionRejected):
    """``MAV_MISSION_UNSUPPORTED_FRAME``: the item's coordinate frame is not supported."""


class UnsupportedCommandError(MissionRejected):
    """``MAV_MISSION_UNSUPPORTED``: the item's command is not supported."""


class MissionNoSpace(MissionRejected):
    """``MAV_MISSION_NO_SPACE``: the mission does not fit.

    Attributes
    ----------
    capacity : int or None
        Items the vehicle can hold, when it said so (ArduPilot's "Only N items are supported").
    count : int or None
        Items we tried to upload.
    """

    def __init__(
        self,
        message: str | None = None,
        *,
        result: int = 4,
        operation: str = "upload",
        seq: int | None = None,
        mission_type: int = 0,
        capacity: int | None = None,
        count: int | None = None,
    ) -> None:
        self.capacity = capacity
        self.count = count
        if message is None and count is not None:
            holds = f"holds at most {capacity}" if capacity is not None else "has no room for"
            message = (
                f"vehicle rejected the {mission_type_name(mission_type)} {operation}: "
                f"MAV_MISSION_NO_SPACE (4); it {holds} items, the plan has {count}"
            )
        super().__init__(
            message, result=result, operation=operation, seq=seq, mission_type=mission_type
        )


class VehicleNotReady(MissionNoSpace):
    """ArduPilot answered NO_SPACE with capacity 0: mission storage is still initialising.

    Raised only after retrying within the not-ready budget; `waited_s` says how long.
    """

    def __init__(
        self,
        message: str | None = None,
        *,
        mission_type: int = 0,
        count: int | None = None,
        waited_s: float = 0.0,
        attempts: int = 0,
    ) -> None:
        self.waited_s = waited_s
        self.attempts = attempts
        if message is None:
            message = (
                f"vehicle not ready: it answered MAV_MISSION_NO_SPACE ('Only 0 items are "
                f"supported') to {attempts} {mission_type_name(mission_type)} uploads over "
                f"{waited_s:.1f} s; mission storage has not initialised (wait for boot to finish)"
            )
        super().__init__(message, mission_type=mission_type, capacity=0, count=count)


class InvalidMissionItem(MissionRejected):
    """``MAV_MISSION_INVALID``: one of the item's parameters is invalid."""


class InvalidParamError(InvalidMissionItem):
    """``MAV_MISSION_INVALID_PARAM1..7``; `param` is the 1-based parameter index."""

    @property
    def param(self) -> int:
        """Which parameter (1..7; 5 = x / latitude, 6 = y / longitude, 7 = z / altitude)."""
        return self.result - 5


class InvalidSequenceError(MissionRejected):
    """``MAV_MISSION_INVALID_SEQUENCE``: an item arrived out of sequence."""


class MissionDenied(MissionRejected):
    """``MAV_MISSION_DENIED``: the vehicle is not accepting mission commands (busy, read-only)."""


class MissionCancelledByVehicle(MissionRejected):
    """``MAV_MISSION_OPERATION_CANCELLED``: the vehicle gave up (e.g. its own timeout)."""


_BY_RESULT: dict[int, type[MissionRejected]] = {
    1: MissionResultError,
    2: UnsupportedFrameError,
    3: UnsupportedCommandError,
    4: MissionNoSpace,
    5: InvalidMissionItem,
    **{code: InvalidParamError for code in range(6, 13)},
    13: InvalidSequenceError,
    14: MissionDenied,
    15: MissionCancelledByVehicle,
}


def mission_error_for(
    result: int, *, operation: str = "upload", seq: int | None = None, mission_type: int = 0
) -> MissionRejected:
    """The typed error for an error ``MAV_MISSION_RESULT``.

    Parameters
    ----------
    result : int
        ``MISSION_ACK.type``; must not be ``MAV_MISSION_ACCEPTED`` (0).
    operation, seq, mission_type
        Context carried by the error.

    Examples
    --------
    >>> err = mission_error_for(6, seq=3)
    >>> type(err).__name__, err.result_name, err.param
    ('InvalidParamError', 'MAV_MISSION_INVALID_PARAM1', 1)
    """
    if int(result) == 0:
        raise ValueError("MAV_MISSION_ACCEPTED is not an error")
    cls = _BY_RESULT.get(int(result), MissionRejected)
    return cls(result=int(result), operation=operation, seq=seq, mission_type=mission_type)


class CommandRejected(BridgeError):
    """A ``COMMAND_ACK`` with a result other than ACCEPTED / IN_PROGRESS.

    Attributes
    ----------
    command : int
        ``MAV_CMD`` (224 = DO_SET_MISSION_CURRENT).
    result : int
        ``MAV_RESULT``.
    result_name : str
    """

    def __init__(self, message: str | None = None, *, command: int, result: int) -> None:
        self.command = int(command)
        self.result = int(result)
        self.result_name = command_result_name(result)
        if message is None:
            message = f"vehicle rejected command {self.command}: {self.result_name} ({self.result})"
        super().__init__(message)


class VerificationError(BridgeError, ValueError):
    """The mission read back from the vehicle differs from the one uploaded.

    Attributes
    ----------
    mission_type : int
    seq : int or None
        The first differing item (None when the counts differ).
    field : str
        ``"count"``, ``"command"``, ``"param1"``, ``"x"``, ...
    sent, read : object
        The values on each side.
    mismatches : tuple
        Every `compare.Difference` that is not a tolerated firmware quirk.
    """

    def __init__(
        self,
        message: str,
        *,
        mission_type: int = 0,
        seq: int | None,
        field: str,
        sent: object,
        read: object,
        mismatches: tuple = (),
    ) -> None:
        self.mission_type = mission_type
        self.seq = seq
        self.field = field
        self.sent = sent
        self.read = read
        self.mismatches = tuple(mismatches)
        super().__init__(message)


class FlightCheckError(BridgeError):
    """A simulated flight failed its check: it did not finish, or came too close to an obstacle.

    Attributes
    ----------
    reason : str
        ``"clearance"`` (flown clearance below the drone radius), ``"worst_case"`` (below
        the builder's reported worst case under the tracking envelope) or ``"unfinished"``.
    clearance_m : float or None
        Minimum flown clearance to the real obstacles.
    radius_m : float or None
        The drone radius it is compared with.
    at_xy : tuple[float, float] or None
        Fractional cell where the minimum occurred.
    """

    def __init__(
        self,
        message: str,
        *,
        reason: str,
        clearance_m: float | None = None,
        radius_m: float | None = None,
        at_xy: tuple[float, float] | None = None,
    ) -> None:
        self.reason = reason
        self.clearance_m = clearance_m
        self.radius_m = radius_m
        self.at_xy = at_xy
        super().__init__(message)


class MissionFarFromHome(BridgeError):
    """The plan's first waypoint is further from the vehicle than the allowed distance.

    Attributes
    ----------
    distance_m, limit_m : float
    what : str
        The point measured (``"first waypoint (seq 1)"``, ``"nearest geofence vertex"``).
    vehicle : mavlink_bridge.home.VehiclePosition
    """

    def __init__(
        self, message: str, *, distance_m: float, limit_m: float, what: str,
        vehicle,
    ) -> None:
        self.distance_m = distance_m
        self.limit_m = limit_m
        self.what = what
        self.vehicle = vehicle
        super().__init__(message)
