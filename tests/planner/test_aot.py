"""The kernels compiled ahead of time at install (`planner._aot`) against the JIT kernels.

The same plans on real MovingAI maps are made in two fresh processes, one with the install's
extension and one with ``JPS_PLANNER_NO_AOT=1`` (numba's JIT, as before the extension), and
every GridPath field and inflation array must be identical. A fresh install's first plan
compiles nothing, and the argument check sends anything the extension was not built for to
the JIT kernel.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from planner import _aot, _clearance_kernels, _reduction_kernels
from planner._aot_spec import KERNELS
from planner._kernel_cache import plan_kernels

REPO = Path(__file__).resolve().parents[2]
MAPS = ("Berlin_0_512", "den312d", "maze512-8-0", "random512-10-0")

_PLANS = textwrap.dedent(
    """
    import pickle, sys
    import numpy as np
    from planner import DroneSpec, inflate, plan_path, _aot
    from planner.errors import PlannerError
    from planner.movingai import read_movingai_map, read_scenarios
    out = {"status": _aot.status(), "results": {}}
    for name in sys.argv[2].split(","):
        path = f"{sys.argv[1]}/{name}.map"
        grid = read_movingai_map(path)
        scen = read_scenarios(path + ".scen")
        picks = [scen[int(i)] for i in np.linspace(0, len(scen) - 1, 8).round()]
        inflated = inflate(grid, DroneSpec(radius_m=0.6, safety_margin_m=0.4), mode="local")
        out["results"][name, "inflation"] = {
            k: np.asarray(getattr(inflated, k)) for k in
            ("clearance_m", "required_m", "traversable", "coefficient", "body_fits")}
        for mode, target in (("none", grid), ("local", inflated)):
            for q in picks:
                try:
                    p = plan_path(target, q.start, q.goal)
                    value = {k: v for k, v in vars(p).items()}
                except PlannerError as exc:
                    value = f"{type(exc).__name__}: {exc}"
                out["results"][name, mode, q.start, q.goal] = value
    # Which of the extension's kernels numba's JIT ran (compiled or loaded) in this process.
    import importlib
    from planner._aot_spec import KERNELS
    out["jit_ran"] = sorted(
        name for module, names in KERNELS.items() for name in names
        if getattr(importlib.import_module(module), name).signatures)
    sys.stdout.buffer.write(pickle.dumps(out))
    """
)


def _plans(no_aot: bool) -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop(_aot.DISABLE_ENV, None)
    if no_aot:
        env[_aot.DISABLE_ENV] = "1"
    done = subprocess.run([sys.executable, "-c", _PLANS, str(REPO / "tests/data/movingai"),
                           ",".join(MAPS)], capture_output=True, env=env, timeout=900,
                          check=False)
    assert done.returncode == 0, done.stderr.decode()[-3000:]
    return pickle.loads(done.stdout)


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        # Bit for bit: NaN where NaN, the same float64 words elsewhere.
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


def test_the_install_built_the_kernels_ahead_of_time_for_this_machine():
    # CI installs with `pip install -e` on a machine with gcc and Python's headers: the
    # extension must be there and current, or the first plan compiles for tens of seconds.
    assert _aot.status() == "loaded", (
        f"planner._aot_kernels: {_aot.status()}; run `python -m pip install -e .` again")
    assert all(_aot.uses_aot(d) for d in plan_kernels())


def test_plans_on_real_maps_are_bit_identical_with_and_without_the_extension():
    aot, jit = _plans(no_aot=False), _plans(no_aot=True)
    assert aot["status"] == "loaded"
    assert jit["status"] == f"disabled by ${_aot.DISABLE_ENV}"
    # The extension process ran none of its kernels through numba; the other all the plans
    # call (the sub-cell passages' included).
    assert aot["jit_ran"] == []
    assert {d.__name__ for d in plan_kernels()} <= set(jit["jit_ran"])
    assert {"merge_tree_open", "dijkstra_path"} <= set(jit["jit_ran"])
    assert aot["results"].keys() == jit["results"].keys()
    planned = [v for v in aot["results"].values() if isinstance(v, dict) and "cells" in v]
    assert len(planned) >= 50  # most queries are routes, not refusals
    for key, value in aot["results"].items():
        assert _same(value, jit["results"][key]), key


def test_a_fresh_install_first_plan_compiles_nothing(tmp_path):
    probe = textwrap.dedent(
        """
        import json
        from numba.core import event
        import planner
        from planner import DroneSpec, inflate, plan_path
        from planner.movingai import read_movingai_map
        compiled = []
        class Listener(event.Listener):
            def on_start(self, ev):
                compiled.append(str(ev.data.get("dispatcher")))
            def on_end(self, ev):
                pass
        before = planner.kernels_cached()
        with event.install_listener("numba:compile", Listener()):
            grid = read_movingai_map("tests/data/movingai/den312d.map")
            inflated = inflate(grid, DroneSpec(radius_m=0.6, safety_margin_m=0.4))
            plan_path(inflated, (10, 11), (40, 60), snap_within_m=5.0)
            plan_path(grid, (10, 11), (40, 60), snap_within_m=5.0)
        print(json.dumps({"before": before, "compiled": compiled}))
        """
    )
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    env.pop(_aot.DISABLE_ENV, None)
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          env=env, cwd=REPO, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report == {"before": True, "compiled": []}


class _Recorder:
    """Stands in for both sides of a guarded kernel: records which one a call reached."""

    def __init__(self, dispatcher, side: str, calls: list) -> None:
        self.py_func, self.__name__, self.__doc__ = dispatcher.py_func, dispatcher.__name__, ""
        self.side, self.calls = side, calls

    def __call__(self, *args):
        self.calls.append(self.side)
        return self.side


def _recording(dispatcher):
    calls: list[str] = []
    spec = KERNELS[dispatcher.py_func.__module__][dispatcher.__name__]
    wrapper = _aot._guarded(_Recorder(dispatcher, "jit", calls),
                            [(spec[0], _Recorder(dispatcher, "aot", calls))])
    return wrapper, calls


def test_arguments_of_other_types_go_to_the_jit_kernel():
    # The extension's wrapper would read any ndarray as the declared type; the guard must
    # send every other dtype, dimension count, layout or scalar type to numba's dispatcher.
    wrapper, calls = _recording(_clearance_kernels.polyline_clearance)
    blocked = np.zeros((6, 7), dtype=bool)
    blocked[2, 3] = True
    centre = _clearance_kernels.centre_clearance_cells(blocked, False)
    pts = np.array([[0.0, 0.0], [5.0, 4.0], [6.0, 0.0], [1.0, 5.0]])
    readonly = pts.copy()
    readonly.flags.writeable = False  # the JIT types it read-only; the kernel reads only
    for args in ((blocked, centre, False, pts), (blocked, centre, np.bool_(True), pts),
                 (blocked, centre, False, readonly)):
        assert wrapper(*args) == "aot", args
    others = [
        (blocked, centre, False, pts[::2]),                    # strided rows
        (blocked, centre, False, np.asfortranarray(pts)),      # Fortran order
        (blocked, centre, False, pts.astype(np.float32)),      # another dtype
        (blocked, centre, False, pts.ravel()),                 # another dimension count
        (blocked, centre, 0, pts),                             # int where a bool is declared
        (blocked.astype(np.uint8), centre, False, pts),        # uint8 grid, same itemsize
        (blocked, centre, False, pts.tolist()),                # not an array
    ]
    for args in others:
        assert wrapper(*args) == "jit", args
    assert calls == ["aot"] * 3 + ["jit"] * len(others)


def test_the_installed_guard_gives_the_jit_answer_for_a_strided_route():
    pts = np.array([[0.0, 0.0], [9.0, 9.0], [5.0, 4.0], [2.0, 7.0], [6.0, 0.0]])
    blocked = np.zeros((8, 9), dtype=bool)
    blocked[3:5, 3] = True
    centre = _clearance_kernels.centre_clearance_cells(blocked, False)
    guarded = _aot.kernels(_clearance_kernels.polyline_clearance)
    expected = _clearance_kernels.polyline_clearance(blocked, centre, False, pts[::2].copy())
    assert guarded(blocked, centre, False, pts[::2]) == expected
    assert guarded(blocked, centre, False, pts[::2].copy()) == expected


def test_scalar_checks_follow_numba_typing():
    wrapper, calls = _recording(_reduction_kernels.check_cells)
    cells = np.array([[0, 0], [1, 1]], dtype=np.int64)
    assert wrapper(cells, 4, np.int64(4)) == "aot"
    for width, height in ((4.0, 4), (True, 4), (np.int32(4), 4), (4, np.float64(4))):
        assert wrapper(cells, width, height) == "jit"
    assert calls == ["aot"] + ["jit"] * 4


def test_the_extension_is_not_used_when_built_from_other_sources(monkeypatch):
    monkeypatch.setattr(_aot, "kernel_sources_digest", lambda: "edited since the install")
    ext, why = _aot._load()
    assert ext is None and why.startswith("stale"), why


@pytest.mark.parametrize("value", ["1", "yes"])
def test_the_environment_switch_turns_the_extension_off(monkeypatch, value):
    monkeypatch.setenv(_aot.DISABLE_ENV, value)
    assert _aot._load() == (None, f"disabled by ${_aot.DISABLE_ENV}")


def test_returning_arrays_changes_reference_counts_as_the_jit_does():
    # The build keeps each unpickled constant (the ndarray class) in a global after its first
    # use (`planner._aot_build.aot_codegen`); calls must take and give back references as
    # numba's JIT does (which itself leaves one on the ndarray class per array it returns).
    from planner import _graph

    def deltas(kernel) -> tuple[int, int]:
        kernel(4, 3)
        before = sys.getrefcount(np.ndarray), sys.getrefcount(np.dtype(np.int32))
        for _ in range(500):
            arrays = kernel(4, 3)
        assert len(arrays) == 6 and all(type(a) is np.ndarray for a in arrays)
        del arrays
        return (sys.getrefcount(np.ndarray) - before[0],
                sys.getrefcount(np.dtype(np.int32)) - before[1])

    aot = _aot.kernels(_graph.merge_tree_init)
    assert aot is not _graph.merge_tree_init
    assert deltas(aot) == deltas(_graph.merge_tree_init)
