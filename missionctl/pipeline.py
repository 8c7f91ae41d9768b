"""The orchestration behind ``missionctl``: one function per subcommand.

- `plan_scenario`: map -> inflation -> JPS legs -> mission -> ``.plan`` / ``.waypoints`` /
  ``.geojson`` files and a PNG figure (`PlanResult`); `compare_mode` says how another
  inflation mode fares on the same route (`ModeComparison`).
- `upload_file`, `download_to_file`, `clear_vehicle`: mission transfers over a MAVLink link
  (`TransferReport`); `upload_file` also takes a scenario and uses its ``link`` section.
- `run_simulator`: a loopback autopilot with a `FlightSimulator` (and a fault-injecting relay
  in front when faults are asked for) until a stop event (`SimulatorOptions`).
- `run_demo`: all of it in one process: plan, write, start an autopilot, upload, verify, arm,
  start the mission, fly it (faster than real time), and measure the flown trajectory's
  clearance against the real obstacles (`DemoReport`; `DemoReport.check` raises
  `FlightCheckError` when it is below the drone radius).

Everything here calls the packages' public APIs; the only protocol code of its own is the
short ``COMMAND_LONG`` / ``COMMAND_ACK`` exchange used to arm and start the mission. The
implementation lives in four private modules, one per subcommand family.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from missions._lazy import lazy_exports

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and IDEs
    from missionctl._demo import DemoReport, run_demo
    from missionctl._flight_check import TrajectoryClearance, trajectory_clearance
    from missionctl._fly import FlyReport, fly_scenario
    from missionctl._plan_files import (
        ModeComparison,
        PlanResult,
        compare_mode,
        plan_scenario,
        scenario_from_options,
    )
    from missionctl._sim_vehicle import SimulatorOptions, run_simulator, split_listen
    from missionctl._transfers import (
        TransferReport,
        clear_vehicle,
        download_to_file,
        upload_file,
    )

# Imported on first use (PEP 562): ``missionctl plan`` needs `_plan_files` only, and the other
# three modules bring pymavlink, the link and the loopback autopilot with them.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "missionctl._demo": ("DemoReport", "run_demo"),
    "missionctl._flight_check": ("TrajectoryClearance", "trajectory_clearance"),
    "missionctl._fly": ("FlyReport", "fly_scenario"),
    "missionctl._plan_files": (
        "ModeComparison",
        "PlanResult",
        "compare_mode",
        "plan_scenario",
        "scenario_from_options",
    ),
    "missionctl._sim_vehicle": ("SimulatorOptions", "run_simulator", "split_listen"),
    "missionctl._transfers": ("TransferReport", "clear_vehicle", "download_to_file",
                              "upload_file"),
}

__all__ = [
    "DemoReport",
    "FlyReport",
    "ModeComparison",
    "PlanResult",
    "SimulatorOptions",
    "TrajectoryClearance",
    "TransferReport",
    "clear_vehicle",
    "compare_mode",
    "download_to_file",
    "fly_scenario",
    "plan_scenario",
    "run_demo",
    "run_simulator",
    "scenario_from_options",
    "split_listen",
    "trajectory_clearance",
    "upload_file",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
