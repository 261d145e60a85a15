"""The kinematics (solver/kinematics.py): finite strain is small strain to first order, a rigid
motion strains nothing at finite strain, and the membrane in space is the plane one in-plane."""

from __future__ import annotations

import math

import numpy as np
import pytest
import ufl
from dolfinx import default_scalar_type, fem
from mpi4py import MPI

from solver import config, kinematics, materials, meshing

COMM = MPI.COMM_WORLD


@pytest.fixture(scope="module")
def plate():
    return meshing.build(length=450.0, width=250.0, nx=4, ny=2, cell="quadrilateral", comm=COMM)


def _integral(expr, mesh) -> float:
    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 4})
    return COMM.allreduce(fem.assemble_scalar(fem.form(expr * dx)), op=MPI.SUM)


def _layer_data(mesh):
    cfg = config.load("paper")
    layer = config.layer_of(cfg.data, 1)
    S = fem.Constant(mesh, np.asarray(materials.compliance(layer), dtype=default_scalar_type))
    R = materials.rotation(fem.Constant(mesh, default_scalar_type(math.radians(30.0))))
    return {"S": S, "kappa": layer.knockdown, "R": R, "thickness": 0.7}


def _field(mesh, components: int, a: float, f) -> fem.Function:
    u = fem.Function(fem.functionspace(mesh, ("Lagrange", 1, (components,))))
    u.interpolate(lambda x: a * f(x)[:components])
    return u


def _wave(x):
    return np.vstack([np.sin(x[0] / 90.0), np.cos(x[1] / 70.0) * x[0] / 450.0, 0.0 * x[0]])


def test_finite_strain_is_small_strain_to_first_order(plate) -> None:
    """Energy and pressure of SVK differ from the linear ones by O(a) relatively, for u = a w."""
    mesh = plate.mesh
    data = _layer_data(mesh)
    small, finite = kinematics.SmallStrain(), kinematics.FiniteStrain()
    gaps = []
    for a in (1e-2, 5e-3):
        u = _field(mesh, 2, a, _wave)
        e_small = _integral(small.energy_density(u, **data), mesh)
        e_finite = _integral(finite.energy_density(u, **data), mesh)
        p_small = _integral(small.pressure(u, u, eta=1.0, R=data["R"]) - 1.0, mesh)
        p_finite = _integral(finite.pressure(u, u, eta=1.0, R=data["R"]) - 1.0, mesh)
        gaps.append((abs(e_finite - e_small) / e_small, abs(p_finite - p_small) / abs(p_small)))
    for k in range(2):  # halving a halves the relative gap: first order, not zero
        assert gaps[0][k] > 0 and gaps[0][k] / gaps[1][k] == pytest.approx(2.0, rel=0.05)


def test_rigid_rotation_strains_nothing_at_finite_strain(plate) -> None:
    mesh = plate.mesh
    data = _layer_data(mesh)
    c, s = math.cos(0.3), math.sin(0.3)
    u = fem.Function(fem.functionspace(mesh, ("Lagrange", 1, (2,))))
    u.interpolate(lambda x: np.vstack([(c - 1) * x[0] - s * x[1], s * x[0] + (c - 1) * x[1]]))
    assert abs(_integral(kinematics.FiniteStrain().energy_density(u, **data), mesh)) < 1e-18
    assert _integral(kinematics.SmallStrain().energy_density(u, **data), mesh) > 1.0
    # the stretch is 1 along both fibres: p = η
    p = kinematics.FiniteStrain().pressure(u, u, eta=1.0, R=data["R"])
    area = _integral(fem.Constant(mesh, 1.0), mesh)
    assert _integral((p - 1.0) ** 2, mesh) < 1e-24 * area


def test_membrane_in_plane_is_the_plane_finite_strain(plate) -> None:
    """A membrane displacement with no z component: the energy, pressure and shear angle of the
    plane finite-strain layer."""
    mesh = plate.mesh
    data = _layer_data(mesh)
    plane, space = kinematics.FiniteStrain(), kinematics.Membrane()
    assert space.components == 3
    u2, u3 = _field(mesh, 2, 0.05, _wave), _field(mesh, 3, 0.05, _wave)
    R = data["R"]
    pairs = [
        (plane.energy_density(u2, **data), space.energy_density(u3, **data)),
        (plane.pressure(u2, 0.5 * u2, eta=1.0, R=R), space.pressure(u3, 0.5 * u3, eta=1.0, R=R)),
        (plane.shear_angle(u2, 0.5 * u2, R=R), space.shear_angle(u3, 0.5 * u3, R=R)),
    ]
    for a, b in pairs:
        assert abs(_integral(a - b, mesh)) <= 1e-12 * abs(_integral(a, mesh))
        assert _integral(a**2, mesh) > 0
