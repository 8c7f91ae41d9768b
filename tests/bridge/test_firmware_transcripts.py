"""The firmware profiles' storage rules, checked against what real PX4 and ArduCopter returned.

The loopback vehicle (``readback="firmware"``) and the verifier both read their storage rules
from `missions.firmware.PX4` / `.ARDUPILOT`: checking one against the other would be one
reading of the firmware checked against itself. The recorded sessions in
``tests/data/transcripts`` (real PX4 1.15.2 and ArduCopter 4.7.0-dev SITL, recorded by
``tests/sitl``) are the independent oracle: every item the ground station uploaded is paired
with the item the vehicle sent back for it (ArduPilot's home row 0 left out: it reads back the
vehicle's own home), and

- the rules observed there (which params of which command came back, which read 0, the frame
  and autocontinue of fence points) must be what the profile says;
- the loopback's storage model must turn each uploaded item into exactly the real readback.

The recorded uploads send yaw as NaN only, so PX4's yaw wrap (-90 -> 270) is not checked here.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from mavlink_bridge.compare import verify_items
from mavlink_bridge.loopback.storage import ardupilot_firmware_readback, px4_firmware_readback
from missions.firmware import ARDUPILOT, PX4, profile_of, stored_param
from missions.items import MissionItem

TRANSCRIPTS = Path(__file__).resolve().parents[1] / "data" / "transcripts"
_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
           "param4", "x", "y", "z", "mission_type")
_GLOBAL_FRAMES = (0, 3, 5, 6, 10, 11)


def _item(msg: dict) -> MissionItem:
    return MissionItem(**{name: msg[name] for name in _FIELDS})


MODEL = {PX4.name: px4_firmware_readback, ARDUPILOT.name: ardupilot_firmware_readback}


def _pairs(firmware: str) -> list[tuple[str, MissionItem, MissionItem]]:
    """(session, uploaded item, what the vehicle sent back for it) over its transcripts."""
    pairs = []
    home_row = profile_of(firmware).home_row
    for path in sorted(TRANSCRIPTS.glob("*.jsonl")):
        lines = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        if lines[0].get("firmware") != firmware:
            continue
        latest: dict[tuple[int, int], MissionItem] = {}
        for entry in lines[1:]:
            msg = entry["msg"]
            if msg["mavpackettype"] != "MISSION_ITEM_INT":
                continue
            key = (msg["mission_type"], msg["seq"])
            if entry["dir"] == "gcs":
                latest[key] = _item(msg)
            elif key in latest and not (home_row and key == (0, 0)):
                pairs.append((path.stem, latest[key], _item(msg)))
    return pairs


PAIRS = {name: _pairs(name) for name in MODEL}
ALL_PAIRS = [(name, *pair) for name in MODEL for pair in PAIRS[name]]


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or np.float32(a) == np.float32(b)


@pytest.mark.parametrize("firmware", list(MODEL))
def test_the_transcripts_cover_mission_fence_and_rally_items(firmware):
    commands = {(sent.mission_type, sent.command) for _, sent, _ in PAIRS[firmware]}
    assert {(0, 16), (0, 22), (1, 5001), (2, 5100)} <= commands
    assert len(PAIRS[firmware]) >= 50


@pytest.mark.parametrize("firmware", list(MODEL))
def test_the_params_kept_and_dropped_are_the_profiles_rule(firmware):
    # Observed per (mission type, command) of a global-frame item: a param that came back
    # non-zero for a non-zero value sent was kept; one that came back 0 was dropped (unless
    # the rule's storage itself makes it 0, e.g. a hold of 0.5 s as ArduCopter's whole seconds).
    fw = profile_of(firmware)
    kept: dict[tuple[int, int], set[int]] = defaultdict(set)
    dropped: dict[tuple[int, int], set[int]] = defaultdict(set)
    for _, sent, read in PAIRS[firmware]:
        if sent.frame not in _GLOBAL_FRAMES:
            continue
        rule = fw.param_rule(sent.mission_type, sent.command, positional=True) or {}
        for index, (a, b) in enumerate(zip(sent.params, read.params, strict=True), start=1):
            if math.isnan(a) or a == 0.0:
                continue  # says nothing about storage
            if index in rule and stored_param(rule[index], a, nan_reads_zero=True) == 0.0:
                continue
            (dropped if b == 0.0 else kept)[(sent.mission_type, sent.command)].add(index)
    assert kept, "no kept param observed"
    for key in kept.keys() | dropped.keys():
        rule = fw.param_rule(key[0], key[1], positional=True)
        assert rule is not None, f"{fw.label} stored command {key} the profile does not model"
        assert kept[key] <= set(rule), (key, kept[key], rule)
        assert not dropped[key] & set(rule), (key, dropped[key], rule)


@pytest.mark.parametrize("firmware", list(MODEL))
def test_fence_points_come_back_in_the_profiles_frame_with_its_autocontinue(firmware):
    fw = profile_of(firmware)
    fence = [(sent, read) for _, sent, read in PAIRS[firmware] if sent.mission_type == 1]
    assert fence
    for sent, read in fence:
        assert read.frame in fw.fence_readback_frames
        assert read.autocontinue == fw.autocontinue_readback[1]
        assert sent.autocontinue == 1  # so the 0 is the firmware's doing
    for _, sent, read in PAIRS[firmware]:  # and every other type's readback autocontinue
        expected = fw.autocontinue_readback.get(sent.mission_type, sent.autocontinue)
        assert read.autocontinue == expected, (sent.mission_type, sent.seq)


@pytest.mark.parametrize(("firmware", "session", "sent", "read"), ALL_PAIRS,
                         ids=[f"{s}-{i.mission_type}-{i.seq}" for _, s, i, _ in ALL_PAIRS])
def test_the_loopback_storage_model_returns_what_the_vehicle_returned(firmware, session, sent,
                                                                     read):
    model = MODEL[firmware](sent)
    for name in ("frame", "command", "autocontinue", "x", "y", "mission_type"):
        assert getattr(model, name) == getattr(read, name), name
    for name in ("param1", "param2", "param3", "z"):
        assert _same(getattr(model, name), getattr(read, name)), name
    assert _same(model.param4, read.param4) or abs(model.param4 - read.param4) < 1e-3


@pytest.mark.parametrize("firmware", list(MODEL))
def test_the_verifier_accepts_every_real_readback_item(firmware):
    for _, sent, read in PAIRS[firmware]:
        verify_items([sent], [read], mission_type=sent.mission_type, firmware=firmware)
