"""``missionctl``: plan, upload, download, clear, simulate and demo from the command line.

Thin by design: each subcommand parses its arguments, calls ONE function of
`missionctl.pipeline`, and prints a human summary or one JSON object. Errors become one
line on stderr and an exit code:

====  ==================================================================================
0     success
1     internal error (a bug: rerun with ``--debug`` for the traceback and report it)
2     bad input: arguments, scenario / map / mission files (PlannerError, MissionError)
3     no path: the planner proved no route exists (NoPathError; the message says why)
4     link or autopilot error: nobody answered, timeout, rejection (BridgeError)
5     flight check failed: the simulated flight did not finish or came closer to an
      obstacle than the drone's radius (``demo`` only)
130   interrupted (Ctrl-C / SIGINT)
143   terminated (SIGTERM); ``sim`` stops cleanly on SIGINT / SIGTERM and exits 0
====  ==================================================================================

The same table, worded for users, is `missionctl._help.EXIT_CODES` (``missionctl --help``).
Output helpers (progress, notices, -q / -v, pymavlink's prints) are in `missionctl._console`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from missionctl import _console
from missionctl._dash_values import attach_dash_values
from missionctl._help import EXAMPLES, HelpFormatter, exit_code_text

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_FLIGHT_CHECK",
    "EXIT_INTERRUPTED",
    "EXIT_LINK",
    "EXIT_NO_PATH",
    "EXIT_TERMINATED",
    "main",
]

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_NO_PATH = 3
EXIT_LINK = 4
EXIT_FLIGHT_CHECK = 5
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143  # 128 + SIGTERM, as a shell reports it


class _UsageError(Exception):
    """An argparse error, turned into exit code 2 instead of `SystemExit`."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)  # defaults and examples shown
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # argparse's hook: raise instead of exiting
        raise _UsageError(f"{self.prog}: {message}")


# -- argument types ---------------------------------------------------------------------------


def _cell(text: str) -> tuple[int, int]:
    parts = text.replace(" ", "").split(",")
    try:
        x, y = (int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a cell X,Y (two integers), got {text!r}"
        ) from None
    if x < 0 or y < 0:
        raise argparse.ArgumentTypeError(f"cell coordinates must be >= 0, got {text!r}")
    return (x, y)


def _origin(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(p) for p in text.replace(" ", "").split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON[,ALT], got {text!r}") from None
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected LAT,LON[,ALT], got {text!r}")
    return values


def _latlon(text: str) -> tuple[float, float]:
    try:
        lat, lon = (float(p) for p in text.replace(" ", "").split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON (degrees), got {text!r}") from None
    if not (math.isfinite(lat) and -90 < lat < 90 and math.isfinite(lon) and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(
            f"expected LAT,LON with -90 < LAT < 90 and -180 <= LON <= 180, got {text!r}"
        )
    return (lat, lon)


def _number(low: float | None = None, high: float | None = None, *, strict_low: bool = False):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        if low is not None and (value < low or (strict_low and value == low)):
            raise argparse.ArgumentTypeError(
                f"must be {'>' if strict_low else '>='} {low:g}, got {text}"
            )
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"must be <= {high:g}, got {text}")
        return value

    return parse


def _count(low: int = 0, high: int | None = None):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {text}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"must be <= {high}, got {text}")
        return value

    return parse


def _listen(text: str) -> str:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or int(port) > 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT (port 0..65535), got {text!r}")
    return text


_probability = _number(0.0, 1.0)
_positive = _number(0.0, strict_low=True)
_nonnegative = _number(0.0)


# -- the parser -------------------------------------------------------------------------------


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not sep or not name.strip() or not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE (a number), got {text!r}")
    return name.strip(), number


def _link_options(parser: argparse.ArgumentParser, *, connect_required: bool = True) -> None:
    parser.add_argument(
        "--connect",
        required=connect_required,
        metavar="URL",
        help="pymavlink connection: udpout:127.0.0.1:14550 (a 'missionctl sim' or SITL "
        "listening there), udpin:0.0.0.0:14550, tcp:127.0.0.1:5760, /dev/ttyACM0",
    )
    parser.add_argument("--baud", type=_count(1), default=57600, help="serial baud rate")
    parser.add_argument(
        "--signing-key",
        metavar="HEX|FILE",
        help="MAVLink 2 signing key: 64 hex characters or a file holding them (or 32 bytes)",
    )
    parser.add_argument(
        "--timeout",
        type=_positive,
        metavar="S",
        help="seconds to wait for the vehicle's heartbeat (default 10, or the scenario's "
        "link.timeout_s)",
    )
    parser.add_argument(
        "--target-system",
        type=_count(1, 255),
        metavar="N",
        help="talk to this MAVLink system id (default: the first autopilot heard)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _build_parser() -> _Parser:
    parser = _Parser(
        prog="missionctl",
        description="Plan safety-inflated JPS drone routes, write QGC/ArduPilot mission files, "
        "upload them over MAVLink and prove it, or run the whole loop in simulation.",
        epilog=f"{exit_code_text()}\n\n{EXAMPLES['missionctl']}",
    )
    parser.add_argument("--version", action="version", version=f"missionctl {_version()}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    _verbosity_options(parser, top=True)
    common = _Parser(add_help=False)
    _verbosity_options(common, top=False)
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    commands.required = True

    plan = commands.add_parser(
        "plan",
        parents=[common],
        epilog=EXAMPLES["plan"],
        help="plan a route and write .plan, .waypoints, .geojson and a PNG figure",
        description="Plan from a scenario file, or from flags (--map, --start, --goal ...). "
        "Flags given together with a scenario override its values.",
    )
    plan.add_argument("scenario", nargs="?", help="scenario YAML (see sim_configs/)")
    plan.add_argument(
        "--map", metavar="FILE",
        help=".map, ROS .yaml, .png/.pgm or .npy map, or a .geojson / .kml site",
    )
    plan.add_argument("--resolution", type=_positive, metavar="M", help="metres per cell")
    plan.add_argument("--start", type=_cell, metavar="X,Y", help="start cell (column,row)")
    plan.add_argument(
        "--goal", type=_cell, action="append", metavar="X,Y", help="goal cell; repeat for legs"
    )
    plan.add_argument(
        "--start-latlon", type=_latlon, metavar="LAT,LON",
        help="start in WGS84 degrees instead of --start (needed with a .geojson / .kml site)",
    )
    plan.add_argument(
        "--goal-latlon", type=_latlon, action="append", metavar="LAT,LON",
        help="goal in WGS84 degrees instead of --goal; repeat for legs",
    )
    plan.add_argument("--drone-radius", type=_nonnegative, metavar="M", help="drone radius r")
    plan.add_argument("--safety-margin", type=_nonnegative, metavar="M", help="margin beyond r")
    plan.add_argument("--inflation", choices=("none", "uniform", "obstacle", "local"),
                      help="inflation mode: how far k may drop in narrow passages")
    plan.add_argument("--edge", choices=("open", "wall"), help="map edge as obstacle or not")
    plan.add_argument(
        "--origin", type=_origin, metavar="LAT,LON[,ALT]", help="south-west map corner (WGS84)"
    )
    plan.add_argument("--rotation", type=_number(-360, 360), metavar="DEG", help="map rotation")
    plan.add_argument("--altitude", type=_positive, metavar="M", help="cruise altitude over home")
    plan.add_argument("--speed", type=_positive, metavar="M/S", help="cruise speed")
    plan.add_argument("--hold", type=_nonnegative, metavar="S", help="hold at each goal")
    plan.add_argument("--firmware", choices=("px4", "ardupilot"),
                      help="autopilot the mission is numbered for")
    plan.add_argument("--end", choices=("land", "rtl", "loiter"), help="end action")
    plan.add_argument(
        "--flight-envelope", choices=("measured", "none"), default="measured",
        help="measured (default): keep clearance >= r as flown under the firmware's measured "
        "tracking envelope, or refuse (exit 3); none: the drawn route only, flown clearance "
        "not guaranteed",
    )  # fmt: skip
    plan.add_argument(
        "--out", metavar="DIR",
        help="output directory, created (with parents) if missing (default: .)"
    )
    plan.add_argument(
        "--no-figure", action="store_true",
        help="skip the PNG figure (and remove an old NAME.png in --out)",
    )
    plan.add_argument("--json", action="store_true", help="print one JSON object")

    upload = commands.add_parser(
        "upload",
        parents=[common],
        epilog=EXAMPLES["upload"],
        help="upload a mission file to a vehicle and verify it by reading it back",
        description="Upload a .plan / .waypoints / .geojson mission (mission, fence and rally "
        "items) and prove it by downloading it again. A scenario YAML is planned first and "
        "its link section (connect, signing_key, timeout_s) is used unless flags override it.",
    )
    upload.add_argument(
        "--flight-envelope", choices=("measured", "none"), default="measured",
        help="for a scenario, as for plan: measured (default) or none",
    )  # fmt: skip
    upload.add_argument("file", help=".plan, .waypoints or .geojson mission, or scenario YAML")
    _link_options(upload, connect_required=False)
    upload.add_argument("--no-verify", action="store_true", help="skip the readback check")
    upload.add_argument(
        "--force",
        action="store_true",
        help="upload even if the plan's first waypoint is more than 5 km from the vehicle's "
        "home (HOME_POSITION, else its GPS position)",
    )
    upload.add_argument(
        "--firmware",
        choices=("px4", "ardupilot"),
        help="number the mission for this autopilot (default: detected from its heartbeat)",
    )

    download = commands.add_parser(
        "download",
        parents=[common],
        epilog=EXAMPLES["download"],
        help="download the vehicle's mission to a file",
        description="Download the vehicle's mission, fence and rally points and write them to "
        "one file (format by extension). Nothing on the vehicle changes.",
    )
    _link_options(download)
    download.add_argument(
        "--out", required=True, metavar="FILE",
        help=".plan / .waypoints / .geojson; a missing directory is created",
    )

    clear = commands.add_parser(
        "clear",
        parents=[common],
        epilog=EXAMPLES["clear"],
        help="clear the vehicle's mission, fence and rally",
        description="Clear every mission type on the vehicle (MISSION_CLEAR_ALL, mission_type "
        "255) and wait for its MISSION_ACK.",
    )
    _link_options(clear)

    sim = commands.add_parser(
        "sim",
        parents=[common],
        epilog=EXAMPLES["sim"],
        help="run a loopback autopilot with a simulated flight until interrupted",
        description="A PX4- or ArduPilot-like autopilot on UDP that answers whoever talks to "
        "it; pair it with 'missionctl upload FILE --connect udpout:127.0.0.1:14550'. "
        "Faults are injected by a relay in front of it. SIGINT/SIGTERM stop it (exit 0).",
    )
    sim.add_argument(
        "--listen",
        type=_listen,
        default="127.0.0.1:14550",
        metavar="HOST:PORT",
        help="UDP address (port 0: any free port, printed at start)",
    )
    sim.add_argument("--profile", choices=("px4", "ardupilot"), help="default px4")
    sim.add_argument("--loss", type=_probability, metavar="P", help="drop rate (0)")
    sim.add_argument("--dup", type=_probability, metavar="P", help="duplicate rate (0)")
    sim.add_argument("--reorder", type=_probability, metavar="P", help="reorder rate (0)")
    sim.add_argument("--corrupt", type=_probability, metavar="P", help="corrupt rate (0)")
    sim.add_argument("--latency-ms", type=_nonnegative, metavar="N", help="added delay (0)")
    sim.add_argument("--seed", type=_count(0), metavar="N", help="fault RNG seed (0)")
    sim.add_argument("--signing-key", metavar="HEX|FILE", help="require MAVLink 2 signing")
    sim.add_argument("--capacity", type=_count(1), metavar="N", help="mission item capacity")
    sim.add_argument(
        "--map",
        metavar="SCENARIO_OR_MAP",
        help="scenario YAML or bundled name (home = its start cell; its link section gives "
        "the defaults of the options above) or a map file (home = map centre)",
    )
    sim.add_argument(
        "--speedup", type=_positive, default=1.0, metavar="X", help="simulated s per real s"
    )
    sim.add_argument(
        "--json", action="store_true",
        help="print where it listens as one JSON line (listen, connect, port, profile, home)",
    )

    demo = commands.add_parser(
        "demo",
        parents=[common],
        epilog=EXAMPLES["demo"],
        help="plan, write files, upload to an in-process autopilot, verify, fly, check",
        description="The whole loop on one machine: plan the scenario (default: the bundled "
        "warehouse_wide), write the mission files, start a loopback autopilot with a simulated "
        "vehicle, upload and verify, arm and start the mission, fly it faster than real "
        "time, and measure the flown trajectory's clearance against the real obstacles.",
    )
    demo.add_argument(
        "scenario",
        nargs="?",
        help="scenario YAML or bundled name (warehouse_wide, warehouse, city_block, "
        "paper_figure4, paper_figure5, paper_figure5_fine, paper_figure6, narrow_passage); "
        "default warehouse_wide",
    )
    demo.add_argument(
        "--out", metavar="DIR",
        help="output directory, created if missing (default: ./missionctl-demo/NAME)",
    )
    demo.add_argument(
        "--speedup", type=_positive, default=25.0, metavar="X", help="simulation speed (25)"
    )
    demo.add_argument(
        "--flight-envelope", choices=("measured", "none"), default="measured",
        help="as for plan: measured (default) or none (flown clearance not guaranteed)",
    )  # fmt: skip
    demo.add_argument("--json", action="store_true", help="print one JSON object")

    fly = commands.add_parser(
        "fly",
        help="plan, upload, fly on an external vehicle (SITL or aircraft), measure clearance",
        description="Plan the scenario, upload and verify it on the vehicle at --connect, arm, "
        "take off and fly the mission (PX4: MISSION_START; ArduPilot: GUIDED takeoff, then "
        "AUTO), log the vehicle's GLOBAL_POSITION_INT at 20 Hz and report the flown path's "
        "minimum clearance to the real obstacles. The vehicle must stand at the start cell.",
    )
    fly.add_argument("scenario", help="scenario YAML or bundled name")
    _link_options(fly)
    fly.add_argument(
        "--param", action="append", default=[], type=_param, metavar="NAME=VALUE",
        help="set a vehicle parameter first (repeat); default for ArduPilot: WPNAV_RADIUS "
        "from the plan's smallest acceptance radius",
    )  # fmt: skip
    fly.add_argument("--out", metavar="DIR", help="write the mission files here too")
    return parser


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("jps-mission-planner")
    except PackageNotFoundError:  # running from a source tree that was never installed
        return "unknown (not installed)"


def _verbosity_options(parser: argparse.ArgumentParser, *, top: bool) -> None:
    # Accepted before and after the subcommand; the subcommand's copy only sets a value when
    # given (SUPPRESS), so it never resets one given before it.
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-v", "--verbose", action="count", default=0 if top else argparse.SUPPRESS,
                       help="also report each stage and pymavlink's own messages (on stderr)")
    group.add_argument("-q", "--quiet", action="store_true",
                       default=False if top else argparse.SUPPRESS,
                       help="no progress, notices or summary: errors and --json output only")


# -- output -----------------------------------------------------------------------------------


def _json_safe(obj):
    """JSON has no NaN or infinity: they become null (e.g. the clearance of an empty map)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def _print_json(obj, *, indent: int | None = 2) -> None:
    print(json.dumps(_json_safe(obj), indent=indent, allow_nan=False, default=str), flush=True)


def _print_summary(args, lines: list[str]) -> None:
    if args.console.verbosity >= _console.NORMAL:
        print("\n".join(lines))


def _noted_directory(args, path: Path) -> None:
    # Every --out follows one rule: a missing directory is created with its parents, and
    # said so, so a typo in the path is seen at once rather than found later.
    if not path.exists():
        args.console.notice(f"creating output directory {path}")


# -- subcommands ------------------------------------------------------------------------------


def _cmd_plan(args) -> int:
    from missionctl import pipeline

    overrides = {
        "map_path": args.map,
        "resolution_m": args.resolution,
        "start": args.start,
        "goals": args.goal,
        "start_latlon": args.start_latlon,
        "goals_latlon": args.goal_latlon,
        "radius_m": args.drone_radius,
        "safety_margin_m": args.safety_margin,
        "mode": args.inflation,
        "edge": args.edge,
        "origin": args.origin,
        "rotation_deg": args.rotation,
        "altitude_m": args.altitude,
        "cruise_speed_m_s": args.speed,
        "hold_s": args.hold,
        "firmware": args.firmware,
        "end_action": args.end,
    }
    scenario = pipeline.scenario_from_options(
        args.scenario, **{k: v for k, v in overrides.items() if v is not None}
    )
    out_dir = Path(args.out) if args.out else Path.cwd()
    _noted_directory(args, out_dir)
    stages = args.console.stages("plan").start()
    try:
        with _console.compile_notice(args.console):
            result = pipeline.plan_scenario(scenario, out_dir, figure=not args.no_figure,
                                            remove_stale_figure=True, on_stage=stages,
                                            flight_envelope=args.flight_envelope)
    finally:
        stages.close()
    if args.json:
        _print_json(result.as_dict())
    else:
        _print_summary(args, result.summary_lines())
    return EXIT_OK


def _link_kwargs(args) -> dict:
    return {
        "connect": args.connect,
        "signing_key": args.signing_key,
        "timeout_s": args.timeout,
        "target_system": args.target_system,
        "baud": args.baud,
    }


def _report_transfer(args, report) -> int:
    if args.json:
        _print_json(report.as_dict())
    else:
        _print_summary(args, report.summary_lines())
    return EXIT_OK


def _cmd_upload(args) -> int:
    from missionctl import pipeline

    console = args.console
    stages = console.stages("plan")
    planned = Path(args.file).suffix.lower() in ("", ".yaml", ".yml")  # a scenario: planned
    if planned:
        stages.start()
    try:
        with (_console.compile_notice(console) if planned else contextlib.nullcontext(),
              console.progress("upload") as progress, console.progress("readback") as readback,
              console.foreign_output()):
            report = pipeline.upload_file(
                args.file,
                verify=not args.no_verify,
                firmware=args.firmware,
                force=args.force,
                progress=progress,
                readback_progress=readback,
                on_stage=stages,
                flight_envelope=args.flight_envelope,
                **_link_kwargs(args),
            )
    finally:
        stages.close()
    return _report_transfer(args, report)


def _cmd_download(args) -> int:
    from missionctl import pipeline

    _noted_directory(args, Path(args.out).parent)
    with args.console.progress("download") as progress, args.console.foreign_output():
        report = pipeline.download_to_file(args.out, progress=progress, **_link_kwargs(args))
    return _report_transfer(args, report)


def _cmd_clear(args) -> int:
    from missionctl import pipeline

    with args.console.foreign_output():
        report = pipeline.clear_vehicle(**_link_kwargs(args))
    return _report_transfer(args, report)


def _cmd_sim(args) -> int:
    from missionctl import pipeline

    stop = threading.Event()

    def on_signal(signum, frame) -> None:
        stop.set()

    # Both signals end the loop cleanly (exit 0): the simulator is meant to be stopped so.
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        options = pipeline.SimulatorOptions(
            listen=args.listen,
            profile=args.profile,
            loss=args.loss,
            dup=args.dup,
            reorder=args.reorder,
            corrupt=args.corrupt,
            latency_ms=args.latency_ms,
            seed=args.seed,
            signing_key=args.signing_key,
            capacity=args.capacity,
            scenario_or_map=args.map,
            time_scale=args.speedup,
        )

        def ready(description: str) -> None:
            if not args.json:
                print(description, flush=True)

        def ready_info(info: dict) -> None:
            if args.json:  # one line: a script reads it with one readline()
                _print_json({"event": "listening", **info}, indent=None)

        pipeline.run_simulator(options, stop=stop, on_ready=ready, on_ready_info=ready_info)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if args.json:
        _print_json({"event": "stopped"}, indent=None)
    else:
        print("simulator stopped", flush=True)
    return EXIT_OK


def _cmd_demo(args) -> int:
    from missionctl import pipeline

    scenario = pipeline.scenario_from_options(args.scenario, bundled_default=True)
    out_dir = Path(args.out) if args.out else Path.cwd() / "missionctl-demo" / scenario.name
    _noted_directory(args, out_dir)
    progress = args.console.progress("upload")
    progress.enabled = progress.enabled and not args.json
    with _console.compile_notice(args.console), progress, args.console.foreign_output():
        report = pipeline.run_demo(
            scenario, out_dir, time_scale=args.speedup, progress=progress, check=False,
            flight_envelope=args.flight_envelope,
        )
    if not args.json:
        _print_summary(args, report.summary_lines())
        # The report is printed first so the user sees the numbers the check failed on.
        report.check()
        return EXIT_OK
    # --json: one object on stdout, the report, with the error in it when the check fails.
    data = report.as_dict()
    try:
        report.check()
    except Exception as exc:
        data.update(error=_one_line(exc), exit_code=EXIT_FLIGHT_CHECK)
        _print_json(data)
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_FLIGHT_CHECK
    _print_json(data)
    return EXIT_OK


def _cmd_fly(args) -> int:
    from missionctl import pipeline

    params = dict(args.param) if args.param else None
    scenario = pipeline.scenario_from_options(args.scenario, bundled_default=False)
    report = pipeline.fly_scenario(
        scenario, args.out, connect=args.connect, signing_key=args.signing_key,
        timeout_s=args.timeout or 10.0, params=params,
    )  # fmt: skip
    if args.json:
        _print_json(report.as_dict())
    else:
        print("\n".join(report.summary_lines()))
    report.check()
    return EXIT_OK


_COMMANDS: dict[str, Callable] = {
    "plan": _cmd_plan,
    "upload": _cmd_upload,
    "download": _cmd_download,
    "clear": _cmd_clear,
    "sim": _cmd_sim,
    "demo": _cmd_demo,
    "fly": _cmd_fly,
}


def _exit_code(exc: BaseException) -> int | None:
    """The documented exit code for one of our error roots, None for anything else."""
    from missions.errors import MissionError
    from missions.flown import FlownClearanceError
    from planner.errors import NoPathError, PlannerError

    if isinstance(exc, (NoPathError, FlownClearanceError)):
        return EXIT_NO_PATH  # no route / planning refused (nothing flyable keeps r)
    if isinstance(exc, (PlannerError, MissionError)):
        return EXIT_BAD_INPUT
    # mavlink_bridge.errors imports pymavlink: if nothing loaded it, `exc` cannot be one of
    # its errors, and a bad `plan` input should not pay for the import to learn that.
    bridge_errors = sys.modules.get("mavlink_bridge.errors")
    if bridge_errors is None:
        return None
    if isinstance(exc, bridge_errors.FlightCheckError):
        return EXIT_FLIGHT_CHECK
    if isinstance(exc, bridge_errors.BridgeValueError):
        # A bad argument that reached the bridge: a malformed connection string or signing
        # key, a system id out of range. Input, not a link problem.
        return EXIT_BAD_INPUT
    if isinstance(exc, bridge_errors.BridgeError):
        return EXIT_LINK
    return None


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread like KeyboardInterrupt so `finally` blocks run."""


def _on_sigterm(signum, frame) -> NoReturn:
    raise _Terminated()


def _holds(exc: BaseException) -> str:
    """``; the vehicle holds - ...`` for an interrupted upload (`MissionClient.upload`)."""
    holds = getattr(exc, "vehicle_holds", None)
    return f"; {holds.summary()}" if holds is not None else ""


def _fail(message: str, code: int, *, as_json: bool, exc: BaseException | None = None) -> int:
    """One line on stderr; with --json also ``{"error", "exit_code", ...}`` on stdout."""
    print(message, file=sys.stderr, flush=True)
    if as_json:
        data: dict = {"error": message.removeprefix("error: "), "exit_code": code}
        if exc is not None:
            data["type"] = type(exc).__name__
            for name in ("reason", "url", "path", "field", "seq", "message_type"):
                value = getattr(exc, name, None)
                if isinstance(value, (str, int, float)) and not isinstance(value, bool):
                    data[name] = value
        _print_json(data)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``missionctl`` with `argv` (default ``sys.argv[1:]``) and return the exit code."""
    os.environ.setdefault("MPLBACKEND", "Agg")  # figures are files; never open a window
    # One BLAS thread: no command does dense linear algebra, and OpenBLAS's idle workers
    # (numpy and scipy each start a pool) spin for ~0.1 s at import, which on a busy 2-core
    # machine is CPU taken from our own thread. Only effective before numpy is imported,
    # i.e. for the console command; a user's setting wins.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = _build_parser()
    arguments = list(sys.argv[1:] if argv is None else argv)
    # --debug is accepted anywhere on the line, not only before the subcommand.
    debug = "--debug" in arguments
    arguments = [a for a in arguments if a != "--debug"]
    # `--origin -35.36,149.16`: a value that begins with '-' as users write it (see module).
    arguments = attach_dash_values(arguments, parser)
    try:
        args = parser.parse_args(arguments)
    except _UsageError as exc:
        return _fail(f"error: {exc}", EXIT_BAD_INPUT, as_json="--json" in arguments)
    except SystemExit as exc:  # --help / --version print and "exit" 0
        return int(exc.code or 0)
    verbosity = (_console.QUIET if getattr(args, "quiet", False)
                 else min(getattr(args, "verbose", 0) or 0, _console.VERBOSE))
    args.console = _console.Console(verbosity)
    as_json = bool(getattr(args, "json", False))
    # SIGTERM (a service manager, `kill`, a CI timeout) ends like Ctrl-C: cleanup runs, one
    # line says why, exit 143. Only the main thread may install handlers.
    previous_term = None
    if threading.current_thread() is threading.main_thread():
        previous_term = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return _COMMANDS[args.command](args)
    except KeyboardInterrupt as exc:
        # An interrupted upload says what the vehicle holds now (its previous plan, restored).
        return _fail("interrupted" + _holds(exc), EXIT_INTERRUPTED, as_json=as_json)
    except _Terminated as exc:
        return _fail("terminated (SIGTERM)" + _holds(exc), EXIT_TERMINATED, as_json=as_json)
    except Exception as exc:
        code = _exit_code(exc)
        if debug:
            raise
        if code is None:
            return _fail(
                f"internal error: {type(exc).__name__}: {_one_line(exc)} "
                "(rerun with --debug for the traceback)",
                EXIT_INTERNAL, as_json=as_json, exc=exc,
            )
        return _fail(f"error: {_one_line(exc)}", code, as_json=as_json, exc=exc)
    finally:
        if previous_term is not None:
            signal.signal(signal.SIGTERM, previous_term)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
