"""The `flora` command line, the top layer but benchmarks (docs/architecture.md §7).

    cli       every `flora` command (typer); only the CLI prints
    __main__  `python -m pipeline`, which dvc.yaml's stages run
"""
