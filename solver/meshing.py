"""The plate Ω = [0, L] × [0, W] and its mesh, built by gmsh from solver/plate.geo.

Boundary facets carry the physical groups of the geometry file: ``clamped`` (Γ₀, x = 0),
``loaded`` (Γ₁, x = L), ``bottom`` and ``top``.  A user's .msh must carry ``clamped`` and
``loaded`` under those names; ``bottom`` and ``top`` are optional.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from mpi4py import MPI

from . import compat
from .config import BOUNDARIES, InputError
from .plan import file_problem

REQUIRED = ("clamped", "loaded")
# Bytes per cell of a two-layer Q1 solve with MUMPS: measured peak RSS 460 MiB at 200 x 100
# against 167 MiB for the libraries alone, 15 kB per cell; 20 kB allows for the N log N fill.
BYTES_PER_CELL = 2.0e4
# With CG + GAMG (solver.linear = "iterative") the factors' fill is gone: the matrix, the
# multigrid hierarchy and the Krylov vectors grow linearly, about 1.3 kB per unknown (4 per
# cell) in the peak resident set of benchmarks/memory.md; 6 kB per cell (1.5 kB per unknown)
# allows for the libraries and the spread between runs, and still admits the 16.5M unknowns of
# 2720 x 1520 on a 24 GB machine (the 8 kB of before refused them).
BYTES_PER_CELL_ITERATIVE = 6.0e3


@dataclass
class Plate:
    """A distributed plate mesh with its tagged boundary facets."""

    mesh: object  # dolfinx.mesh.Mesh
    facet_tags: object  # dolfinx.mesh.MeshTags
    tags: dict[str, int]  # physical-group name -> tag

    def facets(self, name: str) -> np.ndarray:
        """Local indices of the facets of the boundary ``name``."""
        if name not in self.tags:
            raise InputError(f"the mesh has no boundary group {name!r}")
        return self.facet_tags.find(self.tags[name])


def geometry_file() -> Path:
    """The plate's gmsh geometry, package data (meshes/plate.geo in a checkout points to it)."""
    return Path(str(resources.files("solver") / "plate.geo"))


def check_size(nx: int, ny: int, *, linear: str = "direct") -> None:
    """Refuse, before allocating anything, a mesh whose solve cannot fit in memory with the
    linear solver ``linear`` (solver.linear: direct, iterative or auto)."""
    available = memory_limit()
    if available is None:
        return
    if linear == "auto":  # as linear.resolve decides, on the unknowns of a Q1 two-layer plate
        from .linear import resolve

        linear = resolve(linear, 4 * (int(nx) + 1) * (int(ny) + 1))
    per_cell = BYTES_PER_CELL_ITERATIVE if linear == "iterative" else BYTES_PER_CELL
    need = int(per_cell) * int(nx) * int(ny)  # integers: TOML's have no size limit
    if need > available:
        amount = f"about {need / 2**30:.0f} GiB" if need < 2**100 else "astronomical memory"
        lean = BYTES_PER_CELL_ITERATIVE * int(nx) * int(ny)
        hint = (
            f"; with --linear iterative (solver.linear) about {lean / 2**30:.0f} GiB"
            if linear != "iterative" and lean <= available
            else ""
        )
        raise InputError(
            f"plate.nx x plate.ny = {nx} x {ny}: needs {amount} with the {linear} linear solver, "
            f"more than this machine's {available / 2**30:.0f} GiB (estimated before meshing)"
            f"{hint}"
        )


def memory_limit() -> int | None:
    """Bytes this process may use: physical memory, or a smaller cgroup (container) limit."""
    try:
        limit = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None
    try:
        cgroup = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if cgroup.isdigit():
            limit = min(limit, int(cgroup))
    except OSError:
        pass
    return limit


def build(
    *,
    length: float,
    width: float,
    nx: int,
    ny: int,
    cell: str = "quadrilateral",
    mesh_file: str = "",
    comm: MPI.Comm = MPI.COMM_WORLD,
    shared_facet: bool = False,
    linear: str = "direct",
) -> Plate:
    """Mesh the plate with gmsh on rank 0 (or read ``mesh_file``) and distribute it
    (``shared_facet``: ghosted across the partition's facets, for interior-facet integrals;
    ``linear``: the linear solver the memory check assumes, see :func:`check_size`)."""
    import gmsh

    if not mesh_file:
        check_size(nx, ny, linear=linear)
    error = None
    tags: dict[str, int] = {}
    if comm.rank == 0:
        gmsh.initialize(interruptible=False)
        gmsh.option.setNumber("General.Terminal", 0)
        try:
            if mesh_file:
                tags = _read(gmsh, mesh_file)
            else:
                tags = _generate(gmsh, length, width, nx, ny, cell)
        except InputError as err:
            error = str(err)
    error = comm.bcast(error, root=0)
    if error:
        if comm.rank == 0:
            gmsh.finalize()
        raise InputError(error)
    tags = comm.bcast(tags, root=0)
    try:
        mesh, facet_tags = compat.model_to_mesh(
            gmsh.model, comm, 0, gdim=2, shared_facet=shared_facet
        )
    finally:
        if comm.rank == 0:
            gmsh.finalize()
    return Plate(mesh=mesh, facet_tags=facet_tags, tags=tags)


def from_config(
    plate: dict,
    *,
    comm: MPI.Comm = MPI.COMM_WORLD,
    shared_facet: bool = False,
    linear: str = "direct",
) -> Plate:
    """The plate of a configuration's ``[plate]`` table (``shared_facet``, ``linear``: see
    :func:`build`)."""
    return build(
        length=plate["length"],
        width=plate["width"],
        nx=plate["nx"],
        ny=plate["ny"],
        cell=plate["cell"],
        mesh_file=plate["mesh_file"],
        comm=comm,
        shared_facet=shared_facet,
        linear=linear,
    )


def _generate(gmsh, length: float, width: float, nx: int, ny: int, cell: str) -> dict[str, int]:
    for name, value in (("L", length), ("W", width), ("nx", nx), ("ny", ny)):
        gmsh.parser.setNumber(name, [float(value)])
    gmsh.parser.setNumber("quads", [1.0 if cell == "quadrilateral" else 0.0])
    gmsh.merge(str(geometry_file()))
    gmsh.model.mesh.generate(2)
    return _groups(gmsh, source="solver/plate.geo")


def _read(gmsh, path: str) -> dict[str, int]:
    problem = file_problem(path)  # stat only: gmsh would block opening a named pipe
    if problem is not None:
        raise InputError(f"mesh file {path!r} {'' if problem == 'not found' else 'is '}{problem}")
    try:
        gmsh.open(path)
    except Exception as err:  # gmsh raises a bare Exception with its own message
        raise InputError(f"mesh file {path!r} cannot be read: {err}") from None
    if gmsh.model.getDimension() != 2:
        raise InputError(
            f"mesh file {path!r}: a {gmsh.model.getDimension()}D mesh, a plate needs a 2D one"
        )
    _, coords, _ = gmsh.model.mesh.getNodes()
    if coords.size and np.abs(coords.reshape(-1, 3)[:, 2]).max() > 1e-12:
        raise InputError(f"mesh file {path!r}: the plate must lie in the plane z = 0")
    tags = _groups(gmsh, source=path)
    _check_cells(gmsh, path, tags)
    return tags


def _check_cells(gmsh, path: str, tags: dict[str, int]) -> None:
    """The plate's physical surfaces hold one cell type, of order 1, and the boundary groups lie
    on them."""
    surfaces = [
        entity
        for dim, tag in gmsh.model.getPhysicalGroups(2)
        for entity in gmsh.model.getEntitiesForPhysicalGroup(dim, tag)
    ]
    types = sorted({int(t) for e in surfaces for t in gmsh.model.mesh.getElementTypes(2, e)})
    if not types:
        raise InputError(f"mesh file {path!r}: the plate's physical surfaces hold no cells")
    if len(types) > 1:
        names = " and ".join(gmsh.model.mesh.getElementProperties(t)[0] for t in types)
        raise InputError(
            f"mesh file {path!r} mixes {names} cells: a DOLFINx mesh has one cell type "
            "(mesh every surface with triangles, or recombine every one: Mesh.RecombineAll = 1)"
        )
    name, _, order, *_ = gmsh.model.mesh.getElementProperties(types[0])
    if order > 1:
        raise InputError(
            f"mesh file {path!r} has cells of order {order} ({name}): the layers are P1/Q1 on "
            "straight-sided cells (write the mesh with Mesh.ElementOrder = 1)"
        )
    nodes = [n for e in surfaces for n in gmsh.model.mesh.getElements(2, e)[2]]
    plate = np.unique(np.concatenate(nodes))
    for name, tag in tags.items():
        edges = [
            n
            for curve in gmsh.model.getEntitiesForPhysicalGroup(1, tag)
            for n in gmsh.model.mesh.getElements(1, curve)[2]
        ]
        on = np.concatenate(edges) if edges else np.empty(0, dtype=np.uint64)
        if on.size == 0 or not np.isin(on, plate).all():
            raise InputError(
                f"mesh file {path!r}: the physical group {name!r} has no edge, or edges off "
                "the cells of the plate's physical surface"
            )


def _groups(gmsh, *, source: str) -> dict[str, int]:
    tags = {}
    for dim, tag in gmsh.model.getPhysicalGroups(1):
        name = gmsh.model.getPhysicalName(dim, tag)
        if name in BOUNDARIES:
            tags[name] = tag
    missing = [n for n in REQUIRED if n not in tags]
    if missing:
        raise InputError(
            f"mesh {source!r} lacks the physical group(s) {', '.join(missing)} "
            "(Γ₀ clamped at x = 0 and Γ₁ loaded at x = L)"
        )
    if not gmsh.model.getPhysicalGroups(2):
        raise InputError(f"mesh {source!r} has no physical surface for the plate")
    return tags
