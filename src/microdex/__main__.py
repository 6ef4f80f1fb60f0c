"""`python -m microdex`: the command line, as the `microdex` script."""

from microdex.cli import app

app(prog_name="microdex")
