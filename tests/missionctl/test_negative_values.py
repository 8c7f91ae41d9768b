"""Option values that begin with '-' in the natural spelling, on every subcommand."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from missionctl._dash_values import attach_dash_values, value_options
from missionctl.cli import _build_parser, main

REPO = Path(__file__).resolve().parents[2]
PARSER = _build_parser()
COMMANDS = dict(next(a for a in PARSER._actions if a.dest == "command").choices)
# Every (subcommand, option) that takes one value: the test covers options added later too.
VALUE_OPTIONS = sorted(
    (name, option)
    for name, sub in COMMANDS.items()
    for option in value_options(sub)
    if option.startswith("--")
)


def test_every_subcommand_has_value_options_to_check():
    assert {name for name, _ in VALUE_OPTIONS} >= {"plan", "upload", "download", "clear", "sim"}
    assert ("plan", "--origin") in VALUE_OPTIONS


@pytest.mark.parametrize(("command", "option"), VALUE_OPTIONS)
@pytest.mark.parametrize("value", ["-35.36,149.16", "-1.5", "-2"])
def test_a_dash_value_reaches_the_option(command, option, value):
    # What argparse makes of it: the option's own value (its type may still refuse it, with
    # its own message), never "expected one argument".
    argv = attach_dash_values([command, option, value], PARSER)
    assert f"{option}={value}" in argv
    try:
        args, _ = PARSER.parse_known_args(argv)
    except Exception as exc:  # our _Parser raises instead of exiting
        assert "expected one argument" not in str(exc)
    else:
        dest = next(a.dest for a in COMMANDS[command]._actions if option in a.option_strings)
        assert getattr(args, dest) is not None


def test_flags_and_other_values_are_left_alone():
    argv = ["plan", "--json", "-5", "--out", "plan", "--start", "1,2"]
    assert attach_dash_values(argv, PARSER) == argv
    assert attach_dash_values(["plan", "--", "--origin", "-1,2"], PARSER) == [
        "plan", "--", "--origin", "-1,2"
    ]


def test_plan_places_the_map_south_of_the_equator_and_west_of_greenwich(tmp_path, capsys):
    code = main([
        "plan", "warehouse", "--origin", "-35.36,-149.16,584", "--rotation", "-30",
        "--out", str(tmp_path), "--no-figure", "--json", "--flight-envelope", "none",
    ])
    out, err = capsys.readouterr()
    assert code == 0, err
    report = json.loads(out)
    lat, lon = report["waypoints_wgs84"][0]
    assert -35.37 < lat < -35.35 and -149.17 < lon < -149.15


def test_a_negative_value_an_option_refuses_says_why(capsys):
    code = main(["sim", "--latency-ms", "-5"])
    err = capsys.readouterr().err
    assert code == 2 and "must be >= 0" in err and "expected one argument" not in err
