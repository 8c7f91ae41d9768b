"""The real firmware's behaviour as a regression test: recorded SITL sessions, replayed.

`tests/data/transcripts/` holds sessions recorded against PX4 v1.15.2 (SIH) and ArduCopter
4.7.0-dev SITL built from source (see its README). A `ReplayVehicle` answers our ground station
on a real 127.0.0.1 socket with exactly what the real autopilot answered, so each test runs our
client code against the real firmware's messages: the same verified result, the same items,
the same refusals. The loopback profiles are checked against the same recordings.
"""

from __future__ import annotations

import itertools
import statistics
from dataclasses import replace
from pathlib import Path

import pytest
from replay_vehicle import ReplayVehicle, exchanges
from transcript import Recorder, Transcript

from mavlink_bridge import MissionClient, MissionRejected, connect
from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.loopback import LoopbackAutopilot
from missions import MissionItem, MissionType, read_mission

DATA = Path(__file__).parents[1] / "data"
TRANSCRIPTS = DATA / "transcripts"
PLAN = DATA / "sitl" / "warehouse.plan"  # what every recorded upload sent
# tests/sitl records them as <firmware>_<session>.jsonl (SITL_TRANSCRIPTS=DIR).
FIRMWARES = tuple(
    firmware for firmware in ("px4", "ardupilot")
    if (TRANSCRIPTS / f"{firmware}_upload_readback.jsonl").exists()
)
# How each firmware takes "set current": PX4 v1.15.2 answers MAV_CMD_DO_SET_MISSION_CURRENT
# with UNSUPPORTED, so the client falls back to MISSION_SET_CURRENT.
SET_CURRENT_METHOD = {"px4": "MISSION_SET_CURRENT", "ardupilot": "command"}
TYPES = (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)


def load(firmware: str, session: str) -> Transcript:
    return Transcript.load(TRANSCRIPTS / f"{firmware}_{session}.jsonl")


def item_of(msg: dict) -> MissionItem:
    return MissionItem(
        seq=msg["seq"], frame=msg["frame"], command=msg["command"], current=msg["current"],
        autocontinue=msg["autocontinue"], param1=msg["param1"], param2=msg["param2"],
        param3=msg["param3"], param4=msg["param4"], x=msg["x"], y=msg["y"], z=msg["z"],
        mission_type=msg["mission_type"],
    )  # fmt: skip


def vehicle_items(transcript: Transcript, mission_type: int) -> list[MissionItem]:
    """The items the vehicle sent of one type, first copy of each seq, in seq order."""
    seen: dict[int, MissionItem] = {}
    for entry in transcript.of("vehicle", "MISSION_ITEM_INT"):
        if entry.msg["mission_type"] == mission_type:
            seen.setdefault(entry.msg["seq"], item_of(entry.msg))
    return [seen[s] for s in sorted(seen)]


def _plain(item: MissionItem) -> MissionItem:
    # `current` is the vehicle's state when read, not stored; NaN params compare equal.
    return replace(item, current=0)


@pytest.fixture
def replay():
    """Factory: ``replay(transcript) -> (vehicle, link)``; both closed after the test."""
    opened: list = []

    def start(transcript: Transcript):
        vehicle = ReplayVehicle(transcript).__enter__()
        opened.append(vehicle)
        link = connect(f"udpout:127.0.0.1:{vehicle.port}", heartbeat_timeout_s=5.0)
        opened.append(link)
        return vehicle, link

    yield start
    for thing in reversed(opened):
        if isinstance(thing, ReplayVehicle):
            thing.__exit__(None, None, None)
        else:
            thing.close()


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_upload_to_the_real_firmware_is_verified_against_its_own_readback(firmware, replay):
    transcript = load(firmware, "upload_readback")
    vehicle, link = replay(transcript)
    assert link.vehicle.firmware == firmware
    result = MissionClient(link).upload(read_mission(PLAN))
    assert result.verified
    assert all(c.ok for c in result.comparisons), [c.mismatches for c in result.comparisons]
    # We sent exactly the items the real vehicle got, and asked for nothing it was not asked.
    assert vehicle.divergences == []


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_download_returns_the_items_the_real_firmware_sent(firmware, replay):
    transcript = load(firmware, "download")
    _, link = replay(transcript)
    got = MissionClient(link).download(TYPES).mission
    for kind in TYPES:
        recorded = vehicle_items(transcript, kind)
        assert [_plain(i) for i in got.items_of_type(kind)] == [_plain(i) for i in recorded]
    if firmware == "ardupilot":
        first = vehicle_items(transcript, MissionType.MISSION)[0]
        assert got.planned_home is not None
        assert round(got.planned_home.lat_deg * 1e7) == first.x


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_clear_all_on_the_real_firmware(firmware, replay):
    transcript = load(firmware, "clear")
    vehicle, link = replay(transcript)
    client = MissionClient(link)
    client.clear(MissionType.ALL)
    left = client.download(TYPES).mission
    # Nothing is left on either firmware: ArduCopter 4.7 too answers MISSION_COUNT 0 for the
    # mission after a clear (its home row is not counted; recorded on SITL).
    assert len(left.items) == 0
    assert left.fence == () and left.rally == ()
    assert vehicle.divergences == []


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_set_current_on_the_real_firmware(firmware, replay):
    transcript = load(firmware, "set_current")
    vehicle, link = replay(transcript)
    result = MissionClient(link).set_current(3)
    assert result.seq == 3
    assert result.method == SET_CURRENT_METHOD[firmware]
    assert vehicle.divergences == []


def test_the_recordings_cover_px4():
    """The replay tests above are parametrised over the recorded firmwares: PX4 at least."""
    assert "px4" in FIRMWARES


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_a_refused_item_is_the_recorded_typed_error(firmware, replay):
    transcript = load(firmware, "refused_item")
    # Not ACCEPTED, and not the NO_SPACE ArduCopter answers right after boot ("Only 0 items
    # are supported", recorded in this session too: the client waited and tried again).
    recorded = [
        e.msg["type"] for e in transcript.of("vehicle", "MISSION_ACK")
        if e.msg["type"] not in (0, mavlink.MAV_MISSION_NO_SPACE)
    ]  # fmt: skip
    assert recorded, "the recording has the vehicle's refusal"
    _, link = replay(transcript)
    plan = read_mission(PLAN)
    items = list(plan.items)
    items[2] = MissionItem(**(items[2].as_dict() | {"frame": 1}))  # as in the SITL test
    broken = plan.__class__(**(plan.__dict__ | {"items": tuple(items), "fence": (), "rally": ()}))
    with pytest.raises(MissionRejected) as caught:
        MissionClient(link).upload(broken)
    assert caught.value.result == recorded[0]


def _recorded(session: str) -> tuple[str, ...]:
    return tuple(f for f in FIRMWARES if (TRANSCRIPTS / f"{f}_{session}.jsonl").exists())


@pytest.mark.parametrize("firmware", _recorded("replace_mission_only"))
def test_a_plan_without_fence_and_rally_clears_them_as_on_the_real_firmware(firmware, replay):
    """Whole-plan replace: the recorded vehicle held a fence and rally points; our upload of a
    plan without them sends the same empty uploads (MISSION_COUNT 0) the real vehicle ACKed."""
    transcript = load(firmware, "replace_mission_only")
    emptied = {
        e.msg["mission_type"] for e in transcript.of("gcs", "MISSION_COUNT") if e.msg["count"] == 0
    }
    assert emptied == {MissionType.FENCE, MissionType.RALLY}
    vehicle, link = replay(transcript)
    result = MissionClient(link).upload(replace(read_mission(PLAN), fence=(), rally=()))
    assert result.verified
    assert vehicle.divergences == []


@pytest.mark.parametrize("firmware", _recorded("interrupted_upload"))
def test_ctrl_c_mid_upload_is_cancelled_as_the_real_firmware_saw_it(firmware, replay):
    """The recorded Ctrl-C after 4 items: we send MISSION_ACK OPERATION_CANCELLED, and on
    ArduPilot (which stores items as they arrive) write the previous mission back, item for
    item as the real vehicle took it; the result says the vehicle holds the previous mission."""
    import re

    transcript = load(firmware, "interrupted_upload")
    # Where the recording stopped: "Ctrl-C after N items ..." (progress counts all parts).
    stop_at = int(re.search(r"after (\d+) items", transcript.header["operations"][0]).group(1))
    vehicle, link = replay(transcript)
    recorder = Recorder(link)
    old = read_mission(PLAN)
    new_items = tuple(replace(i, x=i.x + 50, y=i.y + 50) if i.x else i for i in old.items)

    def interrupt(done: int, _total: int) -> None:
        if done >= stop_at:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as caught:
        MissionClient(link).upload(replace(old, items=new_items), progress=interrupt)
    recorder.detach()
    assert caught.value.vehicle_holds.holds["mission"].startswith("previous")
    cancelled = [
        e for e in recorder.entries
        if e.direction == "gcs" and e.type == "MISSION_ACK" and e.msg["type"] == 15
    ]  # fmt: skip
    assert cancelled
    assert vehicle.divergences == []


# -- the loopback autopilot against the same recordings ------------------------------------------


def _loopback_session(firmware: str, readback: str) -> Transcript:
    with LoopbackAutopilot(profile=firmware, readback=readback) as vehicle:
        link = connect(f"udpout:127.0.0.1:{vehicle.port}", heartbeat_timeout_s=5.0)
        try:
            recorder = Recorder(link)
            MissionClient(link).upload(read_mission(PLAN))
            recorder.detach()
        finally:
            link.close()
    return recorder.transcript(firmware=firmware, session="loopback")


def _answers(transcript: Transcript) -> list[tuple]:
    """The vehicle's protocol answers in order, as (type, mission_type, seq or result)."""
    out: list[tuple] = []
    for entry in transcript.of("vehicle", "MISSION_REQUEST", "MISSION_REQUEST_INT",
                               "MISSION_ACK", "MISSION_COUNT"):  # fmt: skip
        msg = entry.msg
        detail = msg.get("seq", msg.get("type", msg.get("count")))
        key = (entry.type, msg.get("mission_type", 0), detail)
        if not out or out[-1] != key:
            out.append(key)
    return out


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_loopback_firmware_readback_stores_what_the_real_firmware_stores(firmware):
    real = load(firmware, "upload_readback")
    ours = _loopback_session(firmware, "firmware")
    for kind in TYPES:
        assert [_plain(i) for i in vehicle_items(ours, kind)] == [
            _plain(i) for i in vehicle_items(real, kind)
        ], f"mission type {kind}"


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_loopback_answers_an_upload_with_the_real_firmware_message_sequence(firmware):
    real = load(firmware, "upload_readback")
    ours = _loopback_session(firmware, "firmware")
    # The recorded session goes on with two more downloads (the SITL test's independent
    # reader and our download); the upload and its readback come first.
    expected = _answers(real)
    assert len(_answers(ours)) > 20
    assert _answers(ours) == expected[: len(_answers(ours))]


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_loopback_takes_set_current_the_way_the_real_firmware_does(firmware):
    with (
        LoopbackAutopilot(profile=firmware) as vehicle,
        connect(f"udpout:127.0.0.1:{vehicle.port}", heartbeat_timeout_s=5.0) as link,
    ):
        client = MissionClient(link)
        client.upload(read_mission(PLAN))
        assert client.set_current(3).method == SET_CURRENT_METHOD[firmware]


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_a_downloaded_plan_file_carries_the_real_vehicles_home(firmware, tmp_path):
    """`missionctl download` (download_to_file): PX4 keeps its home outside the mission, so
    the file's plannedHomePosition comes from HOME_POSITION, not [0, 0, 0]."""
    import json

    from missionctl.pipeline import download_to_file

    transcript = load(firmware, "download")
    homes = [  # what the vehicle answered MAV_CMD_REQUEST_MESSAGE(HOME_POSITION) with
        answer
        for exchange in exchanges(transcript) if exchange.key[:2] == ("COMMAND_LONG", 512)
        for answer in exchange.answers if answer["mavpackettype"] == "HOME_POSITION"
    ]  # fmt: skip
    with ReplayVehicle(transcript) as vehicle:
        out = tmp_path / "held.plan"
        download_to_file(out, connect=f"udpout:127.0.0.1:{vehicle.port}", timeout_s=5.0)
    home = json.loads(out.read_text())["mission"]["plannedHomePosition"]
    if firmware == "px4":
        assert homes, "the recording has PX4's HOME_POSITION"
        assert home[:2] == [homes[0]["latitude"] / 1e7, homes[0]["longitude"] / 1e7]
    else:  # ArduPilot: its home is mission seq 0
        first = vehicle_items(transcript, MissionType.MISSION)[0]
        assert home[:2] == [first.x / 1e7, first.y / 1e7]


def _median(values) -> float:
    return float(statistics.median(list(values)))


@pytest.mark.parametrize("firmware", _recorded("stalled_upload"))
def test_loopback_times_out_a_stalled_upload_as_the_real_firmware_does(firmware, raw_gcs):
    """MISSION_COUNT 3, then silence. The real vehicle's re-request interval and the time to its
    MISSION_ACK OPERATION_CANCELLED (from the recording) against the loopback profile's, run on
    a fake clock in 0.1 s steps: the same messages, the same timing within one step or so."""
    from loopback_helpers import FakeClock

    real = load(firmware, "stalled_upload")
    requests = [
        e.t for e in real.of("vehicle", "MISSION_REQUEST", "MISSION_REQUEST_INT")
        if e.msg["mission_type"] == 0
    ]  # fmt: skip
    acks = [e for e in real.of("vehicle", "MISSION_ACK") if e.msg["mission_type"] == 0]
    assert acks and acks[0].msg["type"] == 15 and len(requests) >= 3
    real_interval = _median(b - a for a, b in itertools.pairwise(requests))
    real_timeout = acks[0].t - requests[0]
    clock = FakeClock()
    with LoopbackAutopilot(firmware, clock=clock) as vehicle:
        gcs = raw_gcs(vehicle.port)
        start = clock()
        gcs.mav.mission_count_send(1, 1, 3, 0)
        times, ack = [], None
        while ack is None and clock() - start < 20.0:
            message = gcs.recv(("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"),
                               timeout=0.05)  # fmt: skip
            if message is None:
                clock.advance(0.1)
            elif message.get_type() == "MISSION_ACK":
                ack = message
            else:
                times.append(clock() - start)
    assert ack is not None and ack.type == acks[0].msg["type"]
    # ... and then the text, as the real vehicle sent it.
    texts = [e for e in real.of("vehicle", "STATUSTEXT") if e.t >= acks[0].t]
    assert texts and texts[0].msg["text"] == "Mission upload timeout"
    assert gcs.recv("STATUSTEXT", where=lambda m: m.text == texts[0].msg["text"])
    ours_interval = _median(b - a for a, b in itertools.pairwise(times))
    assert abs(ours_interval - real_interval) <= 0.25, (times, requests)
    assert abs((clock() - start - times[0]) - real_timeout) <= 0.5, (times, real_timeout)


@pytest.mark.parametrize("firmware", _recorded("boot_no_space"))
def test_loopback_refuses_an_upload_during_boot_as_the_real_firmware_did(firmware, raw_gcs):
    """ArduCopter asked for 3 items about a second after it started: MAV_MISSION_NO_SPACE
    (its mission storage reports 0 free items until it is ready). The loopback's not-ready
    period answers the same MISSION_COUNT with the same ACK."""
    real = load(firmware, "boot_no_space")
    counts = [e.msg["count"] for e in real.of("gcs", "MISSION_COUNT")]
    answers = [e.msg["type"] for e in real.of("vehicle", "MISSION_ACK")]
    assert counts == [3] and answers == [mavlink.MAV_MISSION_NO_SPACE]
    with LoopbackAutopilot(firmware, not_ready_s=30.0) as vehicle:
        gcs = raw_gcs(vehicle.port)
        gcs.mav.mission_count_send(1, 1, counts[0], 0)
        ack = gcs.recv("MISSION_ACK")
    assert ack is not None and ack.type == answers[0]


@pytest.mark.parametrize("firmware", _recorded("signed_upload"))
def test_a_signed_upload_to_the_real_firmware_is_verified(firmware, replay):
    """The vehicle's answers over a MAVLink 2 signed link (ArduCopter SERIAL1 after
    SETUP_SIGNING), replayed unsigned: the same protocol answers as an unsigned link's, so
    the transfer logic is the same; the signatures themselves are tested on SITL."""
    transcript = load(firmware, "signed_upload")
    vehicle, link = replay(transcript)
    result = MissionClient(link).upload(read_mission(PLAN))
    assert result.verified and all(c.ok for c in result.comparisons)
    assert vehicle.divergences == []


@pytest.mark.parametrize("firmware", _recorded("unsigned_ignored"))
def test_an_unsigned_request_to_a_signing_vehicle_gets_no_answer(firmware, replay):
    """After signing was set up, the real vehicle answered nothing we sent unsigned on a
    non-secure channel (heartbeats only): the client times out, it does not report success."""
    from mavlink_bridge import TransferConfig, TransferTimeout

    transcript = load(firmware, "unsigned_ignored")
    answers = [e for e in transcript.entries if e.direction == "vehicle" and e.type != "HEARTBEAT"]
    assert [e for e in answers if e.type.startswith("MISSION_")] == []
    _, link = replay(transcript)
    with pytest.raises(TransferTimeout):
        MissionClient(link, config=TransferConfig(timeout_s=0.3, max_retries=1)).clear()
