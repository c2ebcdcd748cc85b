"""What the benchmark scripts share: writing a results file whole or not at all."""
from __future__ import annotations

from pathlib import Path


def write_whole(path, text: str) -> Path:
    """Write `text` to `path` through a hidden sibling file renamed over it, so that a reader
    (or an interrupted run) never sees half a file; the folder is made if missing."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path
