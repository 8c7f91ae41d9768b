"""What the vehicle holds after an upload that did not finish, and putting the old plan back.

A plan is uploaded part by part (mission, fence, rally). When one part fails - an error ACK, a
timeout, Ctrl-C or SIGTERM - the vehicle must be left holding its previous plan, or nothing,
never a prefix of the new one:

- PX4 (``mavlink_mission.cpp``) writes an upload into the inactive dataman buffer and switches
  buffers only when the last item arrived, so the failing part keeps its previous items; the
  parts completed before it hold the new ones.
- ArduPilot (``MissionItemProtocol``) truncates the stored mission (and rally list) to the new
  count at ``MISSION_COUNT`` and writes each item as it arrives (the fence is written at the
  end), and it ignores a ground station's ``MISSION_ACK``, so a part that fails half-way
  leaves the first items of the new plan behind the old ones it truncated.

So before the upload, `take_backup` reads back every part about to be written ("the
previous plan"); when a part fails, `recover` uploads the backup of every part already
written or stored part-way (a new ``MISSION_COUNT`` from the same ground station restarts
ArduPilot's upload even while it still waits for our items), or, without a backup or when that
fails too, writes the part empty ("nothing"). `Recovery` says what the vehicle holds, part by
part; it is attached to the exception as ``exc.vehicle_holds`` and appended to a
`BridgeError`'s message.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

from mavlink_bridge.errors import BridgeError, FinalAckLost, TransferTimeout, mission_type_name
from missions.firmware import PROFILES
from missions.items import MissionItem

__all__ = ["Recovery", "stores_as_received"]


PREVIOUS_RESTORED = "previous (restored)"
PREVIOUS_KEPT = "previous (never changed)"
CLEARED = "nothing (cleared: the previous one could not be put back)"
UNKNOWN = "unknown"


def stores_as_received(firmware: str, mission_type: int) -> bool:
    """Whether `firmware` overwrites the stored `mission_type` items while an upload runs."""
    profile = PROFILES.get(firmware)
    return profile is not None and int(mission_type) in profile.stores_as_received


@dataclass(frozen=True, kw_only=True)
class Recovery:
    """What the vehicle holds per part after a failed upload.

    Attributes
    ----------
    holds : dict
        ``{"mission": "previous (restored)", "fence": ..., "rally": ...}`` over the parts the
        upload was to replace.
    details : tuple of str
        Why a part could not be restored (the errors met), in order.
    """

    holds: dict[str, str] = field(default_factory=dict)
    details: tuple[str, ...] = ()

    def summary(self) -> str:
        """One line: ``the vehicle holds its previous mission (restored), ...``."""
        parts = ", ".join(f"{kind}: {state}" for kind, state in self.holds.items())
        text = f"the vehicle holds - {parts}"
        if self.details:
            text += " (" + "; ".join(self.details) + ")"
        return text


def take_backup(
    download: Callable[[int], tuple[MissionItem, ...]], kinds: Iterable[int]
) -> tuple[dict[int, tuple[MissionItem, ...]], dict[int, str]]:
    """Read every part in `kinds` from the vehicle before it is overwritten.

    Returns ``(backups, failures)``: the items per part that could be read, and why the
    others could not (a failed read does not stop the upload; that part can then only be
    cleared if the upload fails).
    """
    backups: dict[int, tuple[MissionItem, ...]] = {}
    failures: dict[int, str] = {}
    for kind in kinds:
        try:
            backups[kind] = download(kind)
        except BridgeError as exc:
            failures[kind] = f"{type(exc).__name__}: {exc}"
    return backups, failures


def _link_is_down(exc: BaseException, alive: Callable[[TransferTimeout], bool]) -> bool:
    return isinstance(exc, TransferTimeout) and not isinstance(exc, FinalAckLost) and not alive(
        exc
    )


def recover(
    exc: BaseException,
    *,
    firmware: str,
    kinds: Iterable[int],
    written: Iterable[int],
    failed: int | None,
    backups: Mapping[int, tuple[MissionItem, ...]],
    backup_failures: Mapping[int, str],
    write: Callable[[int, tuple[MissionItem, ...]], None],
    empty: Callable[[int], tuple[MissionItem, ...]],
    alive: Callable[[TransferTimeout], bool],
) -> Recovery:
    """Put the previous plan back after `exc` ended an upload; say what the vehicle holds.

    Parameters
    ----------
    exc : BaseException
        What ended the upload (a `BridgeError`, `KeyboardInterrupt`, ...).
    kinds : iterable of int
        The parts the upload was to replace, in order.
    written : iterable of int
        Parts uploaded completely before the failure.
    failed : int or None
        The part whose upload (or readback) failed, None if the failure came between parts.
    backups, backup_failures
        From `take_backup`.
    write : callable(mission_type, items)
        Uploads `items` as that part (no cancel: the restore must run even after Ctrl-C).
    empty : callable(mission_type) -> items
        What an empty part is for this vehicle (ArduPilot's mission: its home row).
    alive : callable(TransferTimeout) -> bool
        Whether the vehicle was still heard from when the timeout ended the transfer.
    """
    written = list(written)
    holds: dict[str, str] = {}
    details: list[str] = []
    if _link_is_down(exc, alive):
        # Nothing can be sent over a dead link; say what is known without trying.
        for kind in kinds:
            name = mission_type_name(kind)
            if kind in written or (kind == failed and stores_as_received(firmware, kind)):
                holds[name] = f"{UNKNOWN} (the link is down: upload again or check)"
            else:
                holds[name] = PREVIOUS_KEPT
        return Recovery(holds=holds)
    for kind in kinds:
        name = mission_type_name(kind)
        # A failure in the readback comes after every part was written (all in `written`).
        touched = kind in written or (kind == failed and stores_as_received(firmware, kind))
        if not touched:
            holds[name] = PREVIOUS_KEPT
            continue
        if kind in backups:
            try:
                write(kind, backups[kind])
            except BaseException as error:  # a second Ctrl-C too: then clear
                details.append(f"restoring the {name} failed: {type(error).__name__}: {error}")
            else:
                holds[name] = PREVIOUS_RESTORED
                continue
        else:
            details.append(
                f"the previous {name} could not be read before the upload: "
                f"{backup_failures.get(kind, 'not read')}"
            )
        try:
            write(kind, empty(kind))
        except BaseException as error:
            details.append(f"clearing the {name} failed: {type(error).__name__}: {error}")
            holds[name] = f"{UNKNOWN} (maybe a part of the new {name}: upload again or clear)"
        else:
            holds[name] = CLEARED
    return Recovery(holds=holds, details=tuple(details))


def attach(exc: BaseException, recovery: Recovery) -> None:
    """Record `recovery` on `exc` (``exc.vehicle_holds``) and, for our errors, in its message."""
    with contextlib.suppress(AttributeError, TypeError):
        exc.vehicle_holds = recovery  # type: ignore[attr-defined]
    if isinstance(exc, BridgeError) and exc.args:
        exc.args = (f"{exc.args[0]}; {recovery.summary()}", *exc.args[1:])
