"""Specific exceptions for bad input. Each message says which file, which table/layer/column,
what was found and what was expected (STYLE: errors that help)."""

from __future__ import annotations

from pathlib import Path


class FloraInputError(Exception):
    """Base class of all bad-input errors; batch commands catch it, report, and skip."""


class BadLogError(FloraInputError):
    """A nuPlan log database that cannot be read as one.

    ``table``/``column`` name where the problem is (None when it is the file itself).
    """

    def __init__(
        self,
        path: Path | str,
        problem: str,
        *,
        table: str | None = None,
        column: str | None = None,
        expected: str | None = None,
    ) -> None:
        self.path = Path(path)
        self.table = table
        self.column = column
        self.problem = problem
        self.expected = expected
        where = f"{self.path}"
        if table:
            where += f" [table {table}" + (f", column {column}" if column else "") + "]"
        msg = f"{where}: {problem}"
        if expected:
            msg += f" (expected {expected})"
        super().__init__(msg)


class SchemaError(BadLogError):
    """A table or column of the nuPlan schema is missing or has the wrong type."""


class MapError(FloraInputError):
    """A map (GeoPackage or the maps root) that cannot be read as a nuPlan map."""

    def __init__(
        self,
        path: Path | str,
        problem: str,
        *,
        layer: str | None = None,
        column: str | None = None,
        expected: str | None = None,
    ) -> None:
        self.path = Path(path)
        self.layer = layer
        self.column = column
        where = f"{self.path}"
        if layer:
            where += f" [layer {layer}" + (f", column {column}" if column else "") + "]"
        msg = f"{where}: {problem}"
        if expected:
            msg += f" (expected {expected})"
        super().__init__(msg)


class MissingMapError(MapError):
    """The map a log names (log.map_version) is not under the maps root."""
