"""The `microdex` command line: every Typer command, thin over the library, and the one
error → exit-code mapping (`microdex.cli.errors`): 2 bad input, 1 station fault,
128 + N signal N. No module outside this package imports Typer."""

import gc

from microdex.cli.app import app

__all__ = ["app", "main"]


def main() -> None:
    """The `microdex` script (and `python -m microdex`): the command group, run once in this
    process, which then exits. The objects still alive are frozen first (`gc.freeze`): the
    interpreter's teardown then skips collecting them, and the OS takes their memory back
    with the process (after a campaign, 1500 modules loaded, the teardown took 0.4-0.5 s;
    0.06 s frozen). The exit handlers run as before (`atexit`, multiprocessing's)."""
    try:
        app(prog_name="microdex")
    finally:
        gc.freeze()
