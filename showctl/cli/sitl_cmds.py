"""``showctl sitl``: a thin wrapper around the ``sitl`` emulator's own command line."""

from __future__ import annotations

import typer

from showctl.cli._app import app, guarded
from showctl.errors import LinkError, UsageError


@app.command(
    "sitl",
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True,
                      "help_option_names": []},
    add_help_option=False,
)
@guarded
def sitl_command(ctx: typer.Context) -> None:
    """Run the MAVLink emulator (same flags as ``python -m sitl``; ``showctl sitl --help``)."""
    from sitl.__main__ import CliError, build_parser, config_from_args, run

    args = list(ctx.args)
    parser = build_parser()
    if "-h" in args or "--help" in args:
        typer.echo(parser.format_help().replace("python -m sitl", "showctl sitl"))
        raise typer.Exit(0)
    try:
        ns = parser.parse_args(args)
        cfg = config_from_args(ns)
    except CliError as exc:
        raise UsageError(f"sitl: {exc}") from None
    try:
        code = run(cfg, ns.duration, ns.quiet)
    except OSError as exc:
        raise LinkError(f"sitl: {exc.strerror or exc}") from None
    if code:
        raise typer.Exit(code)
