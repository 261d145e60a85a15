"""The distribution of a mesh's cells over the ranks: recursive coordinate bisection.

DOLFINx's default partitioner (PT-Scotch on this stack) allows a few per cent of imbalance and,
on several ranks, is not reproducible: the same mesh is cut differently from run to run, so the
algebraic multigrid aggregates, CG's iteration count and the last digits of a parallel answer
change between identical runs.  Bisecting the cell midpoints along the longest extent, into
parts of as equal a count as the ranks allow, is exactly balanced and the same on every run; on
the plate it cuts straight across the long side, the shortest interface there is.
"""

from __future__ import annotations

from collections.abc import Callable

import basix
import numpy as np
from dolfinx import cpp


def coordinate_bisection(points: np.ndarray, parts: int) -> np.ndarray:
    """The part (0 … parts − 1) of each point: the points are halved by count along the axis
    of their longest extent, recursively, into ``parts`` sets whose sizes differ by at most 1."""
    owner = np.zeros(len(points), dtype=np.int32)
    pending = [(np.arange(len(points)), 0, parts)]
    while pending:
        index, first, count = pending.pop()
        if count == 1 or index.size == 0:
            owner[index] = first
            continue
        lower = count // 2
        sub = points[index]
        axis = int(np.argmax(sub.max(axis=0) - sub.min(axis=0)))
        cut = (index.size * lower) // count
        # a selection, not a sort: the cut-th smallest coordinate in its place, smaller before it
        order = index[np.argpartition(sub[:, axis], cut)]
        pending += [(order[:cut], first, lower), (order[cut:], first + lower, count - lower)]
    return owner


def _facet_neighbours(vertices: np.ndarray, cell_type: cpp.mesh.CellType) -> np.ndarray:
    """The pairs (cell, cell) that share a facet, from each cell's vertex indices."""
    tdim = cpp.mesh.cell_dim(cell_type)
    local = basix.topology(getattr(basix.CellType, cell_type.name))[tdim - 1]
    facets = np.sort(np.concatenate([vertices[:, f] for f in local]), axis=1)
    cells = np.tile(np.arange(len(vertices)), len(local))
    _, inverse, counts = np.unique(facets, axis=0, return_inverse=True, return_counts=True)
    order = np.argsort(inverse.ravel(), kind="stable")
    inner = np.repeat(counts == 2, counts)  # the sorted facets shared by two cells
    return cells[order][inner].reshape(-1, 2)


def bisection_partitioner(x: np.ndarray, *, ghost_facets: bool = False) -> Callable:
    """A cell partitioner for ``dolfinx.mesh.create_mesh`` whose input cells are all on one rank
    with the node coordinates ``x`` (of that rank): each cell goes to the part of its midpoint
    under :func:`coordinate_bisection`.  ``ghost_facets`` also sends each cell, as a ghost, to
    the ranks that own a cell across one of its facets (DOLFINx's ``GhostMode.shared_facet``)."""

    def partition(comm, parts: int, cell_types, cells) -> cpp.graph.AdjacencyList_int32:
        (cell_type,) = cell_types
        nv = cpp.mesh.cell_num_vertices(cell_type)
        vertices = np.asarray(cells[0], dtype=np.int64).reshape(-1, nv)
        if vertices.size and (len(x) == 0 or vertices.max() >= len(x)):
            raise RuntimeError("bisection_partitioner: the cells must all be on one rank")
        owner = coordinate_bisection(x[vertices].mean(axis=1), parts)
        if not ghost_facets or parts == 1:
            return cpp.graph.AdjacencyList_int32(owner.reshape(-1, 1))
        pairs = _facet_neighbours(vertices, cell_type)
        pairs = pairs[owner[pairs[:, 0]] != owner[pairs[:, 1]]]
        # (cell, rank) for each ghost: each cell of a pair goes to the other cell's owner
        ghosts = np.unique(
            np.concatenate(
                [np.c_[pairs[:, 0], owner[pairs[:, 1]]], np.c_[pairs[:, 1], owner[pairs[:, 0]]]]
            ),
            axis=0,
        )
        counts = np.bincount(ghosts[:, 0], minlength=len(owner)) + 1
        offsets = np.zeros(len(owner) + 1, dtype=np.int32)
        np.cumsum(counts, out=offsets[1:])
        data = np.empty(offsets[-1], dtype=np.int32)
        data[offsets[:-1]] = owner  # the owner first, then the ghosts' ranks
        slot = offsets[ghosts[:, 0]] + 1 + _rank_within(ghosts[:, 0])
        data[slot] = ghosts[:, 1]
        return cpp.graph.AdjacencyList_int32(data, offsets)

    return partition


def _rank_within(sorted_keys: np.ndarray) -> np.ndarray:
    """0, 1, 2, … within each run of equal values of a sorted array."""
    start = np.r_[0, np.flatnonzero(np.diff(sorted_keys)) + 1]
    return np.arange(sorted_keys.size) - np.repeat(start, np.diff(np.r_[start, sorted_keys.size]))
