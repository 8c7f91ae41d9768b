"""The README's first quick-start command, in a brand-new virtual environment.

``python -m venv`` (no system site-packages) + ``pip install -e .`` from this checkout, then
``missionctl demo`` from an unrelated working directory: proves the dependencies in
pyproject.toml are complete and the bundled scenario is found from an installed checkout.
pip may use the machine's local wheel cache / find-links (no network needed).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_missionctl_demo_runs_in_a_fresh_venv(tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    env = {k: v for k, v in os.environ.items()
           if k not in ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME", "MISSIONCTL_SIM_CONFIGS")}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    install = subprocess.run(
        [str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "-e", str(REPO)],
        capture_output=True, text=True, timeout=240, env=env,
    )
    assert install.returncode == 0, install.stderr[-3000:]
    work = tmp_path / "elsewhere"
    work.mkdir()
    demo = subprocess.run(
        [str(venv / "bin" / "missionctl"), "demo"],
        capture_output=True, text=True, timeout=240, env=env, cwd=work,
    )
    assert demo.returncode == 0, demo.stdout[-2000:] + demo.stderr[-2000:]
    match = re.search(r"flown min clearance ([\d.]+) m vs drone radius ([\d.]+) m: OK",
                      demo.stdout)
    assert match, demo.stdout
    assert float(match.group(1)) >= float(match.group(2))
    assert (work / "missionctl-demo" / "warehouse" / "warehouse_flight.png").is_file()
