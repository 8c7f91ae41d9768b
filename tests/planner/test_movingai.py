"""MovingAI .map / .scen readers: the benchmark maps load, and every malformed input is a typed
error that names the file and line."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.errors import MapFormatError, MapTooLargeError, PlannerError
from planner.movingai import Scenario, read_movingai_map, read_scenarios

MOVINGAI = Path(__file__).resolve().parents[1] / "data" / "movingai"
MAPS = sorted(p.name for p in MOVINGAI.glob("*.map"))

HEADER = "type octile\nheight {h}\nwidth {w}\nmap\n"


def write(tmp_path: Path, text: str | bytes, name: str = "m.map") -> Path:
    path = tmp_path / name
    if isinstance(text, str):
        text = text.encode()
    path.write_bytes(text)
    return path


def test_the_eight_benchmark_maps_load_with_the_size_their_scenarios_expect():
    assert len(MAPS) == 8
    for name in MAPS:
        grid = read_movingai_map(MOVINGAI / name)
        scenarios = read_scenarios(MOVINGAI / f"{name}.scen")
        assert len(scenarios) >= 300
        assert {(s.map_width, s.map_height) for s in scenarios} == {(grid.width, grid.height)}
        assert grid.source == str(MOVINGAI / name)
        assert not grid.blocked.flags.writeable
        # Every scenario endpoint is a free cell.
        ends = np.array([s.start + s.goal for s in scenarios])
        assert not grid.blocked[ends[:, 1], ends[:, 0]].any()
        assert not grid.blocked[ends[:, 3], ends[:, 2]].any()


def test_passable_and_blocked_characters_map_to_the_right_cells(tmp_path):
    path = write(tmp_path, HEADER.format(h=2, w=4) + ".GS@\nOTW.\n")
    grid = read_movingai_map(path)
    assert grid.blocked.tolist() == [[False, False, False, True], [True, True, True, False]]
    assert grid.shape == (2, 4)


def test_crlf_line_ends_and_a_missing_final_newline_are_accepted(tmp_path):
    path = write(tmp_path, HEADER.format(h=2, w=3).replace("\n", "\r\n") + "..@\r\n@..")
    assert read_movingai_map(path).blocked.tolist() == [[0, 0, 1], [1, 0, 0]]


def test_mixed_line_ends_still_parse_row_by_row(tmp_path):
    path = write(tmp_path, HEADER.format(h=3, w=2) + ".@\r\n@.\n..\r\n\n")
    assert read_movingai_map(path).blocked.tolist() == [[0, 1], [1, 0], [0, 0]]


def test_width_and_height_swapped_in_the_header_are_read_by_name(tmp_path):
    path = write(tmp_path, "type octile\nwidth 3\nheight 1\nmap\n.@.\n")
    assert read_movingai_map(path).shape == (1, 3)


@pytest.mark.parametrize(
    "text, line, field",
    [
        ("type grid\nheight 1\nwidth 1\nmap\n.\n", 1, "type"),
        ("octile\nheight 1\nwidth 1\nmap\n.\n", 1, "type"),
        ("type octile\nheight x\nwidth 1\nmap\n.\n", 2, "height"),
        ("type octile\nheight 0\nwidth 1\nmap\n.\n", 2, "height"),
        ("type octile\nheight 1\nwidth -3\nmap\n.\n", 3, "width"),
        ("type octile\nheight 1\nwidth 1\ngrid\n.\n", 4, "map"),
        ("type octile\nheight 1\n", 3, None),
    ],
)
def test_bad_header_names_the_line_and_field(tmp_path, text, line, field):
    path = write(tmp_path, text)
    with pytest.raises(MapFormatError) as info:
        read_movingai_map(path)
    assert info.value.line == line
    assert info.value.field == field
    assert info.value.path == str(path)
    assert str(path) in str(info.value)


def test_short_row_is_reported_with_its_file_line(tmp_path):
    path = write(tmp_path, HEADER.format(h=3, w=4) + "....\n...\n....\n")
    with pytest.raises(MapFormatError, match="row 1 has 3 characters") as info:
        read_movingai_map(path)
    assert info.value.line == 6


def test_long_row_is_reported_with_its_file_line(tmp_path):
    path = write(tmp_path, HEADER.format(h=3, w=4) + "....\n....\n.....\n")
    with pytest.raises(MapFormatError, match="row 2 has 5") as info:
        read_movingai_map(path)
    assert info.value.line == 7


def test_unknown_character_names_line_and_column(tmp_path):
    path = write(tmp_path, HEADER.format(h=3, w=4) + "....\n....\n..X.\n")
    with pytest.raises(MapFormatError, match="'X' at column 2") as info:
        read_movingai_map(path)
    assert info.value.line == 7


def test_missing_and_extra_rows_are_errors(tmp_path):
    with pytest.raises(MapFormatError, match="only 2 map rows") as info:
        read_movingai_map(write(tmp_path, HEADER.format(h=3, w=2) + "..\n..\n"))
    assert info.value.line == 7
    with pytest.raises(MapFormatError, match="more than 2 map rows") as info:
        read_movingai_map(write(tmp_path, HEADER.format(h=2, w=2) + "..\n..\n..\n"))
    assert info.value.line == 7


def test_huge_declared_map_is_refused_before_anything_is_allocated(tmp_path):
    path = write(tmp_path, HEADER.format(h=100_000, w=100_000) + "..\n")
    tracemalloc.start()
    try:
        with pytest.raises(MapTooLargeError) as info:
            read_movingai_map(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert info.value.cells == 10**10 and info.value.limit == 100_000_000
    assert peak < 1_000_000


def test_max_cells_is_configurable(tmp_path):
    path = write(tmp_path, HEADER.format(h=4, w=4) + "....\n" * 4)
    assert read_movingai_map(path, max_cells=16).shape == (4, 4)
    with pytest.raises(MapTooLargeError):
        read_movingai_map(path, max_cells=15)


def test_body_far_longer_than_declared_is_refused_without_reading_it_all(tmp_path):
    path = write(tmp_path, HEADER.format(h=1, w=2) + "..\n" + "x" * 100_000)
    with pytest.raises(MapFormatError, match="longer than 1 rows"):
        read_movingai_map(path)


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(body=st.binary(max_size=80), h=st.integers(-1, 4), w=st.integers(-1, 4))
def test_any_bytes_give_a_grid_or_one_of_our_errors(tmp_path, body, h, w):
    path = write(tmp_path, HEADER.format(h=h, w=w).encode() + body)
    try:
        grid = read_movingai_map(path)
    except PlannerError:
        return
    assert grid.shape == (h, w)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    rows=st.lists(st.text(alphabet=".GS@OTW", min_size=3, max_size=3), min_size=1, max_size=5),
    crlf=st.booleans(),
)
def test_written_grid_reads_back_cell_for_cell(tmp_path, rows, crlf):
    end = "\r\n" if crlf else "\n"
    text = HEADER.format(h=len(rows), w=3).replace("\n", end) + end.join(rows) + end
    grid = read_movingai_map(write(tmp_path, text))
    expected = [[c in "@OTW" for c in row] for row in rows]
    assert grid.blocked.tolist() == expected


# --- scenarios -------------------------------------------------------------------------


def test_scenarios_parse_all_fields(tmp_path):
    path = write(
        tmp_path,
        "version 1\n0\tmaps/dao/x.map\t65\t81\t10\t11\t13\t12\t3.41421\n\n"
        "3\tmaps/dao/x.map\t65\t81\t1\t2\t3\t4\t12.5\n",
        "x.scen",
    )
    scenarios = read_scenarios(path)
    assert scenarios[0] == Scenario(
        bucket=0,
        map_name="maps/dao/x.map",
        map_width=65,
        map_height=81,
        start=(10, 11),
        goal=(13, 12),
        optimal_length=3.41421,
        optimal_length_tolerance=1e-4,
        line=2,
    )
    assert scenarios[1].line == 4 and scenarios[1].bucket == 3


def test_eight_decimal_sets_get_the_strict_tolerance_and_g_printed_sets_a_wider_one():
    dao = read_scenarios(MOVINGAI / "den312d.map.scen")
    street = read_scenarios(MOVINGAI / "Berlin_0_512.map.scen")
    assert {s.optimal_length_tolerance for s in street} == {1e-4}
    long_dao = max(dao, key=lambda s: s.optimal_length)
    assert 1e-4 < long_dao.optimal_length_tolerance < 2e-3


@pytest.mark.parametrize(
    "text, line, field",
    [
        ("0\tm\t1\t1\t0\t0\t0\t0\t0\n", 1, "version"),
        ("version 2\n", 1, "version"),
        ("version 1\n0\tm\t1\t1\t0\t0\t0\t0\n", 2, None),
        ("version 1\n0\tm\t5\t5\t0\tx\t0\t0\t0\n", 2, "start_y"),
        ("version 1\n\n0\tm\t5\t5\t0\t0\t0\t0\tnan\n", 3, "optimal_length"),
        ("version 1\n0\tm\t5\t5\t0\t0\t5\t0\t1\n", 2, None),
    ],
)
def test_bad_scenario_lines_name_the_line(tmp_path, text, line, field):
    path = write(tmp_path, text, "bad.scen")
    with pytest.raises(MapFormatError) as info:
        read_scenarios(path)
    assert (info.value.line, info.value.field) == (line, field)
    assert str(path) in str(info.value)
