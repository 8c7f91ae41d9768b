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

from mavlink_bridge._demo import DemoReport, run_demo
from mavlink_bridge._plan_files import (
    ModeComparison,
    PlanResult,
    compare_mode,
    plan_scenario,
    scenario_from_options,
)
from mavlink_bridge._sim_vehicle import SimulatorOptions, run_simulator, split_listen
from mavlink_bridge._transfers import (
    TransferReport,
    clear_vehicle,
    download_to_file,
    upload_file,
)

__all__ = [
    "DemoReport",
    "ModeComparison",
    "PlanResult",
    "SimulatorOptions",
    "TransferReport",
    "clear_vehicle",
    "compare_mode",
    "download_to_file",
    "plan_scenario",
    "run_demo",
    "run_simulator",
    "scenario_from_options",
    "split_listen",
    "upload_file",
]
