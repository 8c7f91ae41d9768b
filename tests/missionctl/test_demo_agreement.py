"""`missionctl demo`'s simulated flight agrees with the builder's reported worst case.

"Agrees" (`DemoReport.agrees_with_worst_case`): the loopback vehicle, flying the firmware's
navigator model (fitted to the recorded SITL tracks, tests/bridge/test_flight_fit.py), keeps a
flown clearance >= the worst case the builder reports under the measured tracking envelope,
and at most `AGREEMENT_BAND_M` above it (ArduCopter 0.2 m: the model's fit error plus the
envelope's look-up rounding; PX4 1.08 m: PX4 SIH's own run-to-run spread at one corner).
The flown clearance is measured exactly against the map (`trajectory_clearance`) and here once
more with shapely.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, box
from shapely.ops import unary_union

from mavlink_bridge.errors import FlightCheckError
from missionctl._demo import AGREEMENT_BAND_M, run_demo
from missions.errors import MissionError
from missions.scenario import load_scenario, resolve_scenario

REPO = Path(__file__).resolve().parents[2]


def _scenario(firmware: str, door: tuple[float, float] | None = None):
    scenario = load_scenario(resolve_scenario("warehouse_wide"))
    if door is not None:
        radius, margin = door
        scenario = dataclasses.replace(
            scenario, name=f"wall_door_r{radius}", map_path=REPO / "tests/data/maps/wall_door.map",
            resolution_m=0.5, start=(5, 5), goals=((55, 20),),
            drone=dataclasses.replace(scenario.drone, radius_m=radius, safety_margin_m=margin,
                                      cruise_speed_m_s=3.0, altitude_m=10.0),
        )  # fmt: skip
    return dataclasses.replace(
        scenario, firmware=firmware, link=dataclasses.replace(scenario.link, profile=firmware)
    )


def _shapely_clearance(report) -> float:
    plan = report.plan
    res = plan.grid.resolution_m
    ys, xs = np.nonzero(np.asarray(plan.grid.blocked))
    walls = unary_union([box((x - 0.5) * res, (y - 0.5) * res, (x + 0.5) * res, (y + 0.5) * res)
                         for x, y in zip(xs, ys, strict=True)])  # fmt: skip
    return float(LineString(np.asarray(report.flown_cells) * res).distance(walls))


CASES = [
    ("px4", None),
    ("ardupilot", None),
    ("ardupilot", (0.5, 0.3)),
    ("ardupilot", (0.3, 0.3)),
]


@pytest.mark.parametrize(("firmware", "door"), CASES)
def test_demo_simulated_flight_agrees_with_the_reported_worst_case(tmp_path, firmware, door):
    report = run_demo(_scenario(firmware, door), tmp_path, time_scale=200.0)  # check() passes
    worst = report.worst_case_m
    assert worst is not None and worst >= report.radius_m
    assert report.flown_min_clearance_m == pytest.approx(_shapely_clearance(report), abs=2e-3)
    assert worst - 1e-3 <= report.flown_min_clearance_m <= worst + AGREEMENT_BAND_M[firmware]
    assert report.agrees_with_worst_case is True
    assert "agrees" in "\n".join(report.summary_lines())


@pytest.mark.parametrize("door", [(0.5, 0.3), (0.74, 0.5)])
def test_px4_wall_door_is_refused_rather_than_flown_below_its_worst_case(tmp_path, door):
    # PX4 SIH strays 0.5 m at the door's 79-degree corner: no mission keeps r there, so
    # there is no simulated flight to disagree with; the builder refuses (exit 3).
    with pytest.raises(MissionError, match=r"PX4 1\.15\.2"):
        run_demo(_scenario("px4", door), tmp_path, time_scale=200.0)


def test_demo_check_fails_when_the_simulation_undercuts_the_worst_case(tmp_path):
    report = run_demo(_scenario("ardupilot", (0.5, 0.3)), tmp_path, time_scale=200.0)
    worst = report.worst_case_m
    assert worst is not None
    below = dataclasses.replace(report, flown_min_clearance_m=worst - 0.05)
    assert below.clearance_ok and below.agrees_with_worst_case is False
    with pytest.raises(FlightCheckError) as caught:
        below.check()
    assert caught.value.reason == "worst_case"
    assert "DOES NOT AGREE" in "\n".join(below.summary_lines())
