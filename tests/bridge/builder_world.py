"""Builder-made missions on a small planned map, for readback tests against firmware models."""

from __future__ import annotations

import numpy as np

import planner
from missions import END_ACTIONS, FIRMWARES, FlightSettings, GeoReference, Mission, build_mission


def builder_mission(firmware: str, end_action: str, *, fence: str = "obstacles") -> Mission:
    """A two-leg route around a wall on a 24 x 24 map, planned and built as an operator would.

    Odd values on purpose: a 12.3456 m cruise altitude (ArduPilot keeps whole centimetres)
    and a 2.7 s hold at the intermediate goal (ArduCopter keeps whole seconds).
    """
    blocked = np.zeros((24, 24), dtype=bool)
    blocked[4:18, 11:13] = True  # a wall the route must go around
    blocked[19:21, 3:5] = True  # a second obstacle, for a second exclusion polygon
    grid = planner.OccupancyGrid(blocked=blocked, resolution_m=1.0)
    drone = planner.DroneSpec(radius_m=0.4, safety_margin_m=0.2)
    inflated = planner.inflate(grid, drone, mode="local")
    legs = [
        planner.plan_path(inflated, (4, 10), (8, 20)),
        planner.plan_path(inflated, (8, 20), (19, 6)),
    ]
    georef = GeoReference(
        origin_lat_deg=47.397742, origin_lon_deg=8.545594, resolution_m=1.0,
        map_height_cells=24, home_alt_amsl_m=488.0,
    )  # fmt: skip
    settings = FlightSettings(
        cruise_alt_m=12.3456, cruise_speed_m_s=4.0, firmware=firmware, end_action=end_action,
        hold_s=2.7, fence=fence,
    )  # fmt: skip
    return build_mission(legs, inflated, georef, drone, settings)


def all_builder_missions():
    """(firmware, end_action, mission) for both flavours and every end action."""
    for firmware in FIRMWARES:
        for end_action in END_ACTIONS:
            yield firmware, end_action, builder_mission(firmware, end_action)
