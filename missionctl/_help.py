"""The texts of ``missionctl --help``: exit codes, examples, and every option's default.

Kept apart from the parser in `missionctl.cli` so the wording can change without touching
the options.
"""

from __future__ import annotations

import argparse
import dataclasses
import textwrap

# (code, meaning): the one table; ``missionctl --help``, the module docstring of
# `missionctl.cli` and the README say the same.
EXIT_CODES = (
    (0, "success"),
    (1, "internal error (a bug: rerun with --debug for the traceback and report it)"),
    (2, "bad input: arguments, connection string, signing key, scenario / map / mission "
        "files, an --out that cannot be used"),
    (3, "no route: the planner proved none exists (the message says why)"),
    (4, "link or vehicle problem: cannot open, peer closed, name not resolved, no "
        "heartbeat, timeout, rejection, readback mismatch, invalid values from the vehicle"),
    (5, "flight check failed (demo only): the simulated flight did not finish or flew "
        "closer to an obstacle than the drone radius"),
    (130, "interrupted (Ctrl-C / SIGINT)"),
    (143, "terminated (SIGTERM); 'missionctl sim' stops cleanly on either signal (exit 0)"),
)


def exit_code_text(width: int = 88) -> str:
    lines = ["exit codes:"]
    for code, text in EXIT_CODES:
        lines += textwrap.wrap(text, width, initial_indent=f"  {code:<4} ",
                               subsequent_indent=" " * 7)
    return "\n".join(lines)


EXAMPLES = {
    "missionctl": """\
examples:
  missionctl demo                                   # the whole loop on the bundled warehouse_wide
  missionctl plan warehouse --out out               # plan a bundled scenario into ./out
  missionctl sim --listen 127.0.0.1:14550 &         # a loopback autopilot
  missionctl upload out/warehouse.plan --connect udpout:127.0.0.1:14550
  missionctl <command> --help                       # options and examples of one command

output: the result (summary, or one JSON object with --json) on stdout; progress, notices
and errors on stderr (-q: errors only; -v: also each stage and pymavlink's own messages).
With --json a failure prints {"error": ..., "exit_code": ...} on stdout as well.""",
    "plan": """\
examples:
  missionctl plan warehouse --out out
  missionctl plan sim_configs/city_block.yaml --inflation uniform --json
  missionctl plan --map room.map --resolution 0.5 --start 2,3 --goal 40,20 --goal 2,3 \\
      --drone-radius 0.3 --safety-margin 0.2 --out out --no-figure

files: NAME.plan, NAME.waypoints, NAME.geojson and NAME.png, written all-or-nothing (staged
in a temporary directory inside --out, then renamed into place; modes 0644, a replaced file
keeps its mode). --no-figure removes an old NAME.png there, so the directory never shows a
figure of another plan. A missing --out is created (with its parents) and said so.""",
    "upload": """\
examples:
  missionctl upload out/warehouse.plan --connect udpout:127.0.0.1:14550
  missionctl upload mission.waypoints --connect tcp:127.0.0.1:5760 --firmware ardupilot
  missionctl upload warehouse                       # bundled scenario: planned, then its link
  missionctl upload m.plan --connect /dev/ttyACM0 --baud 115200 --signing-key key.hex""",
    "download": """\
examples:
  missionctl download --connect udpout:127.0.0.1:14550 --out vehicle.plan
  missionctl download --connect tcp:127.0.0.1:5760 --out vehicle.waypoints --json

The format follows the extension of --out (.plan, .waypoints, .geojson). A missing
directory is created (with its parents) and said so on stderr.""",
    "clear": """\
examples:
  missionctl clear --connect udpout:127.0.0.1:14550
  missionctl clear --connect /dev/ttyUSB0 --baud 57600 --target-system 1""",
    "sim": """\
examples:
  missionctl sim                                    # PX4-like on 127.0.0.1:14550
  missionctl sim --profile ardupilot --map warehouse --loss 0.05 --seed 1
  missionctl sim --listen 127.0.0.1:0 --json        # any free port, printed as JSON""",
    "demo": """\
examples:
  missionctl demo
  missionctl demo narrow_passage --out demo-out --speedup 50
  missionctl demo sim_configs/city_block.yaml --json""",
}


def _scenario_defaults() -> dict[str, object]:
    """What a scenario that does not set a value gets: the defaults of missions.scenario."""
    from missions.scenario import DroneSettings, GeoSettings, Scenario

    scenario = {f.name: f.default for f in dataclasses.fields(Scenario)}
    drone = {f.name: f.default for f in dataclasses.fields(DroneSettings)}
    geo = {f.name: f.default for f in dataclasses.fields(GeoSettings)}
    return {
        "rotation": geo["rotation_deg"],
        "inflation": scenario["mode"],
        "edge": scenario["edge"],
        "firmware": scenario["firmware"],
        "end": scenario["end_action"],
        "hold": scenario["hold_s"],
        "altitude": drone["altitude_m"],
        "speed": drone["cruise_speed_m_s"],
        "safety_margin": drone["safety_margin_m"],
    }


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's defaults formatter, for options that override a scenario too.

    An option with a real default shows it (``(default: 57600)``); one whose default is
    None because it overrides the scenario shows the scenario's fallback
    (``(default: the scenario's, else local)``); a help text that already says its default
    is left alone. Epilogs (examples) keep their line breaks.
    """

    _fallbacks: dict[str, object] | None = None

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if "\n" in text:  # laid out by hand (examples, the exit code table): keep it
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)

    def _get_help_string(self, action: argparse.Action) -> str:
        text: str = action.help or ""
        if "default" in text.lower() or action.default is argparse.SUPPRESS:
            return text
        if isinstance(action, (argparse._StoreTrueAction, argparse._HelpAction,
                               argparse._VersionAction, argparse._CountAction)):
            return text
        if action.default is not None:
            return super()._get_help_string(action) or text
        if not action.option_strings:
            return text
        if HelpFormatter._fallbacks is None:
            HelpFormatter._fallbacks = _scenario_defaults()
        fallback = HelpFormatter._fallbacks.get(action.dest)
        if fallback is None or fallback is dataclasses.MISSING:
            return text
        return f"{text} (default: the scenario's, else {fallback:g})" if isinstance(
            fallback, float) else f"{text} (default: the scenario's, else {fallback})"
