"""The `microdex` command group: its global options and every command, registered here.

Each command's module imports only Typer and what it needs on its first call, so that
`microdex --help` starts fast (tests/test_startup.py).
"""

from __future__ import annotations

import typer

from microdex.cli.calibrate import calibrate
from microdex.cli.campaign import campaign
from microdex.cli.core import demo, design_command, examples_command, plan_command, simulate_command
from microdex.cli.emulate import emulate
from microdex.cli.errors import guarded, interruptible, one_line_errors
from microdex.cli.help import PlainHelpGroup
from microdex.cli.run import run
from microdex.cli.serve import serve
from microdex.cli.station import station_app

app = typer.Typer(no_args_is_help=True, add_completion=False, cls=PlainHelpGroup,
                  rich_markup_mode=None,
                  help="Dexterous in-hand micro-manipulation with compliant fingers.")

_BUDGET = typer.Option([], "--budget", metavar="NAME=VALUE",
                       help="Raise (or lower) a work budget for this command: samples, "
                            "regrasps, vertices, duration (s), depth or trials; see "
                            "docs/limits.md.")


def _print_version(value: bool) -> None:
    if value:
        from microdex import __version__

        typer.echo(f"microdex {__version__}")
        raise typer.Exit()


_VERSION = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                        help="Print the version and exit.")


@app.callback()
def main(ctx: typer.Context, budget: list[str] = _BUDGET, version: bool = _VERSION) -> None:
    """Dexterous in-hand micro-manipulation with compliant fingers."""
    from microdex.budgets import parse_budgets, using

    with one_line_errors():
        budgets = parse_budgets(budget)
    ctx.with_resource(using(budgets))


@app.command()
@guarded
def version() -> None:
    """Print the version."""
    from microdex import __version__

    typer.echo(__version__)


app.command("design")(guarded(interruptible(design_command)))
app.command("plan")(guarded(interruptible(plan_command)))
app.command("simulate")(guarded(interruptible(simulate_command)))
app.command("demo")(guarded(interruptible(demo)))
app.command("examples")(guarded(interruptible(examples_command)))
app.command("campaign")(campaign)
app.command("calibrate")(calibrate)
app.command("run")(guarded(run))
app.command("emulate")(guarded(emulate))
app.command("serve")(guarded(serve))
app.add_typer(station_app, name="station", cls=PlainHelpGroup)
