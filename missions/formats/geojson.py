"""GeoJSON (RFC 7946) view of a mission, readable back into the same `Mission`.

A FeatureCollection with

- one ``route`` LineString through the positional mission items, ``[lon, lat, alt]`` (GeoJSON
  order; alt relative to home, as the items fly it),
- one Point per item (``role`` ``mission_item`` / ``fence_item`` / ``rally_item``; null
  geometry for non-positional items) whose properties carry the exact ``MISSION_ITEM_INT``
  fields (``seq``, ``command``, ``frame``, ``current``, ``autocontinue``, ``params``
  [p1..p4, null for NaN], ``x`` / ``y`` integers, ``z``, ``mission_type``) plus readable ones
  (``command_name``, ``alt_m``, ``acceptance_radius_m``, ``hold_s`` for waypoints),
- one Polygon per fence polygon (``role`` ``fence_polygon``, ``inclusion``),
- a top-level foreign member ``"mission"`` with firmware, planned home, vehicle type,
  speeds and notes.

Reading rebuilds the mission from the item properties and the ``"mission"`` member; the
LineString, the polygons and the geometries are views for GIS tools and are not read back
(edit the properties, not the geometry).
"""

from __future__ import annotations

from missions.errors import MissionFileError, MissionValueError
from missions.formats._common import GLOBAL_FRAMES
from missions.formats._json import MISSING, JsonReader, dump_json, json_float
from missions.items import Command, MissionItem, MissionType
from missions.mission import FIRMWARES, HomePosition, Mission
from missions.model import e7_to_deg

__all__ = ["FORMAT_NAME", "dumps", "loads"]

FORMAT_NAME = "jps-mission-planner"
_VERSION = 1
_ROLES = {
    "mission_item": ("items", MissionType.MISSION),
    "fence_item": ("fence", MissionType.FENCE),
    "rally_item": ("rally", MissionType.RALLY),
}
_COMMAND_NAMES = {int(c): c.name for c in Command}
_INT32 = (-(2**31), 2**31 - 1)


def _position(item: MissionItem) -> list[float]:
    return [e7_to_deg(item.y), e7_to_deg(item.x), item.z]


def _item_feature(item: MissionItem, role: str) -> dict:
    positional = item.frame in GLOBAL_FRAMES
    properties = {
        "role": role,
        "seq": item.seq,
        "command": item.command,
        "command_name": _COMMAND_NAMES.get(item.command, "UNKNOWN"),
        "frame": item.frame,
        "current": item.current,
        "autocontinue": item.autocontinue,
        "params": [json_float(p) for p in item.params],
        "x": item.x,
        "y": item.y,
        "z": item.z,
        "mission_type": item.mission_type,
    }
    if positional:
        properties["alt_m"] = item.z
    if item.command == Command.NAV_WAYPOINT and item.mission_type == MissionType.MISSION:
        properties["hold_s"] = json_float(item.param1)
        properties["acceptance_radius_m"] = json_float(item.param2)
    geometry = {"type": "Point", "coordinates": _position(item)} if positional else None
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _fence_polygons(fence: tuple[MissionItem, ...]) -> list[dict]:
    features = []
    index = 0
    polygon_commands = (
        Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    )
    while index < len(fence):
        item = fence[index]
        count = item.param1
        if (
            item.command in polygon_commands
            and count.is_integer()
            and 3 <= count <= len(fence) - index
        ):
            vertices = fence[index : index + int(count)]
            ring = [[e7_to_deg(v.y), e7_to_deg(v.x)] for v in vertices]
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Polygon", "coordinates": [[*ring, ring[0]]]},
                    "properties": {
                        "role": "fence_polygon",
                        "inclusion": item.command == Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                        "first_seq": item.seq,
                    },
                }
            )
            index += int(count)
        else:
            index += 1
    return features


def dumps(mission: Mission) -> str:
    """The GeoJSON text for `mission`."""
    features = []
    route = [_position(i) for i in mission.real_items if i.frame in GLOBAL_FRAMES]
    if len(route) >= 2:
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": route},
                "properties": {"role": "route", "alt_reference": "home"},
            }
        )
    features += _fence_polygons(mission.fence)
    for role, (name, _) in _ROLES.items():
        features += [_item_feature(item, role) for item in getattr(mission, name)]
    home = mission.planned_home
    document = {
        "type": "FeatureCollection",
        "mission": {
            "format": FORMAT_NAME,
            "version": _VERSION,
            "firmware": mission.firmware,
            "planned_home": None
            if home is None
            else {"lat_deg": home.lat_deg, "lon_deg": home.lon_deg, "alt_amsl_m": home.alt_amsl_m},
            "vehicle_type": mission.vehicle_type,
            "cruise_speed_m_s": mission.cruise_speed_m_s,
            "hover_speed_m_s": mission.hover_speed_m_s,
            "notes": list(mission.notes),
        },
        "features": features,
    }
    return dump_json(document)


def _read_item(reader: JsonReader, properties: dict, pointer: str, kind: int) -> MissionItem:
    def get(key, low=None, high=None):
        value = reader.member(properties, pointer, key)
        where = reader.child(pointer, key)
        return reader.integer(value, where, low, high)

    params_pointer = reader.child(pointer, "params")
    params = reader.array(reader.member(properties, pointer, "params"), params_pointer, length=4)
    p = [reader.number(params[i], reader.child(params_pointer, i), nullable=True) for i in range(4)]
    z = reader.altitude(reader.member(properties, pointer, "z"), reader.child(pointer, "z"))
    frame = get("frame", 0, 255)
    x, y = get("x", *_INT32), get("y", *_INT32)
    if frame in GLOBAL_FRAMES:
        if not -900_000_000 <= x <= 900_000_000:
            raise reader.fail(
                reader.child(pointer, "x"), f"latitude {x / 1e7} is outside [-90, 90]"
            )
        if not -1_800_000_000 <= y <= 1_800_000_000:
            raise reader.fail(
                reader.child(pointer, "y"), f"longitude {y / 1e7} is outside [-180, 180]"
            )
    mission_type = get("mission_type", 0, 255)
    if mission_type != kind:
        raise reader.fail(
            reader.child(pointer, "mission_type"),
            f"mission_type {mission_type} does not match role {properties.get('role')!r}",
        )
    return MissionItem(
        seq=get("seq", 0, 65535),
        frame=frame,
        command=get("command", 0, 65535),
        current=get("current", 0, 255),
        autocontinue=get("autocontinue", 0, 255),
        param1=p[0],
        param2=p[1],
        param3=p[2],
        param4=p[3],
        x=x,
        y=y,
        z=z,
        mission_type=mission_type,
    )


def _read_home(reader: JsonReader, meta: dict) -> HomePosition | None:
    raw = reader.member(meta, "/mission", "planned_home")
    if raw is None:
        return None
    pointer = "/mission/planned_home"
    home = reader.obj(raw, pointer)
    lat = reader.latitude(reader.member(home, pointer, "lat_deg"), f"{pointer}/lat_deg")
    lon = reader.longitude(reader.member(home, pointer, "lon_deg"), f"{pointer}/lon_deg")
    alt = reader.altitude(reader.member(home, pointer, "alt_amsl_m"), f"{pointer}/alt_amsl_m")
    return HomePosition(lat_deg=lat, lon_deg=lon, alt_amsl_m=alt)


def loads(data: bytes | str, *, source: str | None = None) -> Mission:
    """Parse our GeoJSON back into the `Mission` it was written from.

    Raises
    ------
    MissionFileError
        Naming `source` and the JSON pointer of the first bad value.
    """
    reader = JsonReader(data, source)
    root = reader.obj(reader.root, "")
    if reader.member(root, "", "type") != "FeatureCollection":
        raise reader.fail("/type", "expected a GeoJSON FeatureCollection")
    meta = reader.obj(reader.member(root, "", "mission"), "/mission")
    if reader.member(meta, "/mission", "format") != FORMAT_NAME:
        raise reader.fail("/mission/format", f"not a {FORMAT_NAME} mission GeoJSON")
    version = reader.integer(
        reader.member(meta, "/mission", "version"), "/mission/version", 0, 1 << 30
    )
    if version != _VERSION:
        raise reader.fail("/mission/version", f"version {version} is not supported")
    firmware = reader.string(reader.member(meta, "/mission", "firmware"), "/mission/firmware")
    if firmware not in FIRMWARES:
        raise reader.fail("/mission/firmware", f"firmware must be one of {FIRMWARES}")
    notes_raw = reader.array(reader.member(meta, "/mission", "notes"), "/mission/notes")
    notes = tuple(reader.string(n, f"/mission/notes/{i}") for i, n in enumerate(notes_raw))
    speeds = {}
    for key in ("cruise_speed_m_s", "hover_speed_m_s"):
        speeds[key] = reader.number(reader.member(meta, "/mission", key), f"/mission/{key}")
        if speeds[key] <= 0:
            raise reader.fail(f"/mission/{key}", f"{key} must be > 0")
    vehicle_type = reader.integer(
        reader.member(meta, "/mission", "vehicle_type"), "/mission/vehicle_type", 0, 255
    )
    lists: dict[str, list[MissionItem]] = {"items": [], "fence": [], "rally": []}
    features = reader.array(reader.member(root, "", "features"), "/features")
    for index, raw_feature in enumerate(features):
        pointer = f"/features/{index}"
        feature = reader.obj(raw_feature, pointer)
        properties = reader.member(feature, pointer, "properties", required=False)
        if not isinstance(properties, dict):
            if properties is MISSING or properties is None:
                continue
            raise reader.fail(f"{pointer}/properties", "expected an object or null")
        role = properties.get("role")
        if not isinstance(role, str) or role not in _ROLES:
            continue  # the route, fence polygons and anything a GIS tool added
        name, kind = _ROLES[role]
        item = _read_item(reader, properties, f"{pointer}/properties", kind)
        expected = len(lists[name])
        if item.seq != expected:
            raise reader.fail(
                f"{pointer}/properties/seq",
                f"{role} seq {item.seq} out of order: expected {expected}",
            )
        lists[name].append(item)
    try:
        return Mission(
            items=tuple(lists["items"]),
            fence=tuple(lists["fence"]),
            rally=tuple(lists["rally"]),
            firmware=firmware,
            planned_home=_read_home(reader, meta),
            vehicle_type=vehicle_type,
            notes=notes,
            **speeds,
        )
    except MissionValueError as exc:
        raise MissionFileError(str(exc), path=source, pointer="/mission") from exc
