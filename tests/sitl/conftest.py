"""Fixtures for the `sitl` tier: a fresh real SITL per test, links to it, transcripts.

Each test gets its own SITL process (loopback ports, a temporary working directory, stopped by
its PID at teardown). ``SITL_TRANSCRIPTS=DIR`` keeps every recorded session as
``DIR/<firmware>_<session>.jsonl`` (tests/data/transcripts holds a selection).
"""

from __future__ import annotations

import contextlib
import itertools
import os
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "bridge"))

from sitl_process import (  # noqa: E402
    ENV_ARDUPILOT,
    ENV_PX4,
    SitlProcess,
    autopilot_version,
    start_ardupilot,
    start_px4,
    wait_port,
)
from transcript import Recorder  # noqa: E402

from mavlink_bridge import connect  # noqa: E402

FIRMWARES = ("px4", "ardupilot")
BOOT_TIMEOUT_S = 90.0


class SitlSession:
    """A booted SITL plus helpers to open (recorded) links to it."""

    def __init__(self, process: SitlProcess, record_dir: Path | None, start=None) -> None:
        self.process = process
        self._start = start
        self.firmware = process.firmware
        self.record_dir = record_dir
        self.version: str | None = None
        self._links: list = []
        self._recorders: list[tuple[str, Recorder, dict]] = []

    def link(self, url: str | None = None, *, timeout_s: float = BOOT_TIMEOUT_S, **kwargs):
        """`mavlink_bridge.connect` to the SITL (its URL unless `url`), retried while it boots."""
        url = url or self.process.connect_url
        deadline = time.monotonic() + timeout_s
        while True:
            if not self.process.alive():
                raise RuntimeError(f"SITL exited:\n{self.process.log_tail()}")
            try:
                link = connect(url, heartbeat_timeout_s=5.0, **kwargs)
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(1.0)
                continue
            self._links.append(link)
            if self.version is None and url == self.process.connect_url:
                self.version = autopilot_version(link)
            return link

    def record(self, link, session: str, **header) -> Recorder:
        """Record `link` from now on; written at teardown when SITL_TRANSCRIPTS is set."""
        recorder = Recorder(link)
        self._recorders.append((session, recorder, header))
        return recorder

    def restart(self) -> None:
        """A fresh SITL in place of this one (same launch), links closed."""
        for link in self._links:
            with contextlib.suppress(Exception):
                link.close()
        self._links.clear()
        self.process.stop()
        self.process = self._start()
        wait_port(self.process)

    def close(self) -> None:
        for session, recorder, header in self._recorders:
            recorder.detach()
            if self.record_dir is not None:
                transcript = recorder.transcript(
                    firmware=self.firmware,
                    firmware_version=self.version,
                    session=session,
                    **header,
                )
                transcript.dump(self.record_dir / f"{self.firmware}_{session}.jsonl")
        for link in self._links:
            with contextlib.suppress(Exception):
                link.close()
        self.process.stop()


@pytest.fixture(params=FIRMWARES)
def firmware(request) -> str:
    return request.param


def _home() -> tuple[float, float, float]:
    # The planned home of tests/data/sitl/warehouse.plan (its start cell), so the vehicle
    # takes off where the route was checked from.
    return (47.3978297, 8.5456238, 488.0)


@pytest.fixture
def sitl(firmware, tmp_path, request):
    """A freshly started, booted SITL of `firmware` (stopped by PID after the test).

    ``@pytest.mark.px4_speed_factor(f)`` slows a PX4 SIH down (flights: bench/sitl_envelope.py
    says why a slowed SIH measures the firmware at any load)."""
    record_dir = os.environ.get("SITL_TRANSCRIPTS")
    if record_dir:
        Path(record_dir).mkdir(parents=True, exist_ok=True)
    runs = itertools.count(1)
    if firmware == "px4":
        marker = request.node.get_closest_marker("px4_speed_factor")

        def start():
            return start_px4(os.environ[ENV_PX4], tmp_path / f"px4_{next(runs)}", home=_home(),
                             speed_factor=marker.args[0] if marker else None)  # fmt: skip
    else:

        def start():
            return start_ardupilot(os.environ[ENV_ARDUPILOT], tmp_path / f"ardupilot_{next(runs)}",
                                   home=_home())  # fmt: skip

    process = start()
    session = SitlSession(process, Path(record_dir) if record_dir else None, start)
    try:
        wait_port(process)
        yield session
    finally:
        session.close()
