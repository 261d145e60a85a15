"""The state carried between meshes (solver/transfer.py): the blocked field in one interpolation
gives what the two layers interpolated one by one give, and an affine field arrives exactly."""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from mpi4py import MPI

from solver import config, simulation, transfer


def _models(cell: str):
    cfg = config.load("paper-slip").with_overrides({"plate.cell": cell})
    coarse = simulation.build_model(cfg.with_overrides({"plate.nx": 9, "plate.ny": 5}))
    fine = simulation.build_model(cfg.with_overrides({"plate.nx": 20, "plate.ny": 11}))
    return coarse, fine


@pytest.mark.parametrize("cell", ["quadrilateral", "triangle"])
def test_blocked_field_at_once_is_the_layers_one_by_one(cell) -> None:
    coarse, fine = _models(cell)
    assert coarse.blocked and fine.blocked
    x = ufl.SpatialCoordinate(coarse.mesh)
    # affine in x, so that both ways must reproduce it exactly on the fine mesh's nodes
    u1 = ufl.as_vector([1e-3 * x[0] + 2e-3 * x[1], -1e-3 * x[1]])
    u2 = ufl.as_vector([3e-3 * x[1], 5e-4 * x[0] + 1e-4])
    coarse.set_layers(u1, u2)
    transfer.carry_state(coarse)(fine)
    at_once = fine.u.x.array.copy()

    fine.u.x.array[:] = 0.0
    layers = [coarse.layer_displacement(a, f"u{a}") for a in (1, 2)]
    onto = transfer._interpolator(fine.W, layers[0].function_space)
    fine.set_layers(*(onto(layer) for layer in layers))
    one_by_one = fine.u.x.array.copy()
    assert np.abs(at_once - one_by_one).max() <= 1e-14

    y = ufl.SpatialCoordinate(fine.mesh)
    fine.set_layers(
        ufl.as_vector([1e-3 * y[0] + 2e-3 * y[1], -1e-3 * y[1]]),
        ufl.as_vector([3e-3 * y[1], 5e-4 * y[0] + 1e-4]),
    )
    error = np.abs(fine.u.x.array - at_once).max()
    assert MPI.COMM_WORLD.allreduce(error, op=MPI.MAX) <= 1e-12
    assert MPI.COMM_WORLD.allreduce(np.abs(at_once).max(), op=MPI.MAX) > 1e-2
