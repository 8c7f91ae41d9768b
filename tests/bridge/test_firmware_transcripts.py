"""The PX4 profile's storage rules, checked against what a real PX4 v1.15.2 returned.

The loopback vehicle (``readback="firmware"``) and the verifier both read their storage rules
from `missions.firmware.PX4`: checking one against the other would be one reading of the
firmware checked against itself. The recorded sessions in ``tests/data/transcripts`` (real PX4
1.15.2 SITL, recorded by ``tests/sitl``) are the independent oracle: every item the ground
station uploaded is paired with the item PX4 sent back for it, and

- the rules observed there (which params of which command came back, which read 0, the frame
  and autocontinue of fence points) must be what the profile says;
- the loopback's storage model must turn each uploaded item into exactly the real readback.

The recorded uploads send yaw as NaN only, so the yaw wrap (-90 -> 270) is not checked here;
ArduPilot has no recorded session yet (README "Real autopilots (SITL)").
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from mavlink_bridge.compare import verify_items
from mavlink_bridge.loopback.storage import px4_firmware_readback
from missions.firmware import PX4
from missions.items import MissionItem

TRANSCRIPTS = Path(__file__).resolve().parents[1] / "data" / "transcripts"
_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
           "param4", "x", "y", "z", "mission_type")
_GLOBAL_FRAMES = (0, 3, 5, 6, 10, 11)


def _item(msg: dict) -> MissionItem:
    return MissionItem(**{name: msg[name] for name in _FIELDS})


def _pairs() -> list[tuple[str, MissionItem, MissionItem]]:
    """(session, uploaded item, what PX4 sent back for it) over every PX4 transcript."""
    pairs = []
    for path in sorted(TRANSCRIPTS.glob("*.jsonl")):
        lines = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        if lines[0].get("firmware") != "px4":
            continue
        latest: dict[tuple[int, int], MissionItem] = {}
        for entry in lines[1:]:
            msg = entry["msg"]
            if msg["mavpackettype"] != "MISSION_ITEM_INT":
                continue
            key = (msg["mission_type"], msg["seq"])
            if entry["dir"] == "gcs":
                latest[key] = _item(msg)
            elif key in latest:
                pairs.append((path.stem, latest[key], _item(msg)))
    return pairs


PAIRS = _pairs()


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or np.float32(a) == np.float32(b)


def test_the_transcripts_cover_mission_fence_and_rally_items():
    commands = {(sent.mission_type, sent.command) for _, sent, _ in PAIRS}
    assert {(0, 16), (0, 22), (1, 5001), (2, 5100)} <= commands
    assert len(PAIRS) >= 50


def test_the_params_px4_kept_and_dropped_are_the_profiles_rule():
    # Observed per (mission type, command) of a global-frame item: a param that came back
    # equal to a non-zero value sent was kept; one that came back 0 was dropped.
    kept: dict[tuple[int, int], set[int]] = defaultdict(set)
    dropped: dict[tuple[int, int], set[int]] = defaultdict(set)
    for _, sent, read in PAIRS:
        if sent.frame not in _GLOBAL_FRAMES:
            continue
        for index, (a, b) in enumerate(zip(sent.params, read.params, strict=True), start=1):
            if math.isnan(a) or a == 0.0:
                continue  # says nothing about storage
            (dropped if b == 0.0 else kept)[(sent.mission_type, sent.command)].add(index)
    assert kept, "no kept param observed"
    for key in kept.keys() | dropped.keys():
        rule = PX4.param_rule(key[0], key[1], positional=True)
        assert rule is not None, f"PX4 stored command {key} the profile does not model"
        assert kept[key] <= set(rule), (key, kept[key], rule)
        assert not dropped[key] & set(rule), (key, dropped[key], rule)


def test_fence_points_come_back_in_the_profiles_frame_with_its_autocontinue():
    fence = [(sent, read) for _, sent, read in PAIRS if sent.mission_type == 1]
    assert fence
    for sent, read in fence:
        assert read.frame in PX4.fence_readback_frames
        assert read.autocontinue == PX4.autocontinue_readback[1]
        assert sent.autocontinue == 1  # so the 0 is PX4's doing


@pytest.mark.parametrize(("session", "sent", "read"), PAIRS,
                         ids=[f"{s}-{i.mission_type}-{i.seq}" for s, i, _ in PAIRS])
def test_the_loopback_storage_model_returns_what_px4_returned(session, sent, read):
    model = px4_firmware_readback(sent)
    for name in ("frame", "command", "autocontinue", "x", "y", "mission_type"):
        assert getattr(model, name) == getattr(read, name), name
    for name in ("param1", "param2", "param3", "z"):
        assert _same(getattr(model, name), getattr(read, name)), name
    assert _same(model.param4, read.param4) or abs(model.param4 - read.param4) < 1e-3


def test_the_verifier_accepts_every_real_px4_readback_item():
    for _, sent, read in PAIRS:
        verify_items([sent], [read], mission_type=sent.mission_type, firmware="px4")
