"""Load, abuse and recovery figures of the real service.

    python -m benchmarks.soak [--seconds 60] [--clients 8] [--workers 2]

For SQLite (a temporary file) and PostgreSQL (a fresh database on 127.0.0.1:5432): the uvicorn
API and ``knitshell worker --processes N``, ``--clients`` threads of mixed reads and writes for
``--seconds`` (tests/support/soak.py), then 40 concurrent anonymous export requests and 40 keyed
requests of one shell's whole bundle (queued once, each answered 202), let loose from another
process while /health is timed on a kept-alive connection, and a 200 MB chunked body; every
accepted sweep must complete. Each database is run twice, the second time with a hostile tenant
beside the same clients (a read key flooding knit exports and holding slow downloads, a write
key flooding sweeps and campaigns past its quota): the table gives the well-behaved clients'
latency and throughput in both runs and their ratio, the server's memory and the database's
growth. The fault figures (a PostgreSQL restart and a SQLite lock
mid-sweep, a SIGKILLed worker) are the fault tests' (tests/integration/test_faults.py).
Writes benchmarks/results/soak.json, docs/soak.png and its section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from benchmarks.report import PAGE, publish, table
from tests.support.pg import backend_database
from tests.support.soak import export_memory, soak

OUT = Path(__file__).resolve().parent / "results"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--export-rows", type=int, default=100_000, help="catalog size of the CSV export's memory test")
    parser.add_argument("--downloads", type=int, default=8, help="the hostile tenant's slow downloads")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for backend in ("sqlite", "postgresql"):
            for hostile in (False, True):
                tag = f"{backend}-{'hostile' if hostile else 'quiet'}"
                with backend_database(backend, tmp, tag.replace("-", "_")) as url:
                    row = {"backend": backend, **soak(url, args.seconds, args.clients, args.workers,
                                                      Path(tmp) / f"{tag}.log", hostile=hostile,
                                                      downloads=args.downloads)}
                if backend == "sqlite" and not hostile:
                    row["export"] = export_memory(f"sqlite:///{tmp}/export.db", args.export_rows,
                                                  Path(tmp) / "export.log")
                rows.append(row)
                print(json.dumps(row))
    OUT.mkdir(exist_ok=True)
    (OUT / "soak.json").write_text(json.dumps(rows, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4))
    labels = ["read p50", "read p99", "write p50", "write p99", "/health max\n(40 anonymous)",
              "/health max\n(40 keyed)"]
    keys = ["read_p50_ms", "read_p99_ms", "write_p50_ms", "write_p99_ms", "health_ms_max", "keyed_health_ms_max"]
    for k, r in enumerate(rows):
        ax.bar([x + 0.2 * k for x in range(len(keys))], [r[key] for key in keys], width=0.2,
               label=f"{r['backend']}{', hostile tenant' if r['hostile'] else ''}")
    ax.set_xticks([x + 0.3 for x in range(len(keys))], labels, rotation=20)
    ax.set_yscale("log")
    ax.set_ylabel("ms")
    ax.set_title(f"{args.clients} clients, {args.workers} workers, {args.seconds:g} s")
    ax.legend()
    fig.tight_layout()
    fig.savefig(PAGE.parent / "soak.png", dpi=110)
    publish("soak", f"python -m benchmarks.soak --seconds {args.seconds:g} --clients {args.clients} "
                    f"--workers {args.workers}",
            table(["database", "requests", "server errors", "resets", "sweeps accepted / unfinished",
                   "read p50 / p99 ms", "write p50 / p99 ms", "40 anonymous exports", "/health p50 / max ms",
                   "40 keyed bundle exports", "/health p50 / max ms", "server memory +MB", "200 MB chunked body"],
                  [[r["backend"] + (", hostile tenant" if r["hostile"] else ""), r["requests"], r["server_errors"],
                    r["resets"],
                    f"{r['sweeps_accepted']} / {r['sweeps_unfinished']}",
                    f"{r['read_p50_ms']:.0f} / {r['read_p99_ms']:.0f}",
                    f"{r['write_p50_ms']:.0f} / {r['write_p99_ms']:.0f}",
                    ", ".join(f"{v} x {k}" for k, v in r["anonymous_exports"].items()),
                    f"{r['health_ms_p50']:.0f} / {r['health_ms_max']:.0f}",
                    ", ".join(f"{v} x {k}" for k, v in r["keyed_exports"].items()),
                    f"{r['keyed_health_ms_p50']:.0f} / {r['keyed_health_ms_max']:.0f}",
                    f"{max(r['anonymous_rss_growth_mb'], r['keyed_rss_growth_mb']):.0f}",
                    f"{r['chunked_200mb_status']} after {r['chunked_bytes_sent_mb']:.0f} MB sent"] for r in rows])
            + "\n\n**The hostile tenant.** The same clients, without and then with a hostile tenant beside them "
              f"(a read key flooding knit exports of every format with the check forced and holding {args.downloads} "
              "slow CSV downloads; a write key flooding sweeps of 5,000 designs and campaigns of 2,000 "
              "evaluations at parallelism 64). Latencies are the well-behaved clients'; the ratio is with / "
              "without.\n\n"
            + table(["database", "hostile", "read p50 / p99 ms", "write p50 / p99 ms", "designs/s (theirs)",
                     "their sweeps drained s", "server errors", "hostile's answers", "server memory MB before / peak",
                     "database growth MB"],
                    [[r["backend"], "yes" if r["hostile"] else "no", f"{r['read_p50_ms']:.0f} / {r['read_p99_ms']:.0f}",
                      f"{r['write_p50_ms']:.0f} / {r['write_p99_ms']:.0f}", f"{r['designs_per_s']:.2f}",
                      f"{r['sweeps_drained_s']:.0f}", r["server_errors"] + r["hostile_server_errors"],
                      ", ".join(f"{v} x {k}" for k, v in r["hostile_codes"].items()) or "-",
                      f"{r['server_rss_before_mb']:.0f} / {r['server_rss_peak_mb']:.0f}",
                      f"{r['database_growth_mb']:.0f}"] for r in rows])
            + "\n\n" + "".join(
                f"{b}: read p50 x{_ratio(rows, b, 'read_p50_ms'):.2f}, read p99 x{_ratio(rows, b, 'read_p99_ms'):.2f}, "
                f"write p50 x{_ratio(rows, b, 'write_p50_ms'):.2f}, write p99 x{_ratio(rows, b, 'write_p99_ms'):.2f}, "
                f"designs/s x{_ratio(rows, b, 'designs_per_s'):.2f} with the hostile tenant.\n"
                for b in ("sqlite", "postgresql"))
            + "\n\n" + "".join(
                f"CSV export of {r['export']['rows']:,} shells (SQLite): {r['export']['seconds']:.1f} s, the server's "
                f"resident memory {r['export']['rss_before_mb']:.0f} MB before, {r['export']['rss_peak_mb']:.0f} MB at "
                f"peak (+{r['export']['growth_mb']:.0f} MB).\n" for r in rows if "export" in r)
            + "\n![soak latencies](soak.png)")


def _ratio(rows: list[dict], backend: str, key: str) -> float:
    """The hostile run's figure over the quiet run's, for one database."""
    quiet = next(r[key] for r in rows if r["backend"] == backend and not r["hostile"])
    loud = next(r[key] for r in rows if r["backend"] == backend and r["hostile"])
    return float(loud / quiet) if quiet else float("nan")


if __name__ == "__main__":
    main()
