"""Mission file formats: QGC .plan, QGC WPL 110 .waypoints, GeoJSON.

`read_mission` / `write_mission` choose the format by extension. Readers raise only
`MissionError` subclasses (`MissionFileError` with the file and line or JSON pointer);
writers render the whole file first and then replace the target atomically, so a failed
write never truncates an existing file.

What each format keeps:

============  =======  =====  =====  ========  ======  =====
format        items    fence  rally  firmware  speeds  notes
============  =======  =====  =====  ========  ======  =====
.plan         yes [1]  yes    yes    yes       yes     no
.waypoints    yes      no     no     no [2]    no      no
.geojson      yes      yes    yes    yes       yes     yes
============  =======  =====  =====  ========  ======  =====

[1] no ``current`` flag (the first real item is current), autocontinue as a boolean, the
    ArduPilot seq-0 item rebuilt from ``plannedHomePosition``, fence polygons before circles.
[2] the caller says which firmware numbering to read (default ArduPilot, the format's own).

`write_mission` returns what the chosen format dropped (`not_kept`), so a caller can tell the
user instead of losing a geofence silently.
"""

from __future__ import annotations

import os
from pathlib import Path

from missions.errors import MissionFileError
from missions.firmware import profile_of
from missions.formats import geojson, qgc_plan, wpl
from missions.formats._common import read_bytes, write_atomic
from missions.mission import FIRMWARES, Mission

__all__ = [
    "FORMATS",
    "dumps_mission",
    "loads_mission",
    "not_kept",
    "read_mission",
    "write_atomic",
    "write_mission",
]

FORMATS = {".plan": qgc_plan, ".waypoints": wpl, ".geojson": geojson}


def _format_of(path: str | os.PathLike) -> str:
    suffix = Path(os.fspath(path)).suffix.lower()
    if suffix not in FORMATS:
        raise MissionFileError(
            f"unknown mission file extension {suffix or '(none)'!r}; use one of "
            f"{', '.join(FORMATS)}",
            path=os.fspath(path),
        )
    return suffix


def loads_mission(
    data: bytes | str, fmt: str, *, source: str | None = None, firmware: str | None = None
) -> Mission:
    """Parse mission text of format `fmt` (``".plan"``, ``".waypoints"``, ``".geojson"``)."""
    if fmt not in FORMATS:
        raise MissionFileError(f"unknown mission format {fmt!r}", path=source)
    if firmware is not None and firmware not in FIRMWARES:
        raise MissionFileError(f"firmware must be one of {FIRMWARES}, got {firmware!r}")
    if fmt == ".waypoints":
        return wpl.loads(data, source=source, firmware=firmware or "ardupilot")
    mission = FORMATS[fmt].loads(data, source=source)
    return mission if firmware is None else mission.for_firmware(firmware)


def dumps_mission(mission: Mission, fmt: str) -> str:
    """Render `mission` in format `fmt`."""
    if fmt not in FORMATS:
        raise MissionFileError(f"unknown mission format {fmt!r}")
    return FORMATS[fmt].dumps(mission)


def not_kept(mission: Mission, fmt: str) -> tuple[str, ...]:
    """What of `mission` a file of format `fmt` cannot hold (empty: it reads back equal)."""
    if fmt not in FORMATS:
        raise MissionFileError(f"unknown mission format {fmt!r}")
    lost = []
    if fmt == ".geojson":
        return ()
    if mission.notes:
        lost.append(f"{len(mission.notes)} builder notes")
    if fmt == ".waypoints":
        if mission.fence:
            lost.append(f"the geofence ({len(mission.fence)} items)")
        if mission.rally:
            lost.append(f"{len(mission.rally)} rally points")
        lost.append(f"the firmware ({mission.firmware}); say it when reading")
        return tuple(lost)
    real = mission.real_items
    if any(item.current != int(index == 0) for index, item in enumerate(real)):
        lost.append("current flags (a .plan makes the first item current)")
    if any(item.autocontinue > 1 for item in real):
        lost.append("autocontinue values above 1 (a .plan stores a boolean)")
    placeholder = mission.home_placeholder()
    home_row = profile_of(mission.firmware).home_row
    if home_row and mission.items and mission.items[0] != placeholder:
        lost.append("the seq-0 item, which is not the planned-home placeholder")
    return tuple(lost)


def read_mission(path: str | os.PathLike, *, firmware: str | None = None) -> Mission:
    """Read a mission file; the format follows the extension.

    Parameters
    ----------
    path : path-like
        ``.plan``, ``.waypoints`` or ``.geojson``.
    firmware : {"px4", "ardupilot"} or None
        Number the result for this firmware (see `Mission.for_firmware`). ``.waypoints``
        files do not record it and are read as ArduPilot unless told otherwise.

    Raises
    ------
    MissionFileError
        Unknown extension, unreadable file, or malformed content (with file and line or
        JSON pointer).
    """
    fmt = _format_of(path)
    name = os.fspath(path)
    return loads_mission(read_bytes(name), fmt, source=name, firmware=firmware)


def write_mission(mission: Mission, path: str | os.PathLike) -> tuple[str, ...]:
    """Write `mission` atomically; the format follows the extension.

    Returns
    -------
    tuple of str
        What the format could not keep (`not_kept`), for the caller to tell the user;
        empty when the file reads back as the same mission.

    Raises
    ------
    MissionFileError
        Unknown extension, missing directory, or an OS error while writing (the existing
        file, if any, is left as it was).
    MissionValueError
        The mission cannot be represented in the format (e.g. a fence item with no .plan
        form).
    """
    fmt = _format_of(path)
    write_atomic(path, dumps_mission(mission, fmt))
    return not_kept(mission, fmt)
