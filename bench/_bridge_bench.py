"""Shared pieces of the bridge benchmarks: missions and the independent stored-mission check.
Not a benchmark itself (result files: `_results`)."""

from __future__ import annotations

import math
import time
from dataclasses import replace

from missions.items import MissionItem
from missions.mission import HomePosition, Mission

HOME = HomePosition(lat_deg=47.3977, lon_deg=8.5456, alt_amsl_m=488.0)


def make_mission(n_items: int, *, variant: int = 0) -> Mission:
    """A PX4-numbered mission of `n_items` waypoints; `variant` shifts it so consecutive trials
    never upload an identical plan (a stale stored plan cannot pass for a new one)."""
    items = tuple(
        MissionItem(
            seq=i, frame=6, command=16, param1=0.0, param2=1.5, param4=math.nan,
            x=473_977_000 + 37 * i + 1000 * variant, y=85_456_000 + 23 * i,
            z=10.0 + (i % 7) + 0.25 * (variant % 4),
        )
        for i in range(n_items)
    )  # fmt: skip
    return Mission(items=items, firmware="px4", planned_home=HOME)


def _ardupilot_view(item: MissionItem) -> MissionItem:
    params = [0.0 if math.isnan(p) else p for p in item.params]
    return replace(
        item, frame={6: 3, 5: 0}.get(item.frame, item.frame), autocontinue=1,
        param1=params[0], param2=params[1], param3=params[2], param4=params[3],
    )  # fmt: skip


def stored_matches(profile: str, sent: Mission, stored: tuple[MissionItem, ...]) -> bool:
    """Whether the vehicle really holds `sent` (independent of the client's own verify).

    PX4 must hold it exactly; ArduPilot its own home at 0 and the real items as it stores them
    (frame 6 -> 3, NaN -> 0.0). The `current` flag is the vehicle's business and not compared.
    """
    plan = sent.for_firmware(profile).items
    if len(plan) != len(stored):
        return False
    pairs = zip(plan, stored, strict=True)
    if profile == "ardupilot":
        pairs = list(pairs)[1:]
        return all(
            replace(_ardupilot_view(a), current=0) == replace(b, current=0) for a, b in pairs
        )
    return all(replace(a, current=0) == replace(b, current=0) for a, b in pairs)


def percentile(values: list[float], q: float) -> float:
    """Linear-interpolated percentile (q in [0, 100]); NaN for no values."""
    if not values:
        return math.nan
    ordered = sorted(values)
    k = (len(ordered) - 1) * q / 100.0
    low, high = math.floor(k), math.ceil(k)
    return ordered[low] + (ordered[high] - ordered[low]) * (k - low)


def wait_idle(vehicle, limit_s: float) -> None:
    """Wait (at most `limit_s`) until the loopback `vehicle` is in no transfer: a failed upload
    may leave it mid-transfer until its own timeout, and trials must start from an idle
    vehicle to be independent."""
    deadline = time.monotonic() + limit_s
    while vehicle.busy and time.monotonic() < deadline:
        time.sleep(0.01)
