"""Geo-referenced waypoint missions and the files PX4 / ArduPilot users exchange."""

from missions.builder import END_ACTIONS, FENCE_MODES, FlightSettings, build_mission, plan_legs
from missions.errors import (
    GeoReferenceError,
    MissionError,
    MissionFileError,
    MissionValueError,
    ScenarioError,
)
from missions.formats import FORMATS, dumps_mission, loads_mission, read_mission, write_mission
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

__all__ = [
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
    "ScenarioError",
    "Takeoff",
    "Waypoint",
    "build_geofence",
    "build_mission",
    "dumps_mission",
    "from_item",
    "loads_mission",
    "plan_legs",
    "read_mission",
    "to_item",
    "write_mission",
]
