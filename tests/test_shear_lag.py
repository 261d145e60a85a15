"""The shear-lag (pull-out) benchmark: two bars coupled by a constant friction stress.

With ν12 = 0, θ = 0, u_y = 0 and u_x = u_x(x) in both layers, ε_yy = γ_xy = 0, so σ_yy = σ_xy = 0
and the free top and bottom edges are satisfied: the plate is two bars of axial stiffness per
unit width k_α = e κ_α E_x^α, coupled by the friction τ = μp with p = η frozen (the reduced
problem of §5.1).  Both are clamped at x = 0; layer 1 is pulled to u¹(L) = U, layer 2 is free.

Near x = L the layers slide over a length ℓ = L − a; on (0, a) they stick and share the strain c.
Equilibrium with N_α = k_α u_α':
    slide (a, L):  N₁' = τ, N₂' = −τ, N₂(L) = 0  ⇒  N₂ = τ(L − x), N₁ = k₁c + τ(x − a);
    stick (0, a):  u¹ = u² = c x, and continuity of N₂ at a gives k₂ c = τ ℓ.
Integrating, u¹ = c x + τ(x − a)₊²/(2k₁), u² = c x + τ[ℓ(x − a)₊ − (x − a)₊²/2]/k₂ − c(x − a)₊,
so that the slip ū = τ (x − a)₊² (1/k₁ + 1/k₂)/2 ≥ 0 opposes the friction on layer 1.
u¹(L) = U gives (τ/2k₁) ℓ² + (τL/k₂) ℓ − U = 0:
    ℓ = (k₁/τ) [√((τL/k₂)² + 2τU/k₁) − τL/k₂]    (valid while ℓ < L).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from dolfinx import fem
from mpi4py import MPI

from solver import config, outputs, simulation, solvers

L, U, NX = 450.0, 5.0, 90


def shear_lag(*, k1: float, k2: float, tau: float, length: float, pull: float):
    """(ℓ, u¹(x), u²(x)) of the pull-out problem above."""
    s = tau * length / k2
    ell = (k1 / tau) * (math.sqrt(s * s + 2.0 * tau * pull / k1) - s)
    a = length - ell
    c = tau * ell / k2

    def u1(x):
        xi = np.maximum(x - a, 0.0)
        return c * x + tau * xi**2 / (2.0 * k1)

    def u2(x):
        xi = np.maximum(x - a, 0.0)
        return c * x + tau * (ell * xi - xi**2 / 2.0) / k2 - c * xi

    return ell, u1, u2


def pull_out_case(cell: str, friction: str) -> config.Config:
    base = config.load("paper-slip")
    overrides = {
        "plate.length": L,
        "plate.nx": NX,
        "plate.ny": 2,
        "plate.cell": cell,
        "material.theta": 0.0,
        "material.layer1.nu12": 0.0,
        "material.layer2.nu12": 0.0,
        "contact.friction": friction,
        "contact.eps": 1e-5,
        "loading.dirichlet": [
            {"boundary": "clamped", "layers": [1, 2], "value": [0.0, 0.0]},
            {"boundary": "loaded", "layers": [1], "value": [U, "free"]},
        ],
    }
    return base.with_overrides(overrides)


@pytest.mark.parametrize("friction", ["exact", "regularised"])
@pytest.mark.parametrize("cell", ["quadrilateral", "triangle"])
def test_pull_out_matches_shear_lag(cell: str, friction: str) -> None:
    cfg = pull_out_case(cell, friction)
    model = simulation.build_model(cfg)
    # regularised: the line search descends the energy (on |F| it stalls at the kink of ρ_ε,
    # where the stick stiffness μp/ε dwarfs the elastic one); exact: semismooth Newton on |F|
    energy = None if friction == "exact" else fem.form(model.energy)
    newton = solvers.NewtonSolver(
        model.residual, model.jacobian, model.u, model.bcs, atol_factor=1e-10, objective=energy
    )
    try:  # p = η frozen: one reduced solve, no pressure loop
        model.lift_boundary_values()
        its, reason, _ = newton.solve()
    finally:
        newton.destroy()
    assert reason > 0, solvers.reason_name(reason)

    e, eta, mu = cfg["material"]["thickness"], cfg["contact"]["eta"], cfg["contact"]["mu"]
    k1, k2 = (e * layer.knockdown * layer.E1 for layer in model.layers)  # E1: modulus along x
    tau = mu * eta
    ell, u1, u2 = shear_lag(k1=k1, k2=k2, tau=tau, length=L, pull=U)
    assert 0.1 * L < ell < 0.9 * L  # both zones present

    comm = MPI.COMM_WORLD
    x = model.W.tabulate_dof_coordinates()[:, 0]
    n = model.W.dofmap.index_map.size_local
    h = L / NX
    disp = [model.layer_displacement(a, f"u{a}").x.array.reshape(-1, 2) for a in (1, 2)]
    bound = tau * h**2 / min(k1, k2)  # 8× the interpolation error h²/8 max|u''|
    for d, exact in zip(disp, (u1, u2), strict=True):
        err_x = comm.allreduce(float(np.abs(d[:n, 0] - exact(x[:n])).max()), op=MPI.MAX)
        err_y = comm.allreduce(float(np.abs(d[:n, 1]).max()), op=MPI.MAX)
        assert err_x < bound
        assert err_y < bound

    # the sliding area of the friction's quadrature (outputs.coulomb): per unit width, the
    # slip length; for the vertex rule each vertex carries its dual cell [x − h/2, x + h/2]
    check = outputs.coulomb(model)
    ell_h = check["slip_fraction"] * L
    assert abs(ell_h - ell) <= h
    if friction == "exact":
        assert check["max_stick_slip"] < 1e-9 * U
