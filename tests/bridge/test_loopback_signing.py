"""A signing loopback autopilot talks only to holders of its key (MAVLink 2 signing)."""

from __future__ import annotations

import pytest
from loopback_helpers import waypoints

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.loopback import LoopbackAutopilot

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
ACCEPTED = 0


@pytest.fixture(params=["px4", "ardupilot"])
def signed_vehicle(request, fake_clock):
    with LoopbackAutopilot(request.param, signing_key=KEY, clock=fake_clock) as vehicle:
        yield vehicle


def _prime(vehicle, gcs_with_key) -> tuple:
    """Upload a mission with the right key; returns what is stored."""
    assert gcs_with_key.upload(waypoints(3)).type == ACCEPTED
    return vehicle.stored(0)


def test_signed_autopilot_rejects_unsigned_and_wrong_key(signed_vehicle, raw_gcs):
    vehicle = signed_vehicle
    owner = raw_gcs(vehicle.port, signing_key=KEY)
    stored = _prime(vehicle, owner)
    for kwargs, counter in (({}, "rejected_unsigned"), ({"signing_key": OTHER_KEY},
                                                        "rejected_bad_signature")):
        intruder = raw_gcs(vehicle.port, system_id=200, **kwargs)
        before = getattr(vehicle.counters(), counter)
        intruder.mav.mission_clear_all_send(1, 1, 0)
        intruder.mav.mission_count_send(1, 1, 1, 0)
        intruder.send_item(waypoints(1)[0])
        intruder.mav.heartbeat_send(6, 8, 0, 0, 0)
        # No answer at all: a rejected packet does not even become the reply address.
        intruder.expect_none(("MISSION_ACK", "MISSION_REQUEST", "MISSION_REQUEST_INT"), 0.3)
        assert getattr(vehicle.counters(), counter) >= before + 4
        assert vehicle.peer[1] != intruder.conn.port.getsockname()[1]
    assert vehicle.stored(0) == stored
    # The owner is still in control (the intruders did not disturb its stream timestamps).
    owner.mav.mission_clear_all_send(1, 1, 0)
    assert owner.recv("MISSION_ACK").type == ACCEPTED
    assert vehicle.stored(0) == ()


def test_autopilot_output_is_signed_with_its_key(signed_vehicle, raw_gcs):
    owner = raw_gcs(signed_vehicle.port, signing_key=KEY)
    hb = owner.hello()
    assert hb is not None
    assert hb.get_header().incompat_flags & mavlink.MAVLINK_IFLAG_SIGNED
    assert owner.mav.signing.goodsig_count >= 1


def test_replayed_packets_are_rejected(signed_vehicle, raw_gcs):
    vehicle = signed_vehicle
    owner = raw_gcs(vehicle.port, signing_key=KEY)
    owner.hello()
    # Capture a genuine signed MISSION_CLEAR_ALL, then replay its exact bytes.
    clear = mavlink.MAVLink_mission_clear_all_message(1, 1, 0)
    frame = clear.pack(owner.mav)
    owner.mav.seq = (owner.mav.seq + 1) % 256
    assert _prime(vehicle, owner)
    owner.conn.write(frame)  # first delivery of this frame: its timestamp is older than the
    # upload's packets, so it is already a replay from the vehicle's point of view
    owner.expect_none("MISSION_ACK", timeout=0.3)
    assert vehicle.counters().rejected_replay >= 1
    assert len(vehicle.stored(0)) == 3
    fresh = mavlink.MAVLink_mission_clear_all_message(1, 1, 0).pack(owner.mav)
    owner.conn.write(fresh)
    assert owner.recv("MISSION_ACK").type == ACCEPTED
    before = vehicle.counters().rejected_replay
    owner.conn.write(fresh)  # the same frame twice: the second is a replay
    owner.expect_none("MISSION_ACK", timeout=0.3)
    assert vehicle.counters().rejected_replay == before + 1


def test_forged_future_timestamp_does_not_lock_out_the_owner(signed_vehicle, raw_gcs):
    """pymavlink's own check records a stream timestamp before checking the signature; ours
    verifies first, so a forged packet cannot push the owner's stream into the future."""
    vehicle = signed_vehicle
    owner = raw_gcs(vehicle.port, signing_key=KEY)
    owner.hello()
    forger = raw_gcs(vehicle.port, system_id=255, component_id=190, signing_key=OTHER_KEY)
    forger.mav.signing.link_id = owner.mav.signing.link_id
    forger.mav.signing.timestamp = owner.mav.signing.timestamp + 10**9
    forger.mav.heartbeat_send(6, 8, 0, 0, 0)
    owner.expect_none("MISSION_ACK", timeout=0.1)
    assert owner.upload(waypoints(2)).type == ACCEPTED
