"""The performance benchmark: ``./warpweft bench [--quick] [--out DIR]``.

For each mesh, serially and on 2 ranks, it runs in a fresh process (so that the peak memory of
each rank is that run's):

- ``floor``: one linear elastic solve of the same system (μ = 0) with the same solver;
- ``paper``: the paper case (everything sticks), the default inner solver;
- ``slip``: the stick/slip case (paper-slip, θ = 30°, η = 1.87 MPa), the default inner solver;
- ``substitution``: paper-slip with the paper's successive substitution (eq. 25), serially, on
  the meshes where it is still practical (SUBSTITUTION_MESHES);
- ``floor-it``, ``paper-it``, ``slip-it``: the same with ``solver.linear = "iterative"`` (CG +
  GAMG on the blocked layout, solver/linear.py);
- ``paper-default``, ``slip-default``: the cases with no solver setting at all, as ``warpweft
  run paper`` runs them (``solver.linear`` and ``solver.grid_sequence`` "auto", which choose
  by size); the runs above pin their path (direct, no nested iteration unless ``-gs``).

``slip-gs``, ``paper-gs`` and their ``-it`` twins solve with nested iteration from about the
paper's 34 × 19 mesh (solver/sequencing.py); their ``solve_s`` counts the coarse solves.

Each run goes through ``simulation.run``, the path of ``warpweft run`` (the summary's
``setup_s`` and ``solve_s``).  ``--meshes``, ``--runs``, ``--ranks``, ``--parallel-meshes`` and
``--linear`` select a part, and ``--substitution`` adds eq. (25) with the Newton runs it is
compared with on meshes of its own; the progress line says "run k/N" and the time left.

Each run records the wall time of the solve split into assembly (forms and λ update),
factorisation (PCSetUp) and the linear solves (MatSolve, the triangular solves, and MatMult, the
products of CG), the Newton and
Krylov iterations, the peak memory of each rank and the summary figures.  The setup (mesh,
forms) is timed apart: it is the same for every solver.  ``per_rank`` holds PETSc's log of
each rank (time, flops, messages, bytes of the main events) for the scaling model
(benchmarks/scaling_model.py).  Results go to DIR/results.json (written after every run) and
DIR/scaling.png; ``--quick`` without ``--out`` writes benchmarks/runs/quick.json and quick.png,
so that the committed results stay.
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
# the paths, pinned: the direct solver from a cold start (the case's defaults are "auto", which
# chooses among these by size, solver/sequencing.py)
PINNED = {"solver.linear": "direct", "solver.grid_sequence": 0}
RUNS = {  # name: (case, overrides)
    "floor": ("paper-slip", {"contact.mu": 0.0, **PINNED}),
    "paper": ("paper", PINNED),
    "slip": ("paper-slip", PINNED),
    "substitution": ("paper-slip", {"solver.inner": "substitution", **PINNED}),
}
# slip-gs, paper-gs: paper-slip and paper with nested iteration from the paper's 34 x 19 mesh
# (solver/sequencing.py)
RUNS["slip-gs"] = ("paper-slip", {"solver.linear": "direct"})
RUNS["paper-gs"] = ("paper", {"solver.linear": "direct"})
ITERATIVE = {"solver.linear": "iterative"}  # CG + GAMG on the blocked layout (solver/linear.py)
RUNS.update({f"{name}-it": (RUNS[name][0], {**RUNS[name][1], **ITERATIVE}) for name in list(RUNS)})
# the defaults, no solver flags at all: what `warpweft run paper` and `warpweft run paper-slip`
# do (solver.linear = solver.grid_sequence = "auto"; issue #30)
RUNS["paper-default"] = ("paper", {})
RUNS["slip-default"] = ("paper-slip", {})
DEFAULT_RUNS = ("paper-default", "slip-default")
# what --substitution runs on its meshes: eq. (25), and Newton cold and nested
SUBSTITUTION_RUNS = ("substitution", "slip", "slip-gs")
DIRECT_RUNS = ("floor", "paper", "slip")
ITERATIVE_RUNS = ("floor-it", "paper-it", "slip-it")
# a rough cost of each run relative to the floor's, for the time left (calibrated as it runs)
COST = {
    "floor": 1.0,
    "paper": 1.3,
    "paper-gs": 1.5,
    "slip": 20.0,
    "slip-gs": 8.0,
    "substitution": 400.0,
    "paper-default": 1.3,
    "slip-default": 8.0,
}
PER_RANK_EVENTS = (
    "SNESSolve",
    "SNESFunctionEval",
    "SNESJacobianEval",
    "KSPSolve",
    "PCSetUp",
    "PCApply",
    "MatMult",
    "MatSolve",
    "MatCholFctrNum",
    "MatPtAPNumeric",
    "VecScatterBegin",
)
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
    "linear",
    "linear_solver",
    "per_rank",
)


# --- the child: one run in this process -------------------------------------------------------


def child(spec: dict[str, Any]) -> dict[str, Any]:
    """Solve one run through ``simulation.run`` (the path of ``warpweft run``, without the
    output files); return its record (on every rank)."""
    from mpi4py import MPI
    from petsc4py import PETSc

    from solver import config, simulation

    comm = MPI.COMM_WORLD
    if spec.get("size"):
        _guard_memory()
    PETSc.Log.begin()
    case, overrides = RUNS[spec["run"]]
    if "gs" in spec["run"].split("-"):  # nested iteration
        overrides = {**overrides, "solver.grid_sequence": grid_levels(spec["nx"], spec["ny"])}
    cfg = config.load(case).with_overrides(
        {"plate.nx": spec["nx"], "plate.ny": spec["ny"], **overrides}
    )
    try:
        sim = simulation.run(cfg, comm=comm, petsc_options=spec.get("petsc", {}), quiet=True)
        summary, converged = sim.summary, sim.summary["converged"]
        history = sim.result.history
        if spec["run"] == "floor":  # one linear solve: Newton on a quadratic energy
            converged = converged and history[0]["newton_iterations"] == 1
    except simulation.ConvergenceError as err:
        converged, history, summary = False, err.history, None
        model = err.model
        dofs = model.V.dofmap.index_map.size_global * model.V.dofmap.index_map_bs
    # looked up after the solve, when PETSc has registered its events (the counts are totals)
    perf = {name: PETSc.Log.Event(name).getPerfInfo() for name in {*EVENTS, *PER_RANK_EVENTS}}
    tmax = lambda x: comm.allreduce(x, op=MPI.MAX)  # noqa: E731
    factor = tmax(perf["PCSetUp"]["time"])
    linear = tmax(perf["MatSolve"]["time"] + perf["MatMult"]["time"])  # substitutions, CG
    numeric = perf["MatCholFctrNum"]["count"] + perf["MatLUFactorNum"]["count"]
    record = {
        "run": spec["run"],
        "case": case,
        "nx": spec["nx"],
        "ny": spec["ny"],
        "ranks": comm.size,
        "converged": converged,
        "linear": RUNS[spec["run"]][1].get("solver.linear", "auto"),
        "factorisation_s": factor,
        "linear_solve_s": linear,
        "factorisations": {
            "numeric": numeric,
            "symbolic": perf["MatCholFctrSym"]["count"] + perf["MatLUFactorSym"]["count"],
        },
        "newton_iterations": [h.get("newton_iterations") for h in history],
        "krylov_iterations": [h.get("linear_iterations") for h in history],
        # work and communication of each rank, from PETSc's log (inclusive events; MUMPS's own
        # messages and DOLFINx's ghost exchanges are not in it)
        "per_rank": comm.gather(
            {
                name: {
                    k: perf[name][k]
                    for k in ("count", "time", "flops", "numMessages", "messageLength")
                }
                for name in PER_RANK_EVENTS
            },
            root=0,
        ),
    }
    if summary is not None:
        # nested iteration: the coarse solves (setup and solve) count as solve time
        coarse_s = summary.get("grid_sequence", {}).get("coarse_s", 0.0)
        record.update(
            dofs=summary["dofs"],
            inner=summary["inner_solver"],
            setup_s=summary["setup_s"],
            solve_s=summary["solve_s"] + coarse_s,
            coarse_s=coarse_s,
            grid_sequence=summary.get("grid_sequence"),
            assembly_s=summary["assembly_s"],
            linear_solver=summary["linear_solver"],
            summary={k: summary[k] for k in SUMMARY_KEYS},
        )
        record["other_s"] = record["solve_s"] - record["assembly_s"] - factor - linear
    else:
        record["dofs"] = dofs
    import resource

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


def grid_levels(nx: int, ny: int) -> int:
    """The nested-iteration levels whose coarsest mesh is about the paper's 34 x 19."""
    return max(0, int(math.floor(math.log2(min(nx / 34, ny / 19) + 1e-12))))


def targets(results: list[dict[str, Any]]) -> dict[str, Any]:
    """The targets of the benchmark, from the records of this run."""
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
    out["slip-gs_over_floor"] = ratio("slip-gs", "floor")
    out["paper_over_floor"] = ratio("paper", "floor")
    out["paper-gs_over_floor"] = ratio("paper-gs", "floor")
    out["substitution_over_newton"] = {k: 1.0 / v for k, v in ratio("slip", "substitution").items()}
    out["substitution_over_nested_newton"] = {
        k: 1.0 / v for k, v in ratio("slip-gs", "substitution").items()
    }
    # every run against both floors, one linear solve on each path
    for base in ("floor", "floor-it"):
        out[f"over_{base}"] = {
            run: vals
            for run in sorted({r["run"] for r in ok} - {base, "substitution"})
            if (vals := ratio(run, base))
        }
    # the defaults (issue #30): against one linear solve, and below 1e5 unknowns against the
    # faster of the two paths they choose between (direct from a cold start, iterative nested)
    for run, paths in (
        ("paper-default", ("paper", "paper-gs-it")),
        ("slip-default", ("slip", "slip-gs-it")),
    ):
        if vals := ratio(run, "floor"):
            out[f"{run}_over_floor"] = vals
        for (name, nx, ny, k), r in by.items():
            if name != run or k != 1:
                continue
            times = {p: by[(p, nx, ny, 1)]["solve_s"] for p in paths if (p, nx, ny, 1) in by}
            if times:
                best = min(times, key=times.get)
                out.setdefault(f"{run}_over_faster_path", {})[f"{nx}x{ny}"] = {
                    "ratio": r["solve_s"] / times[best],
                    "faster": best,
                    "dofs": r["dofs"],
                    "chose": {
                        "linear": r.get("linear_solver", {}).get("kind"),
                        "grid_sequence": (r.get("grid_sequence") or {}).get("used"),
                    },
                }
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
    for run in ("floor", "paper", "slip"):  # the iterative path against the direct one
        vals = ratio(f"{run}-it", run)
        if vals:
            out.setdefault("iterative_over_direct", {})[run] = vals
    for base in ("floor", "floor-it"):
        vals = ratio("slip-it", base)
        if vals:
            out[f"slip-it_over_{base}"] = vals
    for run in {r["run"] for r in ok}:  # the memory slope: MB per unknown between the two
        pts = sorted(  # largest serial meshes (the process's fixed part cancels)
            (r["dofs"], max(r["peak_memory_mb"]))
            for r in ok
            if r["run"] == run and r["ranks"] == 1 and not r.get("size")
        )
        if len(pts) >= 2 and pts[-1][0] > pts[-2][0]:
            (n0, m0), (n1, m1) = pts[-2], pts[-1]
            out.setdefault("memory_bytes_per_dof", {})[run] = (m1 - m0) * 2**20 / (n1 - n0)
    out["growth_exponent"] = {}
    for run in sorted({r["run"] for r in ok} - {"substitution"}):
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

    fig, ax = plt.subplots(figsize=(9, 5))
    styles = {
        "floor": "k--",
        "paper": "b-",
        "slip": "r-",
        "substitution": "g-",
        "floor-it": "k-.",
        "paper-it": "c-.",
        "slip-it": "m-.",
        "slip-gs": "r:",
        "paper-gs-it": "c--",
        "slip-gs-it": "m--",
        "paper-default": "y-",
        "slip-default": "g--",
    }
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
        ax.loglog(ns, [t0 * (n / n0) ** 1.10 for n in ns], "k:", label="N^1.10 (the target)")
    ax.set_xlabel("unknowns N")
    ax.set_ylabel("solve wall time [s]")
    ax.set_title("warpweft: time to solution against the mesh size")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    tmp = path.with_name(path.name + ".partial.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)


def write_json(data: dict[str, Any], path: Path) -> None:
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(path)


def _mesh(text: str) -> tuple[int, int]:
    """``NXxNY`` as (nx, ny), both integers >= 1; ValueError otherwise."""
    nx, ny = text.strip().lower().split("x")
    nx_, ny_ = int(nx), int(ny)
    if nx_ < 1 or ny_ < 1:
        raise ValueError(f"mesh {text!r}: NX and NY must be >= 1")
    return nx_, ny_


def _ranks(text: str) -> list[int]:
    """``1,2`` as [1, 2]: distinct integers >= 1; ValueError otherwise."""
    ranks = [int(k) for k in text.split(",")]
    if any(k < 1 for k in ranks) or len(set(ranks)) != len(ranks):
        raise ValueError(f"ranks {text!r}")
    return ranks


def check_args(args: argparse.Namespace) -> str | None:
    """What is wrong with the arguments of a benchmark (one line), or None: every value is
    checked before anything is written."""
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        return f"--timeout {args.timeout:g}: must be a finite number of seconds > 0"
    if args.repeat < 1:
        return f"--repeat {args.repeat}: must be an integer >= 1"
    if args.budget is not None and not (math.isfinite(args.budget) and args.budget > 0):
        return f"--budget {args.budget:g}: must be a finite number of seconds > 0"
    if args.runs is not None:
        names = args.runs.split(",")
        if not all(names) or any(r not in RUNS for r in names):
            return f"--runs: known runs are {', '.join(RUNS)} (got {args.runs!r})"
    for flag, value in (
        ("--meshes", args.meshes),
        ("--parallel-meshes", args.parallel_meshes),
        ("--substitution", args.substitution),
    ):
        try:
            [_mesh(m) for m in ([] if value is None else value.split(","))]
        except ValueError:
            return (
                f"{flag}: meshes are NXxNY with NX, NY >= 1, comma-separated, e.g. 34x19,68x38 "
                f"(got {value!r})"
            )
    try:
        _ranks(args.ranks)
    except ValueError:
        return (
            "--ranks: rank counts are distinct integers >= 1, comma-separated, e.g. 1,2 "
            f"(got {args.ranks!r})"
        )
    return None


def _cost(spec: dict[str, Any], ranks: int) -> float:
    """A rough cost of a run in seconds, for the time left (the loop rescales it by the runs
    done): process start and setup, plus COST times one linear solve, about 1.4 s at 167k
    unknowns growing as N^1.2 (the earlier full run)."""
    dofs = 4 * (spec["nx"] + 1) * (spec["ny"] + 1)
    return 8.0 + COST[spec["run"].removesuffix("-it")] * 1.4 * (dofs / 1.67e5) ** 1.2 / ranks**0.5


def make_plan(args: argparse.Namespace) -> list[tuple[dict[str, Any], int]]:
    """The runs of this benchmark, in order: per mesh, serially then on 2 ranks."""
    if args.meshes:
        meshes = [_mesh(m) for m in args.meshes.split(",")]
    else:
        meshes = QUICK_MESHES if args.quick else MESHES
    subst = QUICK_SUBSTITUTION if args.quick else SUBSTITUTION_MESHES
    # --quick is the smoke test of the benchmark (the test suite runs it): the direct path only
    everything = DIRECT_RUNS if args.quick else DIRECT_RUNS + ITERATIVE_RUNS
    names = {"direct": DIRECT_RUNS, "iterative": ITERATIVE_RUNS}.get(args.linear, everything)
    if args.runs:
        names = tuple(args.runs.split(","))
    ranks_list = _ranks(args.ranks)
    parallel = [_mesh(m) for m in args.parallel_meshes.split(",")] if args.parallel_meshes else None
    plan = []
    for nx, ny in meshes:
        for ranks in ranks_list:
            if ranks > 1 and parallel is not None and (nx, ny) not in parallel:
                continue
            plan += [({"run": r, "nx": nx, "ny": ny}, ranks) for r in names]
        default = not (args.meshes or args.runs) and args.linear != "iterative"
        if default and (nx, ny) == max(subst):  # eq. (25) before the large meshes
            plan += [({"run": "substitution", "nx": nx, "ny": ny}, 1) for nx, ny in subst]
    if args.substitution:  # eq. (25) against Newton, serially, on meshes of their own
        for nx, ny in (_mesh(m) for m in args.substitution.split(",")):
            for run in SUBSTITUTION_RUNS:
                spec = {"run": run, "nx": nx, "ny": ny}
                if (spec, 1) not in plan:
                    plan.append((spec, 1))
    if not args.quick and not args.meshes and not args.runs:
        plan.append(({"run": "floor", "nx": SIZE_MESH[0], "ny": SIZE_MESH[1], "size": True}, 1))
    return plan


def _input_error(message: str) -> int:
    """Bad input: one line on stderr, exit status 2, nothing written."""
    print(f"warpweft: error: bench: {message}", file=sys.stderr)
    return 2


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage in one line (exit 2), as the command line does."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise SystemExit(_input_error(message))


def main(argv: list[str] | None = None) -> int:
    ap = _Parser(prog="warpweft bench", description=__doc__.splitlines()[0])
    ap.add_argument(
        "--quick", action="store_true", help="the small meshes and the direct runs only"
    )
    ap.add_argument(
        "--out",
        help="output folder (default benchmarks/: results.json and scaling.png; with --quick "
        "benchmarks/runs/: quick.json and quick.png, so that the committed results stay)",
    )
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per run")
    ap.add_argument(
        "--budget",
        type=float,
        help="start no run after this many seconds (the rest are marked skipped; default: "
        "no budget)",
    )
    ap.add_argument(
        "--linear",
        choices=["direct", "iterative", "both"],
        default="both",
        help="the runs with the direct solver, the iterative one (the -it runs), or both",
    )
    ap.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="run each N times and keep the fastest (the others' solve_s in repeats_solve_s)",
    )
    ap.add_argument("--meshes", help="only these meshes, e.g. 34x19,136x76")
    ap.add_argument("--runs", help=f"only these runs, e.g. slip,slip-it (of {', '.join(RUNS)})")
    ap.add_argument("--ranks", default="1,2", help="the rank counts (default 1,2)")
    ap.add_argument("--parallel-meshes", help="run on more than 1 rank only these meshes")
    ap.add_argument(
        "--substitution",
        metavar="MESHES",
        help="also run substitution, slip and slip-gs serially on these meshes, e.g. 34x19,68x38",
    )
    args = ap.parse_args(argv)
    if args.child:
        record = child(json.loads(args.child))
        from mpi4py import MPI

        if MPI.COMM_WORLD.rank == 0:
            print("BENCH " + json.dumps(record), flush=True)
        return 0
    problem = check_args(args)
    if problem is not None:
        return _input_error(problem)
    quick_default = args.quick and args.out is None
    out = Path(args.out) if args.out else (HERE / "runs" if args.quick else HERE)
    stem, png = ("quick", "quick.png") if quick_default else ("results", "scaling.png")
    plan = make_plan(args)
    if not plan:
        return _input_error(
            "nothing to run: no mesh of --meshes is in --parallel-meshes, and --ranks has no 1"
        )
    if out.exists() and not out.is_dir():
        return _input_error(f"--out {str(out)!r} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    data: dict[str, Any] = {
        "command": " ".join(["benchmarks/run.py", *(sys.argv[1:] if argv is None else argv)]),
        "quick": args.quick,
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "load_average_at_start": os.getloadavg(),
        },
        "meshes": sorted({f"{s['nx']}x{s['ny']}" for s, _ in plan}),
        "substitution_meshes": sorted(
            {f"{s['nx']}x{s['ny']}" for s, _ in plan if s["run"] == "substitution"}
        ),
        "results": [],
    }
    start = time.perf_counter()
    costs = [_cost(spec, ranks) for spec, ranks in plan]
    done_cost = 0.0
    for k, (spec, ranks) in enumerate(plan, start=1):
        where = f"run {k}/{len(plan)}: {spec['run']:>12} {spec['nx']}x{spec['ny']} on {ranks}"
        if args.budget is not None and time.perf_counter() - start > args.budget:
            record = {**spec, "ranks": ranks, "skipped": f"over the budget of {args.budget:g} s"}
            data.setdefault("skipped", []).append(record)
            print(f"bench: {where}: skipped", flush=True)
            continue
        record = run_child(spec, ranks, args.timeout)
        tries = [record]
        for _ in range(args.repeat - 1):  # the fastest of N: the machine is shared
            tries.append(run_child(spec, ranks, args.timeout))
        good = [r for r in tries if "error" not in r and "solve_s" in r]
        if good:
            record = min(good, key=lambda r: r["solve_s"])
        if args.repeat > 1:
            record["repeats_solve_s"] = [r.get("solve_s") for r in tries]
        record["size"] = spec.get("size", False)
        data["results"].append(record)
        data["targets"] = targets(data["results"])
        write_json(data, out / f"{stem}.json")
        status = record.get("error") or (
            f"{record['solve_s']:.2f} s (setup {record['setup_s']:.2f} s, factorisation "
            f"{record['factorisation_s']:.2f} s), Newton {record['newton_iterations']}, "
            f"Krylov {record['krylov_iterations']}, peak {max(record['peak_memory_mb']):.0f} MB"
        )
        done_cost += costs[k - 1]
        elapsed = time.perf_counter() - start
        left = elapsed / done_cost * sum(costs[k:])
        print(f"bench: {where}: {status}; about {left / 60:.0f} min left", flush=True)
    data["finished"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    write_json(data, out / f"{stem}.json")
    plot(data["results"], out / png)
    print(f"bench: {out / (stem + '.json')} and {out / png}")
    return 0 if all("error" not in r for r in data["results"]) else 1


if __name__ == "__main__":
    sys.exit(main())
