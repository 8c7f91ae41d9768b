"""MAVSDK (the C++ core, via its ctypes binding) against our loopback autopilot.

The proof that the loopback speaks the protocol as others understand it, not only as our own
client does: MAVSDK uploads and downloads through it, and missions cross between MAVSDK and our
bridge in both directions.
"""

from __future__ import annotations

import math
from dataclasses import replace

import mavsdk.plugins.mission_raw as mavsdk_raw
import pytest
from loopback_helpers import fence_polygon, rally_points, waypoints
from mavsdk import ComponentType, Configuration, Mavsdk  # a declared test dependency
from mavsdk.plugins.mission_raw import MissionItem as RawItem
from mavsdk.plugins.mission_raw import MissionRaw

from mavlink_bridge import connect, download_mission, upload_mission
from mavlink_bridge.loopback import LoopbackAutopilot
from mavlink_bridge.loopback.vehicle import StationaryVehicle
from missions.items import MissionItem
from missions.mission import HomePosition, Mission

HOME = HomePosition(lat_deg=47.3977, lon_deg=8.5456, alt_amsl_m=488.0)
PROFILES = ("px4", "ardupilot")


def to_raw(item: MissionItem) -> RawItem:
    return RawItem(
        item.seq, item.frame, item.command, item.current, item.autocontinue,
        item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z,
        item.mission_type,
    )  # fmt: skip


def from_raw(raw: RawItem) -> MissionItem:
    return MissionItem(
        seq=raw.seq, frame=raw.frame, command=raw.command, current=raw.current,
        autocontinue=raw.autocontinue, param1=raw.param1, param2=raw.param2,
        param3=raw.param3, param4=raw.param4, x=raw.x, y=raw.y, z=raw.z,
        mission_type=raw.mission_type,
    )  # fmt: skip


def ardupilot_view(item: MissionItem) -> MissionItem:
    """ArduPilot's documented readback: frame 6 -> 3, NaN -> 0.0, autocontinue 1, current 0."""
    params = [0.0 if math.isnan(p) else p for p in item.params]
    return replace(
        item, frame={6: 3, 5: 0}.get(item.frame, item.frame), current=0, autocontinue=1,
        param1=params[0], param2=params[1], param3=params[2], param4=params[3],
    )  # fmt: skip


def home_item() -> MissionItem:
    return MissionItem(seq=0, frame=0, command=16, x=473977000, y=85456000, z=488.0)


# One vehicle and one MAVSDK instance per profile for the module: MAVSDK's discovery takes a
# second, and every test overwrites what it reads back.
@pytest.fixture(scope="module", params=PROFILES)
def vehicle(request):
    model = StationaryVehicle(home=HOME)
    # MAVSDK and our bridge share the vehicle, as two GCSs on one radio link would.
    with LoopbackAutopilot(request.param, vehicle=model, udp_peers="all") as autopilot:
        yield autopilot


@pytest.fixture(scope="module")
def mission_raw(vehicle):
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert sdk.add_any_connection(f"udpout://127.0.0.1:{vehicle.port}") == 0
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK did not discover the loopback autopilot"
        yield MissionRaw(system)
    finally:
        sdk.destroy()


def test_mavsdk_upload_then_download_is_equal_item_for_item(vehicle, mission_raw):
    items = waypoints(25)  # MAVSDK insists on exactly one item with current = 1
    mission_raw.upload_mission([to_raw(i) for i in items])
    back = [from_raw(r) for r in mission_raw.download_mission()]
    if vehicle.profile == "px4":
        assert back == items
    else:  # ArduPilot: its home at 0, then the items as ArduPilot stores them
        assert back[0] == home_item()
        assert back[1:] == [ardupilot_view(i) for i in items[1:]]
    assert back == list(vehicle.stored(0))


def test_mavsdk_geofence_and_rally_round_trip(vehicle, mission_raw):
    fence, rally = fence_polygon(5), rally_points(3)
    mission_raw.upload_geofence([to_raw(i) for i in fence])
    mission_raw.upload_rally_points([to_raw(i) for i in rally])
    expect = (lambda i: i) if vehicle.profile == "px4" else ardupilot_view
    assert [from_raw(r) for r in mission_raw.download_geofence()] == [expect(i) for i in fence]
    assert [from_raw(r) for r in mission_raw.download_rallypoints()] == [expect(i) for i in rally]


def test_mission_uploaded_by_our_bridge_downloads_in_mavsdk(vehicle, mission_raw):
    items = tuple(replace(i, current=0) for i in waypoints(12))
    plan = Mission(items=items, firmware="px4", planned_home=HOME)
    with connect(vehicle.address) as link:
        result = upload_mission(link, plan)
    assert result.verified
    back = [from_raw(r) for r in mission_raw.download_mission()]
    sent = plan.for_firmware(vehicle.profile).items
    if vehicle.profile == "px4":
        assert [replace(i, current=0) for i in back] == [replace(i, current=0) for i in sent]
    else:
        assert back[0] == home_item()
        assert back[1:] == [ardupilot_view(i) for i in sent[1:]]


def test_mission_uploaded_by_mavsdk_downloads_in_our_bridge(vehicle, mission_raw):
    items = waypoints(9)
    mission_raw.upload_mission([to_raw(i) for i in items])
    with connect(vehicle.address) as link:
        result = download_mission(link)
    assert list(result.items) == list(vehicle.stored(0))
    if vehicle.profile == "px4":
        assert list(result.items) == items
    else:
        assert list(result.mission.real_items) == [ardupilot_view(i) for i in items[1:]]


def test_mavsdk_backend_uploads_and_verifies_a_plan(vehicle):
    from mavlink_bridge.mavsdk_backend import MavsdkMissionClient

    fence = tuple(fence_polygon(4))
    items = tuple(replace(i, current=0) for i in waypoints(15))
    plan = Mission(items=items, fence=fence, firmware="px4", planned_home=HOME)
    with MavsdkMissionClient(vehicle.address) as client:
        result = client.upload(plan, firmware=vehicle.profile)
        # Mission, fence and the (empty, so cleared) rally part, each read back.
        assert result.verified and len(result.comparisons) == 3
        assert all(not c.mismatches for c in result.comparisons)
        assert client.download(1) == tuple(vehicle.stored(1))
        assert vehicle.stored(2) == ()
    stored = vehicle.stored(0)
    assert len(stored) == len(plan.for_firmware(vehicle.profile).items)
    assert [i.x for i in stored[-len(items) :]] == [i.x for i in items]


def test_mavsdk_backend_reports_no_autopilot_as_link_error():
    import socket

    from mavlink_bridge.errors import LinkError
    from mavlink_bridge.mavsdk_backend import MavsdkMissionClient, mavsdk_url

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as quiet:
        quiet.bind(("127.0.0.1", 0))  # a port where nobody answers
        with pytest.raises(LinkError):
            MavsdkMissionClient(f"udpout:127.0.0.1:{quiet.getsockname()[1]}",
                                discovery_timeout_s=0.5)
    assert mavsdk_url("tcp:127.0.0.1:5760") == "tcpout://127.0.0.1:5760"


@pytest.mark.parametrize(
    "code", [c for c in mavsdk_raw.MissionRawResult if c.name not in ("SUCCESS", "NEXT")],
    ids=lambda c: c.name,
)
def test_every_mavsdk_failure_code_becomes_one_typed_bridge_error(code):
    from mavlink_bridge.errors import (
        BridgeError,
        LinkError,
        MissionProtocolError,
        MissionRejected,
        TransferTimeout,
    )
    from mavlink_bridge.mavsdk_backend import _as_bridge_error

    failure = mavsdk_raw.MissionRawError(code, "upload_mission()")
    error = _as_bridge_error(failure, "upload", 1)
    assert isinstance(error, BridgeError) and str(error)
    expected = {
        "TIMEOUT": TransferTimeout, "NO_SYSTEM": LinkError, "BUSY": MissionProtocolError,
        "PROTOCOL_ERROR": MissionProtocolError,
    }.get(code.name, MissionRejected)  # fmt: skip
    assert isinstance(error, expected)
    if not isinstance(error, LinkError):
        assert (error.operation, error.mission_type) == ("upload", 1)


def test_mavsdk_backend_upload_of_a_plan_without_fence_and_rally_clears_them(vehicle, tmp_path):
    """QGroundControl's rule for a .plan upload: the whole plan is replaced, so the types the
    file leaves empty are cleared on the vehicle, not kept from the previous upload."""
    from mavlink_bridge.mavsdk_backend import MavsdkMissionClient
    from missions.formats import read_mission, write_mission

    items = tuple(replace(i, current=0) for i in waypoints(6))
    full = Mission(items=items, fence=tuple(fence_polygon(4)), rally=tuple(rally_points(2)),
                   firmware="px4", planned_home=HOME)
    path = tmp_path / "mission_only.plan"
    write_mission(replace(full, fence=(), rally=()), path)
    mission_only = read_mission(path)
    assert mission_only.fence == () and mission_only.rally == ()
    with MavsdkMissionClient(vehicle.address) as client:
        client.upload(full, firmware=vehicle.profile)
        assert len(vehicle.stored(1)) == 4 and len(vehicle.stored(2)) == 2
        result = client.upload(mission_only, firmware=vehicle.profile)
        # Each part was read back: the fence and rally downloads are empty now.
        assert [len(c.mismatches) for c in result.comparisons] == [0, 0, 0]
        assert client.download(1) == () and client.download(2) == ()
    assert vehicle.stored(1) == () and vehicle.stored(2) == ()
    assert len(vehicle.stored(0)) == len(full.for_firmware(vehicle.profile).items)
    # Nothing else was touched: a download by our own bridge agrees.
    with connect(vehicle.address, heartbeat_timeout_s=5) as link:
        read = download_mission(link, (0, 1, 2)).mission
    assert read.fence == () and read.rally == () and len(read.real_items) == len(items)


@pytest.mark.parametrize("code", [2, 3, 4, 5, 6, 7, 0], ids=lambda c: f"GeofenceResult{c}")
def test_every_mavsdk_geofence_clear_failure_becomes_one_typed_bridge_error(code):
    from mavsdk.plugins.geofence import GeofenceError, GeofenceResult

    from mavlink_bridge.errors import BridgeError, LinkError, TransferTimeout
    from mavlink_bridge.mavsdk_backend import _GEOFENCE_AS_RAW, _as_bridge_error

    failure = GeofenceError(GeofenceResult(code), "clear_geofence()")
    error = _as_bridge_error(failure, "clear", 1, _GEOFENCE_AS_RAW.get(code, 1))
    assert isinstance(error, BridgeError) and "clear" in str(error)
    expected = {5: TransferTimeout, 7: LinkError}.get(code, BridgeError)
    assert isinstance(error, expected)
    if not isinstance(error, LinkError):
        assert (error.operation, error.mission_type) == ("clear", 1)
