"""Manufactured solutions for the full two-layer operator: rotated orthotropic layers (θ = 30°),
the coupled pressure p(u) of eq. (13) through the outer loop, and the regularised friction in its
sliding regime (|ū| ≥ 0.015 ≫ ε everywhere, so ∂ρ_ε(ū) = ū/|ū|).

With u^α given, the body forces are the strong form of (23):
    f¹ = −div(e σ¹(u¹)) + μ p(u) ū/|ū|,   f² = −div(e σ²(u²)) − μ p(u) ū/|ū|,
and u^α = g^α on the whole boundary.  P1 and Q1 must converge at O(h²) in L² and O(h) in H¹.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from solver import config, materials, simulation
from solver.model import contact_pressure, strain

CASE = {
    "plate.length": 1.0,
    "plate.width": 1.0,
    "material.theta": 30.0,
    "contact.eta": 100.0,
    "contact.eps": 1e-6,
    "solver.outer_tol": 1e-10,
    "solver.atol_factor": 1e-11,
}


def exact_solution(x) -> tuple[ufl.core.expr.Expr, ufl.core.expr.Expr]:
    u2 = 0.01 * ufl.as_vector(
        [ufl.sin(1.3 * x[0] + 0.4 * x[1]), x[0] * ufl.cos(0.7 * x[0] - 1.1 * x[1])]
    )
    slip = ufl.as_vector(
        [0.02 + 0.005 * ufl.sin(2.0 * x[0] + x[1]), 0.01 + 0.005 * ufl.cos(x[0] - 2.0 * x[1])]
    )
    return u2 + slip, u2


def layer_stress(u, *, layer, R, thickness) -> ufl.core.expr.Expr:
    """e σ in the plate's axes: σ' = κ S⁻¹ ε' in the fibre frame, rotated back, σ = R σ' Rᵀ."""
    s = materials.stress_fibre(
        materials.fibre_strain(strain(u), R),
        ufl.as_matrix(materials.compliance(layer).tolist()),
        layer.knockdown,
    )
    return thickness * R * ufl.as_matrix([[s[0], s[2]], [s[2], s[1]]]) * R.T


def body_forces(cfg: config.Config, x) -> tuple[ufl.core.expr.Expr, ufl.core.expr.Expr]:
    u1, u2 = exact_solution(x)
    R = materials.rotation(math.radians(cfg["material"]["theta"]))
    e = cfg["material"]["thickness"]
    layers = [config.layer_of(cfg.data, a) for a in (1, 2)]
    p = contact_pressure(u1, u2, eta=cfg["contact"]["eta"], R=R)
    slip = u1 - u2
    friction = cfg["contact"]["mu"] * p * slip / ufl.sqrt(ufl.dot(slip, slip))
    f1 = -ufl.div(layer_stress(u1, layer=layers[0], R=R, thickness=e)) + friction
    f2 = -ufl.div(layer_stress(u2, layer=layers[1], R=R, thickness=e)) - friction
    return f1, f2


def errors(cell: str, n: int) -> tuple[float, float, float]:
    """(h, ‖u_h − u‖_L², |u_h − u|_H¹) summed over both layers."""
    cfg = config.load("paper-slip").with_overrides(
        {**CASE, "plate.nx": n, "plate.ny": n, "plate.cell": cell}
    )
    plate = simulation.build_model(cfg).plate
    x = ufl.SpatialCoordinate(plate.mesh)
    sim = simulation.run(
        cfg,
        quiet=True,
        plate=plate,
        body_forces=body_forces(cfg, x),
        model_options={"boundary_values": exact_solution(x)},
    )
    assert sim.summary["slip_area_fraction"] == pytest.approx(1.0)  # sliding everywhere
    m = sim.model
    dx = ufl.dx(domain=m.mesh, metadata={"quadrature_degree": 6})
    l2 = h1 = 0.0
    for uh, ue in zip((m.u1, m.u2), exact_solution(x), strict=True):
        l2 += fem.assemble_scalar(fem.form(ufl.dot(uh - ue, uh - ue) * dx))
        h1 += fem.assemble_scalar(fem.form(ufl.inner(ufl.grad(uh - ue), ufl.grad(uh - ue)) * dx))
    comm = MPI.COMM_WORLD
    return 1.0 / n, math.sqrt(comm.allreduce(l2)), math.sqrt(comm.allreduce(h1))


@pytest.mark.parametrize("cell", ["quadrilateral", "triangle"])
def test_manufactured_rates(cell: str) -> None:
    table = np.array([errors(cell, n) for n in (4, 8, 16)])
    h, l2, h1 = table.T
    rate_l2 = np.log(l2[:-1] / l2[1:]) / np.log(h[:-1] / h[1:])
    rate_h1 = np.log(h1[:-1] / h1[1:]) / np.log(h[:-1] / h[1:])
    assert rate_l2[-1] == pytest.approx(2.0, abs=0.15), table
    assert rate_h1[-1] == pytest.approx(1.0, abs=0.1), table
