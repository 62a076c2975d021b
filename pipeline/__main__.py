"""``python -m pipeline`` is the ``flora`` CLI."""

from pipeline.cli import app

app(prog_name="flora")
