"""A case from configuration to summary: mesh, model, solve, figures of merit, files.

This is the API that the command line, the demos and the tests share::

    from solver import config, simulation
    sim = simulation.run(config.load("paper-slip").with_overrides({"material.theta": 45.0}))
    sim.summary["slip_area_fraction"]
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from mpi4py import MPI

from . import mesh as plate_mesh
from . import outputs
from .config import Config
from .model import TwoLayerModel
from .solvers import ConvergenceError, NewtonSolver, OuterResult, outer_loop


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


def build_model(cfg: Config, *, comm: MPI.Comm = MPI.COMM_WORLD, body_forces=None) -> TwoLayerModel:
    """Mesh the plate and set up the two-layer model of ``cfg``."""
    plate = cfg["plate"]
    mesh = plate_mesh.build(
        length=plate["length"],
        width=plate["width"],
        nx=plate["nx"],
        ny=plate["ny"],
        cell=plate["cell"],
        mesh_file=plate["mesh_file"],
        comm=comm,
    )
    return TwoLayerModel(mesh, cfg, body_forces=body_forces)


def run(
    cfg: Config,
    *,
    comm: MPI.Comm = MPI.COMM_WORLD,
    petsc_options: dict[str, Any] | None = None,
    quiet: bool = False,
    body_forces=None,
) -> Simulation:
    """Solve ``cfg``; raises :class:`ConvergenceError` (with the history) when it fails."""
    t0 = time.perf_counter()
    log = _log(comm, quiet)
    model = build_model(cfg, comm=comm, body_forces=body_forces)
    dofs = model.V.dofmap.index_map.size_global * model.V.dofmap.index_map_bs
    log(
        f"warpweft: case {cfg.name}, {dofs} unknowns on {comm.size} rank(s), "
        f"theta = {cfg['material']['theta']:g} deg, eta = {cfg['contact']['eta']:g} MPa, "
        f"mu = {cfg['contact']['mu']:g}, eps = {cfg['contact']['eps']:g} mm"
    )
    options = {**cfg["solver"]["petsc"], **(petsc_options or {})}
    newton = NewtonSolver(
        model.residual,
        model.jacobian,
        model.u,
        model.bcs,
        options=options,
        atol_factor=cfg["solver"]["atol_factor"],
    )
    try:
        result = outer_loop(
            model,
            newton,
            tol=cfg["solver"]["outer_tol"],
            max_outer=cfg["solver"]["max_outer"],
            log=log,
        )
    finally:
        newton.destroy()
    sim = Simulation(cfg=cfg, model=model, result=result)
    sim.summary = {
        "converged": result.converged,
        "kappa": [layer.knockdown for layer in model.layers],
        "outer_iterations": len(result.history),
        "newton_iterations": result.newton_iterations,
        "dofs": dofs,
        "ranks": comm.size,
        **outputs.summarise(model),
        "history": result.history,
        "parameters": cfg.data,
        "wall_time_s": comm.allreduce(time.perf_counter() - t0, op=MPI.MAX),
    }
    return sim


def failure_summary(cfg: Config, err: ConvergenceError, *, comm: MPI.Comm) -> dict[str, Any]:
    """What summary.json says of a run that did not converge."""
    return {
        "converged": False,
        "error": str(err),
        "history": err.history,
        "ranks": comm.size,
        "parameters": cfg.data,
    }
