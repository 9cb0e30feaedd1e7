"""Load, abuse and recovery figures of the real service.

    python -m benchmarks.soak [--seconds 60] [--clients 8] [--workers 2]

For SQLite (a temporary file) and PostgreSQL (a fresh database on 127.0.0.1:5432): the uvicorn
API and ``knitshell worker --processes N``, ``--clients`` threads of mixed reads and writes for
``--seconds`` (tests/support/soak.py), then 40 concurrent anonymous export requests and 40 keyed
requests of one shell's whole bundle (queued once, each answered 202), let loose from another
process while /health is timed on a kept-alive connection, and a 200 MB chunked body; every
accepted sweep must complete. The fault figures (a PostgreSQL restart and a SQLite lock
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
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for backend in ("sqlite", "postgresql"):
            with backend_database(backend, tmp, "soak") as url:
                row = {"backend": backend, **soak(url, args.seconds, args.clients, args.workers,
                                                  Path(tmp) / f"{backend}.log")}
            if backend == "sqlite":
                row["export"] = export_memory(f"sqlite:///{tmp}/export.db", args.export_rows, Path(tmp) / "export.log")
            rows.append(row)
            print(json.dumps(row))
    OUT.mkdir(exist_ok=True)
    (OUT / "soak.json").write_text(json.dumps(rows, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    labels = ["read p50", "read p99", "write p50", "write p99", "/health max\n(40 anonymous)",
              "/health max\n(40 keyed)"]
    keys = ["read_p50_ms", "read_p99_ms", "write_p50_ms", "write_p99_ms", "health_ms_max", "keyed_health_ms_max"]
    for k, r in enumerate(rows):
        ax.bar([x + 0.4 * k for x in range(len(keys))], [r[key] for key in keys], width=0.4, label=r["backend"])
    ax.set_xticks([x + 0.2 for x in range(len(keys))], labels, rotation=20)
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
                  [[r["backend"], r["requests"], r["server_errors"], r["resets"],
                    f"{r['sweeps_accepted']} / {r['sweeps_unfinished']}",
                    f"{r['read_p50_ms']:.0f} / {r['read_p99_ms']:.0f}",
                    f"{r['write_p50_ms']:.0f} / {r['write_p99_ms']:.0f}",
                    ", ".join(f"{v} x {k}" for k, v in r["anonymous_exports"].items()),
                    f"{r['health_ms_p50']:.0f} / {r['health_ms_max']:.0f}",
                    ", ".join(f"{v} x {k}" for k, v in r["keyed_exports"].items()),
                    f"{r['keyed_health_ms_p50']:.0f} / {r['keyed_health_ms_max']:.0f}",
                    f"{max(r['anonymous_rss_growth_mb'], r['keyed_rss_growth_mb']):.0f}",
                    f"{r['chunked_200mb_status']} after {r['chunked_bytes_sent_mb']:.0f} MB sent"] for r in rows])
            + "\n\n" + "".join(
                f"CSV export of {r['export']['rows']:,} shells (SQLite): {r['export']['seconds']:.1f} s, the server's "
                f"resident memory {r['export']['rss_before_mb']:.0f} MB before, {r['export']['rss_peak_mb']:.0f} MB at "
                f"peak (+{r['export']['growth_mb']:.0f} MB).\n" for r in rows if "export" in r)
            + "\n![soak latencies](soak.png)")


if __name__ == "__main__":
    main()
