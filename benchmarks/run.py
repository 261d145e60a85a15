"""The performance benchmark of issue 5: ``./warpweft bench [--quick] [--out DIR]``.

For each mesh, serially and on 2 ranks, it runs in a fresh process (so that the peak memory of
each rank is that run's):

- ``floor``: one linear elastic solve of the same system (μ = 0) with the same solver;
- ``paper``: the paper case (everything sticks), the default inner solver;
- ``slip``: the stick/slip case (paper-slip, θ = 30°, η = 1.87 MPa), the default inner solver;
- ``substitution``: paper-slip with the paper's successive substitution (eq. 25), serially, on
  the meshes where it is still practical (SUBSTITUTION_MESHES).

Each run records the wall time of the solve split into assembly (forms and λ update),
factorisation (PCSetUp) and the linear solves (MatSolve, the triangular solves, and MatMult, the
products of CG), the Newton and
Krylov iterations, the peak memory of each rank and the summary figures.  The setup (mesh,
forms) is timed apart: it is the same for every solver.  Results go to DIR/results.json (written
after every run) and DIR/scaling.png.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

MESHES = [(34, 19), (68, 38), (136, 76), (272, 152), (544, 304), (816, 456)]
QUICK_MESHES = [(34, 19), (68, 38)]
SUBSTITUTION_MESHES = [(34, 19), (68, 38), (136, 76)]
QUICK_SUBSTITUTION = [(34, 19)]
SIZE_MESH = (1360, 760)  # 4.1M unknowns: one linear solve, serially, for the memory target
RUNS = {  # name: (case, overrides)
    "floor": ("paper-slip", {"contact.mu": 0.0}),
    "paper": ("paper", {}),
    "slip": ("paper-slip", {}),
    "substitution": ("paper-slip", {"solver.inner": "substitution"}),
}
EVENTS = (
    "PCSetUp",
    "MatMult",
    "MatSolve",
    "MatCholFctrNum",
    "MatCholFctrSym",
    "MatLUFactorNum",
    "MatLUFactorSym",
)
SUMMARY_KEYS = (
    "reaction_right",
    "max_slip",
    "slip_area_fraction",
    "elastic_energy",
    "friction_dissipation",
    "pressure",
)
RESULT_KEYS = (
    "run",
    "case",
    "nx",
    "ny",
    "dofs",
    "ranks",
    "inner",
    "converged",
    "setup_s",
    "solve_s",
    "assembly_s",
    "factorisation_s",
    "linear_solve_s",
    "other_s",
    "factorisations",
    "newton_iterations",
    "krylov_iterations",
    "peak_memory_mb",
    "summary",
)


# --- the child: one run in this process -------------------------------------------------------


def child(spec: dict[str, Any]) -> dict[str, Any]:
    """Solve one run; return its record (on every rank)."""
    import resource

    from mpi4py import MPI
    from petsc4py import PETSc

    from solver import config, outputs, simulation
    from solver.solvers import outer_loop

    comm = MPI.COMM_WORLD
    if spec.get("size"):
        _guard_memory()
    PETSc.Log.begin()
    case, overrides = RUNS[spec["run"]]
    cfg = config.load(case).with_overrides(
        {"plate.nx": spec["nx"], "plate.ny": spec["ny"], **overrides}
    )
    t0 = time.perf_counter()
    model = simulation.build_model(cfg, comm=comm)
    options = {**cfg["solver"]["petsc"], **spec.get("petsc", {})}
    inner = simulation.inner_solver(model, cfg, options=options)
    comm.Barrier()
    setup = time.perf_counter() - t0
    events = {name: PETSc.Log.Event(name) for name in EVENTS}
    t0 = time.perf_counter()
    converged, history = True, []
    try:
        if spec["run"] == "floor":  # one linear solve: Newton on a quadratic energy
            model.lift_boundary_values()
            its, reason, _ = inner.solve()
            converged = reason > 0 and its == 1
            history = [
                {
                    "newton_iterations": its,
                    "linear_iterations": inner.snes.getLinearSolveIterations(),
                }
            ]
        else:
            result = outer_loop(
                model,
                inner,
                tol=cfg["solver"]["outer_tol"],
                max_outer=cfg["solver"]["max_outer"],
                log=lambda _: None,
            )
            history = result.history
    except simulation.ConvergenceError as err:
        converged, history = False, err.history
    comm.Barrier()
    solve = time.perf_counter() - t0
    perf = {name: e.getPerfInfo() for name, e in events.items()}
    tmax = lambda x: comm.allreduce(x, op=MPI.MAX)  # noqa: E731
    factor = tmax(perf["PCSetUp"]["time"])
    linear = tmax(perf["MatSolve"]["time"] + perf["MatMult"]["time"])  # substitutions, CG
    assembly = tmax(inner.assemble_time)
    numeric = perf["MatCholFctrNum"]["count"] + perf["MatLUFactorNum"]["count"]
    record = {
        "run": spec["run"],
        "case": case,
        "nx": spec["nx"],
        "ny": spec["ny"],
        "dofs": model.V.dofmap.index_map.size_global * model.V.dofmap.index_map_bs,
        "ranks": comm.size,
        "inner": type(inner).__name__,
        "converged": converged,
        "setup_s": tmax(setup),
        "solve_s": solve,
        "assembly_s": assembly,
        "factorisation_s": factor,
        "linear_solve_s": linear,
        "other_s": solve - assembly - factor - linear,
        "factorisations": {
            "numeric": numeric,
            "symbolic": perf["MatCholFctrSym"]["count"] + perf["MatLUFactorSym"]["count"],
        },
        "newton_iterations": [h.get("newton_iterations") for h in history],
        "krylov_iterations": [h.get("linear_iterations") for h in history],
    }
    summary = outputs.summarise(model)
    record["summary"] = {k: summary[k] for k in SUMMARY_KEYS}
    inner.destroy()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    record["peak_memory_mb"] = comm.allgather(round(peak, 1))
    return record


def _guard_memory(need_gib: float = 17.0, cap_gib: float = 20.0) -> None:
    """The size run on a shared machine: start only with need_gib available, and cap the
    address space at cap_gib, so that MUMPS fails (an error record) before the OOM killer."""
    import resource

    with open("/proc/meminfo") as f:
        info = {line.split(":")[0]: float(line.split()[1]) for line in f}
    available = info.get("MemAvailable", 0.0) / 2**20
    if available < need_gib:
        raise MemoryError(f"only {available:.1f} GiB available, the size run needs {need_gib:g}")
    cap = int(cap_gib * 2**30)
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))


# --- the parent: all runs, the JSON and the plot ----------------------------------------------


def run_child(spec: dict[str, Any], ranks: int, timeout: float) -> dict[str, Any]:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", json.dumps(spec)]
    if ranks > 1:
        mpirun = shutil.which("mpirun")
        if mpirun is None:
            return {**spec, "ranks": ranks, "error": "mpirun not found"}
        cmd = [mpirun, "-n", str(ranks), *cmd]
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT
        )
    except subprocess.TimeoutExpired:
        return {**spec, "ranks": ranks, "error": f"timed out after {timeout:.0f} s"}
    for line in reversed(proc.stdout.splitlines()):
        if line.startswith("BENCH "):
            record = json.loads(line[6:])
            record["process_s"] = time.perf_counter() - t0
            return record
    tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
    return {**spec, "ranks": ranks, "error": f"exit {proc.returncode}: {' | '.join(tail)}"}


def targets(results: list[dict[str, Any]]) -> dict[str, Any]:
    """The targets of issue 5, from the records of this run."""
    ok = [r for r in results if "error" not in r and r.get("converged")]
    by = {(r["run"], r["nx"], r["ny"], r["ranks"]): r for r in ok}
    out: dict[str, Any] = {}

    def ratio(run: str, base: str, ranks: int = 1) -> dict[str, float]:
        return {
            f"{nx}x{ny}": r["solve_s"] / by[(base, nx, ny, ranks)]["solve_s"]
            for (name, nx, ny, k), r in by.items()
            if name == run and k == ranks and (base, nx, ny, ranks) in by
        }

    out["slip_over_floor"] = ratio("slip", "floor")
    out["paper_over_floor"] = ratio("paper", "floor")
    out["substitution_over_newton"] = {k: 1.0 / v for k, v in ratio("slip", "substitution").items()}
    out["serial_over_2_ranks"] = {}
    for (run, nx, ny, k), r in by.items():
        if k == 1 and (run, nx, ny, 2) in by:
            out["serial_over_2_ranks"].setdefault(run, {})[f"{nx}x{ny}"] = (
                r["solve_s"] / by[(run, nx, ny, 2)]["solve_s"]
            )
    sizes = [r for r in ok if r.get("size")]
    if sizes:
        out["size"] = {
            "dofs": sizes[-1]["dofs"],
            "peak_memory_gb": max(sizes[-1]["peak_memory_mb"]) / 1024.0,
            "solve_s": sizes[-1]["solve_s"],
        }
    out["growth_exponent"] = {}
    for run in ("floor", "paper", "slip"):
        pts = sorted(
            (r["dofs"], r["solve_s"])
            for (x, *_), r in by.items()
            if x == run and r["ranks"] == 1 and 1e4 <= r["dofs"] <= 2e6
        )
        if len(pts) >= 2:
            (n0, t0), (n1, t1) = pts[0], pts[-1]
            out["growth_exponent"][run] = math.log(t1 / t0) / math.log(n1 / n0)
    return out


def plot(results: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    styles = {"floor": "k--", "paper": "b-", "slip": "r-", "substitution": "g-"}
    for run, style in styles.items():
        for ranks, marker in ((1, "o"), (2, "s")):
            pts = sorted(
                (r["dofs"], r["solve_s"])
                for r in results
                if r.get("run") == run
                and r.get("ranks") == ranks
                and "error" not in r
                and r.get("converged")
            )
            if pts:
                label = f"{run if run != 'floor' else 'one linear solve (floor)'}, {ranks} rank(s)"
                ax.loglog(
                    *zip(*pts, strict=True),
                    style,
                    marker=marker,
                    alpha=1.0 if ranks == 1 else 0.5,
                    label=label,
                )
    floor = sorted(
        (r["dofs"], r["solve_s"])
        for r in results
        if r.get("run") == "floor" and r.get("ranks") == 1 and "error" not in r
    )
    if floor:
        n0, t0 = floor[0]
        ns = [n0, floor[-1][0]]
        ax.loglog(ns, [t0 * (n / n0) ** 1.15 for n in ns], "k:", label="N^1.15 (reference)")
    ax.set_xlabel("unknowns N")
    ax.set_ylabel("solve wall time [s]")
    ax.set_title("warpweft: time to solution against the mesh size")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_name(path.name + ".partial.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)


def write_json(data: dict[str, Any], path: Path) -> None:
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="warpweft bench", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the small meshes only (< 2 min)")
    ap.add_argument("--out", default=str(HERE), help="output folder (default benchmarks/)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per run")
    ap.add_argument(
        "--budget",
        type=float,
        default=math.inf,
        help="start no run after this many seconds (the rest are marked skipped)",
    )
    args = ap.parse_args(argv)
    if args.child:
        record = child(json.loads(args.child))
        from mpi4py import MPI

        if MPI.COMM_WORLD.rank == 0:
            print("BENCH " + json.dumps(record), flush=True)
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meshes = QUICK_MESHES if args.quick else MESHES
    subst = QUICK_SUBSTITUTION if args.quick else SUBSTITUTION_MESHES
    plan = []
    for nx, ny in meshes:
        for ranks in (1, 2):
            plan += [({"run": r, "nx": nx, "ny": ny}, ranks) for r in ("floor", "paper", "slip")]
        if (nx, ny) == max(subst):  # eq. (25) before the large meshes, which take longest
            plan += [({"run": "substitution", "nx": nx, "ny": ny}, 1) for nx, ny in subst]
    if not args.quick:
        plan.append(({"run": "floor", "nx": SIZE_MESH[0], "ny": SIZE_MESH[1], "size": True}, 1))
    data: dict[str, Any] = {
        "quick": args.quick,
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "load_average_at_start": os.getloadavg(),
        },
        "meshes": [f"{nx}x{ny}" for nx, ny in meshes],
        "substitution_meshes": [f"{nx}x{ny}" for nx, ny in subst],
        "results": [],
    }
    start = time.perf_counter()
    for spec, ranks in plan:
        if time.perf_counter() - start > args.budget:
            record = {**spec, "ranks": ranks, "skipped": f"over the budget of {args.budget:g} s"}
            data.setdefault("skipped", []).append(record)
            print(f"bench: {spec['run']:>12} {spec['nx']}x{spec['ny']} on {ranks}: skipped")
            continue
        record = run_child(spec, ranks, args.timeout)
        record["size"] = spec.get("size", False)
        data["results"].append(record)
        data["targets"] = targets(data["results"])
        write_json(data, out / "results.json")
        status = record.get("error") or (
            f"{record['solve_s']:.2f} s (factorisation {record['factorisation_s']:.2f} s), "
            f"Newton {record['newton_iterations']}, peak {max(record['peak_memory_mb']):.0f} MB"
        )
        print(
            f"bench: {spec['run']:>12} {spec['nx']}x{spec['ny']} on {ranks}: {status}", flush=True
        )
    data["finished"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    write_json(data, out / "results.json")
    plot(data["results"], out / "scaling.png")
    print(f"bench: {out / 'results.json'} and {out / 'scaling.png'}")
    return 0 if all("error" not in r for r in data["results"]) else 1


if __name__ == "__main__":
    sys.exit(main())
