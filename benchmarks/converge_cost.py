"""converge at the cost of its finest level (issue #30 item 3): the record of one measurement.

``./warpweft shell python3 benchmarks/converge_cost.py [--levels 4] [--out FILE]`` times, in one
process (the forms compiled beforehand by a small solve), the default study of paper-slip at
θ = 30° (``warpweft converge paper-slip --theta 30``: 34 × 19 to 272 × 152, each level started
from the previous level's solution) and its finest level alone with the default solver
(``warpweft run paper-slip --theta 30 --nx 272 --ny 152``: nested iteration and CG + GAMG,
as "auto" chooses), alone before and after the study (the faster counts: the machine is
shared).  Target: the study ≤ 1.1 × the finest level alone.  ``--cold`` also times the study
with every level from a cold start (``solver.grid_sequence = 0``, as before).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=int, default=4)
    ap.add_argument("--cold", action="store_true")
    ap.add_argument("--out", default=str(HERE / "converge_cost.json"))
    args = ap.parse_args(argv)
    from mpi4py import MPI

    from solver import config, convergence, simulation

    comm = MPI.COMM_WORLD
    log = simulation.logger(comm)
    cfg = config.load("paper-slip").with_overrides({"material.theta": 30.0})
    simulation.run(cfg, comm=comm, quiet=True)  # the JIT cache warm
    scale = 2 ** (args.levels - 1)
    finest = cfg.with_overrides(
        {"plate.nx": cfg["plate"]["nx"] * scale, "plate.ny": cfg["plate"]["ny"] * scale}
    )

    def alone() -> dict:
        t0 = time.perf_counter()
        s = simulation.run(finest, comm=comm, quiet=True).summary
        return {
            "wall_s": time.perf_counter() - t0,
            "summary_wall_time_s": s["wall_time_s"],
            "linear_solver": s["linear_solver"]["kind"],
            "grid_sequence_used": s["grid_sequence"]["used"],
            "friction_dissipation": s["friction_dissipation"],
        }

    record: dict = {
        "command": "./warpweft shell python3 benchmarks/converge_cost.py "
        + " ".join(sys.argv[1:] if argv is None else argv),
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "ranks": comm.size,
        "finest": f"{finest['plate']['nx']} x {finest['plate']['ny']}",
        "alone_before": alone(),
    }
    log(f"finest alone: {record['alone_before']['wall_s']:.1f} s")
    t0 = time.perf_counter()
    study = convergence.study(cfg, levels=args.levels, comm=comm, log=log)
    record["study"] = {
        "wall_s": time.perf_counter() - t0,
        "levels": [
            {k: row[k] for k in ("nx", "ny", "dofs", "wall_time_s", "initial", "newton_iterations")}
            for row in study["levels"]
        ],
        "finest_dissipation": study["levels"][-1]["friction_dissipation"],
    }
    if args.cold:
        t0 = time.perf_counter()
        cold = convergence.study(
            cfg.with_overrides({"solver.grid_sequence": 0}), levels=args.levels, comm=comm, log=log
        )
        record["study_cold"] = {
            "wall_s": time.perf_counter() - t0,
            "levels": [
                {k: row[k] for k in ("nx", "ny", "dofs", "wall_time_s", "newton_iterations")}
                for row in cold["levels"]
            ],
        }
    record["alone_after"] = alone()
    best = min(record["alone_before"]["wall_s"], record["alone_after"]["wall_s"])
    record["ratio_study_over_finest_alone"] = record["study"]["wall_s"] / best
    if args.cold:
        record["ratio_cold_study_over_finest_alone"] = record["study_cold"]["wall_s"] / best
    record["target_met"] = record["ratio_study_over_finest_alone"] <= 1.1
    if comm.rank == 0:
        Path(args.out).write_text(json.dumps(record, indent=1) + "\n")
        print(json.dumps({k: v for k, v in record.items() if "ratio" in k or k == "target_met"}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
