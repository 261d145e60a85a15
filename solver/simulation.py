"""A case from configuration to summary: mesh, model, solve, figures of merit, files.

This is the API that the command line, the demos and the tests share::

    from solver import config, simulation
    sim = simulation.run(config.load("paper-slip").with_overrides({"material.theta": 45.0}))
    sim.summary["slip_area_fraction"]

One driver serves every kind of run, with one contract (:func:`run`) and one result
(:class:`~solver.nonlinear.RunResult`):

* **static** (``forming.steps = 0``): the paper's problem, solved once by the pressure loop of
  §5.2 (or with p(u) inside Newton, ``contact.pressure = "coupled"``);
* **stepped** (``forming.steps >= 1``): the load raised in steps by :func:`solve_steps`, each
  step solved by the same pressure loop: forming at finite strains (:mod:`solver.forming`) and,
  with ``draping.stroke > 0``, the blank formed in space over a punch (:mod:`solver.draping`).
  Those modules supply the model and a :class:`Steps` object (what each step measures, writes
  and reports); they do not import this one.
"""

from __future__ import annotations

import ctypes
import functools
import inspect
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from mpi4py import MPI

from . import (
    draping,
    forming,
    friction,
    linear,
    meshing,
    postprocess,
    provenance,
    results,
    sequencing,
)
from .config import Config, InputError
from .model import TwoLayerModel, refuse_rigid_motions
from .nonlinear import (
    ConvergenceError,
    NewtonSolver,
    PrimalDualNewtonSolver,
    RunResult,
    SubstitutionSolver,
    coupled_solve,
    outer_loop,
    progress_monitor,
)


@dataclass
class Simulation:
    """A solved case: the model (with u and p), what the driver did and the summary."""

    cfg: Config
    model: Any  # TwoLayerModel, forming.FormingModel or draping.DrapingModel
    result: RunResult
    summary: dict[str, Any] = field(default_factory=dict)


class Steps(Protocol):
    """What a stepped run supplies to :func:`solve_steps` (:class:`forming.Steps`,
    :class:`draping.Steps`): the model and its per-step measurements, files and summary."""

    model: Any  # u, u_old, u_older, p, bcs, residual, jacobian, cfg, mesh, proportional,
    # set_load(t), lift_boundary_values(), update_pressure(target), accept_step()
    series_file: str  # the ParaView time series of the steps, in the output folder
    restartable: bool  # whether --restart can continue it (solver/restart.py)
    shots: list  # what the restart state keeps besides the fields (forming's map snapshots)
    n_cells: int

    def header(self, *, dofs: int, ranks: int) -> str: ...
    def displacement(self, t: float) -> float: ...
    def measure(self, t: float) -> dict[str, Any]: ...
    def progress(self, record: dict[str, Any]) -> str: ...
    def series_time(self, record: dict[str, Any]) -> float: ...
    def series_fields(self) -> list[Any]: ...
    def accepted(self, record: dict[str, Any], *, snapshots: bool) -> None: ...
    def restore(self, shots: list, t: float) -> None: ...
    def summary(self, result: RunResult) -> dict[str, Any]: ...
    def figures(self, result: RunResult, folder: Path) -> None: ...
    def report(self, summary: dict[str, Any]) -> str | None: ...


# a study's levels print Newton's progress at most this often (seconds)
PROGRESS_EVERY = 10.0


def time_left(elapsed: float, done: float, total: float, *, prefix: str = "; ") -> str:
    """ "; 12 s elapsed, about 30 s left" from the work done of the total (load factor, unknowns
    solved, ...) in ``elapsed`` seconds, in proportion; "" before anything is done.  Progress
    is printed as lines, not as a tqdm bar (installed in the image): the lines go to logs and
    CI, from rank 0 of many, where a bar's carriage returns would garble them."""
    if done <= 0.0 or total <= 0.0:
        return ""
    left = max(elapsed * (total - done) / done, 0.0)
    return f"{prefix}{_duration(elapsed)} elapsed, about {_duration(left)} left"


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def logger(comm: MPI.Comm, *, quiet: bool = False) -> Callable[[str], None]:
    """``log(message)``: print on rank 0 (nothing if ``quiet``), flushed at once."""

    def log(message: str) -> None:
        if comm.rank == 0 and not quiet:
            print(message, flush=True)

    return log


def kind(cfg: Config) -> str:
    """The kind of run ``cfg`` asks for: "static", "forming" (forming.steps >= 1) or "draping"
    (draping.stroke > 0)."""
    if cfg["draping"]["stroke"] > 0:
        return "draping"
    return "forming" if cfg["forming"]["steps"] > 0 else "static"


def build_model(
    cfg: Config, *, comm: MPI.Comm = MPI.COMM_WORLD, body_forces=None, plate=None, **kwargs
) -> TwoLayerModel:
    """Mesh the plate and set up the two-layer model of ``cfg`` (on ``plate``, a
    :class:`mesh.Plate`, if given: solutions on one mesh compare dof by dof).  Other keywords
    go to :class:`TwoLayerModel`."""
    if plate is not None:
        return TwoLayerModel(plate, cfg, body_forces=body_forces, **kwargs)
    mesh = meshing.from_config(cfg["plate"], comm=comm, linear=cfg["solver"]["linear"])
    return TwoLayerModel(mesh, cfg, body_forces=body_forces, **kwargs)


# the model of each kind of run: its constructor's keywords are what model_options may hold
_MODELS = {
    "static": TwoLayerModel,
    "forming": forming.FormingModel,
    "draping": draping.DrapingModel,
}


def _refuse(what: str, *, body_forces, model_options, initial, restart) -> None:
    """Refuse, in one line, the options of :func:`run` that this kind of run cannot honour
    (before anything is built)."""
    takes = {
        name
        for name, p in inspect.signature(_MODELS[what].__init__).parameters.items()
        if p.kind is p.KEYWORD_ONLY
    }
    model_name = _MODELS[what].__name__
    if body_forces is not None and "body_forces" not in takes:
        raise InputError(f"body_forces: {model_name} (a {what} run) takes no body forces")
    for key in model_options:
        if key not in takes - {"body_forces"}:
            others = ", ".join(sorted(takes - {"body_forces"})) or "none"
            raise InputError(
                f"model_options {key!r}: {model_name} (a {what} run) does not take it "
                f"(it takes: {others})"
            )
    if initial is not None and what != "static":
        raise InputError(
            f"initial: a {what} run starts from the natural state at load factor 0 "
            "(an initial guess applies to the static problem only)"
        )
    if restart is not None and what != "forming":
        raise InputError(
            f"--restart continues a forming run (forming.steps >= 1) only, not a {what} run"
        )


def run(
    cfg: Config,
    *,
    comm: MPI.Comm = MPI.COMM_WORLD,
    petsc_options: dict[str, Any] | None = None,
    quiet: bool = False,
    body_forces=None,
    on_step: Callable[[Any, int], None] | None = None,
    plate=None,
    model_options: dict[str, Any] | None = None,
    out=None,
    initial: Callable[[Any], None] | None = None,
    restart: str | Path | None = None,
    summarise: bool = True,
    progress: Callable[[str], None] | None = None,
) -> Simulation:
    """Solve ``cfg``, static or stepped; raises :class:`ConvergenceError` (with the history)
    when it fails, and :class:`InputError` (one line) for an option this kind of run cannot
    honour.

    ``on_step(model, k)``, if given, is called after each outer step k = 1, 2, ... of the
    pressure loop (numbered through all the load steps of a stepped run), for example an
    :class:`results.SeriesWriter` for output.series.  ``plate``: the mesh to solve on.
    ``body_forces`` and ``model_options``: keywords of the model's constructor (refused where
    the model does not take them).  ``out`` (an :class:`results.OutputDir`) receives what the
    run writes besides the fields: a stepped run's time series and figures, and after each
    step its restart state; ``restart`` continues a forming run from the checkpoint in that
    folder.  ``initial(model)``, for a static run, sets the initial guess (u, p) before the
    solve (adaptivity carries a coarser solution so).  ``summarise=False`` leaves the figures
    of :func:`postprocess.summarise` out of a static run's summary (the counts and times stay):
    nested iteration's coarse solves are only starting points.  ``progress(line)``, if given,
    receives Newton's progress lines of a static run even when ``quiet`` (at most one per
    PROGRESS_EVERY seconds: a study's levels)."""
    what = kind(cfg)
    sequencing.check(cfg)  # nested iteration: refused here for what it cannot serve
    model_options = dict(model_options or {})
    _refuse(
        what, body_forces=body_forces, model_options=model_options, initial=initial, restart=restart
    )
    if what != "static" and cfg["solver"]["linear"] == "iterative":
        raise InputError(f"solver.linear = 'iterative' is not available for {what} runs")
    if what != "static" and cfg["solver"]["inner"] not in ("auto", "newton"):
        raise InputError(
            f"solver.inner = {cfg['solver']['inner']!r} is not available for {what} runs "
            "(they use Newton on the full Jacobian)"
        )
    log = logger(comm, quiet=quiet)
    if what == "static":
        sim = _run_static(
            cfg,
            comm=comm,
            petsc_options=petsc_options,
            quiet=quiet,
            log=log,
            body_forces=body_forces,
            on_step=on_step,
            plate=plate,
            model_options=model_options,
            initial=initial,
            summarise=summarise,
            progress=progress,
        )
    else:
        t0 = time.perf_counter()
        if what == "draping":
            if cfg["forming"]["steps"] < 1:
                raise InputError("draping needs forming.steps >= 1 (the punch stroke's load steps)")
            steps: Steps = draping.Steps(draping.build_model(cfg, comm=comm, plate=plate))
        else:
            model = forming.build_model(
                cfg, comm=comm, plate=plate, body_forces=body_forces, **model_options
            )
            refuse_rigid_motions(model)
            steps = forming.Steps(model)
        sim = run_steps(
            steps,
            petsc_options=petsc_options,
            quiet=quiet,
            on_step=on_step,
            out=out,
            restart=restart,
            t_start=t0,
        )
    sim.summary = provenance.stamp(sim.summary, comm=comm)
    return sim


class _OptionCheck:
    """Refuses PETSc options that no rank used, once, after the first solve that took a Newton
    step (then PETSc has read every option it will read; a start that already converges never
    sets the linear solver up, so its options cannot be judged)."""

    def __init__(self, newton: NewtonSolver, options: dict[str, Any], comm: MPI.Comm) -> None:
        self.newton, self.options, self.comm = newton, options, comm
        self.checked = False

    def __call__(self) -> None:
        stepped = self.comm.allreduce(self.newton.linear_iterations, op=MPI.MAX) > 0
        if not self.checked and stepped:
            self.checked = True
            unused = unused_petsc_options(self.newton.prefix, self.options) or []
            unused = [k for k in unused if all(k in u for u in self.comm.allgather(unused))]
            if unused:  # the same decision on every rank: unused on all of them
                raise InputError(_unused_message(unused) + "; nothing written")

    def warn(self) -> None:
        """After a failed solve: the unused options as a warning (rank 0), if not yet checked."""
        if not self.checked and self.comm.rank == 0:
            unused = unused_petsc_options(self.newton.prefix, self.options)
            if unused:
                sys.stderr.write(f"warpweft: warning: {_unused_message(unused)}\n")


def _run_static(
    cfg: Config,
    *,
    comm: MPI.Comm,
    petsc_options,
    quiet: bool,
    log,
    body_forces,
    on_step,
    plate,
    model_options,
    initial,
    summarise: bool,
    progress: Callable[[str], None] | None = None,
) -> Simulation:
    given = [n for n, v in (("plate", plate), ("body_forces", body_forces)) if v is not None]
    if initial is not None:
        given.append("initial")
    requested = cfg["solver"]["grid_sequence"]
    if requested not in ("auto", 0) and given:
        raise InputError(
            f"solver.grid_sequence: nested iteration makes its own mesh ({', '.join(given)})"
        )
    sequence = sequencing.plan(cfg, given=", ".join(g.replace("_", " ") for g in given))
    coarse: list[dict[str, Any]] = []
    coarse_s = 0.0
    t0 = time.perf_counter()
    model = build_model(cfg, comm=comm, body_forces=body_forces, plate=plate, **model_options)
    refuse_rigid_motions(model)
    dofs = model.V.dofmap.index_map.size_global * model.V.dofmap.index_map_bs
    build_s = time.perf_counter() - t0
    linear_reason = _linear_reason(cfg, model)
    first = None
    if sequence.levels:
        t_coarse = time.perf_counter()
        solve = functools.partial(
            run,
            comm=comm,
            petsc_options=petsc_options,
            quiet=True,
            model_options=model_options,
            summarise=False,
        )
        nx, ny = sequencing.coarse_sizes(cfg["plate"]["nx"], cfg["plate"]["ny"], sequence.levels)[0]
        first = sequencing.solve_level(cfg, nx, ny, solve=solve, initial=None)
        slides = not sequencing.sticks(first[0].model)
        nested_iterative = (
            cfg["solver"]["linear"] == "auto"
            and slides
            and model.blocked
            and dofs >= linear.NESTED_CROSSOVER
        )
        if nested_iterative and model.linear != "iterative":
            model.linear = "iterative"
            linear_reason = (
                f"auto: nested from {nx} x {ny}, which slides, and from "
                f"{linear.NESTED_CROSSOVER} unknowns on"
            )
        if cfg["solver"]["linear"] == "auto" and not slides:
            try:  # where nothing slides: one factorisation per step, if it fits
                meshing.check_size(cfg["plate"]["nx"], cfg["plate"]["ny"], linear="direct")
                fits = True
            except InputError:
                fits = False
            if fits and model.linear != "direct":
                model.linear = "direct"
                linear_reason = f"auto: the coarsest mesh, {nx} x {ny}, sticks everywhere"
            if sequence.requested == "auto":
                sequence.reason = (
                    f"{sequence.reason}, but {nx} x {ny} sticks everywhere: a cold start"
                )
                coarse.append(first[1])
                sequence.levels, first = 0, None
        coarse_s = time.perf_counter() - t_coarse
    log(
        f"warpweft: case {cfg.name}, {dofs} unknowns on {comm.size} rank(s), "
        f"theta = {cfg['material']['theta']:g} deg, eta = {cfg['contact']['eta']:g} MPa, "
        f"mu = {cfg['contact']['mu']:g}, eps = {cfg['contact']['eps']:g} mm; "
        f"linear solver {model.linear} ({linear_reason}); {sequence.describe()}"
    )
    if sequence.levels:
        t_coarse = time.perf_counter()
        auto = cfg["solver"]["linear"] == "auto"
        linear_coarse = None
        if auto and model.linear == "direct":
            linear_coarse = "direct"  # the coarsest mesh sticks, or a mixed layout
        elif auto and slides and model.blocked:
            linear_coarse = "nested"  # iterative from linear.NESTED_CROSSOVER on
        initial, coarse = sequencing.initial_guess(
            cfg, solve=solve, log=log, levels=sequence.levels, first=first, linear=linear_coarse
        )
        coarse_s += time.perf_counter() - t_coarse
    coarse_s = comm.allreduce(coarse_s, op=MPI.MAX)
    t0 = time.perf_counter() - build_s  # the coarse solves are not the fine mesh's setup
    _fault_hook(comm)
    options = {**cfg["solver"]["petsc"], **(petsc_options or {})}
    newton = inner_solver(model, cfg, options=options)
    if initial is not None:
        # A warm start keeps a cold start's tolerance, scaled by |F(u₀)| at the lifted boundary
        # values: the same answer, not a tighter one chasing the small residual of a good guess.
        model.lift_boundary_values()
        newton.set_atol(max(cfg["solver"]["atol_factor"] * newton.residual_norm(), 1e-300))
        t_carry = time.perf_counter()
        initial(model)
        if coarse:  # carrying the coarse solution here is nested iteration's work, not setup
            carry_s = comm.allreduce(time.perf_counter() - t_carry, op=MPI.MAX)
            coarse_s += carry_s
            t0 += carry_s
    if not quiet:
        progress_monitor(newton, model, log)
    elif progress is not None:
        progress_monitor(newton, model, progress, every=PROGRESS_EVERY)
    comm.Barrier()
    setup_s = time.perf_counter() - t0
    check = _OptionCheck(newton, options, comm)

    def step(k: int) -> None:
        check()
        if on_step is not None:
            on_step(model, k)

    fallback = None
    try:
        if model.coupled:
            try:
                outer = coupled_solve(model, newton, log=log)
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
                check.newton = newton
                if not quiet:
                    progress_monitor(newton, model, log)
        if not model.coupled:
            outer = outer_loop(model, newton, cfg["solver"], log=log, on_step=step)
        check()
    except ConvergenceError as err:
        check.warn()
        err.model = model  # the last iterate, for --keep-failed
        raise
    finally:
        solve_s = time.perf_counter() - t0 - setup_s
        linear_solver = linear.describe(
            newton.snes,
            kind=model.linear,
            layout="blocked" if model.blocked else "mixed",
            iterations=newton.linear_iterations,
        )
        assembly_s = newton.assemble_time
        inner_name = type(newton).__name__
        newton.destroy()
    result = outer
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
        **(postprocess.summarise(model) if summarise else {}),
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
    sim.summary["linear_solver"]["requested"] = cfg["solver"]["linear"]
    sim.summary["linear_solver"]["reason"] = linear_reason
    # the coarse solves (also a probe that ended in a cold start) are part of what the user
    # waited for
    sim.summary["wall_time_s"] += coarse_s
    sim.summary["grid_sequence"] = {
        "levels": coarse,
        "coarse_s": coarse_s,
        "requested": sequence.requested,
        "used": sequence.levels,
        "reason": sequence.reason,
    }
    return sim


def _linear_reason(cfg: Config, model) -> str:
    """Why the model's linear solver is the one it is, in words (the run's first line)."""
    choice = cfg["solver"]["linear"]
    if choice != "auto":
        return "solver.linear"
    if not model.blocked:
        return "auto: the mixed layout (exact friction or coupled pressure) is solved directly"
    if model.linear == "iterative":
        return f"auto: from {linear.AUTO_CROSSOVER} unknowns on"
    return f"auto: below {linear.AUTO_CROSSOVER} unknowns"


# --- stepped runs ---------------------------------------------------------------------------


def run_steps(
    steps: Steps,
    *,
    petsc_options: dict[str, Any] | None = None,
    quiet: bool = False,
    on_step: Callable[[Any, int], None] | None = None,
    out=None,
    restart: str | Path | None = None,
    t_start: float | None = None,
) -> Simulation:
    """A stepped run of ``steps`` (its model built): :func:`solve_steps`, the time series of
    the steps (``steps.series_file``), the restart state and the figures into ``out`` if
    given, and the summary.  ``restart``: a run folder whose restart state to continue from."""
    from . import restart as restarts

    t_start = time.perf_counter() if t_start is None else t_start
    model = steps.model
    cfg = model.cfg
    comm = model.mesh.comm
    log = logger(comm, quiet=quiet)
    dofs = model.V.dofmap.index_map.size_global * model.V.dofmap.index_map_bs
    sequence = sequencing.plan(cfg)
    linear_reason = (
        "auto: a stepped run is solved directly"
        if cfg["solver"]["linear"] == "auto"
        else "solver.linear"
    )
    log(
        f"{steps.header(dofs=dofs, ranks=comm.size)}; linear solver direct ({linear_reason}); "
        f"{sequence.describe()}"
    )
    resume = None
    if restart is not None:
        if not steps.restartable:
            raise InputError("--restart continues a forming run (forming.steps >= 1) only")
        resume, shots = restarts.load(restart, model, cfg)
        steps.restore(shots, resume["t"])
        log(
            f"restarting from step {len(resume['steps'])} (load factor {resume['t']:.4g}) of "
            f"{restart}"
        )
    _fault_hook(comm)
    options = {**cfg["solver"]["petsc"], **(petsc_options or {})}
    newton = NewtonSolver(model.residual, model.jacobian, model.u, model.bcs, options=options)
    if not quiet:
        progress_monitor(newton, model, log)
    check = _OptionCheck(newton, options, comm)
    series = (
        results.SeriesWriter(out.tmp / steps.series_file, fields=lambda _: steps.series_fields())
        if out is not None
        else None
    )

    def on_outer(k: int) -> None:
        check()
        if on_step is not None:
            on_step(model, k)

    def on_solved(record: dict[str, Any]) -> None:
        if series is not None:  # before accept_step: the step's increments are still there
            series(model, steps.series_time(record))

    saver = None
    if out is not None and steps.restartable:  # appends each step: a cost independent of N
        saver = restarts.Writer(out.path / results.RESTART_DIR, cfg)

    def on_accept(record: dict[str, Any], state: dict[str, Any]) -> None:
        steps.accepted(record, snapshots=out is not None)
        if saver is not None:
            saver.save(model, state, steps.shots)
            restarts.stop_hook(len(state["steps"]))

    try:
        result = solve_steps(
            steps,
            newton=newton,
            log=log,
            on_outer=on_outer,
            on_solved=on_solved,
            on_accept=on_accept,
            resume=resume,
        )
        check()
    except KeyboardInterrupt:
        folder = out.path / results.RESTART_DIR if out is not None else None
        if folder is not None and comm.rank == 0 and folder.is_dir():
            print(
                f"warpweft: the last completed step is in {folder}; "
                f"continue with --restart {out.path}",
                file=sys.stderr,
                flush=True,
            )
        raise
    except ConvergenceError as err:
        check.warn()
        err.model = model
        raise
    finally:
        linear_solver = linear.describe(
            newton.snes, kind="direct", layout="mixed", iterations=newton.linear_iterations
        )
        newton.destroy()
        if series is not None:
            series.close()
    linear_solver.update(requested=cfg["solver"]["linear"], reason=linear_reason)
    summary: dict[str, Any] = {
        "converged": True,
        "kappa": [layer.knockdown for layer in model.layers],
        "dofs": dofs,
        "ranks": comm.size,
        **steps.summary(result),
        "parameters": cfg.data,
        "linear_solver": linear_solver,
        "grid_sequence": {
            "levels": [],
            "coarse_s": 0.0,
            "requested": sequence.requested,
            "used": 0,
            "reason": sequence.reason,
        },
    }
    if restart is not None:
        summary["restarted_from"] = {"dir": str(restart), "step": len(resume["steps"])}
    line = steps.report(summary)
    if line:
        log(line)
    if out is not None:
        steps.figures(result, out.tmp)
    summary["wall_time_s"] = comm.allreduce(time.perf_counter() - t_start, op=MPI.MAX)
    return Simulation(cfg=cfg, model=model, result=result, summary=summary)


def _after(on_outer: Callable[[int], None], done: int, k: int) -> None:
    on_outer(done + k)  # outer step k of this load step, after ``done`` earlier ones


def solve_steps(
    steps: Steps,
    *,
    newton: NewtonSolver | None = None,
    petsc_options: dict[str, Any] | None = None,
    log: Callable[[str], None] = print,
    on_outer: Callable[[int], None] | None = None,
    on_accept: Callable[[dict[str, Any], dict[str, Any]], None] | None = None,
    on_solved: Callable[[dict[str, Any]], None] | None = None,
    resume: dict[str, Any] | None = None,
) -> RunResult:
    """Raise the load factor from 0 to 1 in ``forming.steps`` increments, cutting on failure.

    Each step: the new boundary values, the predictor u = u_n + (Δt/Δt_prev)(u_n − u_{n−1})
    (for proportional loading; u_n along a path), then the pressure loop of §5.2 (Newton on
    the frozen-p problem, p ← p(u)).  A failed step is undone and retried with half the
    increment; the increment grows back (doubling) up to 1/steps after each success.  Raises
    :class:`ConvergenceError` when it would fall below ``forming.min_step``.

    ``steps`` measures each accepted step (its record) and writes its progress line.
    ``on_outer(k)`` is called after each outer step k (numbered through all the steps);
    ``on_solved(record)`` after each converged step, before the model accepts it (u_n is still
    the last step's: the time series, whose ``slip_increment`` is ū − ū_n);
    ``on_accept(record, state)`` after each accepted step, with the driver's state; ``resume``:
    such a state, with the model's fields already restored: continue from there.  ``newton``:
    the solver to use (its owner destroys it); by default one with the case's PETSc options
    and ``petsc_options``.
    """
    model = steps.model
    cfg = model.cfg
    fcfg = cfg["forming"]
    own = newton is None
    if own:
        options = {**cfg["solver"]["petsc"], **(petsc_options or {})}
        newton = NewtonSolver(model.residual, model.jacobian, model.u, model.bcs, options=options)
    result = RunResult()
    dt_nominal = 1.0 / fcfg["steps"]
    dt, dt_prev, t = dt_nominal, 0.0, 0.0
    u, u_old, u_older = model.u.x.array, model.u_old.x.array, model.u_older.x.array
    p_saved = model.p.x.array.copy()
    warned = False
    scale = 0.0
    if resume is not None:
        t, dt, dt_prev, scale = (resume[k] for k in ("t", "dt", "dt_prev", "scale"))
        warned = resume["warned"]
        result.steps = list(resume["steps"])
        result.cuts = resume["cuts"]
        result.history = list(resume.get("history", []))
    t_steps, t_begin = time.perf_counter(), t  # for the time left (a restart begins at t)
    try:
        while t < 1.0 - 1e-12:
            dt = min(dt, 1.0 - t)
            t0 = time.perf_counter()
            # The tolerance: atol_factor |F| at the last state lifted onto the new boundary
            # values, a measure of an increment's load (not of the predictor's quality); the
            # largest so far, so that a step that adds no load (a hold) has one too.
            model.set_load(t + dt)
            u[:] = u_old
            model.lift_boundary_values()
            scale = max(scale, newton.residual_norm())
            newton.set_atol(cfg["solver"]["atol_factor"] * max(scale, 1e-300))
            if dt_prev > 0 and model.proportional:  # a path need not continue as it went
                u[:] = u_old + (dt / dt_prev) * (u_old - u_older)
                model.u.x.scatter_forward()
            done = len(result.history)
            try:
                outer = outer_loop(
                    model,
                    newton,
                    cfg["solver"],
                    log=lambda message: None,
                    on_step=None if on_outer is None else functools.partial(_after, on_outer, done),
                )
            except ConvergenceError as err:
                result.cuts += 1
                result.history.extend(err.history)
                u[:] = u_old
                model.u.x.scatter_forward()
                model.p.x.array[:] = p_saved
                step = len(result.steps) + 1
                if dt / 2 < fcfg["min_step"] * (1 - 1e-12):
                    raise ConvergenceError(
                        f"load step {step} (load factor {t + dt:.4g}) failed and its increment "
                        f"cannot be cut below forming.min_step = {fcfg['min_step']:g}: {err}",
                        [*result.steps, *err.history],
                    ) from None
                dt /= 2
                log(f"step {step:3d}: {err}; cutting the increment to {dt:.4g}")
                continue
            result.history.extend(outer.history)
            its = sum(outer.newton_iterations)
            t += dt
            record: dict[str, Any] = {
                "step": len(result.steps) + 1,
                "load_factor": t,
                "displacement": steps.displacement(t),
                "increment": dt,
                "outer_iterations": len(outer.history),
                "newton_iterations": its,
                **steps.measure(t),
            }
            record["time_s"] = time.perf_counter() - t0
            result.steps.append(record)
            if on_solved is not None:
                on_solved(record)
            model.accept_step()
            p_saved[:] = model.p.x.array
            dt_prev = dt
            elapsed = time.perf_counter() - t_steps
            log(f"{steps.progress(record)}{time_left(elapsed, t - t_begin, 1.0 - t_begin)}")
            if record["locked_cells"] and not warned:
                warned = True
                log(
                    f"warning: {record['locked_cells']} of {steps.n_cells} cells beyond the "
                    f"locking angle {fcfg['locking_angle']:g} deg at step {record['step']} "
                    "(field 'locked')"
                )
            dt = min(2.0 * dt, dt_nominal)
            if on_accept is not None:
                state = {
                    "t": t,
                    "dt": dt,
                    "dt_prev": dt_prev,
                    "scale": scale,
                    "warned": warned,
                    "steps": result.steps,
                    "cuts": result.cuts,
                    "newton_iterations": sum(result.newton_iterations),
                    "history": result.history,
                }
                on_accept(record, state)
    finally:
        if own:
            newton.destroy()
    result.converged = True
    return result


def inner_solver(model: TwoLayerModel, cfg: Config, *, options: dict[str, Any]) -> NewtonSolver:
    """The solver of the reduced problem that ``solver.inner`` names (see config.py)."""
    inner = cfg["solver"]["inner"]
    smooth = not (model.exact or model.coupled or model.nodal)  # regularised, Gauss points
    if not friction.has_dual_tangent(model.friction_law):
        if inner == "primal-dual":
            raise InputError(
                f"solver.inner = 'primal-dual' uses eq. 21's tangent, which is not that of the "
                f"friction law {type(model.friction_law).__name__}: use solver.inner = 'newton' "
                "(or 'auto'), whose Jacobian is the law's own derivative"
            )
        smooth = False  # auto: Newton on the law's own derivative, never a silent mismatch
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
    if cfg["solver"]["pc_variables"] == "wd" and cfg["solver"]["linear"] == "direct":
        raise InputError(
            "solver.pc_variables = 'wd' needs the iterative path "
            "(solver.linear = 'iterative', or 'auto' on a large mesh)"
        )
    iterative = model.linear == "iterative"
    if iterative:  # CG + GAMG; the user's options come last
        options = {**linear.ITERATIVE_PETSC, **options}
    kwargs = {"options": options, "atol_factor": cfg["solver"]["atol_factor"]}
    if inner == "substitution":
        solver = SubstitutionSolver(model, **kwargs)
    elif inner == "primal-dual" or (inner == "auto" and smooth):
        extra = {}
        if iterative:  # the multigrid setup kept while CG needs few iterations
            extra = {"refactor_its": linear.REFRESH_ITS, "reuse_drop": linear.REFRESH_DROP}
        solver = PrimalDualNewtonSolver(model, **kwargs, **extra)
    else:
        solver = NewtonSolver(model.residual, model.jacobian, model.u, model.bcs, **kwargs)
    if iterative:
        solver.set_near_nullspace(linear.rigid_motions(model.V))
        if cfg["solver"]["pc_variables"] == "wd":
            linear.precondition_in_wd(solver.snes.getKSP())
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
