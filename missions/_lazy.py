"""PEP 562 lazy exports: a package's public names, imported from their modules on first use.

One helper for the lazy tables of `mavlink_bridge.loopback` and `missionctl.pipeline` (a
startup-time measure: ``missionctl plan`` must not import pymavlink or the loopback). It lives
in `missions`, the lowest package both may import (``tests/test_layers.py``), and imports
nothing itself.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping, Sequence

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, exports: Mapping[str, Sequence[str]]
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The module ``__getattr__`` and ``__dir__`` of `package` for `exports`.

    Parameters
    ----------
    package : str
        The importing module's ``__name__``: found names are cached in its globals, so a
        name is imported once and is a plain module attribute from then on.
    exports : mapping
        Full module name -> the names it provides.

    Examples
    --------
    ``__getattr__, __dir__ = lazy_exports(__name__, {"pkg.heavy": ("Thing",)})`` at module
    level of ``pkg/__init__.py``.
    """
    module_of = {name: module for module, names in exports.items() for name in names}

    def __getattr__(name: str) -> object:
        module = module_of.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        vars(sys.modules[package])[name] = value  # later lookups are plain attributes
        return value

    def __dir__() -> list[str]:
        namespace = vars(sys.modules[package])
        return sorted(set(namespace) | set(namespace.get("__all__", ())))

    return __getattr__, __dir__
