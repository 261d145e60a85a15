"""A case (default `paper`, all stick) on the iterative path with nested iteration, the
preconditioner in u or in (w, d) (``solver.pc_variables``): one run, its times, iterations,
reaction and peak memory.

    python3 benchmarks/wd_stick.py NX NY u|wd [CASE] [--refresh-its K]   # mpirun -n N: N ranks

``--refresh-its`` sets ``linear.REFRESH_ITS`` (a new multigrid setup once CG needs more).
Records: benchmarks/wd_stick8.json (paper), wd_slip9.json (paper-slip).
"""

from __future__ import annotations

import argparse
import json
import sys

from mpi4py import MPI

from solver import config, linear, simulation


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("nx", type=int)
    ap.add_argument("ny", type=int)
    ap.add_argument("variables", choices=["u", "wd"])
    ap.add_argument("case", nargs="?", default="paper")
    ap.add_argument("--refresh-its", type=int, default=linear.REFRESH_ITS)
    args = ap.parse_args(argv)
    linear.REFRESH_ITS = args.refresh_its
    overrides = {
        "plate.nx": args.nx,
        "plate.ny": args.ny,
        "solver.linear": "iterative",
        "solver.grid_sequence": 4 if args.nx >= 816 else 3,
        "solver.pc_variables": args.variables,
    }
    s = simulation.run(config.load(args.case).with_overrides(overrides), quiet=True).summary
    coarse = s["grid_sequence"]["coarse_s"]
    record = {
        "case": args.case,
        "wd": args.variables == "wd",
        "refresh_its": linear.REFRESH_ITS,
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
