"""Batch commands: a sweep or an optimization campaign, worked by local processes, with progress."""

from __future__ import annotations

import json
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from service.cli.common import database, err, fail, fail_fields, load_json, local_workers, out

if TYPE_CHECKING:
    from sqlalchemy.engine import Engine

__all__ = ["optimize", "sweep"]

METHODS = ("grid", "random", "lhs", "sobol")
POLL_SECONDS = 0.5
"""How often the progress bars read the catalog, s."""


def _ranges(vary: list[str]) -> dict[str, list[float]]:
    ranges: dict[str, list[float]] = {}
    for item in vary:
        try:
            name, span = item.split("=", 1)
            lo, hi = span.split(":", 1)
            ranges[name.strip()] = [float(lo), float(hi)]
        except ValueError:
            fail(f"--vary {item!r}: expected NAME=LOW:HIGH, e.g. wale_stretch=1.6:2.4")
    return ranges


def sweep(
    preset_name: Annotated[str, typer.Option("--preset", help="base design")] = "pavilion-2019-linear",
    vary: Annotated[list[str], typer.Option(help="NAME=LOW:HIGH, repeatable")] = [],  # noqa: B006
    n: Annotated[int, typer.Option(min=1)] = 100,
    method: Annotated[str, typer.Option(help="grid, random, lhs or sobol")] = "sobol",
    seed: int = 1,
    processes: Annotated[int, typer.Option(min=1, max=64, help="local worker processes")] = 2,
    top: int = 10,
    as_json: Annotated[bool, typer.Option("--json", help="print the sweep's counts, failures and best shells as JSON")]
    = False,
) -> None:
    """Queue a sweep, work it with local worker processes (progress bar), print the best shells that pass (feasible,
    or form only: the linear sketch model makes no structural verdict)."""
    from sqlalchemy.orm import Session

    from service.store.jobs import expand_sweeps, submit_sweep
    from service.store.requests import CatalogError, design_from_request
    from service.store.shells import list_shells

    ranges = _ranges(vary)
    if method not in METHODS:
        fail(f"--method {method!r}: one of {', '.join(METHODS)}")
    settings, engine = database()
    with Session(engine) as session:
        try:
            base = design_from_request(None, preset_name, None)
            sw = submit_sweep(session, base, ranges, method, n, seed, settings.max_sweep_points)
        except CatalogError as exc:
            fail_fields("sweep", exc.errors)
        session.commit()
        sweep_id, total = sw.id, sw.n
    expand_sweeps(engine, sweep_id=sweep_id)
    with local_workers(processes, max_idle=2) as procs:
        _follow_sweep(engine, sweep_id, total, lambda: all(p.poll() is not None for p in procs))
    from service.store.jobs import sweep_failures, sweep_progress

    with Session(engine) as session:
        best = list_shells(session, filters={"sweep": sweep_id, "verdict": "feasible,form only"}, sort="apex_height",
                           order="desc", limit=top, cursor=None, fields=None)["items"]
        progress = sweep_progress(session, sweep_id) or {}
        failures = sweep_failures(session, sweep_id)
    if as_json:
        sys.stdout.write(json.dumps({"sweep": progress, "failures": failures, "best": best}, default=str) + "\n")
        return
    table = Table(title=f"sweep {sweep_id}: best shells that pass, by apex height")
    cols = ["id", "verdict", "apex_height", "min_opening_height", "footprint_diameter", "petal_width", *ranges]
    for c in cols:
        table.add_column(c)
    for item in best:
        values = [item.get(c, item["params"].get(c)) for c in cols]
        table.add_row(*[f"{v:.4g}" if isinstance(v, float) else str(v) for v in values])
    out.print(table)
    out.print(f"{progress.get('done', 0)} done: {progress.get('feasible', 0)} feasible, {progress.get('form_only', 0)} "
              f"form only, {progress.get('infeasible', 0)} infeasible; {progress.get('failed', 0)} failed")
    for f in failures:
        out.print(f"  {f['count']} x {f['reason']}", highlight=False, soft_wrap=True)


def _follow_sweep(engine: Engine, sweep_id: int, total: int, workers_gone: Callable[[], bool]) -> None:
    """A progress bar until every point is done or failed; fails when the workers stop first."""
    from sqlalchemy.orm import Session

    from service.store.jobs import sweep_progress

    with Progress(TextColumn("sweep {task.fields[id]}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TextColumn("{task.fields[feasible]} feasible, {task.fields[form_only]} form only, "
                             "{task.fields[failed]} failed"), TimeRemainingColumn(), console=err) as bar:
        task = bar.add_task("sweep", total=total, id=sweep_id, feasible=0, form_only=0, failed=0)
        while True:
            with Session(engine) as session:
                p = sweep_progress(session, sweep_id) or {}
            bar.update(task, completed=p["done"] + p["failed"], feasible=p["feasible"], form_only=p["form_only"],
                       failed=p["failed"])
            if p["done"] + p["failed"] >= total:
                return
            if workers_gone():
                fail("the workers stopped before the sweep finished")
            time.sleep(POLL_SECONDS)


def optimize(
    spec_file: Annotated[Path, typer.Argument(help='campaign spec JSON: {"preset", "variables", "objective", ...}')],
    as_json: Annotated[bool, typer.Option("--json", help="print the result JSON on stdout")] = False,
    processes: Annotated[int, typer.Option(min=0, max=64, help="local worker processes besides the driver")] = 1,
) -> None:
    """Run an optimization campaign here (progress bar, final table); the same spec as the API's."""
    from sqlalchemy.orm import Session

    from service.store import campaigns
    from service.store.driving import claim_campaign
    from service.store.requests import CatalogError
    from workers.campaign import DriveOutcome, drive
    from workers.loop import owner_id

    body = load_json(spec_file)
    if not isinstance(body, dict):
        fail(f"{spec_file}: a campaign spec is a JSON object")
    settings, engine = database()
    with Session(engine) as session:
        try:
            row = campaigns.submit_campaign(session, body, settings.max_campaign_budget)
        except CatalogError as exc:
            fail_fields("campaign", exc.errors)
        session.commit()
        cid, budget = row.id, int(row.spec["budget"])
    owner = owner_id()
    if claim_campaign(engine, owner, settings.lease_seconds, cid) is None:
        fail(f"campaign {cid} is driven elsewhere")
    # the workers stay for the whole campaign: between its batches they wait while the search chooses the next
    # points (seconds for RBFOpt), and workers that left after 3 idle seconds left the driver evaluating alone
    with local_workers(processes, max_idle=None, quiet=True), \
            Progress(TextColumn(f"campaign {cid}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                     TextColumn("best {task.fields[best]}"), TimeElapsedColumn(), console=err,
                     disable=as_json) as bar:
        task = bar.add_task("campaign", total=budget, best="-")
        done = threading.Event()
        watcher = threading.Thread(target=_watch_campaign, args=(engine, cid, bar, task, done), daemon=True)
        watcher.start()
        final = drive(engine, cid, owner, settings)
        done.set()
        watcher.join()
    with Session(engine) as session:
        st = campaigns.campaign_status(session, cid) or {}
    _report_campaign(cid, final, st, as_json)
    if final != DriveOutcome.DONE:
        raise typer.Exit(1)


def _watch_campaign(engine: Engine, cid: int, bar: Progress, task: TaskID, done: threading.Event) -> None:
    from sqlalchemy.orm import Session

    from service.store.campaigns import campaign_status

    while not done.wait(0.3):
        with Session(engine) as s:
            st = campaign_status(s, cid, with_history=False) or {}
        shown = st.get("best_objective")
        bar.update(task, completed=st.get("evaluations", 0),
                   best="-" if shown is None else f"{shown['label']} {shown['value']:.4g}")


def _report_campaign(cid: int, final: str, st: dict[str, Any], as_json: bool) -> None:
    best = st.get("best") or {}
    payload: dict[str, Any] = {
        "id": cid, "status": final, "evaluations": st.get("evaluations"), "best_value": st.get("best_value"),
        "best_objective": st.get("best_objective"), "best_design": best.get("design"), "best_point": best.get("point"),
        "best_metrics": best.get("metrics"), "history": st.get("history"), "message": st.get("message")}
    if as_json:
        sys.stdout.write(json.dumps(payload) + "\n")
        return
    table = Table(title=f"campaign {cid}: {final}, {payload['evaluations']} evaluations", show_header=False)
    shown = st.get("best_objective")
    if shown:
        table.add_row(f"best {shown['label']}", f"{shown['value']:.6g}")
    table.add_row("best value (searched: minimized, with penalties)",
                  f"{payload['best_value']:.6g}" if payload["best_value"] is not None else "-")
    for k, v in (payload["best_point"] or {}).items():
        table.add_row(k, f"{v:.6g}" if isinstance(v, float) else str(v))
    metrics = payload["best_metrics"] or {}
    for k in ("verdict", "apex_height", "min_opening_height", "footprint_diameter", "petal_width",
              "pocket_intersections", "max_pockets_per_course", "fabricable"):
        if k in metrics:
            v = metrics[k]
            table.add_row(k, f"{v:.4g}" if isinstance(v, float) else str(v))
    table.add_row("message", str(payload["message"]))
    out.print(table)
