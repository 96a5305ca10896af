"""The ``hierctl`` console script.

One Typer application; each command lives in its own module under
``app/commands`` and is registered here, so this file is only the index.
"""

from __future__ import annotations

import typer

from app.commands import compare as compare_command
from app.commands import db as db_command
from app.commands import edge as edge_command
from app.commands import reproduce as reproduce_command
from app.commands import run as run_command
from app.commands import serve as serve_command
from app.commands import study as study_command
from app.commands.help import FlagCommand, FlagGroup

cli = typer.Typer(
    name="hierctl",
    help=(
        "Learning hierarchical control of energy-constrained fleets.\n\n"
        "Level 1 plans each day's routes and charging from learned time/energy "
        "bounds; Level 0 drives each vehicle with a learning MPC. "
        "See README.md and docs/ for the paper behind it."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    cls=FlagGroup,  # every command's cls too: flags help without a type (commands/help.py)
)


@cli.callback()
def _root() -> None:
    """Keep `hierctl` a command group even while it has a single command."""


cli.command(
    "edge",
    help="Drive one edge repeatedly with the Level 0 controller (the paper's Fig. 5 experiment).",
    cls=FlagCommand,
)(edge_command.edge)
cli.command(
    "run",
    help="Run the whole hierarchy day after day (the paper's Sec. VI experiment).",
    cls=FlagCommand,
)(run_command.run)
cli.command(
    "reproduce",
    help="The paper's comparison: P_E = 0.95 against 0.5 on the same world, one overlay figure.",
    cls=FlagCommand,
)(reproduce_command.reproduce)
study_cli = typer.Typer(add_completion=False, pretty_exceptions_enable=False, cls=FlagGroup)
study_cli.callback(
    invoke_without_command=True,
    help="The paper's findings as rates with 95 % intervals over many worlds, P_E values and "
    "re-plan modes (every run a Dask task; resumable). `study compare A B`: are two studies "
    "equivalent?",
)(study_command.study)
study_cli.command(
    "compare",
    help="Two studies paired by world: per metric the mean difference with a 95 % interval "
    "and a TOST equivalence verdict at its margin (exit 0 equivalent, 1 not, 2 usage).",
    cls=FlagCommand,
)(compare_command.compare)
cli.add_typer(study_cli, name="study")
cli.command(
    "serve",
    help="Start the REST service (uvicorn, OpenAPI at /docs) with its embedded run workers.",
    cls=FlagCommand,
)(serve_command.serve)
cli.add_typer(db_command.db_cli, name="db")


def main() -> None:
    """Entry point of the console script."""
    cli()


if __name__ == "__main__":
    main()
