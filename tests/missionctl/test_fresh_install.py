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
import zipfile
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
        # The default scenario, built under the measured PX4 envelope (README "Safety
        # guarantees"): the install is under test.
        [str(venv / "bin" / "missionctl"), "demo"],
        capture_output=True, text=True, timeout=240, env=env, cwd=work,
    )
    assert demo.returncode == 0, demo.stdout[-2000:] + demo.stderr[-2000:]
    match = re.search(r"flown min clearance ([\d.]+) m vs drone radius ([\d.]+) m: OK",
                      demo.stdout)
    assert match, demo.stdout
    assert float(match.group(1)) >= float(match.group(2))
    name = "warehouse_wide"  # missions.DEFAULT_SCENARIO
    assert (work / "missionctl-demo" / name / f"{name}_flight.png").is_file()


@pytest.mark.slow
def test_a_built_wheel_carries_the_bundled_scenarios(tmp_path):
    # A plain (non-editable) install has no checkout to find sim_configs/ in: the wheel itself
    # must carry the scenarios and their maps, and `missionctl plan` must find them by name.
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "MISSIONCTL_SIM_CONFIGS")}
    wheel_dir, target = tmp_path / "wheel", tmp_path / "site"
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheel_dir), str(REPO)],
        capture_output=True, text=True, timeout=240, env=env,
    )
    assert build.returncode == 0, build.stderr[-3000:]
    (wheel,) = wheel_dir.glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for scenario in ("warehouse", "city_block", "narrow_passage", "paper_figure5"):
        assert f"sim_configs/{scenario}.yaml" in names
        assert f"sim_configs/maps/{scenario}.map" in names
    assert {"sim_configs/city_site.yaml", "sim_configs/sites/city_site.geojson",
            "sim_configs/sites/city_site.kml"} <= names
    install = subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target),
         str(wheel)],
        capture_output=True, text=True, timeout=240, env=env,
    )
    assert install.returncode == 0, install.stderr[-3000:]
    work = tmp_path / "elsewhere"
    work.mkdir()
    site_env = {**env, "PYTHONPATH": str(target)}
    where = subprocess.run(
        [sys.executable, "-c", "from missions.scenario import resolve_scenario as r; "
         "print(r('city_block').resolve())"],
        capture_output=True, text=True, timeout=60, env=site_env, cwd=work,
    )
    assert Path(where.stdout.strip()) == (target / "sim_configs" / "city_block.yaml").resolve()
    plan = subprocess.run(
        [sys.executable, "-m", "missionctl", "plan", "city_block", "--no-figure",
         "--flight-envelope", "none",
         "--out", str(work / "out")],
        capture_output=True, text=True, timeout=240, env=site_env, cwd=work,
    )
    assert plan.returncode == 0, plan.stdout[-2000:] + plan.stderr[-2000:]
    assert (work / "out" / "city_block.plan").is_file()
