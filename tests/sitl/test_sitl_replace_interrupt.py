"""Whole-plan replace and interrupted uploads on real PX4 and ArduPilot SITL.

- Replace: after a plan is uploaded the vehicle holds exactly that plan; a part the plan
  leaves empty is cleared (QGroundControl's behaviour).
- Interrupt: Ctrl-C part-way through an upload sends MISSION_ACK OPERATION_CANCELLED, and the
  vehicle is left with its previous mission: PX4 never committed the new one, ArduPilot (which
  stores items as they arrive) gets it written back.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from test_sitl_missions import raw_download

from mavlink_bridge import MissionClient
from mavlink_bridge._mavlink import mavlink
from missions import MissionType, read_mission

pytestmark = pytest.mark.sitl

PLAN = Path(__file__).parents[1] / "data" / "sitl" / "warehouse.plan"


def _same_positions(got, sent) -> bool:
    # Commands everywhere; x / y where the item is a location (ArduPilot's seq-0 home reads
    # 0 / 0 before its GPS has a fix; DO_* items come back in frame 0).
    def key(items):
        return [(i.command, (i.x, i.y) if i.frame in (3, 6) else None) for i in items]

    return key(got) == key(sent)


def test_a_plan_without_fence_and_rally_clears_them_on_the_vehicle(sitl):
    full = read_mission(PLAN)
    link = sitl.link()
    client = MissionClient(link)
    client.upload(full)
    assert len(raw_download(link, MissionType.FENCE)) == len(full.fence)
    mission_only = replace(full, fence=(), rally=())
    sitl.record(link, "replace_mission_only", operations=["upload a plan with no fence/rally"])
    result = client.upload(mission_only)
    assert result.verified
    assert raw_download(link, MissionType.FENCE) == []
    assert raw_download(link, MissionType.RALLY) == []
    held = raw_download(link, MissionType.MISSION)
    assert _same_positions(held, full.for_upload(sitl.firmware).items)


def test_ctrl_c_mid_upload_cancels_and_leaves_the_previous_mission(sitl):
    old = read_mission(PLAN)
    link = sitl.link()
    client = MissionClient(link)
    client.upload(old)
    # The new plan differs in every waypoint's position.
    new_items = tuple(
        replace(i, x=i.x + 50, y=i.y + 50) if i.x else i for i in old.items
    )
    new = replace(old, items=new_items)
    # Fence and rally go first: stop 4 items into the mission, where ArduPilot (which stores
    # items as they arrive) already holds a prefix of the new mission.
    stop_at = len(old.fence) + len(old.rally) + 4
    recorder = sitl.record(
        link, "interrupted_upload", operations=[f"Ctrl-C after {stop_at} items (4 of the mission)"]
    )

    def interrupt_in_the_mission(done: int, _total: int) -> None:
        if done >= stop_at:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as caught:
        client.upload(new, progress=interrupt_in_the_mission)
    holds = caught.value.vehicle_holds.holds
    assert holds["mission"].startswith("previous"), holds
    cancelled = [
        e for e in recorder.entries
        if e.direction == "gcs" and e.type == "MISSION_ACK"
        and e.msg["type"] == mavlink.MAV_MISSION_OPERATION_CANCELLED
    ]  # fmt: skip
    assert cancelled, "no MISSION_ACK OPERATION_CANCELLED was sent"
    held = raw_download(link, MissionType.MISSION)
    assert _same_positions(held, old.for_upload(sitl.firmware).items)
    print(f"\n{sitl.firmware}: after Ctrl-C the vehicle holds {holds}")
