"""The cells' distribution over the ranks: recursive coordinate bisection (solver/partition.py)."""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from solver import meshing
from solver.partition import coordinate_bisection

COMM = MPI.COMM_WORLD


@pytest.mark.parametrize("parts", [1, 2, 3, 5, 8])
def test_bisection_balances_the_parts(parts: int) -> None:
    """Every part gets ⌊n/parts⌋ or ⌈n/parts⌉ points, and every part gets some."""
    points = np.random.default_rng(1).random((1001, 2)) * [450.0, 250.0]
    sizes = np.bincount(coordinate_bisection(points, parts), minlength=parts)
    assert sizes.size == parts
    assert sizes.max() - sizes.min() <= 1
    assert sizes.sum() == len(points)


def test_two_parts_cut_across_the_long_side() -> None:
    """On a long rectangle the first cut is a line x = const: the shortest interface."""
    points = np.random.default_rng(2).random((500, 2)) * [450.0, 250.0]
    owner = coordinate_bisection(points, 2)
    assert points[owner == 0, 0].max() <= points[owner == 1, 0].min()
    tall = coordinate_bisection(points[:, ::-1], 2)  # the long side along y now: cut along y
    np.testing.assert_array_equal(tall, owner)


def _owned_original_cells(plate) -> np.ndarray:
    topology = plate.mesh.topology
    n = topology.index_map(topology.dim).size_local
    return np.sort(np.asarray(topology.original_cell_index[:n]))


@pytest.mark.parametrize("shared_facet", [False, True])
def test_the_plate_is_cut_the_same_way_on_every_run(shared_facet: bool) -> None:
    """Two builds of one mesh give each rank the same cells, as many as on the other ranks
    (±1), and the cells tile the plate once (the area and the interior facets' length)."""
    options = {"length": 450.0, "width": 250.0, "nx": 30, "ny": 17, "comm": COMM}
    first = meshing.build(**options, shared_facet=shared_facet)
    again = meshing.build(**options, shared_facet=shared_facet)
    np.testing.assert_array_equal(_owned_original_cells(first), _owned_original_cells(again))
    sizes = COMM.allgather(first.mesh.topology.index_map(2).size_local)
    assert max(sizes) - min(sizes) <= 1
    mesh = first.mesh
    one = fem.Constant(mesh, 1.0)
    area = COMM.allreduce(fem.assemble_scalar(fem.form(one * ufl.dx(domain=mesh))), op=MPI.SUM)
    assert area == pytest.approx(450.0 * 250.0, rel=1e-12)
    if shared_facet:  # every interior facet counted once: 29 vertical and 16 horizontal lines
        dS = ufl.Measure("dS", domain=mesh)
        inner = COMM.allreduce(fem.assemble_scalar(fem.form(one("+") * dS)), op=MPI.SUM)
        assert inner == pytest.approx(29 * 250.0 + 16 * 450.0, rel=1e-12)
        if COMM.size > 1:  # ghosts exist exactly where the interior facets cross ranks
            assert mesh.topology.index_map(2).num_ghosts > 0
    else:
        assert mesh.topology.index_map(2).num_ghosts == 0
