"""What two ranks can gain on this machine: one serial run alone, two copies at once, 2 ranks.

    ./warpweft shell python3 benchmarks/contention.py --mesh 816x456 --runs floor,paper \
        --out benchmarks/contention.json

For each run, in fresh processes (benchmarks/run.py's ``run_child``): the serial run alone; two
copies of it started together, each on its own core; the same run on 2 ranks.  If the two
copies each took as long as the one alone, the cores would share nothing and 2 ranks could at
best halve the time.  They share the memory bus and the last-level cache, so each copy is
slower; ``ceiling = 2 t_alone / t_together`` is then the speed-up that 2 ranks could reach if
the parallel algorithm itself lost nothing (no extra work, no communication, perfect balance),
per part of the solve (assembly, factorisation, triangular solves).  The 2-rank run's speed-up
beside it shows how much the algorithm loses on top of the machine.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import run as bench  # benchmarks/run.py

PARTS = ("solve_s", "assembly_s", "factorisation_s", "numeric_s", "analysis_s", "linear_solve_s")


def _parts(record: dict[str, Any]) -> dict[str, float]:
    """The solve's parts; on the direct path the factorisation split into MUMPS's numeric
    factorisation and the rest of PCSetUp, its analysis (the ordering, done on one rank in this
    MUMPS build).  On the iterative path PCSetUp is GAMG's setup, not split."""
    if "error" in record:
        raise RuntimeError(f"{record['run']}: {record['error']}")
    parts = {k: record[k] for k in (*PARTS[:3], "linear_solve_s")}
    numeric = max(r.get("MatCholFctrNum", {}).get("time", 0.0) for r in record["per_rank"])
    if numeric > 0.0:  # Cholesky of the whole system, not of a coarse grid
        parts.update(numeric_s=numeric, analysis_s=record["factorisation_s"] - numeric)
    return parts


def measure(run: str, nx: int, ny: int, *, timeout: float) -> dict[str, Any]:
    spec = {"run": run, "nx": nx, "ny": ny}
    _parts(bench.run_child(spec, 1, timeout))  # warm-up: the file and JIT caches
    alone = _parts(bench.run_child(spec, 1, timeout))
    with ThreadPoolExecutor(max_workers=2) as pool:
        together = [
            _parts(r) for r in pool.map(lambda _: bench.run_child(spec, 1, timeout), (0, 1))
        ]
    two_ranks = _parts(bench.run_child(spec, 2, timeout))
    mean = {k: sum(t[k] for t in together) / 2 for k in alone}
    return {
        "run": run,
        "nx": nx,
        "ny": ny,
        "alone": alone,
        "together": together,
        "two_ranks": two_ranks,
        # what 2 ranks could gain on this machine if the parallel algorithm lost nothing
        "ceiling": {k: 2 * alone[k] / mean[k] for k in alone if mean[k] > 0},
        "speed_up_two_ranks": {k: alone[k] / two_ranks[k] for k in alone if two_ranks[k] > 0},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default="544x304", help="NXxNY (default 544x304)")
    ap.add_argument("--runs", default="floor,paper", help="runs of benchmarks/run.py")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per run")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/runs/contention.json"))
    args = ap.parse_args(argv)
    nx, ny = bench._mesh(args.mesh)
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    with open("/proc/loadavg") as f:
        load = [float(x) for x in f.read().split()[:3]]
    records = []
    for run in args.runs.split(","):
        records.append(measure(run, nx, ny, timeout=args.timeout))
        r = records[-1]
        print(
            f"{run} {nx}x{ny}: alone {r['alone']['solve_s']:.1f} s, together "
            f"{r['together'][0]['solve_s']:.1f}/{r['together'][1]['solve_s']:.1f} s, 2 ranks "
            f"{r['two_ranks']['solve_s']:.1f} s: ceiling {r['ceiling']['solve_s']:.2f}, "
            f"2 ranks {r['speed_up_two_ranks']['solve_s']:.2f}",
            flush=True,
        )
    out = {
        "started": started,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": {"platform": platform.platform(), "load_average_at_start": load},
        "results": records,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
