"""The ``knitshell`` command line: the same functions the API calls."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(
    name="knitshell",
    help="Design, form-find and fabricate knit membrane tensegrity shells.",
    no_args_is_help=True,
    add_completion=False,
)
err = Console(stderr=True)


@app.callback()
def _root() -> None:
    """Design, form-find and fabricate knit membrane tensegrity shells."""

out = Console()


def _fail(message: str, code: int = 2) -> None:
    err.print(f"[bold red]error:[/] {message}", highlight=False)
    raise typer.Exit(code)


def _load_json(path: Path) -> object:
    try:
        text = path.read_text()
    except OSError as exc:
        _fail(f"cannot read {path}: {exc.strerror}")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        _fail(f"{path} is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}")
    raise AssertionError  # unreachable


@app.command()
def formfind(
    file: Annotated[Path, typer.Argument(help="problem JSON: {\"network\": {...}, \"solver\": {...}}")],
    as_json: Annotated[bool, typer.Option("--json", help="print the result JSON on stdout")] = False,
    out_file: Annotated[Path | None, typer.Option("--out", help="write the result JSON here")] = None,
) -> None:
    """Form-find a network of struts and cables to static equilibrium."""
    from core.problem import InputError, parse_problem, solve_problem

    data = _load_json(file)
    try:
        result = solve_problem(parse_problem(data))
    except InputError as exc:
        _fail("invalid input\n  " + "\n  ".join(exc.problems))
    payload = result.to_dict()
    if out_file is not None:
        out_file.write_text(json.dumps(payload))
    if as_json:
        sys.stdout.write(json.dumps(payload) + "\n")
    else:
        _print_summary(payload)
    if result.status.value == "invalid_input":
        raise typer.Exit(2)


def _print_summary(payload: dict) -> None:
    table = Table(title="form-finding", show_header=False)
    for key in ("status", "message", "iterations", "newton_iterations", "residual_abs",
                "residual_rel", "solve_ms", "stable", "min_stiffness_eigenvalue"):
        value = payload[key]
        if isinstance(value, float):
            value = f"{value:.6g}"
        table.add_row(key, str(value))
    forces = [m["force"] for m in payload["members"]]
    table.add_row("members", f"{len(forces)} (force {min(forces):.4g} .. {max(forces):.4g} N)")
    table.add_row("nodes", str(len(payload["nodes"])))
    out.print(table)


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
