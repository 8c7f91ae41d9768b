"""Geo-referenced waypoint missions and the files PX4 / ArduPilot users exchange."""

from missions.errors import GeoReferenceError, MissionError, MissionFileError, MissionValueError
from missions.items import Command, Frame, MissionItem, MissionType
from missions.mission import FIRMWARES, HomePosition, Mission

__all__ = [
    "FIRMWARES",
    "Command",
    "Frame",
    "GeoReferenceError",
    "HomePosition",
    "Mission",
    "MissionError",
    "MissionFileError",
    "MissionItem",
    "MissionType",
    "MissionValueError",
]
