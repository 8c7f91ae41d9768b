"""The GCS client against the loopback autopilot over real 127.0.0.1 UDP / TCP, both firmware
profiles, signed and unsigned, directly and through the seeded fault-injecting relay."""

from __future__ import annotations

import contextlib
import math
import threading
from dataclasses import replace

import pytest
from builder_world import builder_mission

from mavlink_bridge.client import MissionClient, clear_mission, download_mission, upload_mission
from mavlink_bridge.errors import (
    MissionRejected,
    TransferTimeout,
    VehicleNotReady,
    VerificationError,
)
from mavlink_bridge.link import connect
from mavlink_bridge.loopback import LoopbackAutopilot
from mavlink_bridge.loopback import autopilot as loopback
from mavlink_bridge.loopback.relay import FaultyRelay
from mavlink_bridge.signing import SigningConfig, key_from_passphrase
from mavlink_bridge.transfer import TransferConfig
from missions.items import MissionItem
from missions.mission import HomePosition, Mission

KEY = key_from_passphrase("loopback integration")
HOME = HomePosition(lat_deg=47.397742, lon_deg=8.545594, alt_amsl_m=488.0)
# Short steps so a dead link ends quickly; the vehicle's own timings stay the firmware's.
FAST = TransferConfig(timeout_s=0.3, item_timeout_s=0.1, max_retries=4)
PROFILES = ["px4", "ardupilot"]


def make_mission(n: int, *, fence: int = 0, rally: int = 0) -> Mission:
    items = [
        MissionItem(seq=0, frame=6, command=22, param4=math.nan, x=473977420, y=85455940, z=10.0)
    ]
    for i in range(1, n):
        items.append(
            MissionItem(
                seq=i,
                frame=6,
                command=16,
                param1=float(i % 2),
                param2=0.75,
                param4=math.nan,
                x=473977420 + 90 * i,
                y=85455940 + 130 * (i % 7),
                z=10.0 + 0.5 * (i % 4),
            )
        )
    fence_items = [
        MissionItem(
            seq=k,
            frame=5,
            command=5001,
            param1=float(fence),
            x=473970000 + 100 * k,
            y=85450000 + 300 * (k % 2),
            mission_type=1,
        )
        for k in range(fence)
    ]
    rally_items = [
        MissionItem(
            seq=k, frame=6, command=5100, x=473975000 + k, y=85452000, z=15.0, mission_type=2
        )
        for k in range(rally)
    ]
    return Mission(
        items=tuple(items),
        fence=tuple(fence_items),
        rally=tuple(rally_items),
        firmware="px4",
        planned_home=HOME,
    )


@contextlib.contextmanager
def vehicle_and_link(profile, *, signed=False, relay=None, listen="127.0.0.1:0", **vehicle_kw):
    """A started loopback (optionally behind a FaultyRelay) and a connected GCS link."""
    key = KEY if signed else None
    with LoopbackAutopilot(profile=profile, listen=listen, signing_key=key, **vehicle_kw) as v:
        address = v.address
        with contextlib.ExitStack() as stack:
            if relay is not None:
                r = stack.enter_context(
                    FaultyRelay(forward_to=f"127.0.0.1:{v.port}", **relay)
                )
                address = f"udpout:127.0.0.1:{r.port}"
            signing = SigningConfig(key=KEY, link_id=1) if signed else None
            link = stack.enter_context(connect(address, signing=signing, heartbeat_timeout_s=5))
            yield v, link


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
@pytest.mark.parametrize("profile", PROFILES)
def test_upload_verify_download_clear_set_current(profile, signed):
    mission = make_mission(12, fence=4, rally=2)
    with vehicle_and_link(profile, signed=signed) as (vehicle, link):
        result = upload_mission(link, mission)
        assert result.verified and all(c.ok for c in result.comparisons)
        assert result.firmware == profile and result.retries == 0
        offset = 1 if profile == "ardupilot" else 0
        assert len(vehicle.stored(0)) == 12 + offset
        assert len(vehicle.stored(1)) == 4 and len(vehicle.stored(2)) == 2

        down = download_mission(link, (0, 1, 2))
        real = down.mission.for_firmware("px4")
        assert [i.command for i in real.items] == [i.command for i in mission.items]
        assert [(i.x, i.y) for i in real.items] == [(i.x, i.y) for i in mission.items]
        assert [(i.x, i.y) for i in down.mission.fence] == [(i.x, i.y) for i in mission.fence]

        current = MissionClient(link).set_current(3)
        assert current.seq == 3

        clear_mission(link)
        assert vehicle.stored(0) == () and vehicle.stored(1) == () and vehicle.stored(2) == ()


def test_tcp_link_to_ardupilot_profile():
    mission = make_mission(6)
    with vehicle_and_link("ardupilot", listen="tcp:127.0.0.1:0") as (vehicle, link):
        assert upload_mission(link, mission).verified
        assert len(vehicle.stored(0)) == 7


@pytest.mark.parametrize("profile", PROFILES)
def test_500_item_mission(profile):
    mission = make_mission(500)
    with vehicle_and_link(profile) as (_, link):
        result = upload_mission(link, mission)  # its time: bench/bench_upload.py
        assert result.verified and result.items == 500 + (profile == "ardupilot")


FAULTS = {"loss": 0.05, "dup": 0.05, "reorder": 0.05, "corrupt": 0.02}
# The stall bound must outlast two of ArduPilot's 1 s re-requests, which are lossy too.
LOSSY = TransferConfig(timeout_s=0.5, item_timeout_s=0.1, max_retries=5)


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
@pytest.mark.parametrize("profile", PROFILES)
def test_upload_and_verify_through_a_lossy_relay(profile, signed):
    mission = make_mission(8, fence=3)
    relay = dict(FAULTS, seed=7)
    with vehicle_and_link(profile, signed=signed, relay=relay) as (vehicle, link):
        result = upload_mission(link, mission, config=LOSSY)
        assert result.verified
        offset = 1 if profile == "ardupilot" else 0
        stored = vehicle.stored(0)
        assert [i.x for i in stored[offset:]] == [i.x for i in mission.items]


def test_link_that_dies_mid_upload_times_out_and_px4_keeps_its_mission():
    # How soon (stall_s + 1 s) is measured by bench/timing_checks.py; the fake-clock stall rules
    # are in test_transfer_upload.
    old = make_mission(5)
    new = make_mission(40)
    with LoopbackAutopilot(profile="px4") as vehicle:
        relay = FaultyRelay(forward_to=f"127.0.0.1:{vehicle.port}").start()
        try:
            with connect(f"udpout:127.0.0.1:{relay.port}", heartbeat_timeout_s=5) as link:
                assert upload_mission(link, old, config=FAST).verified
                dead = threading.Event()

                def kill_at_10(done, total):
                    if done >= 10 and not dead.is_set():
                        dead.set()
                        relay.stop()  # the radio link goes away mid-transfer

                with pytest.raises(TransferTimeout) as info:
                    upload_mission(link, new, progress=kill_at_10, config=FAST)
        finally:
            relay.stop()
        assert info.value.operation == "upload" and info.value.seq is not None
        # PX4 writes uploads to the inactive slot: the old mission is still the stored one.
        assert [i.x for i in vehicle.stored(0)] == [i.x for i in old.items]


def test_ardupilot_not_ready_after_boot_is_retried_until_ready():
    config = TransferConfig(not_ready_retry_s=0.2, not_ready_timeout_s=5.0)
    with vehicle_and_link("ardupilot", not_ready_s=0.8) as (_, link):
        result = upload_mission(link, make_mission(3), config=config)
        # (An empty fence or rally fits even the "0 items" of a booting vehicle.)
        (mission,) = [t for t in result.transfers if t.mission_type == 0]
        assert result.verified and mission.not_ready_attempts >= 1


def test_ardupilot_not_ready_for_too_long_says_so():
    config = TransferConfig(not_ready_retry_s=0.2, not_ready_timeout_s=0.6)
    with vehicle_and_link("ardupilot", not_ready_s=30.0) as (_, link):
        with pytest.raises(VehicleNotReady) as info:
            upload_mission(link, make_mission(3), config=config)
        assert "vehicle not ready" in str(info.value)


def test_px4_rejects_a_two_vertex_fence_with_a_typed_error_and_keeps_the_mission():
    old = make_mission(3)
    with vehicle_and_link("px4") as (vehicle, link):
        upload_mission(link, old)
        # A fence polygon with 2 vertices: PX4 rejects it (needs >= 3).
        fence = tuple(
            MissionItem(
                seq=k, frame=5, command=5001, param1=2.0, x=473970000 + k, y=85450, mission_type=1
            )
            for k in range(2)
        )
        with pytest.raises(MissionRejected) as info:
            MissionClient(link).upload(Mission(fence=fence, firmware="px4"), verify=False)
        assert info.value.mission_type == 1 and info.value.seq in (0, 1)
        assert "fence" in str(info.value)
        assert [i.x for i in vehicle.stored(0)] == [i.x for i in old.items]


# --- builder missions against the firmware storage model (readback="firmware") ---

BUILDER_CASES = [
    pytest.param(flavour, end_action, id=f"{flavour}-{end_action}")
    for flavour in ("px4", "ardupilot")
    for end_action in ("land", "rtl", "loiter")
]


@pytest.mark.parametrize(("flavour", "end_action"), BUILDER_CASES)
@pytest.mark.parametrize("profile", PROFILES)
def test_builder_mission_verifies_against_what_the_firmware_really_stores(
    profile, flavour, end_action
):
    mission = builder_mission(flavour, end_action)
    plan = mission.for_upload(profile)
    loiter = next((i for i in plan.items if i.command == 17), None)
    if profile == "ardupilot" and loiter is not None:
        # AP_Mission::sanity_check_params allows a NaN param4 only for NAV_WAYPOINT, LAND,
        # TAKEOFF and VTOL_TAKEOFF / _LAND: the PX4 flavour's NaN loiter yaw must reach a real
        # ArduCopter as 0, or it refuses the item (INVALID_PARAM4) part-way through the upload.
        assert loiter.param4 == 0.0
    with vehicle_and_link(profile, readback="firmware") as (vehicle, link):
        result = upload_mission(link, mission)
        assert result.verified and all(c.ok for c in result.comparisons)
        stored = vehicle.stored(0)
        assert len(stored) == len(plan.items) and len(vehicle.stored(1)) == len(plan.fence)
    tolerated = {(c.mission_type, d.field) for c in result.comparisons for d in c.tolerated}
    # The vehicle did change the items: verify had to tolerate each change by its rule.
    if profile == "ardupilot":
        speed = next(i.seq for i in plan.items if i.command == 178)
        assert (stored[speed].frame, stored[speed].x, stored[speed].z) == (0, 0, 0.0)
        assert {(0, "frame"), (0, "param2"), (0, "z"), (1, "autocontinue")} <= tolerated
        if end_action == "land":
            assert stored[-1].param4 == 1.0 and (0, "param4") in tolerated
    else:
        assert (1, "frame") in tolerated  # fence points come back in GLOBAL_INT
        assert all(i.frame in (2, 5, 6) for i in stored)


def _corrupting(model, seq, change):
    """A firmware readback model that stores mission item `seq` changed by `change`."""

    def readback(item):
        stored = model(item)
        return change(stored) if item.mission_type == 0 and item.seq == seq else stored

    return readback


@pytest.mark.parametrize(
    ("field", "change"),
    [
        ("x", lambda i: replace(i, x=i.x ^ 1)),  # one flipped bit: 1e-7 deg, ~1 cm
        ("y", lambda i: replace(i, y=-i.y)),
        ("z", lambda i: replace(i, z=i.z + 1.0)),
        ("param1", lambda i: replace(i, param1=i.param1 + 1.0)),  # hold time
        ("command", lambda i: replace(i, command=17)),
    ],
)
@pytest.mark.parametrize("profile", PROFILES)
def test_a_corrupted_firmware_readback_names_seq_and_field(profile, field, change, monkeypatch):
    mission = builder_mission("px4", "land")
    plan = mission.for_firmware(profile)
    seq = next(i.seq for i in plan.items if i.command == 16 and i.seq > 0)  # not home
    name = f"{profile}_firmware_readback"
    monkeypatch.setattr(loopback, name, _corrupting(getattr(loopback, name), seq, change))
    with (
        vehicle_and_link(profile, readback="firmware") as (_, link),
        pytest.raises(VerificationError) as info,
    ):
        upload_mission(link, mission)
    err = info.value
    assert (err.mission_type, err.seq, err.field) == (0, seq, field)
    assert f"item {seq}" in str(err) and field in str(err)


@pytest.mark.parametrize("profile", PROFILES)
def test_an_item_the_vehicle_dropped_is_a_verification_error(profile):
    mission = builder_mission("px4", "rtl")
    plan = mission.for_firmware(profile)
    last = plan.items[-1].seq
    with vehicle_and_link(profile, readback="firmware") as (vehicle, link):
        store = vehicle.missions
        replace_items, write_item = store.replace_items, store.write_item

        def dropping_replace(kind, items, **kw):  # PX4 stores the whole list at the end
            return replace_items(kind, items[:-1] if kind == 0 and items else items, **kw)

        def dropping_write(kind, item):  # ArduPilot stores item by item
            return True if kind == 0 and item.seq == last else write_item(kind, item)

        store.replace_items, store.write_item = dropping_replace, dropping_write
        with pytest.raises(VerificationError) as info:
            upload_mission(link, mission)
    err = info.value
    assert (err.mission_type, err.field, err.sent, err.read) == (
        0, "count", len(plan.items), len(plan.items) - 1,
    )  # fmt: skip


@pytest.mark.parametrize("profile", PROFILES)
def test_fence_and_rally_verify_against_what_the_firmware_really_stores(profile):
    mission = make_mission(4, fence=4, rally=2)
    with vehicle_and_link(profile, readback="firmware") as (vehicle, link):
        result = upload_mission(link, mission)
        assert result.verified and all(c.ok for c in result.comparisons)
        rally = vehicle.stored(2)
    if profile == "ardupilot":
        assert [(i.frame, i.autocontinue) for i in rally] == [(3, 0), (3, 0)]
        reasons = {d.reason for c in result.comparisons for d in c.tolerated if c.mission_type}
        assert "ArduPilot reads fence and rally items back with autocontinue 0" in reasons
    else:
        assert [i.frame for i in rally] == [6, 6]
