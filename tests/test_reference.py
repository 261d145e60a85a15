"""Verification against the closed forms of :mod:`solver.reference`.

Manufactured solutions for the full two-layer operator: rotated orthotropic layers (θ = 30°), the
pressure p(u) of eq. (13) through the outer loop, and the regularised friction in its sliding
regime; P1 and Q1 must converge at O(h²) in L² and O(h) in H¹.  The shear-lag (pull-out)
benchmark: two bars coupled by a constant friction stress, against its closed form."""

from __future__ import annotations

import numpy as np
import pytest
from dolfinx import fem
from mpi4py import MPI

from solver import nonlinear, postprocess, reference, simulation
from solver.reference import manufactured_errors, pull_out_case, shear_lag


@pytest.mark.parametrize("cell", ["quadrilateral", "triangle"])
def test_manufactured_rates(cell: str) -> None:
    rows = [manufactured_errors(cell, n) for n in (4, 8, 16)]
    for *_, sliding in rows:
        assert sliding == pytest.approx(1.0)  # sliding everywhere, as manufactured
    table = np.array([row[:3] for row in rows])
    h, l2, h1 = table.T
    rate_l2 = np.log(l2[:-1] / l2[1:]) / np.log(h[:-1] / h[1:])
    rate_h1 = np.log(h1[:-1] / h1[1:]) / np.log(h[:-1] / h[1:])
    assert rate_l2[-1] == pytest.approx(2.0, abs=0.15), table
    assert rate_h1[-1] == pytest.approx(1.0, abs=0.1), table


L, U, NX = reference.PULL_OUT_LENGTH, reference.PULL_OUT_DISPLACEMENT, reference.PULL_OUT_NX


@pytest.mark.parametrize("friction", ["exact", "regularised"])
@pytest.mark.parametrize("cell", ["quadrilateral", "triangle"])
def test_pull_out_matches_shear_lag(cell: str, friction: str) -> None:
    cfg = pull_out_case(cell, friction)
    model = simulation.build_model(cfg)
    # regularised: the line search descends the energy (on |F| it stalls at the kink of ρ_ε,
    # where the stick stiffness μp/ε dwarfs the elastic one); exact: semismooth Newton on |F|
    energy = None if friction == "exact" else fem.form(model.energy)
    newton = nonlinear.NewtonSolver(
        model.residual, model.jacobian, model.u, model.bcs, atol_factor=1e-10, objective=energy
    )
    try:  # p = η frozen: one reduced solve, no pressure loop
        model.lift_boundary_values()
        its, reason, _ = newton.solve()
    finally:
        newton.destroy()
    assert reason > 0, nonlinear.reason_name(reason)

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

    # the sliding area of the friction's quadrature (postprocess.coulomb): per unit width, the
    # slip length; for the vertex rule each vertex carries its dual cell [x − h/2, x + h/2]
    check = postprocess.coulomb(model)
    ell_h = check["slip_fraction"] * L
    assert abs(ell_h - ell) <= h
    if friction == "exact":
        assert check["max_stick_slip"] < 1e-9 * U
