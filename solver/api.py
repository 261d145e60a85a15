"""The Python API, for notebooks and scripts: ``solver.run``, ``solver.load`` and :class:`Result`.

::

    import solver
    result = solver.run("paper-slip", theta=30, nx=68, ny=38)
    result.summary["slip_area_fraction"]
    result.fields["slip"]               # a dolfinx.fem.Function
    result.save("runs/slip30")          # summary.json, fields.xdmf, VTX, checkpoint.bp
    again = solver.load("runs/slip30")  # the same summary and fields, read back

Overrides are named like the command line's flags (``theta``, ``eta``, ``nx``, ``steps``, ...)
or as dotted keys of the TOML case (``**{"contact.mu": 0.5}``).  Bad input raises
:class:`solver.config.InputError` with the command line's message; a solve that fails raises
:class:`solver.nonlinear.ConvergenceError`.  Nothing here changes the caller's global state
(``pyvista.OFF_SCREEN``, ``$DISPLAY``, PETSc's options database).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mpi4py import MPI

from . import config, postprocess, results
from .config import InputError


@dataclass
class Result:
    """A solved (or loaded) case: its summary, its fields by name and their mesh."""

    summary: dict[str, Any]
    fields: dict[str, Any]  # name -> dolfinx.fem.Function (postprocess.FIELD_UNITS)
    mesh: Any  # dolfinx.mesh.Mesh
    config: config.Config | None = None
    simulation: Any = field(default=None, repr=False)  # simulation.Simulation, if solved here

    def save(self, folder: str | Path) -> Path:
        """Write summary.json and the fields into ``folder``, atomically as ``warpweft run``
        does: the files appear together, and replace an earlier result's.  Only a folder that
        is new, empty or holds a warpweft result is written, and only warpweft's own files are
        replaced (solver/ownership.py).  Collective."""
        from . import figures

        out = results.OutputDir(folder, self.mesh.comm, writes=figures.RUN_FIGURES)
        try:
            out.write_solution(list(self.fields.values()), self.mesh)
            out.write_json(results.SUMMARY_FILE, self.summary)
            out.commit()
        except BaseException:
            out.abandon()
            raise
        return Path(folder)

    def plot(self, name: str, *, screenshot: str | Path | None = None, off_screen=None, **kwargs):
        """A pyvista Plotter showing the field ``name`` on this rank's cells (a vector field
        by its magnitude, on the mesh displaced by it for u1 and u2).

        With ``screenshot`` (a PNG path) it renders off screen and returns the image as an
        array (height, width, 3).  Other keywords go to ``Plotter.add_mesh``."""
        import numpy as np
        import pyvista
        from dolfinx import plot

        from . import figures

        if name not in self.fields:
            raise InputError(f"no field {name!r}; fields: {', '.join(self.fields)}")
        f = self.fields[name]
        space = f.function_space
        element = space.ufl_element()
        cell_field = element.embedded_superdegree == 0
        if cell_field:
            grid = pyvista.UnstructuredGrid(*plot.vtk_mesh(self.mesh))
        else:
            grid = pyvista.UnstructuredGrid(*plot.vtk_mesh(space))
        values = f.x.array.real
        shape = element.reference_value_shape
        if shape:
            vectors = np.zeros((values.size // shape[0], 3))
            vectors[:, : shape[0]] = values.reshape(-1, shape[0])
            values = np.linalg.norm(vectors, axis=1)
            if name in ("u1", "u2"):
                grid.points += vectors
        if cell_field:  # vtk_mesh(mesh) has the cells this rank owns, in local order
            grid.cell_data[name] = values[space.dofmap.list[: grid.n_cells, 0]]
        else:
            grid.point_data[name] = values
        if screenshot is None:
            pl = pyvista.Plotter(off_screen=off_screen)
            figures.add_field(pl, grid, name, **kwargs)  # bar in words, unit, round ticks
            pl.view_xy()
            return pl
        with figures.offscreen():
            figures.display()
            pl = pyvista.Plotter(off_screen=True)
            figures.add_field(pl, grid, name, **kwargs)
            pl.view_xy()
            image = pl.screenshot(str(screenshot), return_img=True)
            pl.close()
        return image


def _interrupted(err: BaseException) -> bool:
    from .cli import _interrupt_cause

    return _interrupt_cause(err) is not None


def _petsc_reason(err: BaseException) -> str:
    from .cli import _petsc_reason as reason

    return reason(err)


def _overrides(overrides: dict[str, Any]) -> dict[str, Any]:
    """CLI-style names (theta=30, nx=68) and dotted keys ("contact.mu") -> dotted keys."""
    import difflib

    from .cli import CASE_FLAGS

    flags = dict(CASE_FLAGS)
    out = {}
    for key, value in overrides.items():
        if "." not in key and key not in flags:
            near = difflib.get_close_matches(key, list(flags), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else f"; options: {', '.join(flags)}"
            raise InputError(f"unknown option {key!r}{hint} (or a dotted key, e.g. 'contact.mu')")
        out[flags.get(key, key)] = value
    return out


def run(
    case: str | Path | config.Config,
    /,
    *,
    comm: MPI.Comm = MPI.COMM_WORLD,
    quiet: bool = True,
    petsc_options: dict[str, Any] | None = None,
    restart: str | Path | None = None,
    body_forces: Any = None,
    friction_law: Any = None,
    **overrides: Any,
) -> Result:
    """Solve a shipped case (``"paper"``, ``"paper-slip"``, ``"bias-extension"``), a TOML file
    or a :class:`config.Config`, with ``overrides`` applied; the progress lines only if
    ``quiet=False``.  ``restart``: a folder whose forming checkpoint to continue from.

    User terms: ``body_forces`` (per layer, a UFL vector or ``None``, as
    :class:`solver.model.TwoLayerModel` takes them) and ``friction_law`` (an instance of a
    subclass of :class:`solver.friction.RegularisedFriction` whose UFL replaces eq. 21; it is
    solved by Newton on its own derivative, see ``demos/custom_law.py``)."""
    from petsc4py import PETSc

    from . import plan, simulation

    cfg = case if isinstance(case, config.Config) else config.load(str(case))
    cfg = cfg.with_overrides(_overrides(overrides))
    given = {**cfg["solver"]["petsc"], **(petsc_options or {})}
    try:  # no output folder here: PETSc's viewers may write to the screen only
        plan.confine_petsc(plan.run_petsc_tokens([], given, dict(os.environ)), None)
    except plan.PlanError as err:
        raise InputError(str(err)) from None
    db = PETSc.Options()
    before = db.getAll()
    try:
        sim = simulation.run(
            cfg,
            comm=comm,
            petsc_options=petsc_options,
            quiet=quiet,
            restart=restart,
            body_forces=body_forces,
            model_options={"friction_law": friction_law} if friction_law is not None else None,
        )
    except PETSc.Error as err:
        if not given or _interrupted(err):
            raise
        names = " ".join(f"-{k} {v}".strip() for k, v in given.items())
        raise InputError(f"PETSc rejected the options ({names}): {_petsc_reason(err)}") from None
    finally:  # leave PETSc's options database as the caller had it
        for key in set(db.getAll()) - set(before):
            db.delValue(key)
    functions = postprocess.solution_fields(sim.model)  # a model in space has its own
    return Result(
        summary=sim.summary,
        fields={f.name: f for f in functions},
        mesh=sim.model.mesh,
        config=cfg,
        simulation=sim,
    )


def _loadable(folder: Path) -> str | None:
    """Why ``folder`` is not a finished run to read back, or None."""
    if not folder.is_dir():
        return (
            f"{str(folder)!r} is not a folder" if folder.exists() else f"{str(folder)!r} not found"
        )
    if not (folder / results.SUMMARY_FILE).is_file():
        return f"{str(folder)!r} holds no {results.SUMMARY_FILE}: not a finished run"
    if not (folder / results.CHECKPOINT_FILE).is_dir():
        return f"{str(folder)!r} has no {results.CHECKPOINT_FILE} to read the fields from"
    return None


def load(folder: str | Path, *, comm: MPI.Comm = MPI.COMM_WORLD) -> Result:
    """A finished run read back from its folder (``warpweft run --out DIR`` or
    :meth:`Result.save`): summary.json, and the fields from checkpoint.bp, each checked
    against the folder's manifest first (a truncated checkpoint is an InputError, not a
    reader that blocks)."""
    from . import checkpoint, ownership

    folder = Path(folder).expanduser()
    summary_path = folder / results.SUMMARY_FILE
    error = None
    summary: Any = None
    if comm.rank == 0:  # rank 0 checks, every rank hears the verdict: none waits for another
        try:
            error = _loadable(folder)
            if error is None:
                ownership.verify(folder, results.SUMMARY_FILE, what="the summary")
                summary = json.loads(summary_path.read_text())
                if not isinstance(summary, dict):
                    error = f"{str(summary_path)!r} is not a warpweft summary (not a JSON object)"
                elif not summary.get("converged", False):
                    error = f"{str(folder)!r} holds a run that did not converge: no fields"
                else:
                    ownership.verify(folder, results.CHECKPOINT_FILE, what="the checkpoint")
        except ownership.OwnershipError as err:
            error = str(err)
        except (OSError, ValueError) as err:
            error = f"{str(summary_path)!r} cannot be read: {err}"
    error, summary = comm.bcast((error, summary), root=0)
    if error:
        raise InputError(error)
    path = folder / results.CHECKPOINT_FILE
    mesh, functions, _ = checkpoint.read(path, comm)
    cfg = None
    if isinstance(summary.get("parameters"), dict):
        try:
            cfg = config.Config(config.validate(summary["parameters"]), str(summary_path))
        except InputError:
            cfg = None
    return Result(summary=summary, fields=functions, mesh=mesh, config=cfg)
