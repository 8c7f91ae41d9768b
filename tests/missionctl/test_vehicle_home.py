"""``upload`` compares the plan with where the vehicle is and refuses a plan far from it.

The loopback autopilot reports its home like the firmwares do (PX4 streams HOME_POSITION every
2 s; both answer MAV_CMD_REQUEST_MESSAGE(242); neither sends it before home is set); checked
here with a bare pymavlink ground station, independent of our client.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pymap3d.vincenty as vincenty
import pytest

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.loopback import LoopbackAutopilot
from mavlink_bridge.loopback.vehicle import StationaryVehicle
from missionctl.cli import main
from missions import HomePosition, Mission, MissionItem, write_mission
from missions.items import MissionType

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bridge"))
from loopback_helpers import RawGcs  # the bridge tests' bare pymavlink GCS

HOME = HomePosition(lat_deg=-35.363262, lon_deg=149.165237, alt_amsl_m=584.0)  # ArduPilot SITL


def plan_at(directory: Path, lat: float, lon: float, name: str = "p.plan") -> Path:
    x, y = round(lat * 1e7), round(lon * 1e7)
    items = (
        MissionItem(seq=0, frame=3, command=22, z=10.0, x=x, y=y),
        MissionItem(seq=1, frame=3, command=16, x=x + 200, y=y + 200, z=10.0),
        MissionItem(seq=2, frame=3, command=21, x=x + 200, y=y + 200, z=0.0),
    )
    path = directory / name
    write_mission(Mission(items=items, planned_home=HomePosition(lat_deg=lat, lon_deg=lon)), path)
    return path


def upload(capsys, path: Path, vehicle: LoopbackAutopilot, *extra: str):
    code = main(["upload", str(path), "--connect", vehicle.address, "--json", *extra])
    out, err = capsys.readouterr()
    return code, out, err


class GpsOnlyVehicle(StationaryVehicle):
    """No home set, but a GPS position in GLOBAL_POSITION_INT (the fallback)."""

    def __init__(self, lat: float, lon: float) -> None:
        super().__init__()
        self._fix = (round(lat * 1e7), round(lon * 1e7))

    def tick(self, now_s, missions):
        return [mavlink.MAVLink_global_position_int_message(
            int(now_s * 1000) & 0xFFFFFFFF, *self._fix, 584000, 0, 0, 0, 0, 0)]


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_loopback_reports_home_like_the_firmware(profile):
    with LoopbackAutopilot(profile, "127.0.0.1:0", vehicle=StationaryVehicle(home=HOME)) as v:
        gcs = RawGcs(v.port)
        try:
            assert gcs.hello() is not None
            if profile == "px4":  # streamed every 2 s without asking
                streamed = gcs.recv("HOME_POSITION", timeout=5.0)
                assert streamed is not None and streamed.latitude == round(HOME.lat_deg * 1e7)
            gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                      mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
            home = gcs.recv("HOME_POSITION", timeout=3.0)
            assert home is not None
            assert (home.latitude, home.longitude, home.altitude) == (
                round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7), 584000)
        finally:
            gcs.close()


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_no_home_position_before_home_is_set(profile):
    with LoopbackAutopilot(profile, "127.0.0.1:0") as vehicle:  # home 0, 0: not set
        gcs = RawGcs(vehicle.port)
        try:
            assert gcs.hello() is not None
            gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                      mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
            ack = gcs.recv("COMMAND_ACK", timeout=3.0)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_FAILED
            assert gcs.recv("HOME_POSITION", timeout=2.5) is None
        finally:
            gcs.close()


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_a_plan_far_from_the_vehicle_is_refused_and_nothing_is_written(capsys, tmp_path, profile):
    # The same plan placed at the old silent default (Zurich) while the vehicle is in Canberra.
    far = plan_at(tmp_path, 47.397742, 8.545594)
    with LoopbackAutopilot(profile, "127.0.0.1:0", vehicle=StationaryVehicle(home=HOME)) as v:
        code, _, err = upload(capsys, far, v)
        assert code == 4
        (line,) = err.strip().splitlines()[-1:]
        reported = re.search(r"is ([\d.]+) km from the vehicle's position \(HOME_POSITION", line)
        # The oracle: Vincenty on the WGS84 ellipsoid (pymap3d), the takeoff being seq 0.
        true_m, _ = vincenty.vdist(HOME.lat_deg, HOME.lon_deg, 47.397742, 8.545594)
        assert reported and abs(float(reported.group(1)) * 1000 - true_m) < 0.005 * true_m
        assert "--force" in line
        assert v.stored(MissionType.MISSION) == ()

        code, out, err = upload(capsys, far, v, "--force")
        assert code == 0, err
        assert any(n.startswith("--force: uploaded although") for n in json.loads(out)["notes"])
        assert len(v.stored(MissionType.MISSION)) == (3 if profile == "px4" else 4)


def test_a_plan_at_the_vehicle_uploads_and_says_how_far_it_is(capsys, tmp_path):
    near = plan_at(tmp_path, HOME.lat_deg, HOME.lon_deg)
    with LoopbackAutopilot("px4", "127.0.0.1:0", vehicle=StationaryVehicle(home=HOME)) as v:
        code, out, err = upload(capsys, near, v)
        assert code == 0, err
        notes = json.loads(out)["notes"]
        assert "the plan's first waypoint (seq 0) is 0 m from the vehicle (HOME_POSITION)" in notes


def test_without_home_the_gps_position_is_used(capsys, tmp_path):
    far = plan_at(tmp_path, 47.397742, 8.545594)
    gps = GpsOnlyVehicle(HOME.lat_deg, HOME.lon_deg)
    with LoopbackAutopilot("ardupilot", "127.0.0.1:0", vehicle=gps) as v:
        code, _, err = upload(capsys, far, v)
        assert code == 4 and "(GLOBAL_POSITION_INT -35.363262, 149.165237)" in err


def test_a_vehicle_that_reports_no_position_is_not_checked_and_says_so(capsys, tmp_path):
    with LoopbackAutopilot("px4", "127.0.0.1:0") as vehicle:
        code, out, err = upload(capsys, plan_at(tmp_path, 47.397742, 8.545594), vehicle)
        assert code == 0, err
        assert any("reported no home (HOME_POSITION) or GPS position" in n
                   for n in json.loads(out)["notes"])
