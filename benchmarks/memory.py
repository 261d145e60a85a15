"""Where the memory of one run goes: the peak resident set of each stage, and the objects.

    python3 benchmarks/memory.py CASE NX NY [--linear iterative] [--grid-sequence N]
        [--out DIR] [--json FILE] [--gc-report]

It runs ``warpweft run CASE --nx NX --ny NY ...`` in this process (``solver.cli.main``, the path
of ``run``: mesh, model, solver, Newton, summary, output) with stage markers around the
functions of that path, serially.  At each stage boundary it reads the resident set (VmRSS) and
its high-water mark (VmHWM) from /proc/self/status and resets the mark (``/proc/self/clear_refs``
5), so that each stage's *peak* is its own; the run's peak is the largest of them (what
``ru_maxrss`` would say).  Before each Newton solver is destroyed it lists its matrices (the
Jacobian, the multigrid levels' operators and interpolations: type, block size, nonzeros and the
bytes of values and column indices) and the live DOLFINx functions and PETSc vectors.

``--json FILE`` writes the stages, the inventories and the summary's answers (Rx, maximum slip,
slip area), so that a change can be checked to leave the answers alone.  benchmarks/memory.md
has the measurements.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import functools
import gc
import json
import re
import sys
import tempfile
import time
import weakref
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

MIB = 2**20


def _status() -> tuple[float, float]:
    """(VmRSS, VmHWM) in MiB."""
    values = {}
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(("VmRSS", "VmHWM")):
                values[line.split(":")[0]] = float(line.split()[1]) / 1024.0
    return values["VmRSS"], values["VmHWM"]


class _MallInfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks")
        + ("uordblks", "fordblks", "keepcost")
    ]


def _libc():
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallinfo2.restype = _MallInfo2
        return libc
    except (OSError, AttributeError):
        return None


LIBC = _libc()


def heap_in_use() -> float | None:
    """The bytes malloc has handed out and not had back (glibc's mallinfo2: the arena's
    allocated chunks plus the mmapped ones), in MiB: the live heap, without the freed memory
    that malloc keeps for reuse."""
    if LIBC is None:
        return None
    info = LIBC.mallinfo2()
    return (info.uordblks + info.hblkhd) / MIB


def heap_free() -> float | None:
    """The free bytes malloc keeps in its arenas for reuse (mallinfo2's fordblks), in MiB: the
    part of the resident set that is neither live data nor code (when its pages were touched)."""
    if LIBC is None:
        return None
    return LIBC.mallinfo2().fordblks / MIB


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


class Stages:
    """Segments of the run between stage boundaries, each with its peak and final RSS."""

    def __init__(self) -> None:
        self.stack: list[str] = []
        self.rows: list[dict[str, Any]] = []
        self.label = "import"
        self.t0 = time.perf_counter()
        self.resettable = True

    def mark(self, label: str) -> None:
        rss, hwm = _status()
        heap, free = heap_in_use(), heap_free()
        self.rows.append(
            {
                "stage": self.label,
                "peak_mb": round(hwm, 1),
                "end_mb": round(rss, 1),
                "heap_mb": None if heap is None else round(heap, 1),
                "free_mb": None if free is None else round(free, 1),
                "t_s": round(time.perf_counter() - self.t0, 2),
            }
        )
        self.resettable = _reset_peak() and self.resettable
        self.label = label

    @contextlib.contextmanager
    def stage(self, name: str):
        self.stack.append(name)
        self.mark("/".join(self.stack))
        try:
            yield
        finally:
            self.stack.pop()
            self.mark("/".join(self.stack) + " (rest)" if self.stack else "after")

    def wrap(self, owner: Any, attr: str, name: str | None = None) -> None:
        """Run ``owner.attr`` (a function or method) as a stage called ``name``."""
        original = getattr(owner, attr)
        label = name or attr

        @functools.wraps(original)
        def staged(*args, **kwargs):
            with self.stage(label if not callable(label) else label(*args, **kwargs)):
                return original(*args, **kwargs)

        setattr(owner, attr, staged)


# --- the objects ---------------------------------------------------------------------------------


def matrix_record(name: str, mat) -> dict[str, Any]:
    """A PETSc matrix's type, block size, rows, nonzeros, and the bytes of its values and
    column indices (MatGetInfo's own ``memory`` is no longer logged by PETSc)."""
    info = mat.getInfo()
    kind = mat.getType()
    bs = mat.getBlockSize()
    nz = info["nz_allocated"]
    rows = mat.getLocalSize()[0]
    index = 4 * (nz / bs**2 if "baij" in kind or "sbaij" in kind else nz)
    return {
        "name": name,
        "type": kind,
        "bs": bs,
        "rows": rows,
        "nz_allocated": int(nz),
        "nz_per_row": round(nz / max(rows, 1), 1),
        "mb": round((8 * nz + index + 8 * rows) / MIB, 1),
    }


def solver_inventory(newton) -> dict[str, Any]:
    """The matrices of a Newton solver: J, and GAMG's levels (operators, interpolations)."""
    from petsc4py import PETSc

    from solver import linear

    mats = [matrix_record("J", newton.A)]
    ksp = newton.snes.getKSP()
    pc = linear.inner_pc(ksp.getPC())
    A, P = ksp.getOperators()
    if P.handle != A.handle:
        mats.append(matrix_record("P (preconditioning matrix)", P))
    out: dict[str, Any] = {"pc": pc.getType(), "ksp": ksp.getType()}
    if pc.getType() == "gamg":
        levels = pc.getMGLevels()
        out["levels"] = levels
        for level in range(levels - 1, -1, -1):  # finest first
            op, _ = pc.getMGSmoother(level).getOperators()
            if level < levels - 1:  # the finest level's operator is J
                mats.append(matrix_record(f"A_{level}", op))
            if level > 0:
                mats.append(
                    matrix_record(f"P_{level} (interpolation)", pc.getMGInterpolation(level))
                )
    elif pc.getType() in ("lu", "cholesky"):
        try:
            factor = pc.getFactorMatrix()
            infog = factor.getMumpsInfog()
            # INFOG(19): the size of the factors' real storage after factorisation (negative:
            # millions of entries), INFOG(22): MUMPS's total memory in MB
            out["mumps_infog"] = {"19": int(infog[18]), "22": int(infog[21])}
        except PETSc.Error:
            pass
    out["matrices"] = mats
    out["matrices_mb"] = round(sum(m["mb"] for m in mats), 1)
    return out


def live_objects() -> dict[str, Any]:
    """The DOLFINx functions and PETSc vectors that Python still holds, by size."""
    from dolfinx import fem
    from petsc4py import PETSc

    gc.collect()
    functions: dict[str, list[float]] = {}
    vectors = [0, 0.0]
    meshes = set()
    for obj in gc.get_objects():
        try:
            if isinstance(obj, fem.Function):
                key = str(obj.function_space.ufl_element())[:60]
                entry = functions.setdefault(key, [0, 0.0])
                entry[0] += 1
                entry[1] += obj.x.array.nbytes / MIB
                meshes.add(id(obj.function_space.mesh))
            elif isinstance(obj, PETSc.Vec) and obj.handle:
                vectors[0] += 1
                vectors[1] += obj.getLocalSize() * 8 / MIB
        except Exception:  # noqa: BLE001 (a half-built object: skip it)
            continue
    return {
        "functions": {k: {"count": v[0], "mb": round(v[1], 1)} for k, v in functions.items()},
        "functions_mb": round(sum(v[1] for v in functions.values()), 1),
        "meshes_with_functions": len(meshes),
        "petsc_vectors": {"count": vectors[0], "mb": round(vectors[1], 1)},
    }


# --- the run -------------------------------------------------------------------------------------


def instrument(stages: Stages, inventories: list[dict[str, Any]], models: list) -> None:
    from solver import compat, meshing, nonlinear, postprocess, results, sequencing, simulation
    from solver import model as model_module

    def level_name(cfg, **kwargs) -> str:
        return f"{cfg['plate']['nx']}x{cfg['plate']['ny']}"

    stages.wrap(simulation, "_run_static", level_name)
    stages.wrap(meshing, "build", "mesh")
    stages.wrap(meshing, "_generate", "gmsh")
    stages.wrap(compat, "model_to_mesh", "distribute")
    stages.wrap(model_module.TwoLayerModel, "__init__", "model")
    stages.wrap(simulation, "inner_solver", "solver")
    stages.wrap(nonlinear.NewtonSolver, "solve", "newton")
    stages.wrap(nonlinear.NewtonSolver, "_assemble_jacobian", "assemble J")
    # primal-dual Newton's Jacobian callback: λ's update, J's assembly, then (its rest) the
    # preconditioner's setup when it asks for one
    stages.wrap(nonlinear.PrimalDualNewtonSolver, "_J", "jacobian")
    stages.wrap(postprocess, "summarise", "summary")
    stages.wrap(postprocess, "coulomb", "coulomb")
    stages.wrap(postprocess, "fields", "output fields")
    stages.wrap(results.OutputDir, "write_solution", "write")

    carry = sequencing.carry_state

    def staged_carry(old):
        with stages.stage("carry (coarse)"):
            initial = carry(old)

        def staged_initial(model):
            with stages.stage("carry (onto fine)"):
                initial(model)

        return staged_initial

    sequencing.carry_state = staged_carry

    init = model_module.TwoLayerModel.__init__

    def keep(self, *args, **kwargs):
        init(self, *args, **kwargs)
        models.append(weakref.ref(self))

    model_module.TwoLayerModel.__init__ = keep

    destroy = nonlinear.NewtonSolver.destroy

    def inventory_then_destroy(self):
        rss, _ = _status()
        before = heap_in_use()
        record = {
            "level": next((s for s in reversed(stages.stack) if re.fullmatch(r"\d+x\d+", s)), "?"),
            "rss_mb": round(rss, 1),
            "dofs": self.A.getSize()[0],
            **solver_inventory(self),
            **live_objects(),
            "models_alive": sum(ref() is not None for ref in models),
        }
        inventories.append(record)
        with stages.stage("destroy"):
            self.snes.getKSP().getPC().reset()  # the preconditioner first: what it held alone
            after_pc = heap_in_use()
            destroy(self)
        if before is not None:  # what the solver held: J, the PC, SNES's and KSP's vectors
            record["freed_by_pc_reset_mb"] = round(before - after_pc, 1)
            record["freed_by_destroy_mb"] = round(before - heap_in_use(), 1)

    nonlinear.NewtonSolver.destroy = inventory_then_destroy


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case")
    ap.add_argument("nx", type=int)
    ap.add_argument("ny", type=int)
    ap.add_argument("--linear", default="iterative")
    ap.add_argument("--grid-sequence", type=int, default=0)
    ap.add_argument("--out", help="the run's output folder (default: a temporary one)")
    ap.add_argument("--json", help="write the stages, inventories and answers here")
    args, extra = ap.parse_known_args(argv)

    stages = Stages()
    from mpi4py import MPI  # noqa: F401  (the libraries' memory is the first stage's)

    from solver import cli

    inventories: list[dict[str, Any]] = []
    models: list = []
    instrument(stages, inventories, models)
    out = args.out or tempfile.mkdtemp(prefix="memory-", dir=HERE.parent / ".scratch")
    run_args = ["run", args.case, "--nx", str(args.nx), "--ny", str(args.ny), "--quiet"]
    run_args += ["--linear", args.linear, "--out", out]
    if args.grid_sequence:
        run_args += ["--grid-sequence", str(args.grid_sequence)]
    with stages.stage("run"):
        code = cli.main(run_args + extra)
    stages.mark("end")
    summary = json.loads((Path(out) / "summary.json").read_text()) if code == 0 else {}
    peak = max(row["peak_mb"] for row in stages.rows)
    record = {
        "case": args.case,
        "nx": args.nx,
        "ny": args.ny,
        "linear": args.linear,
        "grid_sequence": args.grid_sequence,
        "exit": code,
        "dofs": summary.get("dofs"),
        "peak_mb": peak,
        "peak_reset_per_stage": stages.resettable,
        "summary_peak_memory_mb": summary.get("peak_memory_mb"),
        "answers": {
            "rx": summary.get("reaction_right", {}).get("x"),
            "max_slip": summary.get("max_slip"),
            "slip_area_fraction": summary.get("slip_area_fraction"),
            "newton": summary.get("newton_iterations"),
            "krylov": summary.get("linear_solver", {}).get("iterations"),
        },
        "stages": stages.rows,
        "solvers": inventories,
    }
    print(f"{'stage':<58} {'peak MB':>9} {'end MB':>9} {'heap MB':>9} {'free MB':>9} {'t s':>8}")
    nan = float("nan")
    for row in stages.rows:
        heap = row["heap_mb"] if row["heap_mb"] is not None else nan
        free = row["free_mb"] if row["free_mb"] is not None else nan
        print(
            f"{row['stage']:<58} {row['peak_mb']:9.1f} {row['end_mb']:9.1f} {heap:9.1f} "
            f"{free:9.1f} {row['t_s']:8.1f}"
        )
    for inv in inventories:
        print(f"solver of {inv['level']} ({inv['dofs']} unknowns), RSS {inv['rss_mb']} MB:")
        for m in inv["matrices"]:
            print(
                f"  {m['name']:<28} {m['type']:<10} bs {m['bs']} rows {m['rows']:>9} "
                f"nz/row {m['nz_per_row']:>7} {m['mb']:9.1f} MB"
            )
        print(
            f"  functions {inv['functions_mb']} MB on {inv['meshes_with_functions']} mesh(es), "
            f"PETSc vectors {inv['petsc_vectors']}, models alive {inv['models_alive']}, "
            f"destroy freed {inv.get('freed_by_destroy_mb')} MB, of it the PC "
            f"{inv.get('freed_by_pc_reset_mb')} MB"
        )
    print(f"peak {peak:.1f} MB; answers {record['answers']}")
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=1))
    return code


if __name__ == "__main__":
    raise SystemExit(main())
