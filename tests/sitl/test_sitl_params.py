"""The parameter protocol of the real firmware: what the loopback's parameter server copies.

One session per firmware (recorded as ``<firmware>_params`` with ``SITL_TRANSCRIPTS``; the CI
replay is ``tests/bridge/test_loopback_params.py``): reads by name and index, sets that change
a value and sets that do not, integer parameters, unknown names, a NaN, and (PX4) a type
mismatch and the ``_HASH_CHECK`` read. Each step waits its full window, so late copies
(PX4's resend of a changed parameter) and missing answers are both seen.
"""

from __future__ import annotations

import math
import struct
import time

import pytest

from mavlink_bridge._mavlink import mavlink

pytestmark = pytest.mark.sitl

WINDOW_S = 1.5
REAL32, INT32, INT8, UINT32 = 9, 6, 2, 5
NO_INDEX = 65535


def _as_int32_float(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", value))[0]


def _int_bytewise(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


def _exchange(link, message) -> list:
    """Send `message`, then every PARAM_VALUE for `WINDOW_S`."""
    link.send(message)
    got = []
    deadline = time.monotonic() + WINDOW_S
    while (left := deadline - time.monotonic()) > 0:
        reply = link.recv(min(left, 0.1))
        if reply is not None and reply.get_type() == "PARAM_VALUE":
            got.append(reply)
    return got


def _named(replies, name: str) -> list:
    return [r for r in replies if r.param_id == name]


def test_parameter_protocol_of_the_real_firmware(sitl):
    link = sitl.link()
    sitl.record(link, "params", operations=["PARAM_REQUEST_READ by name and index, PARAM_SET"])
    system, component = link.target.system, link.target.component

    def read(name: str = "", index: int = -1, target: int | None = None) -> list:
        return _exchange(link, mavlink.MAVLink_param_request_read_message(
            system if target is None else target, component, name.encode(), index))

    def set_(name: str, value: float, type_: int = REAL32) -> list:
        return _exchange(link, mavlink.MAVLink_param_set_message(
            system, component, name.encode(), value, type_))

    if sitl.firmware == "ardupilot":
        (first,) = _named(read("WPNAV_RADIUS"), "WPNAV_RADIUS")
        assert (first.param_value, first.param_type, first.param_index) == (200.0, REAL32,
                                                                            NO_INDEX)
        (zero,) = [r for r in read(index=0) if r.param_index == 0]
        assert zero.param_id == "FORMAT_VERSION"
        (echo,) = _named(set_("WPNAV_RADIUS", 50.0), "WPNAV_RADIUS")
        assert (echo.param_value, echo.param_index) == (50.0, NO_INDEX)
        assert len(_named(set_("WPNAV_RADIUS", 50.0), "WPNAV_RADIUS")) == 1
        (yaw,) = _named(set_("WP_YAW_BEHAVIOR", 1.6), "WP_YAW_BEHAVIOR")
        assert (yaw.param_value, yaw.param_type) == (1.0, INT8)
        assert _named(set_("WP_YAW_BEHAVIOR", 2.0, INT8), "WP_YAW_BEHAVIOR")[0].param_value == 2
        assert _named(set_("NO_SUCH_PARAM", 1.0), "NO_SUCH_PARAM") == []
        assert _named(read("NO_SUCH_PARAM"), "NO_SUCH_PARAM") == []
        assert _named(set_("WPNAV_RADIUS", math.nan), "WPNAV_RADIUS") == []
        assert _named(read("WPNAV_RADIUS", target=0), "WPNAV_RADIUS")[0].param_value == 50.0
    else:
        (first,) = _named(read("NAV_ACC_RAD"), "NAV_ACC_RAD")
        assert (first.param_value, first.param_type) == (2.0, REAL32)
        assert first.param_index != NO_INDEX
        echoes = _named(set_("NAV_ACC_RAD", 0.5), "NAV_ACC_RAD")
        assert [e.param_value for e in echoes] == [0.5, 0.5]  # the echo and the resend
        assert all(e.param_index == first.param_index for e in echoes)
        assert len(_named(set_("NAV_ACC_RAD", 0.5), "NAV_ACC_RAD")) == 1
        assert _named(set_("NAV_DLL_ACT", 2.0), "NAV_DLL_ACT") == []  # REAL32 for an int
        dll = _named(set_("NAV_DLL_ACT", _as_int32_float(2), INT32), "NAV_DLL_ACT")
        assert [(_int_bytewise(e.param_value), e.param_type) for e in dll] == [(2, INT32)] * 2
        assert _named(set_("MPC_XY_CRUISE", _as_int32_float(3), INT32), "MPC_XY_CRUISE") == []
        assert _named(set_("NO_SUCH_PARAM", 1.0), "NO_SUCH_PARAM") == []
        assert _named(read("NO_SUCH_PARAM"), "NO_SUCH_PARAM") == []
        (hash_msg,) = _named(read("_HASH_CHECK"), "_HASH_CHECK")
        assert (hash_msg.param_type, hash_msg.param_index) == (UINT32, NO_INDEX)
        assert _named(read("NAV_ACC_RAD", target=0), "NAV_ACC_RAD") == []
