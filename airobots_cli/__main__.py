"""`python -m airobots_cli` runs the `airobots` command."""

from airobots_cli.main import cli

cli()
