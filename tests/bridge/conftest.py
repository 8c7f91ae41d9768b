"""Fixtures for the bridge tests.

`loopback_helpers` (a raw pymavlink GCS and a fake clock) is importable from test modules here
because this directory is put on ``sys.path`` (pytest runs with ``--import-mode=importlib``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from loopback_helpers import FakeClock, RawGcs


@pytest.fixture
def fake_clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def raw_gcs():
    """Factory: ``raw_gcs(port, **kwargs) -> RawGcs``; all are closed after the test."""
    made: list[RawGcs] = []

    def make(port: int, **kwargs) -> RawGcs:
        gcs = RawGcs(port, **kwargs)
        made.append(gcs)
        return gcs

    yield make
    for gcs in made:
        gcs.close()
