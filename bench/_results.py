"""Where the benchmarks write: ``bench/results``, one file at a time, atomically (a run that
dies half-way never leaves a truncated table behind). Not a benchmark itself."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def write_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` via a temp file in the same directory and ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_results(out_dir: Path, name: str, data: dict, markdown: str) -> tuple[Path, Path]:
    """``<name>.json`` and ``<name>.md`` in `out_dir` (atomically)."""
    json_path, md_path = out_dir / f"{name}.json", out_dir / f"{name}.md"
    write_atomic(json_path, json.dumps(data, indent=2, allow_nan=False) + "\n")
    write_atomic(md_path, markdown)
    return json_path, md_path
