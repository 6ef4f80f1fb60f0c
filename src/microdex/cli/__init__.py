"""The `microdex` command line: every Typer command, thin over the library, and the one
error → exit-code mapping (`microdex.cli.errors`): 2 bad input, 1 station fault,
128 + N signal N. No module outside this package imports Typer."""

from microdex.cli.app import app

__all__ = ["app"]
