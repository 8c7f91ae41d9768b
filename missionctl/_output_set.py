"""Writing a set of output files all-or-nothing, and the one rule for output directories.

`OutputSet` stages every file of a set (``NAME.plan``, ``NAME.waypoints``, ``NAME.geojson``,
``NAME.png``) in a temporary directory inside the target directory, and only when all of them
were written renames them into place. A failure part-way (a full disk, an unwritable figure)
leaves the old set untouched and removes the staging directory.

`output_directory` is the rule every subcommand applies to ``--out``: a missing directory is
created with its parents (``mkdir -p``), and ``missionctl`` says so in one line on stderr, so
a typo in the path is seen at once; a file where a directory is expected is an error.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

from missions import MissionFileError

# Modes of what we write: what a shell's ``umask 022`` would give; a replaced file keeps its own.
FILE_MODE = 0o644


def output_directory(path: str | os.PathLike) -> tuple[Path, bool]:
    """The directory `path`, created with its parents when missing: ``(path, created)``.

    Raises
    ------
    MissionFileError
        `path` or one of its parents is a file, or it cannot be created (names the path).
    """
    directory = Path(path)
    if directory.is_dir():
        return directory, False
    for candidate in (directory, *directory.parents):
        if candidate.exists():
            if not candidate.is_dir():
                where = "" if candidate == directory else f" ({str(candidate)!r} is a file)"
                raise MissionFileError(f"is a file, not a directory{where}",
                                       path=str(directory))
            break
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MissionFileError(f"cannot create output directory: {exc.strerror or exc}",
                               path=str(directory)) from exc
    return directory, True


class OutputSet:
    """Stage files in ``DIR/.NAME.XXXX.tmp/``, then move them into ``DIR`` together.

    Use as a context manager; `path` gives where to write a file of the set, `commit` moves
    them all into place (and removes the files listed in `remove`). Leaving the block without
    `commit` (an exception) deletes the staging directory and everything in it.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with OutputSet(d, "demo") as staged:
    ...     _ = staged.path("demo.plan").write_text("{}")
    ...     moved = staged.commit()
    >>> sorted(p.name for p in d.iterdir()), oct(moved[0].stat().st_mode & 0o777)
    (['demo.plan'], '0o644')
    """

    def __init__(self, directory: str | os.PathLike, name: str) -> None:
        self.directory = Path(directory)
        self.name = name
        self._staging: Path | None = None
        self._files: list[str] = []

    def __enter__(self) -> OutputSet:
        try:
            self._staging = Path(tempfile.mkdtemp(prefix=f".{self.name}.", suffix=".tmp",
                                                  dir=self.directory))
        except OSError as exc:
            raise MissionFileError(
                f"cannot create a file in {str(self.directory)!r}: {exc.strerror or exc}",
                path=str(self.directory),
            ) from exc
        return self

    def path(self, filename: str) -> Path:
        """Where to write `filename` of the set (inside the staging directory)."""
        if self._staging is None:
            raise RuntimeError("OutputSet.path outside its with-block")
        if filename not in self._files:
            self._files.append(filename)
        return self._staging / filename

    def commit(self, *, remove: tuple[str, ...] = ()) -> list[Path]:
        """Move every staged file into the directory; delete the names in `remove` there.

        Each move is an atomic `os.replace` on one filesystem. A replaced file keeps its
        mode; a new one gets `FILE_MODE`.
        """
        if self._staging is None:
            raise RuntimeError("OutputSet.commit outside its with-block")
        moved = []
        for filename in self._files:
            staged = self._staging / filename
            if not staged.exists():
                continue  # asked for but not written (nothing to move)
            target = self.directory / filename
            try:
                mode = target.stat().st_mode & 0o777 if target.is_file() else FILE_MODE
                os.chmod(staged, mode)
                os.replace(staged, target)
            except OSError as exc:
                raise MissionFileError(f"cannot write: {exc.strerror or exc}",
                                       path=str(target)) from exc
            moved.append(target)
        for filename in remove:
            with contextlib.suppress(FileNotFoundError):
                (self.directory / filename).unlink()
        return moved

    def __exit__(self, *exc) -> None:
        if self._staging is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            self._staging = None
