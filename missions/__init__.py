"""Geo-referenced waypoint missions and the files PX4 / ArduPilot users exchange.

The mission model, the file formats, the geofence and the scenarios import nothing of the
planner. The GridPath -> Mission builder (`build_mission`, `plan_legs`, `FlightSettings`,
`END_ACTIONS`, `FENCE_MODES`; module `missions.builder`) does, so it is imported on first use
(PEP 562): reading, writing or uploading a mission file never loads the planner or numba.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from missions.errors import (
    GeoReferenceError,
    MissionError,
    MissionFileError,
    MissionValueError,
    ScenarioError,
    SiteEndpointError,
    SiteFileError,
)
from missions.formats import (
    FORMATS,
    dumps_mission,
    loads_mission,
    not_kept,
    read_mission,
    write_mission,
)
from missions.geofence import Geofence, build_geofence
from missions.georef import GeoReference
from missions.items import Command, Frame, MissionItem, MissionType
from missions.mission import FIRMWARES, HomePosition, Mission
from missions.model import (
    ChangeSpeed,
    FenceVertex,
    Land,
    LoiterUnlimited,
    RawItem,
    ReturnToLaunch,
    Takeoff,
    Waypoint,
    from_item,
    to_item,
)
from missions.scenario import (
    DEFAULT_SCENARIO,
    Scenario,
    bundled_scenarios,
    load_scenario,
    parse_scenario,
    resolve_scenario,
    scenario_schema,
)

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and IDEs
    from missions.builder import (
        END_ACTIONS,
        FENCE_MODES,
        FlightSettings,
        build_mission,
        build_mission_flown,
        plan_legs,
    )

_BUILDER_NAMES = (
    "END_ACTIONS", "FENCE_MODES", "FlightSettings", "build_mission", "build_mission_flown",
    "plan_legs",
)  # fmt: skip

__all__ = [
    "DEFAULT_SCENARIO",
    "END_ACTIONS",
    "FENCE_MODES",
    "FIRMWARES",
    "FORMATS",
    "ChangeSpeed",
    "Command",
    "FenceVertex",
    "FlightSettings",
    "Frame",
    "GeoReference",
    "GeoReferenceError",
    "Geofence",
    "HomePosition",
    "Land",
    "LoiterUnlimited",
    "Mission",
    "MissionError",
    "MissionFileError",
    "MissionItem",
    "MissionType",
    "MissionValueError",
    "RawItem",
    "ReturnToLaunch",
    "Scenario",
    "ScenarioError",
    "SiteEndpointError",
    "SiteFileError",
    "Takeoff",
    "Waypoint",
    "build_geofence",
    "build_mission",
    "build_mission_flown",
    "bundled_scenarios",
    "dumps_mission",
    "from_item",
    "load_scenario",
    "loads_mission",
    "not_kept",
    "parse_scenario",
    "plan_legs",
    "read_mission",
    "resolve_scenario",
    "scenario_schema",
    "to_item",
    "write_mission",
]


def __getattr__(name: str):
    if name in _BUILDER_NAMES:
        value = getattr(importlib.import_module("missions.builder"), name)
        globals()[name] = value  # later lookups are plain module attributes
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
