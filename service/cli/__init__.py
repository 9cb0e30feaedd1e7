"""The ``knitshell`` command line: the same store and core functions the API calls.

``design`` (one design: formfind, params, preset, preview, export), ``batch`` (sweep,
optimize), ``processes`` (serve, worker, driver, run), ``admin`` (db, apikey); ``common`` holds
what they share (the design-from-FILE-or-preset helper, the database set-up, local workers).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Annotated

import typer

from service.cli import admin, batch, design, fitting, processes

__all__ = ["app", "main"]

app = typer.Typer(
    name="knitshell",
    help="Design, form-find and fabricate knit membrane tensegrity shells.",
    no_args_is_help=True,
    add_completion=False,
)


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        from core.versions import DESIGN_VERSION, SOLVER_VERSION

        typer.echo(f"knitshell {version('knitshell')} (solver {SOLVER_VERSION}, design {DESIGN_VERSION})")
        raise typer.Exit()


@app.callback()
def _root(show_version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                                     help="print the version and exit")] = False) -> None:
    """Design, form-find and fabricate knit membrane tensegrity shells."""


def _plain(command: Callable[..., None]) -> Callable[..., None]:
    """``command`` with its help text in plain words: the docstrings' reStructuredText literals (double
    backticks) shown as quotes."""
    if command.__doc__:
        command.__doc__ = re.sub(r"``([^`]+)``", r"'\1'", command.__doc__)
    return command


for _command in (design.formfind, design.params, design.preset, design.presets, design.preview, design.export,
                 design.knitcheck,
                 processes.serve, processes.worker, processes.run, batch.sweep, processes.driver, batch.optimize,
                 processes.warm, fitting.fit, fitting.calibrate):
    app.command()(_plain(_command))

db_app = typer.Typer(help="Database migrations.", no_args_is_help=True)
db_app.command("upgrade")(_plain(admin.db_upgrade))
db_app.command("downgrade")(_plain(admin.db_downgrade))
apikey_app = typer.Typer(help="API keys.", no_args_is_help=True)
apikey_app.command("create")(_plain(admin.apikey_create))
apikey_app.command("list")(_plain(admin.apikey_list))
apikey_app.command("revoke")(_plain(admin.apikey_revoke))
app.add_typer(db_app, name="db")
app.add_typer(apikey_app, name="apikey")


def main() -> None:  # pragma: no cover
    app()
