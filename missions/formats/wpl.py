"""QGC WPL 110 ``.waypoints`` (Mission Planner, MAVProxy, pymavlink ``mavwp``).

::

    QGC WPL 110
    0<TAB>0<TAB>0<TAB>16<TAB>0<TAB>0<TAB>0<TAB>0<TAB>47.3976000000<TAB>8.5455000000<TAB>488.0<TAB>1
    1<TAB>1<TAB>3<TAB>22<TAB>...

Twelve TAB-separated columns: index, current, frame, command, p1, p2, p3, p4, lat, lon, alt,
autocontinue.

- Row 0 is the home (frame 0, command 16, AMSL altitude), as Mission Planner writes and
  ArduPilot numbers its missions. An ArduPilot `Mission` is written as it is (its seq-0
  placeholder is row 0); a PX4 mission gets its planned home as row 0 and its items from
  row 1 (index = PX4 seq + 1). The file does not say which firmware it was for: reading
  takes ``firmware`` ("ardupilot" by default) and drops row 0 into `Mission.planned_home`
  for PX4. A 0 / 0 / 0 home row means "no home" (`planned_home` None).
- lat / lon are degrees with 10 decimals for global frames (degE7 exactly, where pymavlink's
  own writer keeps 6), the raw x / y integers for other frames (as MAVSDK's importer reads
  them); params and altitude are written shortest-exact (``repr``), NaN as ``NaN``.
- Only mission items: the format has no geofence, rally points, speeds or notes.
- Reading is as lenient as ``mavwp`` about separators (any whitespace) and ``#`` comment
  lines, and strict about everything else.
"""

from __future__ import annotations

import math

from missions.errors import MissionFileError, MissionValueError
from missions.firmware import ARDUPILOT, profile_of
from missions.formats._common import GLOBAL_FRAMES, UNSET_HOME, decode_text
from missions.items import Command, Frame, MissionItem
from missions.mission import FIRMWARES, HomePosition, Mission
from missions.model import deg_to_e7, e7_to_deg

__all__ = ["HEADER", "dumps", "loads"]

HEADER = "QGC WPL 110"
_COLUMNS = 12
_INT32 = (-(2**31), 2**31 - 1)


def _number(value: float) -> str:
    if math.isnan(value):
        return "NaN"
    # repr is the shortest text that reads back to the same double.
    return repr(float(value))


def _row(index: int, item: MissionItem) -> str:
    if item.frame in GLOBAL_FRAMES:
        lat, lon = f"{e7_to_deg(item.x):.10f}", f"{e7_to_deg(item.y):.10f}"
    else:
        lat, lon = str(item.x), str(item.y)
    columns = [
        str(index),
        str(item.current),
        str(item.frame),
        str(item.command),
        *(_number(p) for p in item.params),
        lat,
        lon,
        _number(item.z),
        str(item.autocontinue),
    ]
    return "\t".join(columns)


def dumps(mission: Mission) -> str:
    """The ``.waypoints`` text for `mission` (mission items only)."""
    rows = mission.for_firmware(ARDUPILOT.name).items if mission.items else ()
    if not rows and mission.planned_home is not None:
        rows = (mission.home_placeholder(),)
    lines = [HEADER, *(_row(i, item) for i, item in enumerate(rows))]
    return "\n".join(lines) + "\n"


def _parse_int(text: str, low: int, high: int, what: str, source, line: int) -> int:
    try:
        value = int(text, 10)
    except ValueError:
        raise MissionFileError(
            f"{what}: {text[:40]!r} is not an integer", path=source, line=line
        ) from None
    if not low <= value <= high:
        raise MissionFileError(
            f"{what}: {value} is outside [{low}, {high}]", path=source, line=line
        )
    return value


def _parse_float(text: str, what: str, source, line: int, *, allow_nan: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        raise MissionFileError(
            f"{what}: {text[:40]!r} is not a number", path=source, line=line
        ) from None
    if math.isnan(value):
        if not allow_nan:
            raise MissionFileError(f"{what} is NaN: it must be a number", path=source, line=line)
        return value
    if math.isinf(value):
        raise MissionFileError(f"{what} is infinite", path=source, line=line)
    return value


def _parse_row(fields: list[str], expected_index: int, source, line: int) -> MissionItem:
    if len(fields) != _COLUMNS:
        raise MissionFileError(
            f"{len(fields)} columns, expected {_COLUMNS} (index, current, frame, command, "
            "p1..p4, lat, lon, alt, autocontinue)",
            path=source,
            line=line,
        )
    index = _parse_int(fields[0], 0, 65535, "index", source, line)
    if index != expected_index:
        raise MissionFileError(
            f"index {index} out of order: expected {expected_index}", path=source, line=line
        )
    current = _parse_int(fields[1], 0, 255, "current", source, line)
    frame = _parse_int(fields[2], 0, 255, "frame", source, line)
    command = _parse_int(fields[3], 0, 65535, "command", source, line)
    params = [
        _parse_float(fields[4 + i], f"param{i + 1}", source, line, allow_nan=True) for i in range(4)
    ]
    z = _parse_float(fields[10], "altitude", source, line, allow_nan=False)
    autocontinue = _parse_int(fields[11], 0, 255, "autocontinue", source, line)
    lat = _parse_float(fields[8], "latitude", source, line, allow_nan=False)
    lon = _parse_float(fields[9], "longitude", source, line, allow_nan=False)
    if frame in GLOBAL_FRAMES:
        if not -90.0 <= lat <= 90.0:
            raise MissionFileError(f"latitude {lat} is outside [-90, 90]", path=source, line=line)
        if not -180.0 <= lon <= 180.0:
            raise MissionFileError(
                f"longitude {lon} is outside [-180, 180]", path=source, line=line
            )
        x, y = deg_to_e7(lat), deg_to_e7(lon)
    else:
        x, y = round(lat), round(lon)
        for value, what in ((x, "x"), (y, "y")):
            if not _INT32[0] <= value <= _INT32[1]:
                raise MissionFileError(
                    f"{what} {value} does not fit MISSION_ITEM_INT's int32", path=source, line=line
                )
    if index == 0 and command == 0:
        # Mission Planner writes its home row with command 0 in some versions (mavwp fixes it
        # up the same way).
        command = int(Command.NAV_WAYPOINT)
    return MissionItem(
        seq=index,
        frame=frame,
        command=command,
        current=current,
        autocontinue=autocontinue,
        param1=params[0],
        param2=params[1],
        param3=params[2],
        param4=params[3],
        x=x,
        y=y,
        z=z,
    )


def _home_of(row: MissionItem) -> HomePosition | None:
    if row.frame not in GLOBAL_FRAMES:
        return None
    lat, lon = e7_to_deg(row.x), e7_to_deg(row.y)
    if (lat, lon, row.z) == UNSET_HOME:
        return None
    return HomePosition(lat_deg=lat, lon_deg=lon, alt_amsl_m=row.z)


def loads(data: bytes | str, *, source: str | None = None, firmware: str = "ardupilot") -> Mission:
    """Parse ``.waypoints`` text into a `Mission` numbered for `firmware`.

    Raises
    ------
    MissionFileError
        Naming `source` and the 1-based line of the first bad value.
    """
    if firmware not in FIRMWARES:
        raise MissionValueError(f"firmware must be one of {FIRMWARES}, got {firmware!r}")
    text = decode_text(data, source)
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        found = lines[0].strip()[:40] if lines else ""
        raise MissionFileError(f"first line must be {HEADER!r}, got {found!r}", path=source, line=1)
    rows: list[MissionItem] = []
    row_lines: list[int] = []
    for number, raw in enumerate(lines[1:], start=2):
        stripped = raw.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if len(rows) >= 65536:
            raise MissionFileError("more than 65536 rows", path=source, line=number)
        rows.append(_parse_row(stripped.split(), len(rows), source, number))
        row_lines.append(number)
    if not rows:
        return Mission(firmware=firmware)
    if rows[0].frame != Frame.GLOBAL or rows[0].command != Command.NAV_WAYPOINT:
        raise MissionFileError(
            f"row 0 must be the home (frame 0, command 16), got frame {rows[0].frame} "
            f"command {rows[0].command}",
            path=source,
            line=row_lines[0],
        )
    home = _home_of(rows[0])
    mission = Mission(items=tuple(rows), firmware="ardupilot", planned_home=home)
    mission = mission.for_firmware(firmware)
    if mission.real_items and not any(item.current for item in mission.items):
        # Mission Planner flags only its home row current; read as PX4 that row is gone,
        # and MAVSDK / PX4 want exactly one current item: the first real one, as QGC does.
        index = profile_of(mission.firmware).first_real_seq
        items = list(mission.items)
        items[index] = MissionItem(**{**items[index].as_dict(), "current": 1})
        mission = Mission(items=tuple(items), firmware=mission.firmware, planned_home=home)
    return mission
