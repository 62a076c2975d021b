"""The ``flora`` command line (also ``python -m pipeline``).

Only the CLI prints; library code logs. Every command takes ``--params`` (default
``params.yaml``) and repeatable ``--set KEY=VALUE`` overrides of any params.yaml value.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from pipeline.config import ConfigError, FloraConfig, load_config

app = typer.Typer(
    name="flora",
    help="FLoRA-pipeline: learn temporal-logic scoring rules for motion planning from nuPlan logs.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
)
logs_app = typer.Typer(help="Inspect nuPlan-format log databases.", no_args_is_help=True)
app.add_typer(logs_app, name="logs")

console = Console()
err_console = Console(stderr=True)

ParamsOpt = Annotated[
    Optional[Path], typer.Option("--params", help="params.yaml to read (default ./params.yaml).")
]
SetOpt = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Override a params.yaml value, e.g. --set synth.logs=4 (repeatable)."),
]


def _config(params: Path | None, overrides: list[str] | None, **extra: object) -> FloraConfig:
    merged = list(overrides or []) + [f"{k}={json.dumps(v)}" for k, v in extra.items() if v is not None]
    try:
        return load_config(params, merged)
    except ConfigError as exc:
        err_console.print(f"[red]config error:[/red] {exc}")
        raise typer.Exit(2) from exc


@app.callback()
def main(
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Debug logging.")] = False,
) -> None:
    """FLoRA-pipeline command line."""
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )


if __name__ == "__main__":  # pragma: no cover
    app()
