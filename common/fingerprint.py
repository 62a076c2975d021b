"""Digests that decide whether stored results are still valid: of the project's source, of a
file's bytes."""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@lru_cache(maxsize=16)
def source_digest(packages: tuple[str, ...]) -> str:
    """sha256 over the path and bytes of every ``.py`` file of the named top-level packages:
    results stored by other code are not reused."""
    h = hashlib.sha256()
    for package in packages:
        for src in sorted((ROOT / package).rglob("*.py")):
            h.update(src.relative_to(ROOT).as_posix().encode())
            h.update(src.read_bytes())
    return h.hexdigest()


def file_digest(path: Path) -> str:
    """sha256 of a file's bytes (``"missing"`` for a file that does not exist)."""
    path = Path(path)
    if not path.exists():
        return "missing"
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
