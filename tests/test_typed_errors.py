"""Bad arguments to public functions raise the package's own error, not a bare builtin.

Each error is also the matching builtin (`MissionValueError` is a `ValueError`), so existing
``except ValueError`` code keeps working, and ``missionctl`` maps the root to its documented
exit code instead of "internal error" (exit 1, which is kept for real bugs).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavlink_bridge._trajectory import Trajectory
from mavlink_bridge.errors import BridgeError, BridgeValueError, FlightCheckError
from mavlink_bridge.loopback import FaultSpec, FlightParams, LoopbackAutopilot
from mavlink_bridge.loopback.transfer import VehicleTimings
from mavlink_bridge.loopback.vehicle import HeartbeatState
from missionctl.cli import _exit_code
from missions.errors import MissionError, MissionTypeError, MissionValueError
from missions.firmware import profile_of
from missions.geofence import polygon_items
from missions.items import MissionItem


@pytest.mark.parametrize("make", [
    lambda: MissionItem(seq=0, frame=999, command=16),
    lambda: MissionItem(seq=0, frame=3, command=16, z=math.nan),
    lambda: MissionItem(seq=0, frame=3, command=16, param1=math.inf),
    lambda: polygon_items(np.array([47.0, 47.1]), np.array([8.0, 8.0]), inclusion=True),
    lambda: profile_of("apm"),
    lambda: MissionItem(seq=0, frame=3, command=16, x="47.1"),
    lambda: MissionItem(seq=0, frame=3, command=16, param1="2"),
], ids=["frame", "nan-z", "inf-param", "two-vertex-fence", "firmware", "str-x", "str-param"])
def test_bad_mission_values_raise_mission_errors(make):
    with pytest.raises((MissionValueError, MissionTypeError)) as caught:
        make()
    assert isinstance(caught.value, (ValueError, TypeError))
    assert _exit_code(caught.value) == 2


@pytest.mark.parametrize("make", [
    lambda: LoopbackAutopilot("px4", capacity=-1),
    lambda: LoopbackAutopilot("px4", listen="nowhere"),
    lambda: LoopbackAutopilot("px4", readback="exact"),
    lambda: FlightParams(profile="px4", cruise_speed_m_s=0.0),
    lambda: FaultSpec(loss=1.5),
    lambda: VehicleTimings(request_interval_s=-1.0, transfer_timeout_s=1.0),
    lambda: HeartbeatState(base_mode=256),
], ids=["capacity", "listen", "readback", "cruise-speed", "loss", "timing", "heartbeat"])
def test_bad_vehicle_arguments_raise_bridge_value_errors(make):
    with pytest.raises(BridgeValueError) as caught:
        make()
    assert isinstance(caught.value, ValueError)
    assert _exit_code(caught.value) == 2


def _room():
    from planner import OccupancyGrid

    return OccupancyGrid(blocked=np.zeros((4, 5), dtype=bool), resolution_m=0.5)


def _plan(**kw):
    from planner import DroneSpec, inflate, plan_path

    inflated = inflate(_room(), DroneSpec(radius_m=0.2, safety_margin_m=0.1))
    return plan_path(inflated, (0, 0), (4, 3), **kw)


def _argument_cases():
    from planner import DroneSpec, JumpPointSearch, OccupancyGrid, clearance_field, inflate

    drone = DroneSpec(radius_m=0.2, safety_margin_m=0.1)
    return [
        ("grid-1d", lambda: OccupancyGrid(blocked=np.zeros(5, dtype=bool))),
        ("resolution", lambda: OccupancyGrid(blocked=np.zeros((2, 2), dtype=bool),
                                             resolution_m=0.0)),
        ("mode", lambda: inflate(_room(), drone, mode="paper")),
        ("edge", lambda: inflate(_room(), drone, edge="torus")),
        ("jps-dtype", lambda: JumpPointSearch(np.ones((3, 3), dtype=np.int8))),
        ("field-edge", lambda: clearance_field(np.zeros((3, 3), dtype=bool), 1.0, edge="x")),
        ("snap", lambda: _plan(snap_within_m=-1.0)),
    ]


@pytest.mark.parametrize("case", _argument_cases(), ids=lambda case: case[0])
def test_bad_planner_arguments_raise_planner_errors(case):
    from planner.errors import PlannerArgumentError, PlannerError

    with pytest.raises(PlannerArgumentError) as caught:
        case[1]()
    assert isinstance(caught.value, PlannerError) and isinstance(caught.value, ValueError)
    assert _exit_code(caught.value) == 2


def test_a_wrong_type_to_the_planner_is_a_planner_type_error():
    from planner import DroneSpec, inflate
    from planner.errors import PlannerError, PlannerTypeError

    with pytest.raises(PlannerTypeError) as caught:
        inflate(np.zeros((3, 3), dtype=bool), DroneSpec(radius_m=0.2, safety_margin_m=0.1))
    assert isinstance(caught.value, PlannerError) and isinstance(caught.value, TypeError)
    assert _exit_code(caught.value) == 2


def test_the_planner_raises_no_bare_builtin_errors():
    # Every raise in planner/ is one of the planner's own errors (an AST walk, not a grep:
    # a re-raise of a caught error is fine, a new ValueError is not).
    import ast
    from pathlib import Path

    bare = {"ValueError", "TypeError", "KeyError", "RuntimeError", "IndexError"}
    found = []
    for path in sorted((Path(__file__).parents[1] / "planner").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                call = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(call, ast.Name) and call.id in bare:
                    found.append(f"{path.name}:{node.lineno} {call.id}")
    assert found == []


def test_measuring_a_flight_that_never_happened_is_a_flight_check_error():
    from missionctl.pipeline import trajectory_clearance
    from missions.georef import GeoReference
    from planner import OccupancyGrid

    empty = Trajectory(time_s=[], lat_deg=[], lon_deg=[], alt_m=[], east_m=[], north_m=[])
    grid = OccupancyGrid(blocked=np.zeros((3, 3), dtype=bool))
    georef = GeoReference(origin_lat_deg=47.0, origin_lon_deg=8.0, resolution_m=1.0,
                          map_height_cells=3)
    with pytest.raises(FlightCheckError) as caught:
        trajectory_clearance(empty, grid, georef)
    assert isinstance(caught.value, BridgeError)
    assert _exit_code(caught.value) == 5


def test_a_plain_builtin_error_is_still_an_internal_error():
    # The CLI keeps exit 1 for what is not one of our errors: a bug, not bad input.
    assert _exit_code(ValueError("a bug")) is None
    assert not issubclass(ValueError, MissionError)
