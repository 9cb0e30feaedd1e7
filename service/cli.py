"""The ``knitshell`` command line: the same functions the API calls."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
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


def _design_from(data: object) -> object:
    """A design from ``{"design": {...}}``, ``{"preset": NAME, "overrides": {...}}`` or a bare design."""
    from pydantic import ValidationError

    from core.design import Design
    from core.presets import PRESETS

    if isinstance(data, dict) and "preset" in data:
        name = data["preset"]
        if name not in PRESETS:
            _fail(f"preset: unknown preset {name!r}; presets: {', '.join(sorted(PRESETS))}")
        data = {**PRESETS[name], **data.get("overrides", {})}
    elif isinstance(data, dict) and "design" in data:
        data = data["design"]
    try:
        return Design.model_validate(data)
    except ValidationError as exc:
        lines = [f"{'.'.join(str(p) for p in e['loc']) or 'design'}: {e['msg']}" for e in exc.errors()]
        _fail("invalid design\n  " + "\n  ".join(lines))
    raise AssertionError  # unreachable


@app.command()
def formfind(
    file: Annotated[Path | None, typer.Argument(
        help="problem JSON: {\"network\": ..., \"solver\": ...}, or a design / {\"design\": ...}")] = None,
    preset_name: Annotated[str | None, typer.Option("--preset", help="a named design")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the result JSON on stdout")] = False,
    out_file: Annotated[Path | None, typer.Option("--out", help="write the result (or the form) JSON here")] = None,
) -> None:
    """Form-find a network of struts and cables, or a shell design, to static equilibrium."""
    if (file is None) == (preset_name is None):
        _fail("give a FILE or --preset NAME (one of them)")
    data = {"preset": preset_name} if preset_name else _load_json(file)  # type: ignore[arg-type]
    if isinstance(data, dict) and "network" in data:
        _formfind_network(data, as_json, out_file)
        return
    from core.evaluate import evaluate

    ev = evaluate(_design_from(data))  # type: ignore[arg-type]
    payload = {"feasible": ev.feasible, "reasons": ev.reasons, "metrics": ev.metrics}
    if out_file is not None:
        out_file.write_text(json.dumps(ev.form_json()))
    if as_json:
        sys.stdout.write(json.dumps(payload) + "\n")
    else:
        table = Table(title="shell metrics (SI units)", show_header=False)
        for key, value in ev.metrics.items():
            if isinstance(value, float):
                value = f"{value:.4g}"
            elif isinstance(value, list):
                value = ", ".join(f"{v:.3f}" for v in value)
            table.add_row(key, str(value))
        out.print(table)
        verdict = "[green]feasible[/]" if ev.feasible else "[red]not feasible[/]: " + "; ".join(ev.reasons)
        out.print(verdict)


def _formfind_network(data: dict, as_json: bool, out_file: Path | None) -> None:
    from core.problem import InputError, parse_problem, solve_problem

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


@app.command()
def params(schema: Annotated[bool, typer.Option("--schema", help="print the JSON schema")] = False) -> None:
    """The design parameters: names, units, bounds (``--schema`` for the JSON schema)."""
    from core.design import Design

    if schema:
        sys.stdout.write(json.dumps(Design.model_json_schema(), indent=1) + "\n")
        return
    table = Table(title="design parameters")
    for col in ("name", "default", "bounds", "description"):
        table.add_column(col)
    for name, f in Design.model_fields.items():
        bounds = " ".join(f"{type(m).__name__.lower()} {next(iter(vars(m).values()))}" for m in f.metadata)
        table.add_row(name, str(f.get_default(call_default_factory=True)), bounds, f.description or "")
    out.print(table)


@app.command()
def preset(name: Annotated[str, typer.Argument(help="preset name")]) -> None:
    """Print a complete named design as JSON."""
    from core.presets import PRESETS
    from core.presets import preset as get

    if name not in PRESETS:
        _fail(f"unknown preset {name!r}; presets: {', '.join(sorted(PRESETS))}")
    sys.stdout.write(get(name).model_dump_json(indent=1) + "\n")


@app.command()
def preview(
    file: Annotated[Path | None, typer.Argument(help="design JSON")] = None,
    preset_name: Annotated[str | None, typer.Option("--preset", help="a named design")] = None,
    out_file: Annotated[Path, typer.Option("--out", help="PNG to write")] = Path("shell.png"),
) -> None:
    """Picture of the form-found shell (perspective, plan) and its flat pattern."""
    if (file is None) == (preset_name is None):
        _fail("give a FILE or --preset NAME (one of them)")
    from core.evaluate import evaluate
    from core.preview import preview_png

    data = {"preset": preset_name} if preset_name else _load_json(file)  # type: ignore[arg-type]
    ev = evaluate(_design_from(data))  # type: ignore[arg-type]
    assert ev.cable_net is not None and ev.result is not None
    m = ev.metrics
    title = (f"{preset_name or file}: apex {m['apex_height']:.2f} m, footprint {m['footprint_diameter']:.2f} m, "
             f"openings >= {m['min_opening_height']:.2f} m, {'feasible' if ev.feasible else 'not feasible'}")
    out_file.write_bytes(preview_png(ev.pattern, ev.cable_net, ev.result, title))
    out.print(f"wrote {out_file}")


@app.command()
def export(
    file: Annotated[Path | None, typer.Argument(help="design JSON")] = None,
    preset_name: Annotated[str | None, typer.Option("--preset", help="a named design")] = None,
    shell: Annotated[int | None, typer.Option("--shell", help="a catalog shell id (KNITSHELL_DATABASE_URL)")] = None,
    out_dir: Annotated[Path, typer.Option("--out", help="directory to write")] = Path("export"),
    formats: Annotated[str, typer.Option("--format", help="comma-separated: all, zip, knitout, stitchmap, "
                                         "manifest, assembly, obj, glb, 3dm, dat (all = every format "
                                         "but dat, which takes about a minute a small section)")] = "all",
    section: Annotated[list[str], typer.Option(help="only these sections (repeatable)")] = [],  # noqa: B006
    validate: Annotated[bool | None, typer.Option(
        "--validate/--no-validate",
        help="run the knitout on knitout-interpreter (default: when the programs are small enough)")] = None,
) -> None:
    """Knit files, manifest, assembly documents and geometry of a shell, into a directory."""
    from core.export import FORMATS
    from core.knit import KnitPlanError
    from service.exporting import ALL_FORMATS, export_shell, zip_bundle

    if sum(x is not None for x in (file, preset_name, shell)) != 1:
        _fail("give a FILE, --preset NAME or --shell ID (one of them)")
    wanted = {f.strip() for f in formats.split(",") if f.strip()}
    as_zip = "zip" in wanted
    wanted.discard("zip")
    if not wanted or "all" in wanted:
        wanted = (wanted - {"all"}) | set(FORMATS)
    bad = wanted - set(ALL_FORMATS)
    if bad:
        _fail(f"--format: unknown {', '.join(sorted(bad))}; formats: all, zip, {', '.join(ALL_FORMATS)}")
    if shell is not None:
        design, name = _design_of_shell(shell), f"shell-{shell}"
    else:
        data = {"preset": preset_name} if preset_name else _load_json(file)  # type: ignore[arg-type]
        design, name = _design_from(data), preset_name or Path(str(file)).stem
    with err.status(f"exporting {name} (knit plan, knitout, files; the interpreter check can take minutes)"):
        try:
            result = export_shell(design, wanted, sections=set(section) or None, validate=validate,  # type: ignore[arg-type]
                                  name=name)
        except (KnitPlanError, ValueError) as exc:
            _fail(f"cannot export {name}: {exc}")
    out_dir.mkdir(parents=True, exist_ok=True)
    if as_zip:
        (out_dir / f"{name}.zip").write_bytes(zip_bundle(result.files))
    else:
        for fname, blob in result.files.items():
            (out_dir / fname).write_bytes(blob)
    m = result.manifest
    if m:
        table = Table(title=f"{name}: knit sections")
        for col in ("section", "needles", "courses", "pockets", "passes", "machine time h", "check"):
            table.add_column(col)
        checks = m["validation"].get("programs", {})
        for s in m["sections"]:
            est = m["estimates"]["sections"][s["name"]]
            chk = checks.get(s["files"]["knitout"])
            verdict = "-" if chk is None else ("ok" if chk["ok"] else "FAILED") + (
                f" ({chk['warnings']['count']} warnings)" if chk and chk.get("warnings") else "")
            table.add_row(s["name"], str(s["needles"]), str(s["courses"]), str(s["pockets"]),
                          str(est["carriage_passes"]), f"{est['machine_time_h']:.1f}", verdict)
        out.print(table)
        tot = m["estimates"]["total"]
        basis = {"knitout": "", "model": ", passes by the simple model",
                 "mixed": ", passes by the simple model where no program was generated"}[tot["carriage_passes_source"]]
        out.print(f"{len(m['pockets'])} pockets, {tot['stitches']:,} stitches, {tot['machine_time_h']:.1f} h "
                  f"machine time (calibrated on the paper's ~30 h{basis}), yarn "
                  f"{tot['yarn_g']['body'] / 1e3:.2f} kg body + {tot['yarn_g']['pocket'] / 1e3:.2f} kg pocket; "
                  f"knitout check: {m['validation']['status']}")
    for sec, d in m.get("dat", {}).get("sections", {}).items():
        out.print(f"DAT {sec}: {d['status']}" + (f" ({d['reason']})" if "reason" in d else ""))
    out.print(f"wrote {len(result.files)} files to {out_dir}" + (" (zip)" if as_zip else ""))
    if m and m["validation"]["status"] == "failed":
        raise typer.Exit(1)


def _design_of_shell(shell_id: int) -> object:
    from sqlalchemy.orm import Session

    from service import catalog
    from service.db import make_engine
    from service.settings import get_settings

    with Session(make_engine(get_settings().database_url)) as session:
        found = catalog.get_shell(session, shell_id)
    if found is None or found["design"] is None:
        _fail(f"--shell: no shell {shell_id} in the catalog")
    return _design_from({"design": found["design"]})  # type: ignore[index]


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




db_app = typer.Typer(help="Database migrations.", no_args_is_help=True)
apikey_app = typer.Typer(help="API keys.", no_args_is_help=True)
app.add_typer(db_app, name="db")
app.add_typer(apikey_app, name="apikey")


@db_app.command("upgrade")
def db_upgrade(revision: Annotated[str, typer.Argument()] = "head") -> None:
    """Apply migrations to KNITSHELL_DATABASE_URL."""
    from service.migrate import upgrade
    from service.settings import get_settings

    upgrade(get_settings().database_url, revision)
    out.print(f"database at {revision}")


@db_app.command("downgrade")
def db_downgrade(revision: Annotated[str, typer.Argument()]) -> None:
    """Revert migrations down to REVISION (``base`` for an empty database)."""
    from service.migrate import downgrade
    from service.settings import get_settings

    downgrade(get_settings().database_url, revision)
    out.print(f"database at {revision}")


@apikey_app.command("create")
def apikey_create(name: Annotated[str, typer.Argument()]) -> None:
    """Create an API key; it is printed once and stored hashed."""
    from sqlalchemy.orm import Session

    from service.auth import create_key
    from service.db import make_engine
    from service.settings import get_settings

    engine = make_engine(get_settings().database_url)
    with Session(engine) as session:
        token = create_key(session, name)
        session.commit()
    sys.stdout.write(token + "\n")


@app.command()
def serve(host: str = "127.0.0.1", port: int = 8000) -> None:
    """Run the HTTP API (uvicorn)."""
    import uvicorn

    from service.api.main import create_app

    uvicorn.run(create_app(), host=host, port=port, log_level="info")


def _stop_before_start() -> threading.Event:
    """SIGTERM or SIGINT during the imports and migrations of a start-up is a clean stop (exit 0),
    not a death by signal: the loop's own handlers take over once it runs."""
    import signal

    early = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: early.set())
    return early


@app.command()
def worker(processes: Annotated[int, typer.Option(min=1, max=64)] = 1,
           max_idle: Annotated[float | None, typer.Option(help="exit after this many idle seconds")] = None) -> None:
    """Run worker processes against KNITSHELL_DATABASE_URL."""
    import os

    # one process per core does the parallelism: BLAS threads inside each would oversubscribe
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    early = _stop_before_start()
    from service.settings import get_settings
    from workers.loop import run_worker, run_workers

    if early.is_set():
        return  # stopped while starting: nothing claimed
    if processes == 1:
        run_worker(get_settings(), max_idle_seconds=max_idle)
    else:
        run_workers(get_settings(), processes)


@app.command()
def run(host: str = "127.0.0.1", port: int = 8000, workers: int = 2, demo: int = 300) -> None:
    """The main job: migrate, start the API, workers and a campaign driver, queue a demo sweep on first start."""
    import signal
    import time

    from sqlalchemy import func, select
    from sqlalchemy.orm import Session

    from service import catalog
    from service.auth import create_key
    from service.db import make_engine
    from service.migrate import upgrade
    from service.models import Sweep
    from service.settings import get_settings

    settings = get_settings()
    upgrade(settings.database_url)
    engine = make_engine(settings.database_url)
    with Session(engine) as session:
        key = create_key(session, "make-run")
        if demo and not session.scalar(select(func.count()).select_from(Sweep)):
            base = catalog.design_from_request(None, "pavilion-2019", None)
            vary = {"wale_stretch": [1.9, 2.3], "footprint_contraction": [0.5, 0.7]}
            sweep = catalog.submit_sweep(session, base, vary, "sobol", demo, 1, settings.max_sweep_points)
            out.print(f"queued demo sweep {sweep.id} ({sweep.n} designs around pavilion-2019)")
        session.commit()
    exe = [sys.executable, "-m", "service.cli"]
    procs = [subprocess.Popen([*exe, "serve", "--host", host, "--port", str(port)]),
             subprocess.Popen([*exe, "worker", "--processes", str(workers)]),
             subprocess.Popen([*exe, "driver"])]
    out.print(f"API http://{host}:{port}/docs  catalog http://{host}:{port}/api/v1/shells  "
              f"health http://{host}:{port}/health\nAPI key (shown once): {key}\nCtrl-C stops everything.")
    stopping = False

    def stop(*_: object) -> None:
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    while not stopping and all(p.poll() is None for p in procs):
        time.sleep(0.5)
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        p.wait(timeout=60)


@app.command()
def sweep(
    preset_name: Annotated[str, typer.Option("--preset", help="base design")] = "pavilion-2019",
    vary: Annotated[list[str], typer.Option(help="NAME=LOW:HIGH, repeatable")] = [],  # noqa: B006
    n: Annotated[int, typer.Option(min=1)] = 100,
    method: Annotated[str, typer.Option(help="grid, random, lhs or sobol")] = "sobol",
    seed: int = 1,
    processes: Annotated[int, typer.Option(min=1, max=64, help="local worker processes")] = 2,
    top: int = 10,
) -> None:
    """Queue a sweep, work it with local worker processes (progress bar), print the best feasible shells."""
    import time

    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
    from sqlalchemy.orm import Session

    from service import catalog
    from service.db import make_engine
    from service.migrate import upgrade
    from service.settings import get_settings

    ranges: dict[str, list[float]] = {}
    for item in vary:
        try:
            name, span = item.split("=", 1)
            lo, hi = span.split(":", 1)
            ranges[name.strip()] = [float(lo), float(hi)]
        except ValueError:
            _fail(f"--vary {item!r}: expected NAME=LOW:HIGH, e.g. wale_stretch=1.6:2.4")
    if method not in ("grid", "random", "lhs", "sobol"):
        _fail(f"--method {method!r}: one of grid, random, lhs, sobol")
    settings = get_settings()
    upgrade(settings.database_url)
    engine = make_engine(settings.database_url)
    with Session(engine) as session:
        try:
            base = catalog.design_from_request(None, preset_name, None)
            sw = catalog.submit_sweep(session, base, ranges, method, n, seed, settings.max_sweep_points)
        except catalog.CatalogError as exc:
            _fail("invalid sweep\n  " + "\n  ".join(f"{loc}: {msg}" for loc, msg in exc.errors))
        session.commit()
        sweep_id, total = sw.id, sw.n
    with _local_workers(processes, max_idle=2) as procs:
        with Progress(TextColumn("sweep {task.fields[id]}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                      TextColumn("{task.fields[feasible]} feasible"), TimeRemainingColumn(), console=err) as bar:
            task = bar.add_task("sweep", total=total, id=sweep_id, feasible=0)
            while True:
                with Session(engine) as session:
                    p = catalog.sweep_progress(session, sweep_id) or {}
                bar.update(task, completed=p["done"] + p["failed"], feasible=p["feasible"])
                if p["done"] + p["failed"] >= total:
                    break
                if all(proc.poll() is not None for proc in procs):
                    _fail("the workers stopped before the sweep finished")
                time.sleep(0.5)
    with Session(engine) as session:
        best = catalog.list_shells(session, filters={"sweep": sweep_id, "feasible": "true"}, sort="apex_height",
                                   order="desc", limit=top, cursor=None, fields=None)["items"]
    table = Table(title=f"sweep {sweep_id}: best feasible shells by apex height")
    cols = ["id", "apex_height", "min_opening_height", "footprint_diameter", "petal_width", *ranges]
    for c in cols:
        table.add_column(c)
    for item in best:
        values = [item.get(c, item["params"].get(c)) for c in cols]
        table.add_row(*[f"{v:.4g}" if isinstance(v, float) else str(v) for v in values])
    out.print(table)


@app.command()
def driver(max_idle: Annotated[float | None, typer.Option(help="exit after this many idle seconds")] = None) -> None:
    """Run a campaign driver (a worker role): claims campaigns, asks RBFOpt for points, queues them."""
    early = _stop_before_start()
    from service.migrate import upgrade
    from service.settings import get_settings
    from workers.campaign import run_drivers

    settings = get_settings()
    upgrade(settings.database_url)
    if early.is_set():
        return  # stopped while starting: nothing claimed
    run_drivers(settings, max_idle_seconds=max_idle)


@app.command()
def optimize(
    spec_file: Annotated[Path, typer.Argument(help='campaign spec JSON: {"preset", "variables", "objective", ...}')],
    as_json: Annotated[bool, typer.Option("--json", help="print the result JSON on stdout")] = False,
    processes: Annotated[int, typer.Option(min=0, max=64, help="local worker processes besides the driver")] = 1,
) -> None:
    """Run an optimization campaign here (progress bar, final table); the same spec as the API's."""
    import threading

    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from sqlalchemy.orm import Session

    from service import campaigns
    from service.catalog import CatalogError
    from service.db import make_engine
    from service.migrate import upgrade
    from service.settings import get_settings
    from workers.campaign import claim_campaign, drive
    from workers.loop import owner_id

    body = _load_json(spec_file)
    if not isinstance(body, dict):
        _fail(f"{spec_file}: a campaign spec is a JSON object")
    settings = get_settings()
    upgrade(settings.database_url)
    engine = make_engine(settings.database_url)
    with Session(engine) as session:
        try:
            row = campaigns.submit_campaign(session, body, settings.max_campaign_budget)  # type: ignore[arg-type]
        except CatalogError as exc:
            _fail("invalid campaign\n  " + "\n  ".join(f"{loc}: {msg}" for loc, msg in exc.errors))
        session.commit()
        cid, budget = row.id, int(row.spec["budget"])
    owner = owner_id()
    if claim_campaign(engine, owner, settings.lease_seconds, cid) is None:
        _fail(f"campaign {cid} is driven elsewhere")
    done = threading.Event()

    def watch(bar: Progress, task: object) -> None:
        while not done.wait(0.3):
            with Session(engine) as s:
                st = campaigns.campaign_status(s, cid, with_history=False) or {}
            best = st.get("best_value")
            bar.update(task, completed=st.get("evaluations", 0),  # type: ignore[arg-type]
                       best="-" if best is None else f"{best:.4g}")

    with _local_workers(processes, max_idle=3, quiet=True), \
            Progress(TextColumn(f"campaign {cid}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                     TextColumn("best {task.fields[best]}"), TimeElapsedColumn(), console=err,
                     disable=as_json) as bar:
            task = bar.add_task("campaign", total=budget, best="-")
            watcher = threading.Thread(target=watch, args=(bar, task), daemon=True)
            watcher.start()
            final = drive(engine, cid, owner, settings)
            done.set()
            watcher.join()
    with Session(engine) as session:
        st = campaigns.campaign_status(session, cid) or {}
    best = st.get("best") or {}
    payload = {"id": cid, "status": final, "evaluations": st.get("evaluations"), "best_value": st.get("best_value"),
               "best_design": best.get("design"), "best_point": best.get("point"),
               "best_metrics": best.get("metrics"), "history": st.get("history"), "message": st.get("message")}
    if as_json:
        sys.stdout.write(json.dumps(payload) + "\n")
    else:
        table = Table(title=f"campaign {cid}: {final}, {payload['evaluations']} evaluations", show_header=False)
        table.add_row("best value", f"{payload['best_value']:.6g}" if payload["best_value"] is not None else "-")
        for k, v in (payload["best_point"] or {}).items():
            table.add_row(k, f"{v:.6g}" if isinstance(v, float) else str(v))
        metrics = payload["best_metrics"] or {}
        for k in ("feasible", "apex_height", "min_opening_height", "footprint_diameter", "petal_width",
                  "pocket_intersections", "max_pockets_per_course", "fabricable"):
            if k in metrics:
                v = metrics[k]
                table.add_row(k, f"{v:.4g}" if isinstance(v, float) else str(v))
        table.add_row("message", str(payload["message"]))
        out.print(table)
    if final not in ("done",):
        raise typer.Exit(1)


@contextmanager
def _local_workers(n: int, *, max_idle: float, quiet: bool = False) -> Iterator[list[subprocess.Popen]]:
    """``n`` worker processes on this machine for the duration of a command, then stopped."""
    out = subprocess.DEVNULL if quiet else None
    procs = [subprocess.Popen([sys.executable, "-m", "service.cli", "worker", "--max-idle", str(max_idle)], stdout=out)
             for _ in range(n)]
    try:
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            p.wait(timeout=60)


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
