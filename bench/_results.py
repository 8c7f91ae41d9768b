"""Where the benchmarks write: ``bench/results``, one file at a time, atomically (a run that
dies half-way never leaves a truncated table behind). Not a benchmark itself."""

from __future__ import annotations

import json
from pathlib import Path

from missions.formats import write_atomic as _write_atomic

RESULTS = Path(__file__).parent / "results"


def write_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` (its directory created) with the project's one atomic writer,
    ``missions.formats.write_atomic`` (temp file, fsync, ``os.replace``; 0644)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_atomic(path, text)


def write_results(out_dir: Path, name: str, data: dict, markdown: str) -> tuple[Path, Path]:
    """``<name>.json`` and ``<name>.md`` in `out_dir` (atomically)."""
    json_path, md_path = out_dir / f"{name}.json", out_dir / f"{name}.md"
    write_atomic(json_path, json.dumps(data, indent=2, allow_nan=False) + "\n")
    write_atomic(md_path, markdown)
    return json_path, md_path
