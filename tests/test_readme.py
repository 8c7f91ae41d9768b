"""The README's promises: its Python example runs, its test command is what CI runs."""

from __future__ import annotations

import re
from pathlib import Path

from mavlink_bridge.loopback import LoopbackAutopilot

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def test_readme_python_example_plans_writes_and_uploads(tmp_path, monkeypatch):
    example = re.search(r"```python\n(.*?)```", README, re.S).group(1)
    monkeypatch.chdir(ROOT)
    with LoopbackAutopilot(profile="px4") as vehicle:
        # The README points at PX4 SITL; here the same code talks to our loopback autopilot.
        code = example.replace('"udpin:0.0.0.0:14540"', f'"udpout:127.0.0.1:{vehicle.port}"')
        code = code.replace('"route.plan"', repr(str(tmp_path / "route.plan")))
        namespace: dict = {}
        exec(compile(code, "README.md", "exec"), namespace)
        result = namespace["result"]
        assert result.verified
        assert (tmp_path / "route.plan").exists()
        stored = vehicle.stored(0)
    assert list(stored) == list(namespace["mission"].items)


def test_ci_runs_the_readme_test_command():
    quick_start = re.search(r"## Quick start\n\n```bash\n(.*?)```", README, re.S).group(1)
    test_command = quick_start.strip().splitlines()[-1]
    ci_script = (ROOT / ".ci" / "run").read_text()
    assert test_command in ci_script.splitlines()
