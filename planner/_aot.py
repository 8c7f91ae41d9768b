"""The kernels compiled at install (``planner._aot_kernels``), the JIT kernels as fallback.

The install builds the kernels a plan calls from Python into an extension module
(`planner._aot_build`, run by ``setup.py``): a fresh install's first plan then compiles
nothing, where the JIT would compile for 35-50 s. `kernels` hands a caller, for each JIT
dispatcher it names, a function that calls the ahead-of-time code when the arguments have
exactly the types it was built for (`planner._aot_spec`) and the dispatcher otherwise.

The check matters: the extension's wrapper converts any ndarray to the declared array type
without looking at its dtype, dimensions or strides, so a float array passed where an int
array is declared would be read as garbage. The check is numba's own (see `_guarded`).

The extension is not used (and every kernel runs under the JIT, as before) when it was not
built (no compiler at install, a numba without ``pycc``), when it was built for another CPU,
with another numba or from other kernel sources (an editable tree edited since the install;
``pip install -e .`` rebuilds it), or with ``JPS_PLANNER_NO_AOT=1`` in the environment.
`status` says which.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from planner.errors import PlannerTypeError

__all__ = ["DISABLE_ENV", "kernels", "namespace", "status", "uses_aot"]

DISABLE_ENV = "JPS_PLANNER_NO_AOT"

_state: dict[Any, Any] = {}


def host_cpu() -> dict:
    """The CPU numba's JIT compiles for here: LLVM's name and feature string."""
    import llvmlite.binding as llvm
    from numba.core import config
    from numba.core.codegen import get_host_cpu_features

    return {"name": getattr(config, "CPU_NAME", None) or llvm.get_host_cpu_name(),
            "features": get_host_cpu_features()}


def kernel_sources_digest() -> str:
    """SHA-256 over the planner's kernel sources (every ``planner/*.py`` with an ``@njit``
    decorator, and the signature list): what the extension was built from. After an edit
    (an editable install's tree) the extension is stale and the JIT kernels run instead."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(here.glob("*.py")):
        text = path.read_bytes()
        if b"\n@njit" in text or path.name == "_aot_spec.py":
            digest.update(path.name.encode() + b"\0" + text + b"\0")
    return digest.hexdigest()


def build_stamp() -> dict:
    """What an extension must match to be used here: CPU, numba (the JIT it stands in for)
    and kernel sources."""
    import numba

    return {**host_cpu(), "numba": numba.__version__, "sources": kernel_sources_digest()}


def _load() -> tuple[Any, str]:
    if os.environ.get(DISABLE_ENV, "") not in ("", "0"):
        return None, f"disabled by ${DISABLE_ENV}"
    try:
        ext = importlib.import_module("planner._aot_kernels")
    except ImportError as exc:
        return None, f"not built ({exc})"
    try:
        built = json.loads(ext.build_stamp())
    except (AttributeError, TypeError, ValueError) as exc:
        return None, f"unreadable ({exc})"
    here = build_stamp()
    if built.get("sources") != here["sources"]:
        return None, "stale: built from other kernel sources (reinstall to rebuild)"
    if built.get("numba") != here["numba"]:
        return None, f"built with numba {built.get('numba')}, running {here['numba']}"
    if built != here:
        return None, f"built for CPU {built.get('name')!r}, running on {here['name']!r}"
    return ext, "loaded"


def _extension() -> Any:
    if "ext" not in _state:
        _state["ext"], _state["status"] = _load()
    return _state["ext"]


def status() -> str:
    """``"loaded"``, or why the ahead-of-time kernels are not used."""
    _extension()
    return _state["status"]


def _matches(value, ty) -> bool:
    """Whether numba's dispatcher types `value` as `ty`, read-only arrays included (the
    extension's code only reads them: see `planner._aot_spec`)."""
    from numba.core import types
    from numba.core.typing.typeof import Purpose, typeof

    try:
        got = typeof(value, Purpose.argument)
    except (ValueError, TypeError):
        return False
    if isinstance(got, types.Array) and not got.mutable:
        got = got.copy(readonly=False)
    return got == ty


def _guarded(dispatcher, compiled: list[tuple[tuple, Callable]]) -> Callable:
    """A function with `dispatcher`'s parameters that calls the first of `compiled`
    (``(argument types, ahead-of-time function)``) whose types numba's dispatcher would give
    the arguments, else `dispatcher`.

    The types are decided the way the dispatcher decides them: by numba's fingerprint of the
    arguments (its C ``compute_fingerprint``: dtype, dimensions, layout, flags of an array;
    the kind of a scalar), the first time a fingerprint is seen by `numba.typeof` itself;
    after that a dictionary lookup, ~0.3 µs a call.
    """
    import inspect

    from numba._dispatcher import compute_fingerprint

    params = list(inspect.signature(dispatcher.py_func).parameters.values())
    names = [p.name for p in params]
    for args, _ in compiled:
        if len(args) != len(names):
            raise PlannerTypeError(f"{dispatcher.__name__}: {len(args)} types for {len(names)} "
                                   "parameters (planner/_aot_spec.py is out of date)")
    seen: dict[bytes, Callable] = {}

    def decide(key: bytes, values: tuple) -> Callable:
        chosen = next((function for args, function in compiled
                       if all(_matches(v, ty) for v, ty in zip(values, args, strict=True))),
                      dispatcher)
        seen[key] = chosen
        return chosen

    scope: dict[str, Any] = {"_fp": compute_fingerprint, "_seen": seen, "_decide": decide,
                             "_jit": dispatcher}
    scope.update({f"_default_{p.name}": p.default for p in params
                  if p.default is not inspect.Parameter.empty})
    head = ", ".join(
        p.name if p.default is inspect.Parameter.empty else f"{p.name}=_default_{p.name}"
        for p in params)
    call = ", ".join(names)
    source = "\n".join([
        f"def {dispatcher.__name__}({head}):",
        f"    args = ({call},)",
        "    try:",
        "        key = _fp(args)",
        "    except Exception:",  # a value numba has no fingerprint for: let numba say
        "        return _jit(*args)",
        "    function = _seen.get(key)",
        "    if function is None:",
        "        function = _decide(key, args)",
        "    return function(*args)",
    ])
    exec(source, scope)  # generated from the parameter names only
    wrapper = scope[dispatcher.__name__]
    wrapper.__doc__ = dispatcher.__doc__
    wrapper.__wrapped__ = dispatcher
    wrapper.aot_functions = [f for _, f in compiled]
    return wrapper


def _prefer(dispatcher) -> Callable:
    ext = _extension()
    if ext is None:
        return dispatcher
    from planner import _aot_spec

    func = dispatcher.py_func
    signatures = _aot_spec.KERNELS.get(func.__module__, {}).get(func.__name__)
    if not signatures:
        return dispatcher
    compiled = []
    for n, args in enumerate(signatures):
        function = getattr(ext, _aot_spec.symbol(func.__module__, func.__name__, n), None)
        if function is not None:
            compiled.append((args, function))
    key = (func.__module__, func.__name__)
    if not compiled:
        return dispatcher
    if key not in _state:
        try:
            _state[key] = _guarded(dispatcher, compiled)
        except TypeError:
            # The kernel's parameters changed since `planner._aot_spec` was written (the
            # extension is then stale as well): the JIT kernel, and tests/planner/test_aot.py
            # fails until the list is updated.
            _state[key] = dispatcher
    return _state[key]


def kernels(*dispatchers) -> Any:
    """For each JIT dispatcher, what a Python caller should call: its guarded ahead-of-time
    version (see the module docstring) or the dispatcher itself. One dispatcher: returns one
    callable; several: a tuple, in order."""
    chosen = tuple(_prefer(d) for d in dispatchers)
    return chosen[0] if len(chosen) == 1 else chosen


class namespace:  # stands in for a module, hence the lower-case name
    """A kernel module whose attributes are `kernels` of its dispatchers: write
    ``_rk = namespace(_reduction_kernels)`` and call ``_rk.reduce_points(...)`` as before."""

    def __init__(self, module) -> None:
        self._module = module
        for name, value in vars(module).items():
            if hasattr(value, "py_func") and hasattr(value, "signatures"):
                chosen = _prefer(value)
                if chosen is not value:
                    setattr(self, name, chosen)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._module, name)


def uses_aot(dispatcher) -> bool:
    """Whether Python callers of `dispatcher` get ahead-of-time code for some signature."""
    return _prefer(dispatcher) is not dispatcher
