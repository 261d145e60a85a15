"""A case from configuration to summary: mesh, model, solve, figures of merit, files.

This is the API that the command line, the demos and the tests share::

    from solver import config, simulation
    sim = simulation.run(config.load("paper-slip").with_overrides({"material.theta": 45.0}))
    sim.summary["slip_area_fraction"]
"""

from __future__ import annotations

import ctypes
import functools
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from mpi4py import MPI

from . import linear, meshing, outputs, provenance, sequencing
from .config import Config, InputError
from .model import TwoLayerModel, refuse_rigid_motions
from .nonlinear import (
    ConvergenceError,
    NewtonSolver,
    OuterResult,
    PrimalDualNewtonSolver,
    SubstitutionSolver,
    coupled_solve,
    outer_loop,
    progress_monitor,
)


@dataclass
class Simulation:
    """A solved case: the model (with u and p), the outer-loop record and the summary."""

    cfg: Config
    model: TwoLayerModel
    result: OuterResult
    summary: dict[str, Any] = field(default_factory=dict)


def _log(comm: MPI.Comm, quiet: bool):
    def log(message: str) -> None:
        if comm.rank == 0 and not quiet:
            print(message, flush=True)

    return log


def build_model(
    cfg: Config, *, comm: MPI.Comm = MPI.COMM_WORLD, body_forces=None, plate=None, **kwargs
) -> TwoLayerModel:
    """Mesh the plate and set up the two-layer model of ``cfg`` (on ``plate``, a
    :class:`mesh.Plate`, if given: solutions on one mesh compare dof by dof).  Other keywords
    go to :class:`TwoLayerModel`."""
    if plate is not None:
        return TwoLayerModel(plate, cfg, body_forces=body_forces, **kwargs)
    mesh = meshing.from_config(cfg["plate"], comm=comm)
    return TwoLayerModel(mesh, cfg, body_forces=body_forces, **kwargs)


def run(
    cfg: Config,
    *,
    comm: MPI.Comm = MPI.COMM_WORLD,
    petsc_options: dict[str, Any] | None = None,
    quiet: bool = False,
    body_forces=None,
    on_step=None,
    plate=None,
    model_options: dict[str, Any] | None = None,
    out=None,
    initial=None,
    restart=None,
) -> Simulation:
    """Solve ``cfg``; raises :class:`ConvergenceError` (with the history) when it fails.

    ``on_step(model, k)``, if given, is called after each outer step k (for example an
    :class:`outputs.SeriesWriter`, for output.series).  A case with ``forming.steps >= 1`` goes
    to the quasi-static driver of :mod:`solver.forming`, which writes its time series and
    figures into ``out`` (an :class:`outputs.OutputDir`) if given, and continues from the
    checkpoint in the folder ``restart`` if given.  ``initial(model)``, if given, sets the
    initial guess (u, p) before the solve (adaptivity carries a coarser solution so)."""
    levels = sequencing.check(cfg)  # nested iteration: refused here for what it cannot serve
    if cfg["draping"]["stroke"] > 0:  # the blank formed in space over a punch
        from . import draping

        if restart is not None:
            raise InputError("--restart continues a forming run (forming.steps >= 1) only")
        sim = draping.run(cfg, comm=comm, petsc_options=petsc_options, quiet=quiet, out=out)
        sim.summary = provenance.stamp(sim.summary, comm=comm)
        return sim
    if cfg["forming"]["steps"] > 0:
        from . import forming

        if cfg["solver"]["linear"] == "iterative":
            raise InputError("solver.linear = 'iterative' is not available for forming runs")

        sim = forming.run(
            cfg, comm=comm, petsc_options=petsc_options, quiet=quiet, out=out, restart=restart
        )
        sim.summary = provenance.stamp(sim.summary, comm=comm)
        return sim
    if restart is not None:
        raise InputError("--restart continues a forming run (forming.steps >= 1) only")
    log = _log(comm, quiet)
    model_options = model_options or {}
    coarse: list[dict[str, Any]] = []
    t_coarse = time.perf_counter()
    if levels:
        given = [n for n, v in (("plate", plate), ("body_forces", body_forces)) if v is not None]
        if given or initial is not None:
            what = ", ".join(given) or "initial"
            raise InputError(
                f"solver.grid_sequence: nested iteration makes its own meshes ({what})"
            )
        solve = functools.partial(
            run, comm=comm, petsc_options=petsc_options, quiet=True, model_options=model_options
        )
        initial, coarse = sequencing.initial_guess(cfg, solve=solve, log=log)
    coarse_s = time.perf_counter() - t_coarse
    t0 = time.perf_counter()
    model = build_model(cfg, comm=comm, body_forces=body_forces, plate=plate, **model_options)
    refuse_rigid_motions(model)
    if initial is not None:
        initial(model)
    dofs = model.V.dofmap.index_map.size_global * model.V.dofmap.index_map_bs
    log(
        f"warpweft: case {cfg.name}, {dofs} unknowns on {comm.size} rank(s), "
        f"theta = {cfg['material']['theta']:g} deg, eta = {cfg['contact']['eta']:g} MPa, "
        f"mu = {cfg['contact']['mu']:g}, eps = {cfg['contact']['eps']:g} mm"
    )
    _fault_hook(comm)
    options = {**cfg["solver"]["petsc"], **(petsc_options or {})}
    newton = inner_solver(model, cfg, options=options)
    if not quiet:
        progress_monitor(newton, model, log)
    comm.Barrier()
    setup_s = time.perf_counter() - t0
    checked = False

    def check_options() -> None:  # after a solve PETSc has read every option it will read
        nonlocal checked
        if not checked:
            checked = True
            unused = unused_petsc_options(newton.prefix, options) or []
            unused = [k for k in unused if all(k in u for u in comm.allgather(unused))]
            if unused:  # the same decision on every rank: unused on all of them
                raise InputError(_unused_message(unused) + "; nothing written")

    def step(k: int) -> None:
        check_options()
        if on_step is not None:
            on_step(model, k)

    fallback = None
    try:
        if model.coupled:
            try:
                result = coupled_solve(model, newton, log=log)
            except ConvergenceError as err:  # Φ is not convex: fall back to the outer loop
                log(f"warpweft: {err}; falling back to the outer pressure loop")
                fallback = str(err)
                newton.destroy()
                outer_cfg = cfg.with_overrides({"contact.pressure": "outer"})
                model = build_model(
                    outer_cfg,
                    comm=comm,
                    body_forces=body_forces,
                    plate=model.plate,
                    **model_options,
                )
                newton = inner_solver(model, outer_cfg, options=options)
                if not quiet:
                    progress_monitor(newton, model, log)
        if not model.coupled:
            result = outer_loop(
                model,
                newton,
                tol=cfg["solver"]["outer_tol"],
                max_outer=cfg["solver"]["max_outer"],
                log=log,
                on_step=step,
            )
        check_options()
    except ConvergenceError as err:
        if not checked and comm.rank == 0:
            unused = unused_petsc_options(newton.prefix, options)
            if unused:
                sys.stderr.write(f"warpweft: warning: {_unused_message(unused)}\n")
        err.model = model  # the last iterate, for --keep-failed
        raise
    finally:
        solve_s = time.perf_counter() - t0 - setup_s
        linear_solver = linear.describe(
            newton.snes,
            kind="iterative" if model.blocked else "direct",
            layout="blocked" if model.blocked else "mixed",
            iterations=newton.linear_iterations,
        )
        assembly_s = newton.assemble_time
        inner_name = type(newton).__name__
        newton.destroy()
    sim = Simulation(cfg=cfg, model=model, result=result)
    sim.summary = {
        "converged": result.converged,
        "kappa": [layer.knockdown for layer in model.layers],
        "outer_iterations": len(result.history),
        "newton_iterations": result.newton_iterations,
        "dofs": dofs,
        "ranks": comm.size,
        "pressure_coupling": {
            "requested": cfg["contact"]["pressure"],
            "used": "coupled" if model.coupled else "outer",
            **({"coupled_failure": fallback} if fallback else {}),
        },
        **outputs.summarise(model),
        "history": result.history,
        "parameters": cfg.data,
        "wall_time_s": comm.allreduce(time.perf_counter() - t0, op=MPI.MAX),
        "setup_s": comm.allreduce(setup_s, op=MPI.MAX),  # mesh, spaces, forms, solver
        "solve_s": comm.allreduce(solve_s, op=MPI.MAX),  # Newton and the pressure loop
        "assembly_s": comm.allreduce(assembly_s, op=MPI.MAX),  # of solve_s: F, J and λ
        "linear_solver": linear_solver,
        "inner_solver": inner_name,
        "peak_memory_mb": linear.peak_memory_mb(comm),
    }
    if levels:  # the coarse solves are part of what the user waited for
        sim.summary["wall_time_s"] += comm.allreduce(coarse_s, op=MPI.MAX)
        sim.summary["grid_sequence"] = {
            "levels": coarse,
            "coarse_s": comm.allreduce(coarse_s, op=MPI.MAX),
        }
    sim.summary = provenance.stamp(sim.summary, comm=comm)
    return sim


def inner_solver(model: TwoLayerModel, cfg: Config, *, options: dict[str, Any]) -> NewtonSolver:
    """The solver of the reduced problem that ``solver.inner`` names (see config.py)."""
    inner = cfg["solver"]["inner"]
    smooth = not (model.exact or model.coupled or model.nodal)  # regularised, Gauss points
    if inner in ("primal-dual", "substitution") and not smooth:
        raise InputError(
            f"solver.inner = {inner!r} needs contact.friction = 'regularised', "
            "contact.pressure = 'outer' and the Gauss-point friction"
        )
    if model.linear == "iterative" and not model.blocked:
        if cfg["solver"]["linear"] == "iterative":
            raise InputError(
                "solver.linear = 'iterative' needs contact.friction = 'regularised' and "
                "contact.pressure = 'outer' (the blocked layout)"
            )
    if model.blocked:  # CG + GAMG; the user's options come last
        options = {**linear.ITERATIVE_PETSC, **options}
    kwargs = {"options": options, "atol_factor": cfg["solver"]["atol_factor"]}
    if inner == "substitution":
        solver = SubstitutionSolver(model, **kwargs)
    elif inner == "primal-dual" or (inner == "auto" and smooth):
        # iterative: a fresh multigrid setup (on the kept interpolation) at every Jacobian
        extra = {"refactor_its": linear.REFRESH_ITS} if model.blocked else {}
        solver = PrimalDualNewtonSolver(model, **kwargs, **extra)
    else:
        solver = NewtonSolver(model.residual, model.jacobian, model.u, model.bcs, **kwargs)
    if model.blocked:
        solver.set_near_nullspace(linear.rigid_motions(model.V))
    return solver


def failure_summary(cfg: Config, err: ConvergenceError, *, comm: MPI.Comm) -> dict[str, Any]:
    """What summary.json says of a run that did not converge."""
    return provenance.stamp(
        {
            "converged": False,
            "error": str(err),
            "history": err.history,
            "ranks": comm.size,
            "parameters": cfg.data,
        },
        comm=comm,
    )


# --- reliability: PETSc options that were never used, and the fault hook ---------------------

FAULT_RANK_ENV = "WARPWEFT_FAULT_RANK"


def _fault_hook(comm: MPI.Comm) -> None:
    """Test hook (see solver/cli.py): raise on rank $WARPWEFT_FAULT_RANK as the solve starts."""
    rank = os.environ.get(FAULT_RANK_ENV, "").strip()
    if rank and rank == str(comm.rank):
        raise RuntimeError(f"deliberate fault on rank {comm.rank} ({FAULT_RANK_ENV}={rank})")


@functools.cache
def _petsc_options_used():
    """PetscOptionsUsed from the loaded libpetsc (petsc4py 3.22 does not wrap it), or None."""
    try:
        with open("/proc/self/maps") as maps:
            paths = {line.split()[-1] for line in maps if "/libpetsc" in line}
        lib = ctypes.CDLL(sorted(paths)[0])
        used = lib.PetscOptionsUsed
    except (OSError, IndexError, AttributeError):
        return None
    used.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_int)]
    used.restype = ctypes.c_int
    return used


def unused_petsc_options(prefix: str, keys) -> list[str] | None:
    """The PETSc options (without ``prefix``) that PETSc never read; None if it cannot tell.

    The same test as PETSc's ``-options_left``, asked before the prefixed options are deleted.
    """
    used = _petsc_options_used()
    if used is None:
        return None
    out = []
    for key in keys:
        flag = ctypes.c_int(0)
        if used(None, f"{prefix}{key}".encode(), ctypes.byref(flag)) == 0 and not flag.value:
            out.append(key)
    return out


def _unused_message(keys: list[str]) -> str:
    names = ", ".join(f"-{k}" for k in keys)
    return (
        f"PETSc option(s) {names} never used: unknown, misspelt or not applicable to this "
        "solver (PETSc: 'There are options you set that were not used!')"
    )
