"""`python -m microdex`: the command line, as the `microdex` script."""

from microdex.cli import main

main()
