"""The ``knitshell`` command line: the same store and core functions the API calls.

``design`` (one design: formfind, params, preset, preview, export), ``batch`` (sweep,
optimize), ``processes`` (serve, worker, driver, run), ``admin`` (db, apikey); ``common`` holds
what they share (the design-from-FILE-or-preset helper, the database set-up, local workers).
"""

from __future__ import annotations

import typer

from service.cli import admin, batch, design, processes

__all__ = ["app", "main"]

app = typer.Typer(
    name="knitshell",
    help="Design, form-find and fabricate knit membrane tensegrity shells.",
    no_args_is_help=True,
    add_completion=False,
)


@app.callback()
def _root() -> None:
    """Design, form-find and fabricate knit membrane tensegrity shells."""


for _command in (design.formfind, design.params, design.preset, design.preview, design.export,
                 processes.serve, processes.worker, processes.run, batch.sweep, processes.driver, batch.optimize,
                 processes.warm):
    app.command()(_command)

db_app = typer.Typer(help="Database migrations.", no_args_is_help=True)
db_app.command("upgrade")(admin.db_upgrade)
db_app.command("downgrade")(admin.db_downgrade)
apikey_app = typer.Typer(help="API keys.", no_args_is_help=True)
apikey_app.command("create")(admin.apikey_create)
apikey_app.command("list")(admin.apikey_list)
apikey_app.command("revoke")(admin.apikey_revoke)
app.add_typer(db_app, name="db")
app.add_typer(apikey_app, name="apikey")


def main() -> None:  # pragma: no cover
    app()
