"""QGroundControl ``.plan`` (JSON), the keys QGC's PlanMasterController / MissionController /
SimpleMissionItem write::

    {"fileType": "Plan", "version": 1, "groundStation": "...",
     "mission": {"version": 2, "firmwareType": 12 | 3, "vehicleType": 2,
                 "cruiseSpeed": m/s, "hoverSpeed": m/s, "globalPlanAltitudeMode": 1,
                 "plannedHomePosition": [lat, lon, alt AMSL],
                 "items": [{"type": "SimpleItem", "command", "frame", "params": [7],
                            "autoContinue", "doJumpId",
                            positional only: "Altitude", "AltitudeMode",
                            "AMSLAltAboveTerrain"}]},
     "geoFence": {"version": 2, "circles": [...], "polygons": [...]},
     "rallyPoints": {"version": 2, "points": [[lat, lon, alt], ...]}}

- ``params[4:6]`` are degrees for global frames and the raw x / y integers for
  MAV_FRAME_MISSION (as MAVSDK's importer reads them); NaN params are ``null``.
- The ArduPilot home placeholder is not an item here: QGC keeps it as
  ``plannedHomePosition``. Reading an ArduPilot plan rebuilds it at seq 0 from that home
  (`Mission.home_placeholder`).
- A ``.plan`` has no ``current`` flag: reading marks the first real item current, as QGC and
  MAVSDK do. ``autoContinue`` is a boolean. Fence items come back in the order polygons,
  circles. `Mission.notes` are not stored.
"""

from __future__ import annotations

from missions.errors import MissionFileError, MissionValueError
from missions.formats._common import GLOBAL_FRAMES, UNSET_HOME
from missions.formats._json import MISSING, JsonReader, dump_json, json_float
from missions.items import Command, Frame, MissionItem, MissionType
from missions.mission import HomePosition, Mission
from missions.model import deg_to_e7, e7_to_deg

__all__ = ["dumps", "loads"]

GROUND_STATION = "jps-mission-planner"
_FIRMWARE_TYPE = {"px4": 12, "ardupilot": 3}
# MAV_AUTOPILOT_GENERIC (0) vehicles number missions as PX4 does (no home at seq 0).
_FIRMWARE_OF_TYPE = {12: "px4", 3: "ardupilot", 0: "px4"}
# QGroundControlQmlGlobal::AltMode for the frames QGC maps (SimpleMissionItem.cc).
_ALTITUDE_MODE = {
    int(Frame.GLOBAL_RELATIVE_ALT): 1,
    int(Frame.GLOBAL_RELATIVE_ALT_INT): 1,
    int(Frame.GLOBAL): 2,
    int(Frame.GLOBAL_INT): 2,
    int(Frame.GLOBAL_TERRAIN_ALT): 4,
    11: 4,
}
_POLYGON_COMMANDS = {
    int(Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION): True,
    int(Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION): False,
}
_CIRCLE_COMMANDS = {
    int(Command.NAV_FENCE_CIRCLE_INCLUSION): True,
    int(Command.NAV_FENCE_CIRCLE_EXCLUSION): False,
}
_INT32 = 2**31 - 1


# -- writing ---------------------------------------------------------------------------------


def _xy_params(item: MissionItem) -> tuple[float | int, float | int]:
    if item.frame == Frame.MISSION:
        return item.x, item.y
    return e7_to_deg(item.x), e7_to_deg(item.y)


def _item_json(item: MissionItem, jump_id: int) -> dict:
    x, y = _xy_params(item)
    entry = {
        "type": "SimpleItem",
        "command": item.command,
        "frame": item.frame,
        "params": [json_float(p) for p in item.params] + [x, y, item.z],
        "autoContinue": bool(item.autocontinue),
        "doJumpId": jump_id,
    }
    if item.frame in _ALTITUDE_MODE:
        entry["Altitude"] = item.z
        entry["AltitudeMode"] = _ALTITUDE_MODE[item.frame]
        entry["AMSLAltAboveTerrain"] = None
    return entry


def _home_json(mission: Mission) -> list[float]:
    home = mission.planned_home
    if home is None:
        return list(UNSET_HOME)
    return [home.lat_deg, home.lon_deg, home.alt_amsl_m]


def _fence_json(fence: tuple[MissionItem, ...]) -> dict:
    polygons, circles = [], []
    index = 0
    while index < len(fence):
        item = fence[index]
        if item.command in _POLYGON_COMMANDS:
            count = item.param1
            if not (count.is_integer() and 3 <= count <= len(fence) - index):
                raise MissionValueError(
                    f"fence[{index}]: polygon vertex count p1={count} does not fit the "
                    f"{len(fence) - index} remaining fence items"
                )
            vertices = fence[index : index + int(count)]
            if any(v.command != item.command or v.param1 != count for v in vertices):
                raise MissionValueError(
                    f"fence[{index}]: the {int(count)} vertices of a polygon must share "
                    "command and p1"
                )
            polygons.append(
                {
                    "inclusion": _POLYGON_COMMANDS[item.command],
                    "polygon": [[e7_to_deg(v.x), e7_to_deg(v.y)] for v in vertices],
                    "version": 1,
                }
            )
            index += int(count)
        elif item.command in _CIRCLE_COMMANDS:
            circles.append(
                {
                    "circle": {
                        "center": [e7_to_deg(item.x), e7_to_deg(item.y)],
                        "radius": item.param1,
                    },
                    "inclusion": _CIRCLE_COMMANDS[item.command],
                    "version": 1,
                }
            )
            index += 1
        else:
            raise MissionValueError(
                f"fence[{index}]: command {item.command} has no .plan representation "
                "(polygon vertices 5001/5002 and circles 5003/5004 only)"
            )
    return {"circles": circles, "polygons": polygons, "version": 2}


def dumps(mission: Mission) -> str:
    """The ``.plan`` text for `mission`."""
    items = [_item_json(item, jump) for jump, item in enumerate(mission.real_items, start=1)]
    for index, item in enumerate(mission.rally):
        if item.command != Command.NAV_RALLY_POINT:
            raise MissionValueError(f"rally[{index}]: command {item.command} is not a rally point")
    document = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": GROUND_STATION,
        "mission": {
            "version": 2,
            "firmwareType": _FIRMWARE_TYPE[mission.firmware],
            "vehicleType": mission.vehicle_type,
            "cruiseSpeed": mission.cruise_speed_m_s,
            "hoverSpeed": mission.hover_speed_m_s,
            "globalPlanAltitudeMode": 1,
            "plannedHomePosition": _home_json(mission),
            "items": items,
        },
        "geoFence": _fence_json(mission.fence),
        "rallyPoints": {
            "points": [[e7_to_deg(p.x), e7_to_deg(p.y), p.z] for p in mission.rally],
            "version": 2,
        },
    }
    return dump_json(document)


# -- reading ---------------------------------------------------------------------------------


def _version(reader: JsonReader, obj: dict, pointer: str, expected: int) -> None:
    where = reader.child(pointer, "version")
    value = reader.integer(reader.member(obj, pointer, "version"), where, 0, 1 << 30)
    if value != expected:
        raise reader.fail(where, f"version {value} is not supported (only {expected})")


def _read_item(reader: JsonReader, raw, pointer: str, seq: int) -> MissionItem:
    entry = reader.obj(raw, pointer)
    kind = reader.string(reader.member(entry, pointer, "type"), reader.child(pointer, "type"))
    if kind != "SimpleItem":
        raise reader.fail(
            reader.child(pointer, "type"),
            f"item type {kind!r} is not supported: only SimpleItem (convert surveys and other "
            "complex items to waypoints in QGC first)",
        )
    command = reader.integer(
        reader.member(entry, pointer, "command"), reader.child(pointer, "command"), 0, 65535
    )
    frame = reader.integer(
        reader.member(entry, pointer, "frame"), reader.child(pointer, "frame"), 0, 255
    )
    auto = reader.boolean(
        reader.member(entry, pointer, "autoContinue"), reader.child(pointer, "autoContinue")
    )
    params_pointer = reader.child(pointer, "params")
    params = reader.array(reader.member(entry, pointer, "params"), params_pointer, length=7)
    p = [reader.number(params[i], reader.child(params_pointer, i), nullable=True) for i in range(4)]
    x_value, y_value, z_value = params[4], params[5], params[6]
    px, py, pz = (reader.child(params_pointer, i) for i in (4, 5, 6))
    if frame in GLOBAL_FRAMES:
        x = deg_to_e7(reader.latitude(x_value, px))
        y = deg_to_e7(reader.longitude(y_value, py))
        z = reader.altitude(z_value, pz)
    else:
        # Non-positional items: QGC writes null or raw numbers; MAVSDK reads null as 0.
        x_raw = 0.0 if x_value is None else reader.number(x_value, px)
        y_raw = 0.0 if y_value is None else reader.number(y_value, py)
        z = 0.0 if z_value is None else reader.number(z_value, pz)
        if frame == Frame.MISSION:
            x, y = round(x_raw), round(y_raw)
        else:
            x, y = deg_to_e7(x_raw), deg_to_e7(y_raw)
        for value, where in ((x, px), (y, py)):
            if not -_INT32 - 1 <= value <= _INT32:
                raise reader.fail(where, f"{value} does not fit MISSION_ITEM_INT's int32")
    return MissionItem(
        seq=seq,
        frame=frame,
        command=command,
        current=0,
        autocontinue=int(auto),
        param1=p[0],
        param2=p[1],
        param3=p[2],
        param4=p[3],
        x=x,
        y=y,
        z=z,
    )


def _read_home(reader: JsonReader, mission: dict) -> HomePosition | None:
    pointer = "/mission/plannedHomePosition"
    raw = reader.member(mission, "/mission", "plannedHomePosition", required=False)
    if raw is MISSING or raw is None:
        return None
    values = reader.array(raw, pointer, length=3)
    lat = reader.latitude(values[0], reader.child(pointer, 0))
    lon = reader.longitude(values[1], reader.child(pointer, 1))
    alt = reader.altitude(values[2], reader.child(pointer, 2))
    if (lat, lon, alt) == UNSET_HOME:
        return None
    return HomePosition(lat_deg=lat, lon_deg=lon, alt_amsl_m=alt)


def _fence_item(seq: int, command: int, lat: float, lon: float, p1: float) -> MissionItem:
    return MissionItem(
        seq=seq,
        frame=Frame.GLOBAL,
        command=command,
        param1=p1,
        x=deg_to_e7(lat),
        y=deg_to_e7(lon),
        z=0.0,
        mission_type=MissionType.FENCE,
    )


def _read_fence(reader: JsonReader, root: dict) -> tuple[MissionItem, ...]:
    raw = reader.member(root, "", "geoFence", required=False)
    if raw is MISSING:
        return ()
    fence = reader.obj(raw, "/geoFence")
    _version(reader, fence, "/geoFence", 2)
    items: list[MissionItem] = []
    polygons = reader.member(fence, "/geoFence", "polygons", required=False)
    if polygons is not MISSING:
        polygons = reader.array(polygons, "/geoFence/polygons")
        for index, raw_polygon in enumerate(polygons):
            pointer = f"/geoFence/polygons/{index}"
            polygon = reader.obj(raw_polygon, pointer)
            inclusion = reader.member(polygon, pointer, "inclusion", required=False)
            inclusion = (
                True
                if inclusion is MISSING
                else reader.boolean(inclusion, reader.child(pointer, "inclusion"))
            )
            vertices_pointer = reader.child(pointer, "polygon")
            vertices = reader.array(reader.member(polygon, pointer, "polygon"), vertices_pointer)
            if len(vertices) < 3:
                raise reader.fail(
                    vertices_pointer, f"a polygon needs >= 3 vertices, got {len(vertices)}"
                )
            command = (
                Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION
                if inclusion
                else Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION
            )
            for v_index, raw_vertex in enumerate(vertices):
                v_pointer = reader.child(vertices_pointer, v_index)
                vertex = reader.array(raw_vertex, v_pointer, length=2)
                lat = reader.latitude(vertex[0], reader.child(v_pointer, 0))
                lon = reader.longitude(vertex[1], reader.child(v_pointer, 1))
                items.append(_fence_item(len(items), command, lat, lon, float(len(vertices))))
    circles = reader.member(fence, "/geoFence", "circles", required=False)
    if circles is not MISSING:
        circles = reader.array(circles, "/geoFence/circles")
        for index, raw_circle in enumerate(circles):
            pointer = f"/geoFence/circles/{index}"
            circle = reader.obj(raw_circle, pointer)
            inclusion = reader.boolean(
                reader.member(circle, pointer, "inclusion"), reader.child(pointer, "inclusion")
            )
            shape_pointer = reader.child(pointer, "circle")
            shape = reader.obj(reader.member(circle, pointer, "circle"), shape_pointer)
            center_pointer = reader.child(shape_pointer, "center")
            center = reader.array(
                reader.member(shape, shape_pointer, "center"), center_pointer, length=2
            )
            radius_pointer = reader.child(shape_pointer, "radius")
            radius = reader.number(reader.member(shape, shape_pointer, "radius"), radius_pointer)
            if radius <= 0:
                raise reader.fail(radius_pointer, f"circle radius {radius} must be > 0")
            command = (
                Command.NAV_FENCE_CIRCLE_INCLUSION
                if inclusion
                else Command.NAV_FENCE_CIRCLE_EXCLUSION
            )
            lat = reader.latitude(center[0], reader.child(center_pointer, 0))
            lon = reader.longitude(center[1], reader.child(center_pointer, 1))
            items.append(_fence_item(len(items), command, lat, lon, radius))
    return tuple(items)


def _read_rally(reader: JsonReader, root: dict) -> tuple[MissionItem, ...]:
    raw = reader.member(root, "", "rallyPoints", required=False)
    if raw is MISSING:
        return ()
    rally = reader.obj(raw, "/rallyPoints")
    _version(reader, rally, "/rallyPoints", 2)
    points = reader.member(rally, "/rallyPoints", "points", required=False)
    if points is MISSING:
        return ()
    items = []
    for index, raw_point in enumerate(reader.array(points, "/rallyPoints/points")):
        pointer = f"/rallyPoints/points/{index}"
        point = reader.array(raw_point, pointer, length=3)
        lat = reader.latitude(point[0], reader.child(pointer, 0))
        lon = reader.longitude(point[1], reader.child(pointer, 1))
        alt = reader.altitude(point[2], reader.child(pointer, 2))
        items.append(
            MissionItem(
                seq=index,
                frame=Frame.GLOBAL_RELATIVE_ALT,
                command=Command.NAV_RALLY_POINT,
                x=deg_to_e7(lat),
                y=deg_to_e7(lon),
                z=alt,
                mission_type=MissionType.RALLY,
            )
        )
    return tuple(items)


def _optional_speed(reader: JsonReader, mission: dict, key: str) -> float:
    value = reader.member(mission, "/mission", key, required=False)
    if value is MISSING:
        return 5.0
    speed = reader.number(value, f"/mission/{key}")
    if speed <= 0:
        raise reader.fail(f"/mission/{key}", f"{key} {speed} must be > 0")
    return speed


def loads(data: bytes | str, *, source: str | None = None) -> Mission:
    """Parse ``.plan`` text (bytes or str) into a `Mission`.

    Raises
    ------
    MissionFileError
        Naming `source` and the JSON pointer of the first bad value.
    """
    reader = JsonReader(data, source)
    root = reader.obj(reader.root, "")
    file_type = reader.member(root, "", "fileType")
    if file_type != "Plan":
        raise reader.fail("/fileType", f"fileType must be 'Plan', got {file_type!r}")
    _version(reader, root, "", 1)
    mission = reader.obj(reader.member(root, "", "mission"), "/mission")
    _version(reader, mission, "/mission", 2)
    firmware_type = reader.integer(
        reader.member(mission, "/mission", "firmwareType"), "/mission/firmwareType", 0, 255
    )
    if firmware_type not in _FIRMWARE_OF_TYPE:
        raise reader.fail(
            "/mission/firmwareType",
            f"firmwareType {firmware_type} is not supported (12 PX4, 3 ArduPilot, 0 generic)",
        )
    vehicle_raw = reader.member(mission, "/mission", "vehicleType", required=False)
    vehicle_type = (
        2 if vehicle_raw is MISSING else reader.integer(vehicle_raw, "/mission/vehicleType", 0, 255)
    )
    raw_items = reader.array(reader.member(mission, "/mission", "items"), "/mission/items")
    if len(raw_items) > 65535:
        raise reader.fail("/mission/items", f"{len(raw_items)} items exceed MAVLink's 65535")
    items = [_read_item(reader, raw, f"/mission/items/{i}", i) for i, raw in enumerate(raw_items)]
    if items:
        fields = items[0].as_dict()
        fields["current"] = 1
        items[0] = MissionItem(**fields)
    try:
        result = Mission(
            items=tuple(items),
            fence=_read_fence(reader, root),
            rally=_read_rally(reader, root),
            firmware="px4",
            planned_home=_read_home(reader, mission),
            vehicle_type=vehicle_type,
            cruise_speed_m_s=_optional_speed(reader, mission, "cruiseSpeed"),
            hover_speed_m_s=_optional_speed(reader, mission, "hoverSpeed"),
        )
    except MissionValueError as exc:
        raise MissionFileError(str(exc), path=source, pointer="/mission") from exc
    return result.for_firmware(_FIRMWARE_OF_TYPE[firmware_type])
