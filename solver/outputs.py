"""Outputs: the figures of merit (summary.json) and the fields for ParaView (XDMF).

Everything is written under a temporary name in the output folder and renamed into place at
the end, so that an interrupted or failed run leaves earlier results intact.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import ufl
from dolfinx import fem, io
from mpi4py import MPI

from .config import InputError
from .model import TwoLayerModel

FIELDS_FILE = "fields.xdmf"
SUMMARY_FILE = "summary.json"


# --- figures of merit -------------------------------------------------------------------------


def _sum(comm: MPI.Comm, form: fem.Form) -> float:
    return float(comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM))


def _boundary_test_function(model: TwoLayerModel, boundary: str, comp: int) -> fem.Function:
    """1 on the ``comp`` component of both layers on ``boundary``, 0 elsewhere."""
    w = fem.Function(model.V)
    facets = model.plate.facets(boundary)
    for layer in (1, 2):
        sub = model.layer_space(layer).sub(comp)
        dofs = fem.locate_dofs_topological(sub, model.mesh.topology.dim - 1, facets)
        w.x.array[dofs] = 1.0
    return w


def reaction(model: TwoLayerModel, boundary: str) -> dict[str, float]:
    """Total force of both layers on a boundary, in N: the residual tested with a unit field."""
    comm = model.mesh.comm
    out = {}
    for comp, name in enumerate("xy"):
        w = _boundary_test_function(model, boundary, comp)
        out[name] = _sum(comm, fem.form(ufl.action(model.residual_ufl, w)))
    return out


def summarise(model: TwoLayerModel) -> dict[str, Any]:
    """The summary figures of the current solution (the same on every rank)."""
    comm = model.mesh.comm
    prm = model.params
    dx = model.dx
    area = _sum(comm, fem.form(fem.Constant(model.mesh, 1.0) * dx))
    slip = model.slip
    slipping = ufl.conditional(ufl.ge(ufl.dot(slip, slip), prm.eps**2), 1.0, 0.0)

    bar = interpolate(model.W, slip, "slip vector")
    nodal = bar.x.array.reshape(-1, 2)[: model.W.dofmap.index_map.size_local]
    max_slip = comm.allreduce(float(np.linalg.norm(nodal, axis=1).max(initial=0.0)), op=MPI.MAX)

    p_owned = model.p.x.array[: model.Q.dofmap.index_map.size_local]
    summary = {
        "reaction_right": reaction(model, "loaded"),
        "reaction_left": reaction(model, "clamped"),
        "max_slip": max_slip,
        "slip_area_fraction": _sum(comm, fem.form(slipping * dx)) / area,
        "pressure": {
            "min": comm.allreduce(float(p_owned.min(initial=np.inf)), op=MPI.MIN),
            "max": comm.allreduce(float(p_owned.max(initial=-np.inf)), op=MPI.MAX),
            "mean": _sum(comm, fem.form(model.p * dx)) / area,
        },
        "elastic_energy": _sum(comm, fem.form(model.elastic)),
        "friction_dissipation": _sum(
            comm, fem.form(prm.mu * model.p * ufl.sqrt(ufl.dot(slip, slip)) * dx)
        ),
        "area": area,
    }
    return summary


# --- fields -----------------------------------------------------------------------------------


def interpolate(space: fem.FunctionSpace, expr, name: str) -> fem.Function:
    """A Function of ``space`` interpolating the UFL expression ``expr``."""
    f = fem.Function(space, name=name)
    f.interpolate(fem.Expression(expr, space.element.interpolation_points()))
    f.x.scatter_forward()
    return f


def fields(model: TwoLayerModel) -> list[fem.Function]:
    """The fields written for ParaView, with names that say what and in which unit."""
    from .model import shear_angle

    prm = model.params
    u1 = interpolate(model.W, model.u1, "u1 (weft) [mm]")
    u2 = interpolate(model.W, model.u2, "u2 (warp) [mm]")
    bar = interpolate(model.W, model.slip, "slip u1-u2 [mm]")
    indicator = fem.Function(model.N, name="sliding (1) or sticking (0)")
    nodal = np.linalg.norm(bar.x.array.reshape(-1, 2), axis=1)
    indicator.x.array[:] = (nodal >= prm.eps.value).astype(float)
    p = model.p.copy()
    p.name = "p (contact pressure) [MPa]"
    phi = interpolate(model.Q, shear_angle(model.u1, model.u2, R=model.R), "phi (shear angle) [deg]")
    return [u1, u2, bar, indicator, p, phi]


# --- writing, atomically ----------------------------------------------------------------------


class OutputDir:
    """An output folder whose files appear only when :meth:`commit` renames them into place."""

    def __init__(self, path: str | Path, comm: MPI.Comm) -> None:
        self.path = Path(path)
        self.comm = comm
        error = None
        token = None
        if comm.rank == 0:
            try:
                self.path.mkdir(parents=True, exist_ok=True)
                token = uuid.uuid4().hex[:8]
                (self.path / f".partial-{token}").mkdir()
            except OSError as err:
                error = f"output folder {str(path)!r} cannot be written: {err.strerror}"
        error, token = comm.bcast((error, token), root=0)
        if error:
            raise InputError(error)
        self.tmp = self.path / f".partial-{token}"

    def write_fields(self, functions: list[fem.Function], mesh) -> None:
        """XDMF (with its HDF5 heavy data), written collectively."""
        with io.XDMFFile(self.comm, self.tmp / FIELDS_FILE, "w") as xdmf:
            xdmf.write_mesh(mesh)
            for f in functions:
                xdmf.write_function(f)

    def write_json(self, name: str, data: dict[str, Any]) -> None:
        if self.comm.rank == 0:
            (self.tmp / name).write_text(json.dumps(data, indent=2, default=_jsonable) + "\n")

    def commit(self) -> None:
        """Rename everything into place (the summary last) and remove the temporary folder."""
        self.comm.barrier()
        if self.comm.rank == 0:
            names = sorted(os.listdir(self.tmp), key=lambda n: n == SUMMARY_FILE)
            for name in names:
                os.replace(self.tmp / name, self.path / name)
            self.tmp.rmdir()
        self.comm.barrier()

    def discard(self) -> None:
        self.comm.barrier()
        if self.comm.rank == 0:
            shutil.rmtree(self.tmp, ignore_errors=True)


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x)}")
