"""The loopback vehicle's parameter protocol, driven by pymavlink's own helpers.

The ground station here is mavutil (``param_fetch_all``, ``param_fetch_one``,
``param_set_send`` and the ``params`` dict mavutil fills from every PARAM_VALUE), not our
client. Expected values and wire behaviour come from the firmware sources (PX4 v1.15.2
``mavlink_parameters.cpp`` and parameters.json / boot scripts; ArduCopter 4.7.0-dev
``GCS_Param.cpp``, ``AP_Param::set_float`` and the AC_WPNav / config.h defaults), written
out here as numbers rather than read back from ``missions.firmware``.
"""

from __future__ import annotations

import math
import struct
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from transcript import Transcript

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.errors import BridgeValueError
from mavlink_bridge.loopback import LoopbackAutopilot
from mavlink_bridge.loopback.params import ParameterServer
from missions.firmware import profile_of

INT32, REAL32, UINT32 = 6, 9, 5
NO_INDEX = 65535  # param_index -1 on the wire (uint16)
TRANSCRIPTS = Path(__file__).parents[1] / "data" / "transcripts"


def _int_bytewise(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


def _crc32_nuttx(data: bytes, crc: int) -> int:
    # Bit by bit, reflected polynomial 0xEDB88320, no pre / post inversion (NuttX crc32part).
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0xEDB88320 if crc & 1 else 0)
    return crc


def _fetch_all(gcs, timeout: float = 10.0) -> dict[str, object]:
    """param_fetch_all, then every PARAM_VALUE until each index 0..count-1 has arrived."""
    gcs.conn.param_fetch_all()
    by_index: dict[int, object] = {}
    extra: dict[str, object] = {}
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = gcs.recv("PARAM_VALUE", timeout=1.0)
        if msg is None:
            continue
        if msg.param_index == NO_INDEX:
            extra[msg.param_id] = msg
        else:
            by_index[msg.param_index] = msg
        if len(by_index) == msg.param_count:
            break
    return {"by_index": by_index, "extra": extra}


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_pymavlink_param_fetch_all_reads_every_parameter_once_with_the_firmware_defaults(
        profile, raw_gcs):
    with LoopbackAutopilot(profile, system_id=7) as vehicle:
        gcs = raw_gcs(vehicle.port)
        assert gcs.hello() is not None
        got = _fetch_all(gcs)
        by_index = got["by_index"]
        count = next(iter(by_index.values())).param_count
        assert sorted(by_index) == list(range(count))
        assert all(m.param_count == count for m in by_index.values())
        params = gcs.conn.params  # what pymavlink itself collected
        values = vehicle.params
    assert set(values) == {m.param_id for m in by_index.values()}
    if profile == "px4":
        # Floats as floats; INT32 parameters bytewise (MAV_SYS_ID = the vehicle's id, 7).
        assert params["MPC_XY_CRUISE"] == 5.0 and params["MPC_ACC_HOR"] == 3.0
        assert params["NAV_ACC_RAD"] == 2.0  # rc.mc_defaults: param set-default NAV_ACC_RAD 2
        assert _int_bytewise(params["MAV_SYS_ID"]) == 7
        assert _int_bytewise(params["NAV_RCL_ACT"]) == 2
        types = {m.param_id: m.param_type for m in by_index.values()}
        assert types["MAV_SYS_ID"] == INT32 and types["NAV_ACC_RAD"] == REAL32
        # PX4's index order is its (sorted) parameter table.
        names = [by_index[i].param_id for i in range(count)]
        assert names == sorted(names)
        # The list begins with _HASH_CHECK: CRC-32 of each name and its four value bytes.
        (hash_msg,) = got["extra"].values()
        assert hash_msg.param_id == "_HASH_CHECK" and hash_msg.param_type == UINT32
        crc = 0
        for i in range(count):
            crc = _crc32_nuttx(by_index[i].param_id.encode(), crc)
            crc = _crc32_nuttx(struct.pack("<f", by_index[i].param_value), crc)
        assert struct.unpack("<I", struct.pack("<f", hash_msg.param_value))[0] == crc
    else:
        # ArduPilot sends every type cast to float, in its var_info order.
        assert params["WPNAV_RADIUS"] == 200.0 and params["WPNAV_SPEED"] == 1000.0
        assert params["WPNAV_ACCEL"] == 250.0 and params["WP_YAW_BEHAVIOR"] == 2.0
        assert params["MAV_SYSID"] == 7.0 and params["RTL_ALT"] == 1500.0
        assert by_index[0].param_id == "FORMAT_VERSION"
        assert got["extra"] == {}  # no hash message
        assert values["WP_YAW_BEHAVIOR"] == 2 and isinstance(values["WP_YAW_BEHAVIOR"], int)


def test_ardupilot_param_set_send_is_echoed_with_index_minus_one_and_changes_the_vehicle(raw_gcs):
    with LoopbackAutopilot("ardupilot") as vehicle:
        gcs = raw_gcs(vehicle.port)
        assert gcs.hello() is not None
        gcs.conn.param_set_send("WPNAV_RADIUS", 50)
        echo = gcs.recv("PARAM_VALUE", where=lambda m: m.param_id == "WPNAV_RADIUS")
        assert echo.param_value == 50.0 and echo.param_index == NO_INDEX
        assert echo.param_type == REAL32 and echo.param_count == len(vehicle.params)
        assert vehicle.params["WPNAV_RADIUS"] == 50.0
        # Integers: AP_Param::set_float adds 0.01, clamps to the type and truncates; the
        # echo carries the parameter's own type, whatever type the request named.
        for sent, stored in ((2.999, 3), (1.6, 1), (300.0, 127), (-300.0, -128)):
            gcs.conn.param_set_send("WP_YAW_BEHAVIOR", sent)
            echo = gcs.recv("PARAM_VALUE", where=lambda m: m.param_id == "WP_YAW_BEHAVIOR")
            assert (echo.param_value, echo.param_type) == (float(stored), 2)
            assert vehicle.params["WP_YAW_BEHAVIOR"] == stored
        # The mavutil dict follows the echoes.
        assert gcs.conn.params["WPNAV_RADIUS"] == 50.0


def test_px4_param_set_is_echoed_with_its_index_then_resent_once_changed(raw_gcs):
    with LoopbackAutopilot("px4") as vehicle:
        gcs = raw_gcs(vehicle.port)
        assert gcs.hello() is not None
        index = sorted(vehicle.params).index("NAV_ACC_RAD")
        gcs.conn.param_set_send("NAV_ACC_RAD", 0.5)
        echoes = [gcs.recv("PARAM_VALUE", where=lambda m: m.param_id == "NAV_ACC_RAD")
                  for _ in range(2)]  # the answer, then send_untransmitted's copy
        assert [(e.param_value, e.param_index) for e in echoes] == [(0.5, index)] * 2
        assert vehicle.params["NAV_ACC_RAD"] == 0.5
        # The same value again changes nothing: one echo, no resend.
        gcs.conn.param_set_send("NAV_ACC_RAD", 0.5)
        assert gcs.recv("PARAM_VALUE", where=lambda m: m.param_id == "NAV_ACC_RAD") is not None
        gcs.expect_none("PARAM_VALUE", timeout=0.5)


def test_px4_takes_an_int_param_only_as_int32_and_bytewise(raw_gcs):
    with LoopbackAutopilot("px4") as vehicle:
        gcs = raw_gcs(vehicle.port)
        assert gcs.hello() is not None
        # mavutil's default type is REAL32: PX4 logs "param types mismatch" and answers nothing.
        gcs.conn.param_set_send("NAV_DLL_ACT", 2)
        gcs.expect_none("PARAM_VALUE", timeout=0.5)
        assert vehicle.params["NAV_DLL_ACT"] == 0
        as_float = struct.unpack("<f", struct.pack("<i", 2))[0]
        gcs.conn.param_set_send("NAV_DLL_ACT", as_float, parm_type=INT32)
        echo = gcs.recv("PARAM_VALUE", where=lambda m: m.param_id == "NAV_DLL_ACT")
        assert _int_bytewise(echo.param_value) == 2 and echo.param_type == INT32
        assert vehicle.params["NAV_DLL_ACT"] == 2
        # A float parameter sent as INT32 is refused the same way.
        gcs.conn.param_set_send("MPC_XY_CRUISE", 3.0, parm_type=INT32)
        assert gcs.recv("PARAM_VALUE", timeout=0.5,
                        where=lambda m: m.param_id == "MPC_XY_CRUISE") is None
        assert vehicle.params["MPC_XY_CRUISE"] == 5.0


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_param_fetch_one_reads_by_name_and_by_index(profile, raw_gcs):
    with LoopbackAutopilot(profile) as vehicle:
        gcs = raw_gcs(vehicle.port)
        assert gcs.hello() is not None
        listed = _fetch_all(gcs)["by_index"]
        name = "NAV_ACC_RAD" if profile == "px4" else "WPNAV_SPEED"
        index = next(i for i, m in listed.items() if m.param_id == name)
        gcs.conn.param_fetch_one(name)
        by_name = gcs.recv("PARAM_VALUE", where=lambda m: m.param_id == name)
        gcs.conn.param_fetch_one(str(index + 1))  # mavutil reads a number as an index
        by_index = gcs.recv("PARAM_VALUE", where=lambda m: m.param_index == index + 1)
    # PX4 answers a read by name with the parameter's index, ArduPilot with the -1 it was asked.
    assert by_name.param_index == (index if profile == "px4" else NO_INDEX)
    assert by_name.param_value == listed[index].param_value
    assert by_index.param_id == listed[index + 1].param_id


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_unknown_names_and_indexes_get_no_answer(profile, raw_gcs):
    with LoopbackAutopilot(profile) as vehicle:
        gcs = raw_gcs(vehicle.port)
        assert gcs.hello() is not None
        before = vehicle.params
        gcs.conn.param_set_send("NO_SUCH_PARAM", 1.0)
        gcs.conn.param_fetch_one("NO_SUCH_PARAM")
        gcs.conn.param_fetch_one(str(len(before)))  # one past the last index
        gcs.expect_none("PARAM_VALUE", timeout=0.5)
        assert vehicle.params == before


def test_ardupilot_ignores_a_nan_or_infinite_param_set(raw_gcs):
    with LoopbackAutopilot("ardupilot") as vehicle:
        gcs = raw_gcs(vehicle.port)
        assert gcs.hello() is not None
        for value in (math.nan, math.inf):
            gcs.conn.param_set_send("WPNAV_RADIUS", value)
        gcs.expect_none("PARAM_VALUE", timeout=0.5)
        assert vehicle.params["WPNAV_RADIUS"] == 200.0


@pytest.mark.parametrize(("profile", "answers"), [("px4", False), ("ardupilot", True)])
def test_a_request_for_target_system_zero(profile, answers, raw_gcs):
    # PX4 checks target_system == its own id; ArduPilot's routing takes broadcasts.
    with LoopbackAutopilot(profile) as vehicle:
        gcs = raw_gcs(vehicle.port)
        assert gcs.hello() is not None
        name = next(iter(vehicle.params))
        gcs.mav.param_request_read_send(0, 0, name.encode(), -1)
        got = gcs.recv("PARAM_VALUE", timeout=0.7, where=lambda m: m.param_id == name)
    assert (got is not None) == answers


def _px4_server(sent: list):
    return ParameterServer(profile_of("px4").params, send=sent.append, system_id=1,
                           component_id=1)


def test_px4_hash_check_set_stops_the_list_and_a_second_request_restarts_it():
    # Sans-I/O: on a socket PX4 streams 20 a loop, so the whole table is out within 10 ms.
    sent: list = []
    server = _px4_server(sent)
    server.handle(mavlink.MAVLink_param_request_list_message(1, 1), 0.0)
    server.update(0.0)
    assert [m.param_id for m in sent[:2]] == ["_HASH_CHECK", "COM_DISARM_LAND"]
    assert len(sent) == 20 and server.streaming
    # QGC found its cache matches the hash: PARAM_SET _HASH_CHECK stops the stream.
    server.handle(mavlink.MAVLink_param_set_message(1, 1, b"_HASH_CHECK", 0.0, UINT32), 0.0)
    server.update(0.01)
    assert len(sent) == 20 and not server.streaming
    # A request while a list runs restarts it at index 0, without the hash.
    sent.clear()
    server.handle(mavlink.MAVLink_param_request_list_message(1, 1), 0.02)
    server.update(0.02)
    server.handle(mavlink.MAVLink_param_request_list_message(1, 1), 0.03)
    server.update(0.03)
    ids = [m.param_id for m in sent]
    assert ids[0] == "_HASH_CHECK" and ids[20] == "COM_DISARM_LAND"
    assert "_HASH_CHECK" not in ids[1:]


@pytest.mark.parametrize(("profile", "bytewise"), [("px4", True), ("ardupilot", False)])
def test_autopilot_version_says_how_params_are_encoded(profile, bytewise, raw_gcs):
    with LoopbackAutopilot(profile) as vehicle:
        gcs = raw_gcs(vehicle.port)
        assert gcs.hello() is not None
        gcs.mav.command_long_send(1, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0)
        version = gcs.recv("AUTOPILOT_VERSION")
    caps = version.capabilities
    assert caps & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    assert bool(caps & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE) == bytewise


def test_boot_values_replace_the_defaults_and_bad_ones_are_refused():
    vehicle = LoopbackAutopilot("ardupilot", params={"WPNAV_SPEED": 500, "WP_YAW_BEHAVIOR": 0})
    assert vehicle.params["WPNAV_SPEED"] == 500.0 and vehicle.params["WP_YAW_BEHAVIOR"] == 0
    # The flight-model inputs in SI units, from the vehicle's current values.
    model = profile_of("ardupilot").params.flight_model_values(vehicle.params)
    assert model == {"cruise_speed_m_s": 5.0, "acceptance_radius_m": 2.0, "max_accel_m_s2": 2.5}
    with pytest.raises(BridgeValueError, match="unknown parameter 'MPC_XY_CRUISE'"):
        LoopbackAutopilot("ardupilot", params={"MPC_XY_CRUISE": 5.0})
    with pytest.raises(BridgeValueError, match="integer"):
        LoopbackAutopilot("px4", params={"NAV_DLL_ACT": 1.5})
    with pytest.raises(BridgeValueError, match="finite"):
        LoopbackAutopilot("px4", params={"NAV_ACC_RAD": math.nan})


def _wire(message):
    """`message` as the vehicle receives it: packed by a ground station and parsed back."""
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    return mavlink.MAVLink(None).decode(bytearray(message.pack(gcs)))


def _request(msg: dict):
    if msg["mavpackettype"] == "PARAM_SET":
        return mavlink.MAVLink_param_set_message(
            msg["target_system"], msg["target_component"], msg["param_id"].encode(),
            msg["param_value"], msg["param_type"])  # fmt: skip
    return mavlink.MAVLink_param_request_read_message(
        msg["target_system"], msg["target_component"], msg["param_id"].encode(),
        msg["param_index"])  # fmt: skip


def _answer(param_id: str, param_type: int, param_index: int, value: float) -> tuple:
    # The four value bytes as sent (bytewise ints stay exact); an index only as "none" or
    # "some", since the real tables are larger (PX4 898, ArduCopter 1349 parameters).
    raw = None if param_id == "_HASH_CHECK" else struct.pack("<f", value)
    return (param_id, param_type, param_index == NO_INDEX, raw)


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_the_loopback_answers_the_recorded_param_session_as_the_real_firmware_did(firmware):
    """Every PARAM_REQUEST_READ / PARAM_SET our ground station sent to the real SITL (tests/sitl
    test_sitl_params.py, recorded) goes to the loopback's parameter server at its recorded time;
    its PARAM_VALUE answers must be the ones the firmware sent before the next request: the
    same parameters, types, values (defaults included), "no index" flags, resends and
    silences. Parameters outside the loopback's table (ArduCopter's boot-time sends of
    calibration values) are left out."""
    transcript = Transcript.load(TRANSCRIPTS / f"{firmware}_params.jsonl")
    system, component = transcript.header["vehicle"]
    protocol = profile_of(firmware).params
    sent: list = []
    server = ParameterServer(protocol, send=sent.append, system_id=system,
                             component_id=component)
    known = set(protocol.defaults) | {"_HASH_CHECK"}
    entries = transcript.entries
    requests = [e for e in entries if e.direction == "gcs" and e.type.startswith("PARAM_")]
    assert len(requests) == 10
    for n, request in enumerate(requests):
        until = requests[n + 1].t if n + 1 < len(requests) else math.inf
        recorded = [
            _answer(m["param_id"], m["param_type"], m["param_index"], m["param_value"])
            for e in entries
            if e.direction == "vehicle" and e.type == "PARAM_VALUE" and request.t <= e.t < until
            and (m := e.msg)["param_id"] in known
        ]
        sent.clear()
        server.handle(_wire(_request(request.msg)), request.t)
        for step in (0.0, 0.05, 1.0):
            server.update(request.t + step)
        ours = [_answer(m.param_id, m.param_type, m.param_index, m.param_value) for m in sent]
        assert ours == recorded, (n, request.msg)


def test_the_loopback_command_line_refuses_a_param_without_a_value(capsys):
    from mavlink_bridge.loopback.autopilot import main

    with pytest.raises(SystemExit) as exited:
        main(["--listen", "127.0.0.1:0", "--param", "WPNAV_RADIUS"])
    assert exited.value.code == 2
    assert "--param must be NAME=VALUE, got 'WPNAV_RADIUS'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exited:
        main(["--listen", "127.0.0.1:0", "--profile", "px4", "--param", "WPNAV_RADIUS=50"])
    assert exited.value.code == 2
    assert "unknown parameter 'WPNAV_RADIUS'" in capsys.readouterr().err


_TYPES = st.sampled_from([1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 0, 255])


@settings(max_examples=300, deadline=None)
@given(firmware=st.sampled_from(["px4", "ardupilot"]),
       requests=st.lists(st.tuples(
           st.sampled_from(["set", "read", "list"]),
           st.one_of(st.sampled_from(["WPNAV_RADIUS", "WP_YAW_BEHAVIOR", "NAV_ACC_RAD",
                                      "NAV_DLL_ACT", "MAV_SYS_ID", "MAV_SYSID", "_HASH_CHECK"]),
                     st.text(max_size=16).filter(lambda t: "\x00" not in t)),
           st.binary(min_size=4, max_size=4), _TYPES, st.integers(-1, 40)), max_size=12))
def test_any_parameter_traffic_keeps_every_value_in_its_type(firmware, requests):
    """Arbitrary PARAM_SET / READ / LIST bytes never raise, every answer is a PARAM_VALUE of a
    parameter of the table (or the hash), and every stored value fits its type."""
    sent: list = []
    protocol = profile_of(firmware).params
    server = ParameterServer(protocol, send=sent.append, system_id=1, component_id=1)
    for n, (kind, name, raw, type_, index) in enumerate(requests):
        value = struct.unpack("<f", raw)[0]
        encoded = name.encode()[:16]
        if kind == "set":
            message = mavlink.MAVLink_param_set_message(1, 1, encoded, value, type_)
        elif kind == "read":
            message = mavlink.MAVLink_param_request_read_message(1, 1, encoded, index)
        else:
            message = mavlink.MAVLink_param_request_list_message(1, 1)
        try:
            wired = _wire(message)
        except (UnicodeDecodeError, mavlink.MAVError):
            continue  # a name pymavlink itself cannot carry
        server.handle(wired, float(n))
        server.update(float(n) + 0.5)
    assert {m.param_id for m in sent} <= set(protocol.defaults) | {"_HASH_CHECK"}
    ranges = {2: (-(2**7), 2**7 - 1), 4: (-(2**15), 2**15 - 1), 6: (-(2**31), 2**31 - 1)}
    for name, value in server.values().items():
        type_ = protocol.defaults[name][0]
        if type_ in ranges:
            low, high = ranges[type_]
            assert isinstance(value, int) and low <= value <= high, (name, value)
        else:
            assert isinstance(value, float)


def test_on_params_sees_the_boot_values_and_every_change(raw_gcs):
    seen: list[dict] = []
    with LoopbackAutopilot("ardupilot", on_params=seen.append) as vehicle:
        assert [v["WPNAV_RADIUS"] for v in seen] == [200.0]
        gcs = raw_gcs(vehicle.port)
        assert gcs.hello() is not None
        for value in (50, 50, 75):  # the repeated value changes nothing
            gcs.conn.param_set_send("WPNAV_RADIUS", value)
            assert gcs.recv("PARAM_VALUE", where=lambda m: m.param_id == "WPNAV_RADIUS")
    assert [v["WPNAV_RADIUS"] for v in seen] == [200.0, 50.0, 75.0]
    model = profile_of("ardupilot").params.flight_model_values(seen[-1])
    assert model["acceptance_radius_m"] == 0.75 and model["cruise_speed_m_s"] == 10.0
