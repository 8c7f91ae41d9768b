"""The demo's ground station sees the end of the flight even when the link hides what it was
waiting for: a lost COMMAND_ACK for MISSION_START (retried 1.5 s later, while the vehicle at
25x real time flies the whole mission) and lost MISSION_ITEM_REACHED messages (a real vehicle
sends each once). Before, the demo then reported "items reached [] of 5" for a flight that
had finished (`test_demo.py::test_demo_through_a_lossy_link_still_verifies` failed about half
its runs under load)."""

from __future__ import annotations

import select
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from mavlink_bridge.client import upload_mission
from mavlink_bridge.external_flight import FlightWatch
from mavlink_bridge.loopback import FlightParams, FlightSimulator
from mavlink_bridge.transfers import MessageRouter
from missionctl import _demo
from missionctl._plan_files import plan_scenario
from missionctl._sim_vehicle import SimulatedVehicle
from missionctl._transfers import open_link
from missions.scenario import load_scenario

ROOM = "............\n" * 2 + "..@@........\n" * 2 + "............\n" * 4
_MISSION_ITEM_REACHED, _COMMAND_ACK, _MISSION_START = 46, 77, 300


def _msgid_and_payload(datagram: bytes) -> tuple[int, bytes]:
    if datagram[:1] == b"\xfd":  # MAVLink 2: 10-byte header, 24-bit message id
        return datagram[7] | datagram[8] << 8 | datagram[9] << 16, datagram[10:]
    return datagram[5], datagram[6:]  # MAVLink 1


class _DroppingRelay:
    """A UDP relay on 127.0.0.1 that drops the vehicle's datagrams `drop` says to drop."""

    def __init__(self, vehicle_port: int, drop: Callable[[int, bytes], bool]) -> None:
        self.gcs_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gcs_side.bind(("127.0.0.1", 0))
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind(("127.0.0.1", 0))
        self.vehicle = ("127.0.0.1", vehicle_port)
        self.drop = drop
        self.dropped: list[int] = []
        self.gcs: tuple[str, int] | None = None
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.gcs_side.getsockname()[1]}"

    def _run(self) -> None:
        while not self.stopping.is_set():
            ready, _, _ = select.select([self.gcs_side, self.vehicle_side], [], [], 0.05)
            for sock in ready:
                data, address = sock.recvfrom(65535)
                if sock is self.gcs_side:
                    self.gcs = address
                    self.vehicle_side.sendto(data, self.vehicle)
                elif self.gcs is not None:
                    msgid, payload = _msgid_and_payload(data)
                    if self.drop(msgid, payload):
                        self.dropped.append(msgid)
                    else:
                        self.gcs_side.sendto(data, self.gcs)

    def __enter__(self) -> _DroppingRelay:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stopping.set()
        self.thread.join(5)
        self.gcs_side.close()
        self.vehicle_side.close()


def _plan(tmp_path: Path):
    (tmp_path / "room.map").write_text("type octile\nheight 8\nwidth 12\nmap\n" + ROOM)
    (tmp_path / "room.yaml").write_text(
        "map: room.map\ndrone: {radius_m: 0.3, safety_margin_m: 0.2, altitude_m: 4}\n"
        "georef: {origin_lat_deg: 47.397742, origin_lon_deg: 8.545594}\n"
        "start: [0, 0]\ngoals: [[11, 7]]\n"
    )
    return plan_scenario(load_scenario(tmp_path / "room.yaml"), tmp_path / "o", figure=False,
                         flight_envelope="none")


@pytest.mark.parametrize("lost", ["first MISSION_START ack", "every MISSION_ITEM_REACHED"])
def test_the_demo_sees_the_flight_end_when_the_link_loses_what_it_waits_for(tmp_path, lost):
    plan = _plan(tmp_path)
    last = len(plan.mission.items) - 1
    acks = {"dropped": 0}

    def drop(msgid: int, payload: bytes) -> bool:
        if lost == "every MISSION_ITEM_REACHED":
            return msgid == _MISSION_ITEM_REACHED
        if msgid == _COMMAND_ACK and int.from_bytes(payload[:2], "little") == _MISSION_START:
            acks["dropped"] += 1
            return acks["dropped"] == 1
        return False

    assert plan.mission.planned_home is not None
    simulator = FlightSimulator(home=plan.mission.planned_home,
                                params=FlightParams(profile="px4", time_scale=25.0))
    vehicle = SimulatedVehicle(profile="px4", listen="127.0.0.1:0", vehicle=simulator,
                               signing_key=None, capacity=None, faults=None, heartbeat_hz=5.0)
    with vehicle, _DroppingRelay(vehicle.port, drop) as relay, \
            open_link(relay.url, timeout_s=5.0) as link:
        assert upload_mission(link, plan.mission, verify=True).verified
        watch = FlightWatch(link, time.monotonic)
        router = MessageRouter(target=link.target,
                               listeners=[lambda message, _now: watch.observe(message)])
        _demo._command(link, 400, (1.0,), router=router)
        _demo._command(link, 300, (0.0, 0.0), router=router)
        over_before_waiting = last in simulator.reached
        finished = _demo._wait_for_flight(watch, plan.mission, timeout_s=20.0)
    assert relay.dropped  # the link did lose what the case says
    if lost == "first MISSION_START ack":
        # The premise: the flight was over while the command was retried, so a watch begun
        # after the ACK (as the demo's was) saw none of it.
        assert over_before_waiting
    # The vehicle flew the mission to its end (its own log) and the ground station knew it.
    assert last in simulator.reached
    assert finished
