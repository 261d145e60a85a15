"""Checkpoints that load back: named DOLFINx Functions in an ADIOS2 file (adios4dolfinx).

A checkpoint holds the mesh, each Function under its name, and as attributes the element of
each (family, degree, value shape, discontinuous), so that :func:`read` rebuilds the spaces and
Functions on any number of ranks.  The restart state of a forming run (solver/restart.py) is
written with :func:`write` at every load step; ``run`` writes the final fields with it
(``checkpoint.bp``, which :func:`solver.load` reads).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
from dolfinx import fem
from mpi4py import MPI

ENGINE = "BP4"
ELEMENTS = "elements"  # the attribute group holding each field's element, as JSON text


def _element(f: fem.Function) -> dict[str, Any]:
    """Enough of ``f``'s element to rebuild its space: quadrature, or (discontinuous) Lagrange."""
    e = f.function_space.ufl_element()
    shape = list(e.reference_value_shape)
    if e.is_quadrature:
        return {"family": "quadrature", "degree": int(e.degree), "shape": shape}
    if e.is_mixed:
        raise ValueError(f"checkpoint field {f.name!r}: write the sub-functions of a mixed space")
    return {
        "family": "Lagrange",
        "degree": int(e.embedded_superdegree),
        "shape": shape,
        "discontinuous": bool(e.discontinuous),
    }


def space(mesh, element: dict[str, Any]) -> fem.FunctionSpace:
    """The function space of an element description written by :func:`write`."""
    import basix.ufl

    cell = mesh.topology.cell_name()
    shape = tuple(element["shape"]) or None
    if element["family"] == "quadrature":
        e = basix.ufl.quadrature_element(
            cell, value_shape=shape or (), degree=element["degree"], scheme="default"
        )
    else:
        e = basix.ufl.element(
            "Lagrange",
            cell,
            element["degree"],
            shape=shape,
            discontinuous=element["discontinuous"],
        )
    return fem.functionspace(mesh, e)


def write(
    path: str | Path,
    mesh,
    functions: list[fem.Function],
    *,
    meta: dict | None = None,
    input_order: bool = False,
):
    """Write ``mesh`` and ``functions`` (by their names) to the ADIOS2 folder ``path``;
    ``meta`` (JSON-able) goes with them.  Collective.  An existing ``path`` is replaced.

    ``input_order``: for :func:`read_into` on a mesh built again from the same input (the same
    gmsh call); otherwise the fields are for :func:`read`, with the mesh read from the file."""
    import adios4dolfinx

    path = Path(path)
    comm = mesh.comm
    if comm.rank == 0 and path.exists():
        shutil.rmtree(path)
    comm.barrier()
    names = [f.name for f in functions]
    if len(set(names)) != len(names):
        raise ValueError(f"checkpoint fields need distinct names: {names}")
    if input_order:
        adios4dolfinx.write_mesh_input_order(path, mesh, engine=ENGINE)
    else:
        adios4dolfinx.write_mesh(path, mesh, engine=ENGINE)
    write_function = (
        adios4dolfinx.write_function_on_input_mesh if input_order else adios4dolfinx.write_function
    )
    for f in functions:
        write_function(path, f, engine=ENGINE, name=f.name)
    text = json.dumps({"elements": {f.name: _element(f) for f in functions}, "meta": meta or {}})
    adios4dolfinx.write_attributes(
        path, comm, ELEMENTS, {"json": np.frombuffer(text.encode(), dtype=np.uint8)}, engine=ENGINE
    )


def read_meta(path: str | Path, comm: MPI.Comm) -> dict[str, Any]:
    """The elements and meta of a checkpoint: ``{"elements": {name: ...}, "meta": {...}}``."""
    import adios4dolfinx

    attrs = adios4dolfinx.read_attributes(Path(path), comm, ELEMENTS, engine=ENGINE)
    return json.loads(bytes(np.asarray(attrs["json"], dtype=np.uint8)).decode())


def read(path: str | Path, comm: MPI.Comm = MPI.COMM_WORLD):
    """(mesh, {name: Function}, meta) of a checkpoint, on the mesh read from it."""
    import adios4dolfinx

    path = Path(path)
    info = read_meta(path, comm)
    mesh = adios4dolfinx.read_mesh(path, comm, engine=ENGINE)
    spaces: dict[str, fem.FunctionSpace] = {}
    functions = {}
    for name, element in info["elements"].items():
        key = json.dumps(element, sort_keys=True)
        if key not in spaces:
            spaces[key] = space(mesh, element)
        f = fem.Function(spaces[key], name=name)
        adios4dolfinx.read_function(path, f, engine=ENGINE, name=name)
        f.x.scatter_forward()
        functions[name] = f
    return mesh, functions, info["meta"]


def read_into(path: str | Path, functions: list[fem.Function]) -> dict[str, Any]:
    """Read the named fields of a checkpoint written with ``input_order`` into ``functions``,
    on a mesh built from the same input as the writer's (on any number of ranks); its meta."""
    import adios4dolfinx

    path = Path(path)
    comm = functions[0].function_space.mesh.comm
    info = read_meta(path, comm)
    for f in functions:
        if f.name not in info["elements"]:
            raise KeyError(f"checkpoint {path} has no field {f.name!r}")
        adios4dolfinx.read_function(path, f, engine=ENGINE, name=f.name)
        f.x.scatter_forward()
    return info["meta"]


def replace_dir(new: Path, target: Path, *, live: tuple[str, ...] = ()) -> None:
    """Move the folder ``new`` to ``target``, replacing it (rank 0 only; not atomic across the
    two renames, so a reader checks a marker written last).  Each name is recorded in the
    manifest of ``target``'s folder before it appears there (solver/ownership.py), so that a
    later run knows these folders for warpweft's, and checks them before reading.

    Args:
        new: the finished folder.
        target: where it goes.
        live: for a folder its writer goes on changing in place, the shell patterns of the
            names it makes (:func:`ownership.live`); otherwise its content is fingerprinted.
    """
    from . import ownership

    folder = target.parent
    old = target.with_name(target.name + ".old")
    entries = ownership.read_manifest(folder) or {}
    entries[new.name] = ownership.live(live) if live else ownership.fingerprint(new)
    if target.name in entries:
        entries[old.name] = entries[target.name]
    ownership.write_manifest(folder, entries)
    if old.exists():
        shutil.rmtree(old)
    if target.exists():
        os.replace(target, old)
    os.replace(new, target)
    entries[target.name] = entries.pop(new.name)
    ownership.write_manifest(folder, entries)
    shutil.rmtree(old, ignore_errors=True)
    entries.pop(old.name, None)
    ownership.write_manifest(folder, entries)
