"""Shared fixtures. Tests read only files inside this repository (tests/data, sim_configs)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# MAVLink 2 must be chosen before pymavlink is imported anywhere.
os.environ.setdefault("MAVLINK20", "1")
# Keep matplotlib off any display.
os.environ.setdefault("MPLBACKEND", "Agg")

DATA = Path(__file__).parent / "data"
MOVINGAI = DATA / "movingai"
MOVINGAI_MAPS = sorted(p.stem for p in MOVINGAI.glob("*.map"))


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


@pytest.fixture(scope="session")
def movingai_dir() -> Path:
    return MOVINGAI
