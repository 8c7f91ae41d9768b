"""The simulated flight: a point-mass vehicle flying the stored mission, on a fake clock."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pymap3d
import pytest

from mavlink_bridge.loopback.flight import (
    ARDUCOPTER_MODES,
    PX4_MODES,
    FlightParams,
    FlightSimulator,
    Trajectory,
)
from mavlink_bridge.loopback.transfer import WritableMissionStore
from mavlink_bridge.loopback.vehicle import MAV_MODE_FLAG_SAFETY_ARMED, VehicleModel
from missions.items import Command, Frame, MissionItem
from missions.mission import HomePosition

HOME = HomePosition(lat_deg=47.3977, lon_deg=8.5456, alt_amsl_m=488.0)
ARM = (1, 0, 0, 0, 0, 0, 0)
START = (0, 0, 0, 0, 0, 0, 0)


def at(seq: int, east: float, north: float, *, alt: float = 5.0, command=Command.NAV_WAYPOINT,
       radius: float = 0.5, hold: float = 0.0) -> MissionItem:
    lat, lon, _ = pymap3d.enu2geodetic(east, north, 0.0, HOME.lat_deg, HOME.lon_deg,
                                       HOME.alt_amsl_m)
    return MissionItem(seq=seq, frame=Frame.GLOBAL_RELATIVE_ALT_INT, command=command,
                       param1=hold, param2=radius, x=round(float(lat) * 1e7),
                       y=round(float(lon) * 1e7), z=alt)


def square_mission(*, end: str = "land", radius: float = 0.5, hold_at_3: float = 0.0,
                   ardupilot: bool = False) -> list[MissionItem]:
    items = [
        MissionItem(seq=0, frame=Frame.GLOBAL_RELATIVE_ALT, command=Command.NAV_TAKEOFF, z=5.0),
        MissionItem(seq=1, frame=Frame.MISSION, command=Command.DO_CHANGE_SPEED, param1=1,
                    param2=4.0, param3=-1),
        at(2, 20, 0, radius=radius),
        at(3, 20, 20, radius=radius, hold=hold_at_3),
        at(4, 0, 20, radius=radius),
    ]
    if end == "land":
        items.append(at(5, 0, 0, command=Command.NAV_LAND, alt=0.0, radius=0.0))
    elif end == "rtl":
        items.append(MissionItem(seq=5, frame=Frame.MISSION,
                                 command=Command.NAV_RETURN_TO_LAUNCH))
    else:
        items.append(at(5, 0, 0, command=Command.NAV_LOITER_UNLIM))
    if ardupilot:
        home = MissionItem(seq=0, frame=Frame.GLOBAL, command=Command.NAV_WAYPOINT,
                           x=round(HOME.lat_deg * 1e7), y=round(HOME.lon_deg * 1e7),
                           z=HOME.alt_amsl_m)
        items = [home, *items]
    return items


def store_with(items) -> WritableMissionStore:
    store = WritableMissionStore()
    store.replace_items(0, tuple(items))
    return store


class Flight:
    """Drives a simulator with a fake clock, collecting every message it emits."""

    def __init__(self, sim: FlightSimulator, store, *, dt: float = 0.05) -> None:
        self.sim, self.store, self.dt, self.now = sim, store, dt, 0.0
        self.messages: list = []
        self.events: list[tuple[float, object, tuple]] = []  # (sim time, message, position)
        self.sim.tick(self.now, store)

    def run(self, *, until=lambda sim: sim.flight_finished, limit_s: float = 300.0) -> None:
        deadline = self.now + limit_s
        while not until(self.sim) and self.now < deadline:
            self.now += self.dt
            for message in self.sim.tick(self.now, self.store):
                self.messages.append(message)
                self.events.append((self.sim.sim_time_s, message, self.sim.position_enu_m))
        assert until(self.sim), f"condition not met within {limit_s} s of simulated time"

    def of_type(self, name: str) -> list:
        return [m for m in self.messages if m.get_type() == name]


def start(profile: str = "px4", items=None, **params) -> Flight:
    sim = FlightSimulator(home=HOME, params=FlightParams(profile=profile, **params))
    store = store_with(items if items is not None else square_mission())
    flight = Flight(sim, store)
    assert sim.on_command(400, ARM, store) == 0
    assert sim.on_command(300, START, store) == 0
    return flight


def polyline_deviation(traj: Trajectory, corners) -> np.ndarray:
    e, n = traj.east_m, traj.north_m
    best = np.full(e.shape, np.inf)
    for (ax, ay), (bx, by) in itertools.pairwise(corners):
        dx, dy = bx - ax, by - ay
        t = np.clip(((e - ax) * dx + (n - ay) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
        best = np.minimum(best, np.hypot(e - (ax + t * dx), n - (ay + t * dy)))
    return best


def test_simulator_is_a_vehicle_model():
    assert isinstance(FlightSimulator(home=HOME), VehicleModel)


def test_takeoff_climbs_vertically_to_the_item_altitude():
    flight = start()
    flight.run(until=lambda sim: 0 in sim.reached, limit_s=30)
    east, north, up = flight.sim.position_enu_m
    assert up == pytest.approx(5.0, abs=0.31)
    assert math.hypot(east, north) < 0.05
    # Climb at the configured rate: 5 m at 2 m/s takes more than 2.5 s.
    assert flight.sim.sim_time_s > 2.5


def test_waypoints_switch_inside_their_acceptance_radius():
    flight = start(items=square_mission(radius=1.5))
    flight.run()
    targets = {2: (20, 0), 3: (20, 20), 4: (0, 20)}
    for _, message, (east, north, _) in flight.events:
        if message.get_type() == "MISSION_ITEM_REACHED" and message.seq in targets:
            distance = math.dist((east, north), targets[message.seq])
            # Switched inside the radius (up to one step of travel) but before the point:
            # a pass-through waypoint is not flown to its centre.
            assert distance <= 1.5 + 0.25
            assert distance > 0.5


def test_mission_item_reached_in_order_for_every_item():
    flight = start()
    flight.run()
    reached = [m.seq for m in flight.of_type("MISSION_ITEM_REACHED")]
    assert reached == [0, 1, 2, 3, 4, 5]
    currents = [m.seq for m in flight.of_type("MISSION_CURRENT")]
    assert currents == sorted(currents) and currents[-1] == 5


def test_land_ends_disarmed_on_the_ground_at_the_land_point():
    flight = start()
    flight.run()
    sim = flight.sim
    assert not sim.armed and sim.landed and sim.mission_complete
    east, north, up = sim.position_enu_m
    assert math.hypot(east, north) < 0.3 and up == 0.0
    assert not sim.heartbeat_state().armed
    assert flight.of_type("EXTENDED_SYS_STATE")[-1].landed_state == 1  # ON_GROUND


def test_rtl_returns_home_and_lands():
    flight = start(items=square_mission(end="rtl"))
    flight.run(until=lambda sim: sim.mode == "AUTO.RTL", limit_s=120)
    flight.run()
    sim = flight.sim
    east, north, up = sim.position_enu_m
    assert math.hypot(east, north) < 0.3 and up == 0.0
    assert not sim.armed


def test_loiter_end_action_keeps_hovering_at_the_point():
    flight = start(items=square_mission(end="loiter"))
    flight.run()
    t_done = flight.sim.sim_time_s
    flight.run(until=lambda sim: sim.sim_time_s > t_done + 10, limit_s=20)
    east, north, up = flight.sim.position_enu_m
    assert flight.sim.armed and flight.sim.mission_complete
    assert math.hypot(east, north) < 0.6 and up == pytest.approx(5.0, abs=0.3)


def test_hold_time_is_spent_at_the_waypoint():
    flight = start(items=square_mission(hold_at_3=3.0))
    flight.run()
    entered = next(t for t, m, (e, n, _) in flight.events
                   if m.get_type() == "GLOBAL_POSITION_INT" and math.dist((e, n), (20, 20)) <= 0.5)
    left = next(t for t, m, _ in flight.events
                if m.get_type() == "MISSION_ITEM_REACHED" and m.seq == 3)
    assert left - entered >= 3.0 - 0.11


def test_flown_path_stays_near_the_planned_polyline():
    flight = start(items=square_mission(radius=0.5))
    flight.run()
    deviation = polyline_deviation(flight.sim.trajectory(), [(0, 0), (20, 0), (20, 20), (0, 20),
                                                             (0, 0)])
    assert deviation.max() <= 0.5  # within the acceptance radius of the corners


def test_change_speed_sets_the_cruise_speed():
    flight = start(items=square_mission(radius=0.5))
    flight.run()
    speeds = [math.hypot(m.vx, m.vy) / 100 for m in flight.of_type("GLOBAL_POSITION_INT")]
    assert max(speeds) == pytest.approx(4.0, abs=0.15)  # DO_CHANGE_SPEED 4 m/s, default 5


def test_px4_heartbeat_reports_armed_auto_mission():
    flight = start()
    flight.run(until=lambda sim: 2 in sim.reached, limit_s=60)
    state = flight.sim.heartbeat_state()
    assert state.base_mode & MAV_MODE_FLAG_SAFETY_ARMED
    assert state.custom_mode == PX4_MODES["AUTO.MISSION"] == (4 << 16) | (4 << 24)
    assert state.system_status == 4  # ACTIVE


def test_ardupilot_flies_from_item_1_with_wpnav_radius_ignoring_param2():
    items = square_mission(radius=0.2, ardupilot=True)  # param2 0.2 m is ignored
    sim = FlightSimulator(home=HOME, params=FlightParams(profile="ardupilot",
                                                         acceptance_radius_m=2.0))
    store = store_with(items)
    flight = Flight(sim, store)
    assert sim.on_command(300, START, store) == 4  # FAILED: ArduCopter needs to be armed
    assert sim.on_command(400, ARM, store) == 0
    assert sim.on_command(300, START, store) == 0
    assert sim.heartbeat_state().custom_mode == ARDUCOPTER_MODES["AUTO"]
    flight.run()
    assert [m.seq for m in flight.of_type("MISSION_ITEM_REACHED")] == [1, 2, 3, 4, 5, 6]
    switch = next(pos for _, m, pos in flight.events
                  if m.get_type() == "MISSION_ITEM_REACHED" and m.seq == 3)
    assert 1.0 < math.dist(switch[:2], (20, 0)) <= 2.25


def test_set_mode_auto_mission_starts_the_mission():
    sim = FlightSimulator(home=HOME)
    store = store_with(square_mission())
    flight = Flight(sim, store)
    sim.on_command(400, ARM, store)
    assert sim.on_set_mode(1, PX4_MODES["AUTO.MISSION"], store) == 0
    flight.run(until=lambda s: 0 in s.reached, limit_s=30)
    sim2 = FlightSimulator(home=HOME)
    store2 = store_with(square_mission())
    sim2.on_command(400, ARM, store2)
    assert sim2.on_command(176, (1, 4, 4, 0, 0, 0, 0), store2) == 0  # DO_SET_MODE main 4 sub 4
    assert sim2.mode == "AUTO.MISSION"


def test_repeated_mission_start_does_not_restart_the_current_leg():
    reference = start(items=square_mission(radius=0.5))
    reference.run()
    flight = start(items=square_mission(radius=0.5))
    flight.run(until=lambda sim: 2 in sim.reached, limit_s=60)
    # A retransmitted MISSION_START (its ACK was lost) while flying to item 3.
    assert flight.sim.on_command(300, START, flight.store) == 0
    assert flight.sim.on_set_mode(1, PX4_MODES["AUTO.MISSION"], flight.store) == 0
    flight.run()
    np.testing.assert_allclose(flight.sim.trajectory().east_m,
                               reference.sim.trajectory().east_m, atol=1e-9)


def test_a_finished_mission_flies_again_from_the_start():
    flight = start()
    flight.run()
    first = flight.sim.reached
    assert flight.sim.on_command(400, ARM, flight.store) == 0
    assert flight.sim.on_command(300, START, flight.store) == 0
    flight.run(until=lambda sim: sim.flight_finished and len(sim.reached) == 2 * len(first))
    assert flight.sim.reached == first + first


def test_mission_start_without_a_mission_is_denied():
    sim = FlightSimulator(home=HOME)
    store = WritableMissionStore()
    sim.on_command(400, ARM, store)
    assert sim.on_command(300, START, store) == 2


def test_disarm_in_the_air_is_denied_unless_forced():
    flight = start()
    flight.run(until=lambda sim: 0 in sim.reached, limit_s=30)
    sim, store = flight.sim, flight.store
    assert sim.on_command(400, (0, 0, 0, 0, 0, 0, 0), store) == 2
    assert sim.armed
    assert sim.on_command(400, (0, 21196, 0, 0, 0, 0, 0), store) == 0
    assert not sim.armed


def test_ground_station_can_move_the_current_item():
    flight = start()
    flight.run(until=lambda sim: 0 in sim.reached, limit_s=30)
    flight.store.set_current(4)  # as DO_SET_MISSION_CURRENT does in the autopilot
    flight.run()
    reached = [m.seq for m in flight.of_type("MISSION_ITEM_REACHED")]
    assert reached[0] == 0 and 2 not in reached and reached[-2:] == [4, 5]


def test_fixed_step_makes_the_flight_independent_of_tick_timing():
    a, b = start(), start()
    b.dt = 0.13
    a.run()
    b.run()
    ta, tb = a.sim.trajectory(), b.sim.trajectory()
    n = min(len(ta), len(tb))
    assert n > 100
    np.testing.assert_allclose(ta.east_m[:n], tb.east_m[:n], atol=1e-9)
    assert a.sim.reached == b.sim.reached


def test_time_scale_flies_faster_than_the_clock():
    slow, fast = start(), start(time_scale=10.0)
    slow.run()
    fast.run()
    assert fast.now < slow.now / 8
    assert fast.sim.sim_time_s == pytest.approx(slow.sim.sim_time_s, rel=0.02)


def test_global_position_int_matches_the_simulated_position():
    flight = start()
    flight.run(until=lambda sim: 2 in sim.reached, limit_s=60)
    message = flight.of_type("GLOBAL_POSITION_INT")[-1]
    assert message.relative_alt == pytest.approx(5000, abs=400)
    assert message.alt - message.relative_alt == round(HOME.alt_amsl_m * 1000)
    e, n, _ = pymap3d.geodetic2enu(message.lat * 1e-7, message.lon * 1e-7, HOME.alt_amsl_m,
                                   HOME.lat_deg, HOME.lon_deg, HOME.alt_amsl_m)
    assert math.dist((float(e), float(n)), flight.sim.position_enu_m[:2]) < 1.0


def test_trajectory_is_recorded_while_armed_in_wgs84():
    flight = start()
    flight.run()
    traj = flight.sim.trajectory()
    assert len(traj) > 100 and traj.duration_s > 20
    assert 15 < traj.airborne_s < traj.duration_s
    assert traj.alt_m.max() == pytest.approx(5.0, abs=0.3)
    assert traj.horizontal_length_m == pytest.approx(80.0, rel=0.05)
    assert abs(traj.lat_deg[0] - HOME.lat_deg) < 1e-6
    with pytest.raises(ValueError):
        traj.east_m[0] = 1.0


@pytest.mark.parametrize("bad", [{"profile": "inav"}, {"max_accel_m_s2": 0}, {"time_scale": -1}])
def test_flight_params_reject_nonsense(bad):
    with pytest.raises(ValueError):
        FlightParams(**bad)


# -- flown clearance against the real obstacles ------------------------------------------------


def test_trajectory_clearance_is_measured_against_the_uninflated_obstacle_squares():
    from missionctl.pipeline import trajectory_clearance
    from missions.georef import GeoReference
    from planner import OccupancyGrid

    blocked = np.zeros((10, 20), dtype=bool)
    blocked[5, 10] = True  # the square [9.5, 10.5] x [4.5, 5.5]
    grid = OccupancyGrid(blocked=blocked, resolution_m=0.5)
    georef = GeoReference(origin_lat_deg=47.0, origin_lon_deg=8.0, resolution_m=0.5,
                          map_height_cells=10, rotation_deg=20.0)
    # A straight pass along row 3: 1.5 cells above the square's top edge at 4.5 -> 0.75 m.
    xs = np.linspace(0.0, 19.0, 40)
    cells = np.column_stack([xs, np.full_like(xs, 3.0)])
    lat, lon = georef.cell_to_geodetic(cells)
    traj = Trajectory(time_s=np.arange(len(xs)) * 0.1, lat_deg=lat, lon_deg=lon,
                      alt_m=np.full_like(xs, 5.0), east_m=xs, north_m=xs)
    result = trajectory_clearance(traj, grid, georef)
    assert result.min_clearance_m == pytest.approx(0.75, abs=1e-6)
    assert abs(result.at_xy[0] - 10.0) < 0.5 and result.at_xy[1] == pytest.approx(3.0, abs=1e-6)
    assert result.samples == 40 and not result.outside_map
    # Cutting the corner of the square: the polyline between samples is measured, not only
    # the samples (both samples are 1 cell away, the chord touches the square).
    corner = np.array([[9.0, 4.0], [11.0, 6.0]])
    lat, lon = georef.cell_to_geodetic(corner)
    chord = Trajectory(time_s=[0.0, 1.0], lat_deg=lat, lon_deg=lon, alt_m=[5.0, 5.0],
                       east_m=[0.0, 1.0], north_m=[0.0, 1.0])
    assert trajectory_clearance(chord, grid, georef).min_clearance_m == pytest.approx(0.0)


def test_simulated_flight_over_a_map_keeps_its_measured_clearance():
    from missionctl.pipeline import trajectory_clearance
    from missions.georef import GeoReference
    from planner import OccupancyGrid

    blocked = np.zeros((20, 30), dtype=bool)
    blocked[8:12, 10:20] = True  # a block in the middle; fly around its north side
    grid = OccupancyGrid(blocked=blocked, resolution_m=1.0)
    georef = GeoReference(origin_lat_deg=HOME.lat_deg, origin_lon_deg=HOME.lon_deg,
                          resolution_m=1.0, map_height_cells=20,
                          home_alt_amsl_m=HOME.alt_amsl_m)
    route = np.array([[5.0, 4.0], [25.0, 4.0], [25.0, 15.0]])  # 3.5 m from the block
    lat, lon = georef.cell_to_geodetic(route)
    home = HomePosition(lat_deg=float(lat[0]), lon_deg=float(lon[0]),
                        alt_amsl_m=HOME.alt_amsl_m)
    items = [MissionItem(seq=0, frame=Frame.GLOBAL_RELATIVE_ALT, command=Command.NAV_TAKEOFF,
                         z=5.0)]
    for seq, (la, lo) in enumerate(zip(lat[1:], lon[1:], strict=True), start=1):
        items.append(MissionItem(seq=seq, frame=Frame.GLOBAL_RELATIVE_ALT_INT,
                                 command=Command.NAV_WAYPOINT, param2=1.0,
                                 x=round(float(la) * 1e7), y=round(float(lo) * 1e7), z=5.0))
    items.append(MissionItem(seq=len(items), frame=Frame.GLOBAL_RELATIVE_ALT_INT,
                             command=Command.NAV_LAND, x=items[-1].x, y=items[-1].y))
    sim = FlightSimulator(home=home, params=FlightParams(time_scale=5.0))
    store = store_with(items)
    flight = Flight(sim, store)
    sim.on_command(400, ARM, store)
    sim.on_command(300, START, store)
    flight.run()
    result = trajectory_clearance(sim.trajectory(), grid, georef)
    # Planned clearance 3.5 m on the first leg; the corner at (25, 4) is 5.x m away; the
    # vehicle stays within its 1 m acceptance radius of the polyline.
    assert 2.5 <= result.min_clearance_m <= 3.6
