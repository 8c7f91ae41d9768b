"""`missionctl.pipeline` pieces that the CLI tests do not pin down directly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mavlink_bridge.errors import BridgeValueError
from missionctl._demo import max_deviation_m
from missionctl.pipeline import (
    SimulatorOptions,
    plan_scenario,
    scenario_from_options,
    split_listen,
)
from missions.scenario import ScenarioError, load_scenario, resolve_scenario


def test_simulator_options_come_from_the_scenario_link_unless_given(tmp_path: Path):
    (tmp_path / "m.map").write_text("type octile\nheight 2\nwidth 2\nmap\n..\n..\n")
    (tmp_path / "s.yaml").write_text(
        "map: m.map\nstart: [0, 0]\ngoals: [[1, 1]]\nfirmware: ardupilot\n"
        "link: {loss: 0.2, seed: 9, capacity: 50}\n"
    )
    scenario = load_scenario(tmp_path / "s.yaml")
    resolved = SimulatorOptions().resolved(scenario)
    assert (resolved.profile, resolved.loss, resolved.seed, resolved.capacity) == (
        "ardupilot", 0.2, 9, 50
    )
    assert resolved.has_faults
    explicit = SimulatorOptions(profile="px4", loss=0.0).resolved(scenario)
    assert (explicit.profile, explicit.loss, explicit.seed) == ("px4", 0.0, 9)
    bare = SimulatorOptions().resolved(None)
    assert (bare.profile, bare.loss, bare.capacity) == ("px4", 0.0, None)
    assert not bare.has_faults


@pytest.mark.parametrize("text", ["nohost", ":14550", "h:x", "h:70000"])
def test_split_listen_rejects_bad_addresses(text):
    with pytest.raises(BridgeValueError):
        split_listen(text)


def test_split_listen():
    assert split_listen("127.0.0.1:0") == ("127.0.0.1", 0)


def test_max_deviation_is_the_distance_to_the_nearest_segment():
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    track = np.array([[5.0, 0.5], [10.4, 5.0], [9.0, -0.2]])
    assert max_deviation_m(track, line, 2.0) == pytest.approx(1.0)  # 0.5 cells * 2 m


def test_flags_override_a_scenario(tmp_path: Path):
    scenario = scenario_from_options(
        "narrow_passage", mode="uniform", radius_m=0.2, origin=(10.0, 20.0, 5.0), goals=[(30, 5)]
    )
    assert scenario.mode == "uniform" and scenario.drone.radius_m == 0.2
    assert scenario.drone.safety_margin_m == 0.5  # kept from the file
    assert (scenario.georef.origin_lat_deg, scenario.georef.home_alt_amsl_m) == (10.0, 5.0)
    assert scenario.goals == ((30, 5),)
    with pytest.raises(ScenarioError, match="not found"):
        scenario_from_options(map_path=tmp_path / "none.map", start=(0, 0), goals=[(1, 1)],
                              radius_m=0.1, safety_margin_m=0.0)


def test_plan_without_an_output_directory_writes_nothing(tmp_path: Path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = plan_scenario(load_scenario(resolve_scenario("paper_figure5")), None,
                           flight_envelope="none")
    assert result.files == {} and list(tmp_path.iterdir()) == []
    assert result.mission.items and result.as_dict()["files"] == {}


def test_an_upload_report_lists_what_the_lossy_link_rules_did():
    from mavlink_bridge.client import UploadResult
    from mavlink_bridge.transfer import TransferResult
    from missionctl._transfers import _link_events
    from missions.mission import Mission

    result = UploadResult(
        mission=Mission(),
        firmware="px4",
        transfers=(TransferResult(operation="upload", mission_type=0,
                                  ignored_acks=("MISSION_ACK MAV_MISSION_ERROR while item 1",)),),
        final_ack_lost=(0,),
        readback_attempts=3,
        readback_errors=("MissionResultError: a", "MissionResultError: b"),
        upload_errors=("TransferTimeout: c",),
    )
    notes = _link_events(result)
    assert notes[0] == "upload started again after TransferTimeout: c"
    assert notes[1].startswith("not the end of the upload: MISSION_ACK MAV_MISSION_ERROR")
    assert "final ACK was lost" in notes[2]
    assert notes[3] == "readback took 3 attempts (last retried after MissionResultError: b)"
    assert _link_events(UploadResult(mission=Mission(), firmware="px4", transfers=())) == []
