"""How a draping load step converges: Newton iterations and wall time of the `hemisphere` case
for each solver direction, against the time of one assembled-and-solved linear step of the same
system, measured in the same run (issue 27).

    ./warpweft shell python3 benchmarks/draping_newton.py --mesh 16 --directions ptc,proximal
    ./warpweft shell python3 benchmarks/draping_newton.py --mesh 64 --directions ptc --merge

Each run is the shipped case (30 mm in 15 steps) with ``plate.nx = plate.ny = mesh``, solved
in this process; the results are merged into benchmarks/draping_newton.json (one entry per
direction and mesh, the last run of each kept) with the command that made them.

"newton_iterations" counts the linear solves of the whole system (J δu = −F): SNES's Newton
steps and pseudo-transient continuation's, of every attempt (cut steps too).  The preform's
solves (a scalar P1 system, a sixth of the unknowns) are counted apart, "preform_iterations".
"linear_step_s" is the least of three repetitions of: assemble the Jacobian and the residual of
the full system at the final state and solve it with MUMPS LU (analysis, factorisation, solve).

The directions (see solver/draping.py, solver/draping_newton.py):

* ``proximal``: the code before issue 27, SNES Newton (bt line search on |F|) on the proximal
  problem inside the outer pressure loop, until the proximal force is below 1e-3 of the elastic
  forces (c halved per further outer step);
* ``newton``: SNES Newton on the stated problem (no proximal term, c = 0), the flat start;
* ``newton-preform``: the same from the preform (the membrane lifted onto the tools);
* ``ptc-ser``: pseudo-transient continuation with plain SER (σ ← σ|F_new|/|F|), preform;
* ``ptc``: the shipped solver, SER with at least a factor 4 per accepted step, preform at the
  first step;
* ``ptc-nopreform``: the same from the flat blank.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI
from petsc4py import PETSc

from solver import config, draping, simulation
from solver.nonlinear import ConvergenceError

HERE = Path(__file__).resolve().parent
OUT = HERE / "draping_newton.json"
VERBOSE = False  # --verbose: the progress line of each step

DIRECTIONS = {
    "proximal": {"inner": "proximal", "preform": "never"},
    "newton": {"inner": "proximal", "preform": "never", "viscosity": 0.0},
    "newton-preform": {"inner": "proximal", "preform": "first", "viscosity": 0.0},
    "ptc-ser": {"inner": "ptc", "preform": "first", "ptc_options": {"shrink": 1.0}},
    "ptc": {"inner": "ptc", "preform": "first"},
    "ptc-nopreform": {"inner": "ptc", "preform": "never"},
}


def linear_step_time(model, repeats: int = 3) -> float:
    """The least time of: assemble J and F at the current state, MUMPS LU from scratch, solve."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        A = fem_petsc.assemble_matrix(model.jacobian)
        A.assemble()
        b = fem_petsc.assemble_vector(model.residual)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        ksp = PETSc.KSP().create(model.mesh.comm)
        ksp.setOperators(A)
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        ksp.getPC().setFactorSolverType("mumps")
        x = b.duplicate()
        ksp.solve(b, x)
        best = min(best, model.mesh.comm.allreduce(time.perf_counter() - t0, op=MPI.MAX))
        for obj in (ksp, A, b, x):
            obj.destroy()
    return best


def run(direction: str, mesh: int, *, stroke: float, steps: int) -> dict:
    spec = dict(DIRECTIONS[direction])
    overrides = {
        "plate.nx": mesh,
        "plate.ny": mesh,
        "draping.stroke": stroke,
        "forming.steps": steps,
    }
    if "viscosity" in spec:
        overrides["draping.viscosity"] = spec.pop("viscosity")
    cfg = config.load("hemisphere").with_overrides(overrides)
    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    model = draping.DrapingModel(draping.blank(cfg, comm=comm), cfg, **spec)
    steps_ = draping.Steps(model, kinematics=False)
    entry: dict = {"direction": direction, "mesh": f"{mesh}x{mesh}", "ranks": comm.size}
    entry["dofs"] = model.V.dofmap.index_map.size_global * model.V.dofmap.index_map_bs
    try:
        sim = simulation.run_steps(steps_, quiet=not VERBOSE, t_start=t0)
    except ConvergenceError as err:
        entry.update(
            converged=False,
            error=str(err)[:300],
            wall_s=comm.allreduce(time.perf_counter() - t0, op=MPI.MAX),
            newton_iterations=sum(h["newton_iterations"] for h in err.history)
            + (model.ptc.linear_solves if model.ptc else 0),
            preform_iterations=model.preform_total,
        )
        return entry
    s = sim.summary
    d = s["draping"]
    entry.update(
        converged=True,
        wall_s=s["wall_time_s"],
        newton_iterations=s["newton_iterations"],
        preform_iterations=model.preform_total,
        outer_iterations=s["outer_iterations"],
        step_cuts=s["step_cuts"],
        per_step=[
            {
                "stroke_mm": r["punch_stroke_mm"],
                "newton": r["newton_iterations"] + r.get("ptc_iterations", 0),
                "outer": r["outer_iterations"],
                "stabilisation_energy_fraction": r["stabilisation_energy_fraction"],
            }
            for r in s["steps"]
        ],
        punch_force_N=d["punch_force_N"][-1],
        max_shear_angle_deg=d["max_shear_angle_deg"],
        shear_angle_at_probe_deg=d["shear_angle_at_probe_deg"],
        shear_angle_at_probe_disc_deg=d.get("shear_angle_at_probe_disc_deg"),
        shear_angle_at_probe_gauss_disc_deg=d.get("shear_angle_at_probe_gauss_disc_deg"),
        slip_area_fraction=d["slip_area_fraction"],
        wrinkling_area_fraction=d["wrinkling_area_fraction"],
        stabilisation_energy_fraction=d["stabilisation_energy_fraction"],
    )
    entry["linear_step_s"] = linear_step_time(sim.model)
    entry["wall_over_linear_step"] = entry["wall_s"] / entry["linear_step_s"]
    return entry


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mesh", type=int, nargs="+", default=[16])
    ap.add_argument("--directions", default="ptc")
    ap.add_argument("--stroke", type=float, default=30.0)
    ap.add_argument("--steps", type=int, default=15)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--merge", action="store_true", help="merge into the existing JSON")
    ap.add_argument("--verbose", action="store_true", help="print each step's progress line")
    a = ap.parse_args()
    global VERBOSE
    VERBOSE = a.verbose
    comm = MPI.COMM_WORLD
    data = {"runs": []}
    if a.merge and a.out.is_file():
        data = json.loads(a.out.read_text())
    command = "./warpweft shell python3 benchmarks/draping_newton.py " + " ".join(sys.argv[1:])
    for mesh in a.mesh:
        for direction in a.directions.split(","):
            entry = run(direction, mesh, stroke=a.stroke, steps=a.steps)
            entry["command"] = command
            entry["stroke_mm"], entry["steps"] = a.stroke, a.steps
            if comm.rank == 0:
                print(json.dumps({k: v for k, v in entry.items() if k != "per_step"}), flush=True)
            key = (entry["direction"], entry["mesh"], entry["ranks"], a.stroke, a.steps)
            data["runs"] = [
                r
                for r in data["runs"]
                if (r["direction"], r["mesh"], r["ranks"], r.get("stroke_mm"), r.get("steps"))
                != key
            ] + [entry]
            if comm.rank == 0:
                a.out.write_text(json.dumps(data, indent=1) + "\n")


if __name__ == "__main__":
    main()
