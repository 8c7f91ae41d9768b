"""A second upload backend: MAVSDK's MissionRaw plugin (the MAVSDK C++ core via ``mavsdk``).

Same job as `mavlink_bridge.client` (upload, prove by readback, download), done by an
independent protocol implementation. Useful as a cross-check of our own transfer code and for
users who already run MAVSDK. Optional: needs ``pip install jps-mission-planner[mavsdk]``.

    with MavsdkMissionClient("udpout:127.0.0.1:14550") as client:
        result = client.upload(mission, firmware="px4")

MAVSDK insists on exactly one mission item with ``current = 1``; `upload` marks the first item
(PX4: the first real item; ArduPilot: the home placeholder, which ArduPilot ignores anyway).

An upload replaces the whole plan, as QGroundControl's does: a geofence or rally part the plan
leaves empty is cleared on the vehicle (MAVSDK refuses to upload an empty list). The fence is
cleared with MAVSDK's ``Geofence.clear_geofence``; MAVSDK has no rally-point clear, so rally
points are cleared with MISSION_CLEAR_ALL (mission type 2) sent through MAVSDK's
``MavlinkDirect`` plugin, and its MISSION_ACK is awaited.
"""

from __future__ import annotations

import json
import re
import threading
import time
from dataclasses import dataclass, replace

from mavlink_bridge.compare import Comparison, verify_items
from mavlink_bridge.errors import (
    BridgeError,
    BridgeValueError,
    LinkError,
    MissionProtocolError,
    TransferTimeout,
    VehicleDataError,
    mission_error_for,
)
from missions.items import MissionItem, MissionType
from missions.mission import FIRMWARES, Mission

__all__ = ["MavsdkMissionClient", "MavsdkUploadResult", "mavsdk_url"]


def mavsdk_url(url: str) -> str:
    """Our (pymavlink-style) connection string as a MAVSDK one.

    >>> mavsdk_url("udpout:127.0.0.1:14550")
    'udpout://127.0.0.1:14550'
    >>> mavsdk_url("udpin:0.0.0.0:14540")
    'udpin://0.0.0.0:14540'
    >>> mavsdk_url("tcp:127.0.0.1:5760")
    'tcpout://127.0.0.1:5760'
    """
    if "://" in url:
        return url
    for ours, theirs in (("udpout:", "udpout://"), ("udpin:", "udpin://"), ("udp:", "udpin://"),
                         ("tcpin:", "tcpin://"), ("tcp:", "tcpout://")):  # fmt: skip
        if url.startswith(ours):
            return theirs + url[len(ours) :]
    if url.startswith("/dev/") or url.upper().startswith("COM"):
        device, _, baud = url.partition(",")
        return f"serial://{device}:{baud or 57600}"
    raise BridgeValueError(f"cannot express {url!r} as a MAVSDK connection URL")


@dataclass(frozen=True, kw_only=True)
class MavsdkUploadResult:
    """An upload MAVSDK reported successful (and, if `verified`, read back equal).

    Attributes
    ----------
    mission : Mission
        What was sent, numbered for `firmware`.
    firmware : str
    comparisons : tuple of Comparison
    verified : bool
    seconds : float
    """

    mission: Mission
    firmware: str
    comparisons: tuple[Comparison, ...] = ()
    verified: bool = False
    seconds: float = 0.0


# GeofenceResult (clear_geofence) -> the MissionRawResult code meaning the same.
_GEOFENCE_AS_RAW = {2: 1, 3: 3, 4: 4, 5: 5, 6: 1, 7: 12}
# MISSION_CLEAR_ALL for rally points through MavlinkDirect: seconds per try, tries (as MAVSDK's
# own ClearWorkItem retries).
_CLEAR_TIMEOUT_S, _CLEAR_TRIES = 1.5, 4


# MissionRawResult -> our error. Codes from mavsdk.plugins.mission_raw.MissionRawResult.
_TIMEOUT, _NO_SYSTEM, _TOO_MANY, _DENIED, _CANCELLED, _INVALID_SEQ = 5, 12, 3, 13, 9, 15
_UNSUPPORTED, _BUSY, _PROTOCOL = 7, 4, 17


def _as_bridge_error(exc, operation: str, mission_type: int,
                     code: int | None = None) -> BridgeError:
    """`exc` (a MAVSDK error) as ours; `code`: its MissionRawResult code if `exc` is not one."""
    code = int(getattr(exc, "result", 0)) if code is None else code
    text = f"MAVSDK {operation} failed: {getattr(exc, 'result', exc)!s}"
    if code == _TIMEOUT:
        return TransferTimeout(
            text, operation=operation, step="MAVSDK MissionRaw", mission_type=mission_type
        )
    if code == _NO_SYSTEM:
        return LinkError(text)
    mav_result = {_TOO_MANY: 4, _DENIED: 14, _CANCELLED: 15, _INVALID_SEQ: 13, _UNSUPPORTED: 3}
    if code in mav_result:
        return mission_error_for(
            mav_result[code], operation=operation, mission_type=mission_type
        )
    if code in (_BUSY, _PROTOCOL):
        return MissionProtocolError(text, operation=operation, mission_type=mission_type)
    return mission_error_for(1, operation=operation, mission_type=mission_type)


class MavsdkMissionClient:
    """Mission upload / download through MAVSDK's MissionRaw plugin.

    Parameters
    ----------
    url : str
        Our connection string (``udpout:127.0.0.1:14550``) or a MAVSDK one (``udpin://...``).
    discovery_timeout_s : float
        How long to wait for an autopilot's heartbeat.

    Raises
    ------
    LinkError
        MAVSDK is not installed, rejected the URL, or no autopilot appeared in time.
    """

    def __init__(self, url: str, *, discovery_timeout_s: float = 10.0) -> None:
        try:
            from mavsdk import ComponentType, Configuration, Mavsdk
            from mavsdk.plugins.geofence import Geofence, GeofenceError
            from mavsdk.plugins.mavlink_direct import (
                MavlinkDirect,
                MavlinkDirectError,
                MavlinkMessage,
            )
            from mavsdk.plugins.mission_raw import MissionItem as RawItem
            from mavsdk.plugins.mission_raw import MissionRaw, MissionRawError
        except ImportError as exc:  # optional dependency
            raise LinkError("MAVSDK backend needs 'pip install mavsdk'", url=url) from exc
        self._raw_item = RawItem
        self._raw_error = MissionRawError
        self._geofence_error = GeofenceError
        self._direct_message = MavlinkMessage
        self._direct_error = MavlinkDirectError
        self.url = url
        self._sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        result = self._sdk.add_any_connection(mavsdk_url(url))
        if int(result) != 0:  # ConnectionResult.SUCCESS
            self.close()
            raise LinkError(f"MAVSDK cannot open {url}: {result!s}", url=url)
        system = self._sdk.first_autopilot(discovery_timeout_s)
        if system is None:
            self.close()
            raise LinkError(
                f"MAVSDK saw no autopilot on {url} within {discovery_timeout_s} s",
                url=url,
                timeout_s=discovery_timeout_s,
            )
        self._mission_raw = MissionRaw(system)
        self._geofence = Geofence(system)
        self._direct = MavlinkDirect(system)
        self._system_id = int(system.get_system_id())

    def close(self) -> None:
        """Release the MAVSDK instance (idempotent)."""
        sdk, self._sdk = getattr(self, "_sdk", None), None
        if sdk is not None:
            sdk.destroy()

    def __enter__(self) -> MavsdkMissionClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _to_raw(self, item: MissionItem):
        return self._raw_item(
            item.seq, item.frame, item.command, item.current, item.autocontinue,
            item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z,
            item.mission_type,
        )  # fmt: skip

    @staticmethod
    def _from_raw(raw) -> MissionItem:
        try:
            return MissionItem(
                seq=raw.seq, frame=raw.frame, command=raw.command, current=raw.current,
                autocontinue=raw.autocontinue, param1=raw.param1, param2=raw.param2,
                param3=raw.param3, param4=raw.param4, x=raw.x, y=raw.y, z=raw.z,
                mission_type=raw.mission_type,
            )  # fmt: skip
        except (TypeError, ValueError) as exc:  # the vehicle's values, checked at the boundary
            match = re.search(r"MissionItem\.(\w+)", str(exc))
            field = match.group(1) if match else "?"
            raise VehicleDataError(
                f"the vehicle sent mission item {raw.seq} (via MAVSDK) with {field} = "
                f"{getattr(raw, field, '?')!r}: {exc}",
                message_type="MISSION_ITEM_INT", field=field,
                value=getattr(raw, field, None), seq=int(raw.seq),
            ) from exc

    def _call(self, operation: str, mission_type: int, fn, *args):
        try:
            return fn(*args)
        except self._raw_error as exc:
            raise _as_bridge_error(exc, operation, mission_type) from exc

    def download(self, mission_type: int = MissionType.MISSION) -> tuple[MissionItem, ...]:
        """The items of one mission type as the vehicle holds them."""
        fn = {
            MissionType.MISSION: self._mission_raw.download_mission,
            MissionType.FENCE: self._mission_raw.download_geofence,
            MissionType.RALLY: self._mission_raw.download_rallypoints,
        }[MissionType(mission_type)]
        return tuple(self._from_raw(r) for r in self._call("download", mission_type, fn))

    def clear(self, mission_type: int) -> None:
        """Remove every geofence (1) or rally (2) item from the vehicle.

        Raises
        ------
        TransferTimeout
            No MISSION_ACK (rally) or MAVSDK timed out (fence).
        MissionRejected, MissionProtocolError, LinkError
        """
        if mission_type == MissionType.FENCE:
            try:
                self._geofence.clear_geofence()
            except self._geofence_error as exc:
                code = _GEOFENCE_AS_RAW.get(int(getattr(exc, "result", 0)), 1)
                raise _as_bridge_error(exc, "clear", mission_type, code) from exc
        elif mission_type == MissionType.RALLY:
            self._clear_by_message(int(mission_type))
        else:
            raise BridgeValueError(f"clear takes mission type 1 or 2, got {mission_type!r}")

    def _clear_by_message(self, mission_type: int) -> None:
        acks: list[dict] = []
        arrived = threading.Event()

        def on_ack(message, _user_data) -> None:
            fields = json.loads(message.fields_json)
            if fields.get("mission_type") == mission_type and message.system_id in (
                0, self._system_id,
            ):
                acks.append(fields)
                arrived.set()

        request = self._direct_message(
            message_name="MISSION_CLEAR_ALL", system_id=0, component_id=0,
            target_system_id=self._system_id, target_component_id=1,
            fields_json=json.dumps({"target_system": self._system_id, "target_component": 1,
                                    "mission_type": mission_type}),
        )  # fmt: skip
        handle = self._direct.subscribe_message("MISSION_ACK", on_ack)
        try:
            for _ in range(_CLEAR_TRIES):
                self._direct.send_message(request)
                if arrived.wait(_CLEAR_TIMEOUT_S):
                    break
        except self._direct_error as exc:
            raise LinkError(f"MAVSDK could not send MISSION_CLEAR_ALL: {exc}",
                            url=self.url) from exc
        finally:
            self._direct.unsubscribe_message(handle)
        if not acks:
            raise TransferTimeout(
                f"no MISSION_ACK to MISSION_CLEAR_ALL (type {mission_type}) after "
                f"{_CLEAR_TRIES} tries", operation="clear", step="MISSION_ACK",
                mission_type=mission_type, retries=_CLEAR_TRIES - 1,
            )  # fmt: skip
        if acks[0].get("type", 0) != 0:
            raise mission_error_for(int(acks[0]["type"]), operation="clear",
                                    mission_type=mission_type)

    def upload(self, mission: Mission, *, firmware: str, verify: bool = True) -> MavsdkUploadResult:
        """Upload the plan: mission, fence and rally, replacing all three; optionally read
        them back. A fence or rally part the plan leaves empty is cleared on the vehicle.

        Raises
        ------
        TransferTimeout, MissionRejected, MissionProtocolError, LinkError
        VerificationError
            The readback differs beyond the firmware's known quirks.
        """
        if firmware not in FIRMWARES:
            raise BridgeValueError(f"firmware must be one of {FIRMWARES}, got {firmware!r}")
        start = time.monotonic()
        plan = mission.for_upload(firmware)
        items = tuple(replace(i, current=int(i.seq == 0)) for i in plan.items)
        plan = replace(plan, items=items)
        parts = (
            (MissionType.MISSION, plan.items, self._mission_raw.upload_mission),
            (MissionType.FENCE, plan.fence, self._mission_raw.upload_geofence),
            (MissionType.RALLY, plan.rally, self._mission_raw.upload_rally_points),
        )
        comparisons = []
        for mission_type, part, upload in parts:
            if not part and mission_type != MissionType.MISSION:
                self.clear(mission_type)  # QGroundControl's whole-plan replace
            else:
                self._call("upload", mission_type, upload, [self._to_raw(i) for i in part])
            if verify:
                read = self.download(mission_type)
                comparisons.append(
                    verify_items(part, read, mission_type=mission_type, firmware=firmware)
                )
        return MavsdkUploadResult(
            mission=plan,
            firmware=firmware,
            comparisons=tuple(comparisons),
            verified=verify,
            seconds=time.monotonic() - start,
        )
