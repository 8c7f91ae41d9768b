"""The ground station: MAVLink mission transfer (upload, download, clear, verify).

The public names below are imported on first use (PEP 562): ``missionctl plan`` and other
users of the planning pipeline alone never load pymavlink, the link or the autopilot code,
which is a good part of a short command's start-up time. ``from mavlink_bridge import X``,
``mavlink_bridge.X`` and ``from mavlink_bridge import *`` work as before.
"""

from __future__ import annotations

import importlib
import os
from typing import TYPE_CHECKING

# pymavlink reads MAVLINK20 when it is first imported: importing this package must still
# choose MAVLink 2 for whoever imports pymavlink next, even though it no longer imports
# pymavlink itself (see mavlink_bridge._mavlink).
os.environ.setdefault("MAVLINK20", "1")

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and IDEs
    from mavlink_bridge._trajectory import Trajectory
    from mavlink_bridge._transfer_upload import UploadTransfer
    from mavlink_bridge.client import (
        DownloadResult,
        MissionClient,
        UploadResult,
        clear_mission,
        download_mission,
        set_current,
        upload_mission,
    )
    from mavlink_bridge.compare import Comparison, Difference, compare_items, verify_items
    from mavlink_bridge.errors import (
        BridgeError,
        BridgeValueError,
        CommandRejected,
        ConnectionStringError,
        FinalAckLost,
        FlightCheckError,
        InvalidMissionItem,
        InvalidParamError,
        InvalidSequenceError,
        LinkError,
        MissionCancelledByVehicle,
        MissionDenied,
        MissionFarFromHome,
        MissionNoSpace,
        MissionProtocolError,
        MissionRejected,
        MissionResultError,
        SigningError,
        SigningKeyError,
        TransferCancelled,
        TransferTimeout,
        UnsupportedCommandError,
        UnsupportedFrameError,
        VehicleDataError,
        VehicleNotReady,
        VerificationError,
        WrongSystemError,
        mission_error_for,
    )
    from mavlink_bridge.link import MavlinkLink, VehicleInfo, connect, parse_url
    from mavlink_bridge.signing import SigningConfig, key_from_passphrase, load_key
    from mavlink_bridge.transfer import (
        SetCurrentResult,
        Target,
        TransferConfig,
        TransferResult,
        Transport,
        clear_items,
        download_items,
        set_current_item,
        upload_items,
    )
    from mavlink_bridge.transfers import (
        ClearTransfer,
        CommandTransfer,
        DownloadTransfer,
        MessageRouter,
        SetCurrentTransfer,
        run_on_link,
    )

# Submodule (of this package) -> the public names it provides.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "client": (
        "DownloadResult",
        "MissionClient",
        "UploadResult",
        "clear_mission",
        "download_mission",
        "set_current",
        "upload_mission",
    ),
    "compare": (
        "Comparison",
        "Difference",
        "compare_items",
        "verify_items",
    ),
    "errors": (
        "BridgeError",
        "BridgeValueError",
        "CommandRejected",
        "ConnectionStringError",
        "FinalAckLost",
        "FlightCheckError",
        "InvalidMissionItem",
        "InvalidParamError",
        "InvalidSequenceError",
        "LinkError",
        "MissionCancelledByVehicle",
        "MissionDenied",
        "MissionFarFromHome",
        "MissionNoSpace",
        "MissionProtocolError",
        "MissionRejected",
        "MissionResultError",
        "SigningError",
        "SigningKeyError",
        "TransferCancelled",
        "TransferTimeout",
        "UnsupportedCommandError",
        "UnsupportedFrameError",
        "VehicleDataError",
        "VehicleNotReady",
        "VerificationError",
        "WrongSystemError",
        "mission_error_for",
    ),
    "_trajectory": ("Trajectory",),
    "_transfer_upload": ("UploadTransfer",),
    "transfers": (
        "ClearTransfer",
        "CommandTransfer",
        "DownloadTransfer",
        "MessageRouter",
        "SetCurrentTransfer",
        "run_on_link",
    ),
    "home": (
        "DEFAULT_MAX_HOME_DISTANCE_M",
        "VehiclePosition",
        "check_plan_near_home",
        "vehicle_home",
    ),
    "link": (
        "MavlinkLink",
        "VehicleInfo",
        "connect",
        "parse_url",
    ),
    "signing": (
        "SigningConfig",
        "key_from_passphrase",
        "load_key",
    ),
    "transfer": (
        "SetCurrentResult",
        "Target",
        "TransferConfig",
        "TransferResult",
        "Transport",
        "clear_items",
        "download_items",
        "set_current_item",
        "upload_items",
    ),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = [
    "DEFAULT_MAX_HOME_DISTANCE_M",
    "BridgeError",
    "BridgeValueError",
    "ClearTransfer",
    "CommandRejected",
    "CommandTransfer",
    "Comparison",
    "ConnectionStringError",
    "Difference",
    "DownloadResult",
    "DownloadTransfer",
    "FinalAckLost",
    "FlightCheckError",
    "InvalidMissionItem",
    "InvalidParamError",
    "InvalidSequenceError",
    "LinkError",
    "MavlinkLink",
    "MessageRouter",
    "MissionCancelledByVehicle",
    "MissionClient",
    "MissionDenied",
    "MissionFarFromHome",
    "MissionNoSpace",
    "MissionProtocolError",
    "MissionRejected",
    "MissionResultError",
    "SetCurrentResult",
    "SetCurrentTransfer",
    "SigningConfig",
    "SigningError",
    "SigningKeyError",
    "Target",
    "Trajectory",
    "TransferCancelled",
    "TransferConfig",
    "TransferResult",
    "TransferTimeout",
    "Transport",
    "UnsupportedCommandError",
    "UnsupportedFrameError",
    "UploadResult",
    "UploadTransfer",
    "VehicleDataError",
    "VehicleInfo",
    "VehicleNotReady",
    "VehiclePosition",
    "VerificationError",
    "WrongSystemError",
    "check_plan_near_home",
    "clear_items",
    "clear_mission",
    "compare_items",
    "connect",
    "download_items",
    "download_mission",
    "key_from_passphrase",
    "load_key",
    "mission_error_for",
    "parse_url",
    "run_on_link",
    "set_current",
    "set_current_item",
    "upload_items",
    "upload_mission",
    "vehicle_home",
    "verify_items",
]


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
        globals()[name] = value  # later lookups are plain module attributes
        return value
    if not name.startswith("__"):
        # Eager imports used to make every submodule an attribute (mavlink_bridge.client);
        # keep `import mavlink_bridge; mavlink_bridge.client.X` working.
        try:
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
