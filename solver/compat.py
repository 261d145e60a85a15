"""The few DOLFINx calls whose names or signatures change between versions (0.9 here)."""

from __future__ import annotations

from dolfinx.io import gmshio


def model_to_mesh(model, comm, rank: int, *, gdim: int = 2):
    """(mesh, cell_tags, facet_tags) from a gmsh model; 0.9 defaults to gdim=3, so pass it."""
    out = gmshio.model_to_mesh(model, comm, rank, gdim=gdim)
    return out[0], out[1], out[2]
