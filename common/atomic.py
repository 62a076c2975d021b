"""Atomic file writes: a file is written under a temporary name beside its target and renamed
onto it, so a killed run never leaves a partial file where a reader (or a resumed run) would
take it for a finished one."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path


def write_atomic(path: Path, write: Callable[[Path], object]) -> None:
    """Call ``write(tmp)`` on a temporary path next to ``path``, then rename it onto ``path``.

    The temporary name carries the process id, so concurrent writers of one target never share
    it; on an error the temporary file is removed and ``path`` keeps its old content."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_json(path: Path, data: object) -> None:
    """``data`` as indented, key-sorted JSON with a final newline (stable bytes), atomically."""
    write_atomic(path, lambda p: p.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n"))


def write_text(path: Path, text: str) -> None:
    """``text`` to ``path``, atomically."""
    write_atomic(path, lambda p: p.write_text(text))
