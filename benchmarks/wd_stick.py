"""A case (default `paper`, all stick) on the iterative path with nested iteration, the
preconditioner in u or in (w, d) (``linear.WD_SPLIT``): one run, its times, iterations,
reaction and peak memory.

    python3 benchmarks/wd_stick.py NX NY u|wd [CASE]     # under mpirun -n N for N ranks

Records: benchmarks/wd_stick8.json (paper), wd_slip9.json (paper-slip).
"""

from __future__ import annotations

import json
import sys

from mpi4py import MPI

from solver import config, linear, simulation


def main(argv: list[str]) -> int:
    nx, ny, variables = int(argv[0]), int(argv[1]), argv[2]
    case = argv[3] if len(argv) > 3 else "paper"
    linear.WD_SPLIT = variables == "wd"
    overrides = {
        "plate.nx": nx,
        "plate.ny": ny,
        "solver.linear": "iterative",
        "solver.grid_sequence": 4 if nx >= 816 else 3,
    }
    s = simulation.run(config.load(case).with_overrides(overrides), quiet=True).summary
    coarse = s["grid_sequence"]["coarse_s"]
    record = {
        "case": case,
        "wd": linear.WD_SPLIT,
        "ranks": MPI.COMM_WORLD.size,
        "solve+coarse": s["solve_s"] + coarse,
        "solve": s["solve_s"],
        "coarse": coarse,
        "newton": s["newton_iterations"],
        "krylov": s["linear_solver"]["iterations"],
        "Rx": s["reaction_right"]["x"],
        "peak": s["peak_memory_mb"],
    }
    if MPI.COMM_WORLD.rank == 0:
        print(json.dumps(record))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
