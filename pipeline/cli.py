"""The ``flora`` command line (also ``python -m pipeline``).

Only the CLI prints; library code logs. Every command takes ``--params`` (default
``params.yaml``) and repeatable ``--set KEY=VALUE`` overrides of any params.yaml value.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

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
    Path | None, typer.Option("--params", help="params.yaml to read (default ./params.yaml).")
]
SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set", help="Override a params.yaml value, e.g. --set synth.logs=4 (repeatable)."
    ),
]


def _config(params: Path | None, overrides: list[str] | None, **extra: object) -> FloraConfig:
    merged = list(overrides or []) + [
        f"{k}={json.dumps(v)}" for k, v in extra.items() if v is not None
    ]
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


@app.command()
def synth(
    out: Annotated[Path | None, typer.Option(help="Output dir (default: paths.synth).")] = None,
    logs: Annotated[int | None, typer.Option(help="Number of logs (default: synth.logs).")] = None,
    seed: Annotated[int | None, typer.Option(help="Seed (default: synth.seed).")] = None,
    scale: Annotated[
        float | None,
        typer.Option(help="Multiply the number of logs, e.g. --scale 20 for benchmark-sized data."),
    ] = None,
    duration: Annotated[float | None, typer.Option(help="Seconds per log.")] = None,
    workers: Annotated[int | None, typer.Option(help="Worker processes.")] = None,
    params: ParamsOpt = None,
    overrides: SetOpt = None,
) -> None:
    """Write synthetic nuPlan-format logs (*.db) and GeoPackage maps: the embedded default data."""
    from etl import synth as synth_mod

    cfg = _config(
        params,
        overrides,
        **{
            "synth.logs": logs,
            "synth.seed": seed,
            "synth.scale": scale,
            "synth.duration_s": duration,
            "synth.workers": workers,
        },
    )
    s = cfg.synth
    out_dir = out or cfg.path("synth")
    n_logs = max(1, round(s.logs * s.scale))
    try:
        summaries = synth_mod.run(
            out_dir,
            logs=n_logs,
            seed=s.seed,
            duration_s=s.duration_s,
            locations=list(s.locations),
            workers=s.workers,
        )
    except ValueError as exc:
        err_console.print(f"[red]error:[/red] {escape(str(exc))}")
        raise typer.Exit(2) from exc
    table = Table(title=f"flora synth → {escape(str(out_dir))}")
    for col in ("log", "map", "frames", "mean speed", "tags"):
        table.add_column(col)
    for sm in summaries:
        table.add_row(
            sm.name,
            sm.map_name,
            str(sm.frames),
            f"{sm.ego_mean_speed_mps:.1f} m/s",
            str(sum(sm.tags.values())),
        )
    console.print(table)
    console.print(
        f"{len(summaries)} logs, {sum(sm.frames for sm in summaries)} frames, "
        f"{len({t for sm in summaries for t in sm.tags})} distinct scenario tags"
    )


@logs_app.command("info")
def logs_info(
    db: Annotated[Path, typer.Argument(help="A nuPlan log database (.db).")],
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Summarise one log: map, frames, frame rate, window readiness, scenes, tags, agents."""
    from etl.errors import FloraInputError
    from etl.nuplan_db import read_log, summarize  # lazy: keeps `flora --help` fast

    try:
        info = summarize(read_log(db))
    except FloraInputError as exc:
        err_console.print(f"[red]error:[/red] {escape(str(exc))}", soft_wrap=True)
        raise typer.Exit(1) from exc
    if as_json:
        typer.echo(json.dumps(info, indent=2))
        return
    ready = info["window_readiness"]
    rate = info["frame_rate_hz"]
    table = Table(title=f"nuPlan log {escape(info['file'])}", show_header=False)
    table.add_column("field", style="bold")
    table.add_column("value")
    rows = [
        ("location", info["location"]),
        ("map (map_version)", info["map_name"]),
        ("vehicle", info["vehicle_name"]),
        ("date", info["date"]),
        ("logfile", info["logfile"]),
        (
            "frames",
            f"{info['frames']} in {info['duration_s']:.1f} s, {info['segments']} gap-free "
            f"segment(s), {len(info['gaps'])} gap(s)",
        ),
        ("frame rate", "n/a" if rate is None else f"{rate:.2f} Hz (measured median)"),
        (
            "windows",
            ("[green]ready[/green]: " if ready["ok"] else "[yellow]not ready[/yellow]: ")
            + escape(ready["reason"]),
        ),
        ("scenes", str(info["scenes"])),
        ("tags", ", ".join(f"{t}: {n}" for t, n in info["tags"].items()) or "none"),
        (
            "tracks",
            ", ".join(f"{c}: {n}" for c, n in info["tracks_per_category"].items())
            + f" ({info['boxes']} boxes)",
        ),
        ("traffic lights", f"{info['traffic_light_rows']} status rows"),
        ("issues", "\n".join(escape(i) for i in info["issues"]) or "none"),
    ]
    for name, value in rows:
        table.add_row(name, value if name in ("windows", "issues") else escape(str(value)))
    console.print(table)


if __name__ == "__main__":  # pragma: no cover
    app()
