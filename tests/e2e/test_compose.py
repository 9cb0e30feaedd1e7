"""docker-compose.yml without a container engine (none runs on this machine kind).

The file is checked against the Compose Specification (the ``compose-spec`` bindings, after
PyYAML resolves the ``<<`` merge keys Compose itself resolves), and then every service's
``knitshell`` command line, exactly as the file writes it, runs as a process against a real
PostgreSQL database that has the file's role, password and database URL (only the host ``db``
becomes this machine's server, the database name a fresh one, and the API's port a free one):
the migration finishes, the API answers, three workers (``--scale worker=3``) and the driver
compute a sweep and a campaign, and each stops cleanly on the file's stop signal.
"""

from __future__ import annotations

import json
import shlex
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import httpx
import psycopg
import pytest
import yaml
from sqlalchemy import create_engine
from sqlalchemy.orm import Session

from service.store.auth import create_key
from tests.support.pg import PG_ADMIN
from tests.support.processes import ROOT, free_port, wait_sweep

COMPOSE = ROOT / "docker-compose.yml"
KNITSHELL_SERVICES = ("migrate", "api", "worker", "driver")


def _spec() -> dict:
    import compose_spec

    raw = yaml.safe_load(COMPOSE.read_text())
    return compose_spec.PyCompose.from_json(json.dumps(raw)).to_dict()  # raises on a spec violation


def _knitshell_argv(service: dict) -> list[str]:
    """The knitshell invocation of a service's ``sh -c "pip install ... && knitshell ..."``."""
    command = service["command"]
    assert command[:2] == ["sh", "-c"], command
    last = command[2].split("&&")[-1].strip()
    argv = shlex.split(last)
    assert argv[0] == "knitshell", argv
    return argv[1:]


def test_compose_file_follows_the_specification() -> None:
    spec = _spec()
    services = spec["services"]
    assert set(services) == {"db", *KNITSHELL_SERVICES, "store-bench"}
    db = services["db"]["environment"]
    url = f"postgresql+psycopg://{db['POSTGRES_USER']}:{db['POSTGRES_PASSWORD']}@db:5432/{db['POSTGRES_DB']}"
    # the store benchmark's profile: off by default, against the same database's server
    bench = services["store-bench"]
    assert bench["profiles"] == ["bench"] and "python -m benchmarks.store" in bench["command"][2]
    assert bench["environment"]["KNITSHELL_TEST_PG"] == url.replace("postgresql+psycopg://", "postgresql://")
    assert bench["depends_on"] == {"db": {"condition": "service_healthy"}}
    for name in KNITSHELL_SERVICES:
        assert services[name]["environment"]["KNITSHELL_DATABASE_URL"] == url, name
    assert services["migrate"]["depends_on"] == {"db": {"condition": "service_healthy"}}
    for name in ("api", "worker", "driver"):
        assert services[name]["depends_on"] == {"migrate": {"condition": "service_completed_successfully"}}
    assert services["api"]["ports"] == ["8000:8000"]
    assert _knitshell_argv(services["api"])[-2:] == ["--port", "8000"]
    assert {services[n].get("stop_signal") for n in ("worker", "driver")} == {"SIGTERM"}
    import compose_spec

    bad = {"services": {"worker": {"image": "x", "depends_on": {"db": {"condition": "healthy_maybe"}}}}}
    with pytest.raises(ValueError, match="healthy_maybe"):
        compose_spec.PyCompose.from_json(json.dumps(bad))  # the check is real


@pytest.fixture
def compose_database() -> Iterator[tuple[str, str]]:
    """A fresh database owned by the compose file's role; returns (file's URL, URL here)."""
    spec = _spec()
    db = spec["services"]["db"]["environment"]
    user, password = db["POSTGRES_USER"], db["POSTGRES_PASSWORD"]
    name = f"knitshell_compose_{uuid.uuid4().hex[:8]}"
    with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
        exists = conn.execute("SELECT 1 FROM pg_roles WHERE rolname = %s", (user,)).fetchone()
        if not exists:
            conn.execute(f'CREATE ROLE "{user}" LOGIN PASSWORD \'{password}\'')
        conn.execute(f'CREATE DATABASE "{name}" OWNER "{user}"')
    file_url = spec["services"]["worker"]["environment"]["KNITSHELL_DATABASE_URL"]
    here = file_url.replace("@db:5432/", "@127.0.0.1:5432/").rsplit("/", 1)[0] + f"/{name}"
    yield file_url, here
    with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def _run(argv: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "service.cli", *argv], cwd=ROOT, env=env,
                            stdout=log.open("ab"), stderr=subprocess.STDOUT)


def _wait_healthy(base: str, log: Path) -> None:
    deadline = time.monotonic() + 60
    while True:
        try:
            if httpx.get(base + "/health", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        assert time.monotonic() < deadline, log.read_text()[-2000:]
        time.sleep(0.2)


def test_compose_services_run_their_commands_on_postgresql(compose_database, tmp_path: Path) -> None:
    import os

    _, url = compose_database
    services = _spec()["services"]
    log = tmp_path / "compose.log"
    env = {**os.environ, **{k: str(v) for k, v in services["worker"]["environment"].items()},
           "KNITSHELL_DATABASE_URL": url, "KNITSHELL_POLL_SECONDS": "0.2", "KNITSHELL_HEARTBEAT_SECONDS": "0.5"}
    migrate = _run(_knitshell_argv(services["migrate"]), env, log)
    assert migrate.wait(timeout=120) == 0, log.read_text()[-2000:]
    port = free_port()
    api_argv = _knitshell_argv(services["api"])
    api_argv[-1] = str(port)  # the file publishes 8000; here any free port
    procs = {"api": _run(api_argv, env, log)}
    procs.update({f"worker-{k}": _run(_knitshell_argv(services["worker"]), env, log) for k in range(3)})
    procs["driver"] = _run(_knitshell_argv(services["driver"]), env, log)
    base = f"http://127.0.0.1:{port}"
    try:
        _wait_healthy(base, log)
        engine = create_engine(url)
        with Session(engine) as s:
            key = create_key(s, "compose")
            s.commit()
        engine.dispose()
        headers = {"X-API-Key": key}
        sweep = {"preset": "study-1-10", "vary": {"wale_stretch": [1.9, 2.3]}, "method": "sobol", "n": 12, "seed": 3}
        r = httpx.post(base + "/api/v1/sweeps", json=sweep, headers=headers)
        assert r.status_code == 202, r.text
        progress = wait_sweep(base, r.headers["Location"], 12, timeout=180)
        assert progress["done"] == 12 and progress["failed"] == 0
        campaign = {"preset": "study-1-10", "objective": {"maximize": "apex_height"},
                    "variables": {"wale_stretch": [1.9, 2.3]}, "budget": 8, "seed": 1, "parallelism": 3}
        r = httpx.post(base + "/api/v1/campaigns", json=campaign, headers=headers)
        assert r.status_code == 202, r.text
        deadline = time.monotonic() + 180
        while (st := httpx.get(base + r.headers["Location"]).json())["status"] not in ("done", "failed"):
            assert time.monotonic() < deadline, st
            time.sleep(0.5)
        assert st["status"] == "done" and st["evaluations"] == 8
        health = httpx.get(base + "/health").json()
        assert health["workers_seen"] == 3 and health["drivers_seen"] == 1
    finally:
        codes = {}
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(getattr(signal, services["worker"].get("stop_signal", "SIGTERM")))
        for name, p in procs.items():
            codes[name] = p.wait(timeout=60)
    # uvicorn shuts down gracefully, then re-raises the signal it caught (its exit says SIGTERM)
    assert codes.pop("api") in (0, -signal.SIGTERM) and "Application shutdown complete" in log.read_text()
    assert all(c == 0 for c in codes.values()), (codes, log.read_text()[-3000:])  # workers, driver
