"""What every format shares: the size limit, decoding, atomic writes, number rules."""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from missions.errors import MissionFileError
from missions.items import Frame

__all__ = [
    "GLOBAL_FRAMES",
    "MAX_FILE_BYTES",
    "UNSET_HOME",
    "decode_text",
    "is_finite_number",
    "read_bytes",
    "write_atomic",
]

# A mission of 65535 items as .plan is about 25 MB; anything bigger is not a mission.
MAX_FILE_BYTES = 32 * 1024 * 1024

# Frames whose x / y are latitude / longitude (degE7 on the wire, degrees in files).
# MAV_FRAME_GLOBAL_TERRAIN_ALT_INT (11) has no member in `Frame`.
GLOBAL_FRAMES = frozenset(
    {
        int(Frame.GLOBAL),
        int(Frame.GLOBAL_RELATIVE_ALT),
        int(Frame.GLOBAL_INT),
        int(Frame.GLOBAL_RELATIVE_ALT_INT),
        int(Frame.GLOBAL_TERRAIN_ALT),
        11,
    }
)

# ArduPilot reports 0 / 0 / 0 before it has a home, and Mission Planner and QGC write it for
# "no home": files map it to `Mission.planned_home = None` both ways.
UNSET_HOME = (0.0, 0.0, 0.0)


def read_bytes(path: str | os.PathLike) -> bytes:
    """The file's bytes, refusing anything over `MAX_FILE_BYTES` before reading it."""
    name = os.fspath(path)
    try:
        with open(name, "rb") as handle:
            size = os.fstat(handle.fileno()).st_size
            if size > MAX_FILE_BYTES:
                raise MissionFileError(
                    f"file is {size} bytes, more than the {MAX_FILE_BYTES} a mission can be",
                    path=name,
                )
            data = handle.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError as exc:
        raise MissionFileError("no such file", path=name) from exc
    except IsADirectoryError as exc:
        raise MissionFileError("is a directory, not a mission file", path=name) from exc
    except PermissionError as exc:
        raise MissionFileError("permission denied", path=name) from exc
    except OSError as exc:
        raise MissionFileError(f"cannot read: {exc.strerror or exc}", path=name) from exc
    if len(data) > MAX_FILE_BYTES:
        raise MissionFileError(f"file is larger than {MAX_FILE_BYTES} bytes", path=name)
    return data


def decode_text(data: bytes | str, source: str | None) -> str:
    """UTF-8 text (a leading BOM, which Windows tools write, is dropped)."""
    if isinstance(data, str):
        text = data
    else:
        if len(data) > MAX_FILE_BYTES:
            raise MissionFileError(f"input is larger than {MAX_FILE_BYTES} bytes", path=source)
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = data[: exc.start].count(b"\n") + 1
            raise MissionFileError(
                f"not UTF-8 text (byte {exc.start})", path=source, line=line
            ) from exc
    if len(text) > MAX_FILE_BYTES:
        raise MissionFileError(f"input is larger than {MAX_FILE_BYTES} characters", path=source)
    return text.removeprefix("\ufeff")


def write_atomic(path: str | os.PathLike,
                 data: str | bytes | Callable[[BinaryIO], object]) -> None:
    """Write `data` to `path` so a reader sees the old file or the new one, never a part.

    The project's one atomic writer: mission files, figures (``missionctl``) and benchmark
    results all go through it. `data` is text (written as UTF-8), bytes, or a function that
    writes into the binary file it is given (``lambda fh: figure.savefig(fh, format="png")``).
    It goes to a temporary file in the same directory (same filesystem, so `os.replace` is
    atomic), is flushed to disk, then replaces the target. A replaced file keeps its mode, a
    new one is 0644. On any failure the temporary file is removed and the target is
    untouched.
    """
    target = Path(os.fspath(path))
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise MissionFileError(f"directory {str(parent)!r} does not exist", path=str(target))
    if target.is_dir():
        raise MissionFileError("is a directory", path=str(target))
    if isinstance(data, str):
        data = data.encode("utf-8")
    try:
        fd, temp_name = tempfile.mkstemp(dir=parent, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as exc:
        raise MissionFileError(
            f"cannot create a file in {str(parent)!r}: {exc.strerror or exc}", path=str(target)
        ) from exc
    # mkstemp creates the file 0600; keep the mode of the file being replaced, or give a
    # new one the usual 0644, so replacing a mission does not silently hide it.
    try:
        mode = target.stat().st_mode & 0o777
    except OSError:
        mode = 0o644
    try:
        with os.fdopen(fd, "wb") as handle:
            os.fchmod(handle.fileno(), mode)
            if isinstance(data, bytes):
                handle.write(data)
            else:
                data(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temp_name, target)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(temp_name)
        raise MissionFileError(f"cannot write: {exc.strerror or exc}", path=str(target)) from exc
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temp_name)
        raise


def is_finite_number(value: object) -> bool:
    """A JSON number that is not a bool and not infinite / NaN."""
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
