"""`missionctl fly` builds the mission for the vehicle that answers, not for the firmware the
scenario names: each firmware has its own tracking envelope and acceptance-radius rules, so a
PX4-built mission flown on ArduCopter would be checked against the wrong measurements."""

from __future__ import annotations

from dataclasses import replace

import pytest

from mavlink_bridge.loopback import LoopbackAutopilot
from missionctl import _fly
from missions.scenario import load_scenario, resolve_scenario


class _Planned(Exception):
    """Stops `fly_scenario` once it has planned: what was planned is all this test needs."""


@pytest.mark.parametrize("vehicle", ["px4", "ardupilot"])
def test_fly_plans_for_the_connected_vehicles_firmware(monkeypatch, tmp_path, vehicle):
    scenario = load_scenario(resolve_scenario("warehouse"))
    named = "ardupilot" if vehicle == "px4" else "px4"  # the scenario names the other one
    scenario = replace(scenario, firmware=named)
    planned: list[str] = []

    def plan_scenario(scn, out_dir, **kwargs):
        planned.append(scn.firmware)
        raise _Planned

    monkeypatch.setattr(_fly, "plan_scenario", plan_scenario)
    with LoopbackAutopilot(vehicle, "127.0.0.1:0") as autopilot, pytest.raises(_Planned):
        _fly.fly_scenario(scenario, tmp_path, connect=autopilot.address)
    assert planned == [vehicle]
