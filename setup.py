"""Install hook: compile the planner's numba kernels ahead of time (``planner._aot_build``).

Everything else about the package is in ``pyproject.toml``. A fresh install's first plan then
compiles nothing; if the extension cannot be built the install goes on without it and the
kernels compile on first use (numba JIT), as they always did.
"""

import sys
import types
from pathlib import Path

from setuptools import setup

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
try:
    # The kernel modules without ``planner/__init__`` (which imports scipy, matplotlib, ...):
    # the build environment needs numpy and numba only.
    package = types.ModuleType("planner")
    package.__path__ = [str(HERE / "planner")]
    sys.modules["planner"] = package
    from planner._aot_build import setup_kwargs
except Exception as exc:  # no numba / numpy in the build environment
    print(f"planner: kernels not compiled ahead of time ({exc})", file=sys.stderr)
    kwargs: dict = {}
else:
    kwargs = setup_kwargs()
setup(**kwargs)
