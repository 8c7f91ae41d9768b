"""Clear, set-current, result-code mapping and config validation of the transfer module."""

from __future__ import annotations

import pytest
from gcs_fakes import kind, make_items, rig

from mavlink_bridge import errors as E
from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.transfer import (
    Target,
    TransferConfig,
    Transport,
    clear_items,
    set_current_item,
    upload_items,
)

RESULTS = {
    value: entry.name
    for value, entry in mavlink.enums["MAV_MISSION_RESULT"].items()
    if not entry.name.endswith("ENUM_END")
}
EXPECTED_TYPE = {
    1: E.MissionResultError,
    2: E.UnsupportedFrameError,
    3: E.UnsupportedCommandError,
    4: E.MissionNoSpace,
    5: E.InvalidMissionItem,
    **{code: E.InvalidParamError for code in range(6, 13)},
    13: E.InvalidSequenceError,
    14: E.MissionDenied,
    15: E.MissionCancelledByVehicle,
}


def test_pymavlink_result_enum_is_what_we_map():
    assert sorted(RESULTS) == list(range(16))
    assert RESULTS[15] == "MAV_MISSION_OPERATION_CANCELLED"


@pytest.mark.parametrize("result", sorted(r for r in RESULTS if r != 0))
def test_every_mission_result_maps_to_typed_error(result):
    err = E.mission_error_for(result, seq=4, mission_type=1, operation="upload")
    assert type(err) is EXPECTED_TYPE[result]
    assert isinstance(err, E.MissionRejected) and isinstance(err, E.BridgeError)
    assert err.result == result and err.result_name == RESULTS[result]
    assert RESULTS[result] in str(err) and f"({result})" in str(err)
    assert "item 4" in str(err) and "fence" in str(err)
    if isinstance(err, E.InvalidParamError):
        assert err.param == result - 5


@pytest.mark.parametrize("result", [1, 2, 3, 5, 9, 12, 14, 15])
def test_every_error_ack_ends_an_upload_with_its_type(result):
    clock, vehicle, target = rig()

    def on_item(v, message):
        if message.seq == 1:
            v.ack(result, 0)
            v.upload = None
        else:
            type(v).on_mission_item_int(v, message)

    vehicle.handlers["MISSION_ITEM_INT"] = on_item
    with pytest.raises(EXPECTED_TYPE[result]) as info:
        upload_items(vehicle, make_items(3), target=target, clock=clock)
    assert info.value.seq == 1 and info.value.result == result


def test_accepted_is_not_an_error():
    with pytest.raises(ValueError):
        E.mission_error_for(0)


def test_unknown_future_result_is_still_a_mission_rejected():
    err = E.mission_error_for(42)
    assert type(err) is E.MissionRejected and "MAV_MISSION_RESULT_42" in str(err)


def test_fake_vehicle_is_a_transport():
    _, vehicle, _ = rig()
    assert isinstance(vehicle, Transport)


# -- clear ---------------------------------------------------------------------------------


def test_clear_sends_clear_all_and_waits_for_ack():
    clock, vehicle, target = rig()
    vehicle.stored[0] = list(make_items(3))
    result = clear_items(vehicle, target=target, clock=clock)
    assert result.operation == "clear" and vehicle.stored[0] == []
    (clear,) = vehicle.sent_of("MISSION_CLEAR_ALL")
    assert clear.mission_type == 0


def test_clear_all_types_with_255():
    clock, vehicle, target = rig()
    vehicle.stored = {0: list(make_items(2)), 1: list(make_items(2, 1)), 2: list(make_items(1, 2))}
    clear_items(vehicle, target=target, clock=clock, mission_type=255)
    assert vehicle.stored == {0: [], 1: [], 2: []}
    assert vehicle.sent_of("MISSION_CLEAR_ALL")[0].mission_type == 255


def test_clear_retries_then_times_out():
    clock, vehicle, target = rig()
    vehicle.drop_up.append([kind("MISSION_CLEAR_ALL"), 10**6])
    config = TransferConfig(timeout_s=0.5, max_retries=2)
    with pytest.raises(E.TransferTimeout) as info:
        clear_items(vehicle, target=target, clock=clock, config=config)
    assert info.value.retries == 2 and len(vehicle.sent_of("MISSION_CLEAR_ALL")) == 3


def test_clear_recovers_from_one_lost_ack():
    clock, vehicle, target = rig()
    vehicle.drop_down.append([kind("MISSION_ACK"), 1])
    assert clear_items(vehicle, target=target, clock=clock).retries == 1


def test_clear_error_is_typed():
    clock, vehicle, target = rig()
    vehicle.handlers["MISSION_CLEAR_ALL"] = lambda v, m: v.ack(mavlink.MAV_MISSION_ERROR, 0)
    with pytest.raises(E.MissionResultError) as info:
        clear_items(vehicle, target=target, clock=clock)
    assert info.value.operation == "clear"


# -- set current ---------------------------------------------------------------------------


def test_set_current_uses_the_command_and_waits_for_mission_current():
    clock, vehicle, target = rig()
    result = set_current_item(vehicle, 3, target=target, clock=clock)
    assert (result.seq, result.method) == (3, "command") and vehicle.current == 3
    (command,) = vehicle.sent_of("COMMAND_LONG")
    assert command.command == 224 and command.param1 == 3.0


def test_set_current_falls_back_to_mission_set_current_when_unsupported():
    clock, vehicle, target = rig()
    vehicle.set_current_result = mavlink.MAV_RESULT_UNSUPPORTED
    result = set_current_item(vehicle, 2, target=target, clock=clock)
    assert result.method == "MISSION_SET_CURRENT" and vehicle.current == 2
    assert vehicle.sent_of("MISSION_SET_CURRENT")[0].seq == 2


def test_set_current_falls_back_when_the_command_is_never_acknowledged():
    clock, vehicle, target = rig()
    vehicle.set_current_result = None
    config = TransferConfig(timeout_s=0.2, max_retries=1)
    result = set_current_item(vehicle, 1, target=target, clock=clock, config=config)
    assert result.method == "MISSION_SET_CURRENT"
    commands = vehicle.sent_of("COMMAND_LONG")
    assert [c.confirmation for c in commands] == [0, 1]  # a retry bumps confirmation


def test_set_current_rejected_is_typed():
    clock, vehicle, target = rig()
    vehicle.set_current_result = mavlink.MAV_RESULT_DENIED
    with pytest.raises(E.CommandRejected) as info:
        set_current_item(vehicle, 9, target=target, clock=clock)
    assert (info.value.command, info.value.result_name) == (224, "MAV_RESULT_DENIED")


def test_set_current_needs_the_matching_mission_current():
    # ACK accepted, but the streamed MISSION_CURRENT keeps showing another item: not confirmed.
    clock, vehicle, target = rig()

    def on_command(v, message):
        v.reply(mavlink.MAVLink_command_ack_message(224, 0, 0, 0, 255, 190))
        v.reply(mavlink.MAVLink_mission_current_message(0))

    vehicle.handlers["COMMAND_LONG"] = on_command
    config = TransferConfig(timeout_s=0.2, max_retries=1, confirm_timeout_s=0.5)
    with pytest.raises(E.TransferTimeout) as info:
        set_current_item(vehicle, 4, target=target, clock=clock, config=config)
    assert "MISSION_CURRENT" in info.value.step


def test_mission_current_before_ack_is_not_a_confirmation():
    clock, vehicle, target = rig()
    vehicle.reply(mavlink.MAVLink_mission_current_message(5), delay_s=0.0)  # streamed, stale
    vehicle.set_current_result = mavlink.MAV_RESULT_DENIED
    with pytest.raises(E.CommandRejected):
        set_current_item(vehicle, 5, target=target, clock=clock)


# -- validation ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [{"timeout_s": 0}, {"item_timeout_s": -1}, {"max_retries": -1}, {"max_retries": 1.5}],
)
def test_transfer_config_rejects_nonsense(kwargs):
    with pytest.raises(E.BridgeValueError):
        TransferConfig(**kwargs)


def test_target_validation():
    with pytest.raises(E.BridgeValueError):
        Target(system=0)
    with pytest.raises(E.BridgeValueError):
        Target(system=1, component=300)
    with pytest.raises(E.BridgeValueError):
        set_current_item(rig()[1], -1, target=Target(system=1))


def test_cancelling_a_clear_sends_no_mission_ack():
    clock, vehicle, target = rig()
    vehicle.drop_up.append([kind("MISSION_CLEAR_ALL"), 10**6])
    calls = []

    def cancel():
        calls.append(clock())
        return len(calls) > 3

    with pytest.raises(E.TransferCancelled):
        clear_items(vehicle, target=target, clock=clock, cancel=cancel)
    assert vehicle.sent_of("MISSION_ACK") == []
