"""A newcomer's first hour, replayed: ``knitshell run`` names the dashboard only once its port listens and keeps one
local key across starts; a taken port is a clear error and a non-zero exit; a command run from another folder
finds no catalog and says so in one line; a wheel built from this checkout, installed apart from it, migrates a
catalog and serves it (the migrations ship in the package)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.support.processes import ROOT, descendants, free_port

pytestmark = [pytest.mark.slow, pytest.mark.serial]  # a CPU hog, ports and timings: run alone


def _env(data: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "KNITSHELL_DATABASE_URL"}
    # the checkout under test, from any folder (an editable install may name another checkout)
    env.update(KNITSHELL_DATA_DIR=str(data), COLUMNS="80", PYTHONPATH=str(ROOT))
    env.update(extra)
    return env


def _start_run(data: Path, port: int, log: Path) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "service.cli", "run", "--port", str(port), "--workers", "1",
                             "--demo", "0"], cwd=ROOT, env=_env(data), stdout=subprocess.PIPE,
                            stderr=log.open("a"), text=True, start_new_session=True)


def _banner(proc: subprocess.Popen[str], seconds: float = 180.0) -> dict[str, str]:
    """The banner's lines by their first two words, read as they are printed; the port is checked the moment
    the dashboard's line appears."""
    lines: dict[str, str] = {}
    deadline = time.monotonic() + seconds
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        words = line.split()
        lines[" ".join(words[:2])] = line.strip()
        if words and words[0] == "Dashboard":
            assert httpx.get(words[1] + "health", timeout=5).status_code == 200  # it listens before it is named
            lines["url"] = words[1]
        if words and words[0] == "Ctrl-C":
            return lines
    raise AssertionError(f"no banner: {lines}")


def _stop(proc: subprocess.Popen[str]) -> int:
    os.killpg(proc.pid, signal.SIGINT)
    return proc.wait(timeout=90)


def test_run_names_the_dashboard_once_listening_refuses_a_taken_port_and_keeps_one_key(tmp_path: Path) -> None:
    data, port, log = tmp_path / "data", free_port(), tmp_path / "run.log"
    first = _start_run(data, port, log)
    try:
        banner = _banner(first)
        assert banner["url"] == f"http://127.0.0.1:{port}/"
        assert "/docs" in banner["API docs"] and str(data / "knitshell.db") in next(
            v for k, v in banner.items() if k.startswith("Data"))
        key_line = banner["API key"]
        key = key_line.split()[2]
        assert "new, kept in" in key_line and (data / "local-api-key").read_text().strip() == key
        assert (data / "local-api-key").stat().st_mode & 0o077 == 0  # the owner's alone
        # a second service on the same port: refused before it starts anything, with the reason
        t0 = time.monotonic()
        clash = subprocess.run([sys.executable, "-m", "service.cli", "run", "--port", str(port), "--demo", "0"],
                               cwd=ROOT, env=_env(tmp_path / "other"), capture_output=True, text=True, timeout=120)
        assert clash.returncode == 1 and f"port {port}" in clash.stderr and "taken" in clash.stderr, clash
        assert "Dashboard" not in clash.stdout and time.monotonic() - t0 < 60
        assert not (tmp_path / "other" / "local-api-key").exists()
        # no access log: the dashboard's polling does not fill the terminal
        for _ in range(3):
            httpx.get(banner["url"] + "health", timeout=5)
    finally:
        assert _stop(first) == 0
    assert "GET /health" not in log.read_text()
    again = _start_run(data, port, log)
    try:
        line = _banner(again)["API key"]
        assert line.split()[2] == key and "(kept in" in line  # the same key, not another one a start
    finally:
        assert _stop(again) == 0


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_run_restarts_a_dead_api_and_a_stop_ends_every_process_without_a_traceback(tmp_path: Path) -> None:
    data, port, log = tmp_path / "data", free_port(), tmp_path / "run.log"
    proc = _start_run(data, port, log)
    try:
        url = _banner(proc)["url"]
        below = descendants(proc.pid)
        api = next(p for p in below if "serve" in Path(f"/proc/{p}/cmdline").read_text())
        os.kill(api, signal.SIGKILL)  # the API dies: the supervisor starts it again
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                if httpx.get(url + "health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.5)
        else:
            raise AssertionError(f"the API did not come back: {log.read_text()[-2000:]}")
        below = descendants(proc.pid)
        assert len(below) >= 3, below  # the API again, the workers, the driver
    finally:
        t0 = time.monotonic()
        code = _stop(proc)
    from service.cli.processes import GRACE_SECONDS

    assert code == 0 and time.monotonic() - t0 < GRACE_SECONDS + 10
    assert not [p for p in below if _alive(p)], "children left running"
    text = log.read_text()
    assert "Traceback" not in text and "TimeoutExpired" not in text, text[-3000:]


def test_a_command_from_another_folder_says_in_one_line_there_is_no_catalog(tmp_path: Path) -> None:
    elsewhere, data = tmp_path / "elsewhere", tmp_path / "nothing-here"
    elsewhere.mkdir()
    out = subprocess.run([sys.executable, "-m", "service.cli", "apikey", "list"], cwd=elsewhere, env=_env(data),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and "no catalog at" in out.stderr and "knitshell db upgrade" in out.stderr, out
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) <= 2
    assert not data.exists() and not list(elsewhere.iterdir())  # nothing created, here or there


def test_a_wheel_installed_apart_from_the_checkout_migrates_and_serves(tmp_path: Path) -> None:
    """The wheel is built from this checkout and installed into a folder of its own (its dependencies are this
    environment's); run from another folder, its CLI finds its migrations in the package and serves."""
    wheels, target, work = tmp_path / "wheels", tmp_path / "site", tmp_path / "work"
    work.mkdir()
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(wheels), str(ROOT)], check=True, capture_output=True, timeout=600)
    wheel = next(wheels.glob("knitshell-*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
                   check=True, capture_output=True, timeout=600)
    env = _env(tmp_path / "data", PYTHONPATH=str(target))
    where = subprocess.run([sys.executable, "-c", "import service, migrations; print(service.__file__); "
                            "print(migrations.__file__)"], cwd=work, env=env, capture_output=True, text=True,
                           check=True).stdout.split()
    assert all(p.startswith(str(target)) for p in where), where  # the installed copy, not the checkout
    up = subprocess.run([sys.executable, "-m", "service.cli", "db", "upgrade"], cwd=work, env=env,
                        capture_output=True, text=True, timeout=300)
    assert up.returncode == 0, up.stderr[-2000:]
    assert (tmp_path / "data" / "knitshell.db").is_file()
    port = free_port()
    server = subprocess.Popen([sys.executable, "-m", "service.cli", "serve", "--port", str(port)], cwd=work,
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                health = httpx.get(f"http://127.0.0.1:{port}/health", timeout=2)
                break
            except httpx.HTTPError:
                time.sleep(0.3)
        assert health.status_code == 200 and health.json()["database"] == "ok", health.text
        assert httpx.get(f"http://127.0.0.1:{port}/api/v1/shells").status_code == 200
    finally:
        server.terminate()
        server.wait(timeout=60)
