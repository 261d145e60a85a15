"""The gmsh → DOLFINx conversion, on DOLFINx 0.9's gmshio helpers."""

from __future__ import annotations

import numpy as np
from dolfinx import cpp
from dolfinx import mesh as dmesh
from dolfinx.io import gmshio
from dolfinx.io.utils import distribute_entity_data

from .partition import bisection_partitioner


def model_to_mesh(model, comm, rank: int, *, gdim: int = 2, shared_facet: bool = False):
    """(mesh, facet_tags) from a gmsh model: the cells of its highest-dimensional physical groups,
    and the physical groups one dimension lower as facet tags, distributed from ``rank``.

    This is ``gmshio.model_to_mesh`` without its cell tags: distributing a marker per cell costs
    as much as building the mesh, and the plate has one material.  ``shared_facet`` ghosts the
    cells across the partition's facets, which interior-facet integrals (dS) need in parallel."""
    header = None
    if comm.rank == rank:
        x = gmshio.extract_geometry(model)
        topologies = gmshio.extract_topology_and_markers(model)
        props = {key: model.mesh.getElementProperties(key) for key in topologies}
        cell_id = max(topologies, key=lambda key: props[key][1])
        tdim = props[cell_id][1]
        facet_id = next((key for key in topologies if props[key][1] == tdim - 1), None)
        cells = np.asarray(topologies[cell_id]["topology"], dtype=np.int64)
        if facet_id is None:
            facets = np.empty((0, 0), dtype=np.int64)
            values = np.empty(0, dtype=np.int32)
        else:
            facets = np.asarray(topologies[facet_id]["topology"], dtype=np.int64)
            values = np.asarray(topologies[facet_id]["cell_data"], dtype=np.int32)
        # DOLFINx gives every node the owner of a cell around it: a node of no cell (of a
        # surface outside the physical groups, say) has none, and create_mesh aborts MPI
        used = np.unique(cells)
        if used.size < len(x):
            number = np.full(len(x), -1, dtype=np.int64)
            number[used] = np.arange(used.size)
            x, cells = x[used], number[cells]
            if facets.size:
                facets = number[facets]
                kept = (facets >= 0).all(axis=1)
                facets, values = facets[kept], values[kept]
        header = (cell_id, cells.shape[1], facets.shape[1])
    cell_id, num_nodes, num_facet_nodes = comm.bcast(header, root=rank)
    if comm.rank != rank:
        x = np.empty((0, gdim))
        cells = np.empty((0, num_nodes), dtype=np.int64)
        facets = np.empty((0, num_facet_nodes), dtype=np.int64)
        values = np.empty(0, dtype=np.int32)

    domain = gmshio.ufl_mesh(cell_id, gdim, dtype=x.dtype)
    cell_type = cpp.mesh.to_type(str(domain.ufl_cell()))
    cells = cells[:, gmshio.cell_perm_array(cell_type, num_nodes)]
    partitioner = bisection_partitioner(x[:, :gdim], ghost_facets=shared_facet)
    mesh = dmesh.create_mesh(comm, cells, x[:, :gdim], domain, partitioner)

    fdim = mesh.topology.dim - 1
    mesh.topology.create_connectivity(fdim, fdim + 1)
    if num_facet_nodes:
        facet_type = cpp.mesh.cell_entity_type(cell_type, fdim, 0)
        facets = facets[:, gmshio.cell_perm_array(facet_type, num_facet_nodes)]
    entities, local_values = distribute_entity_data(mesh, fdim, facets, values)
    tags = dmesh.meshtags_from_entities(
        mesh, fdim, cpp.graph.AdjacencyList_int32(entities), local_values.astype(np.int32)
    )
    tags.name = "Facet tags"
    return mesh, tags
