"""The constitutive law: κ (eqs. 3–4), the reduced stiffness, its UFL form and the rotation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import ufl
from dolfinx import default_scalar_type, fem
from dolfinx import mesh as dmesh
from mpi4py import MPI

from solver import config, materials

PAPER_KAPPA = 0.812248  # reported by Koko (§5.3) from the data of the paper


def paper_layers() -> list[materials.Layer]:
    data = config.load("paper").data
    return [config.layer_of(data, 1), config.layer_of(data, 2)]


# --- κ ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("index", [0, 1])
def test_kappa_of_paper_data(index: int) -> None:
    layer = paper_layers()[index]
    direct = materials.waviness_factor(
        E=layer.fibre_modulus,
        G=layer.G12,
        nu=layer.fibre_poisson,
        amplitude=layer.amplitude,
        wavelength=layer.wavelength,
    )
    assert round(direct, 6) == PAPER_KAPPA
    assert round(layer.knockdown, 6) == PAPER_KAPPA
    assert layer.knockdown == direct


def test_kappa_of_straight_fibres_is_one_and_falls_with_waviness() -> None:
    layer = paper_layers()[0]
    args = dict(E=layer.fibre_modulus, G=layer.G12, nu=layer.fibre_poisson, wavelength=10.0)
    assert materials.waviness_factor(amplitude=0.0, **args) == 1.0
    values = [materials.waviness_factor(amplitude=d, **args) for d in (0.1, 0.4, 0.7, 1.0)]
    assert all(a > b for a, b in zip(values, values[1:], strict=False))
    # κ depends on d/l only: the same weave at twice the scale has the same knock-down.
    scaled = materials.waviness_factor(
        E=args["E"], G=args["G"], nu=args["nu"], amplitude=1.4, wavelength=20.0
    )
    assert scaled == pytest.approx(values[2], rel=1e-14)


def test_kappa_override_is_used() -> None:
    data = config.load("paper").with_overrides({"material.layer1.kappa": 0.5}).data
    assert config.layer_of(data, 1).knockdown == 0.5
    assert round(config.layer_of(data, 2).knockdown, 6) == PAPER_KAPPA


# --- the reduced stiffness ----------------------------------------------------------------------


def classical_reduced_stiffness(layer: materials.Layer) -> np.ndarray:
    """κ Q of laminate theory: Q11 = E1/(1 − ν12ν21), Q12 = ν12E2/(1 − ν12ν21), ..., Q66 = G12."""
    nu21 = layer.nu12 * layer.E2 / layer.E1
    d = 1.0 - layer.nu12 * nu21
    q = np.array(
        [
            [layer.E1 / d, layer.nu12 * layer.E2 / d, 0.0],
            [layer.nu12 * layer.E2 / d, layer.E2 / d, 0.0],
            [0.0, 0.0, layer.G12],
        ]
    )
    return layer.knockdown * q


@pytest.mark.parametrize("index", [0, 1])
def test_stiffness_is_symmetric_positive_definite(index: int) -> None:
    layer = paper_layers()[index]
    C = materials.stiffness(layer)
    assert C.shape == (3, 3)
    np.testing.assert_allclose(C, C.T, rtol=0, atol=1e-12 * np.abs(C).max())
    assert np.linalg.eigvalsh(0.5 * (C + C.T)).min() > 0
    assert materials.positive_definite(C)
    np.testing.assert_allclose(C, classical_reduced_stiffness(layer), rtol=1e-13, atol=0)


def test_positive_definite_rejects_bad_matrices() -> None:
    good = paper_layers()[0]
    # ν12² > E1/E2 makes the compliance indefinite.
    bad = materials.Layer(E1=5200.0, E2=13800.0, nu12=0.7, G12=1870.0, fibre_axis=0)
    assert materials.positive_definite(materials.compliance(good))
    assert not materials.positive_definite(materials.compliance(bad))
    skew = materials.stiffness(good).copy()
    skew[0, 1] *= 1.01
    assert not materials.positive_definite(skew)


# --- the same law in UFL ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def unit_square() -> dmesh.Mesh:
    return dmesh.create_unit_square(MPI.COMM_WORLD, 2, 2, dmesh.CellType.quadrilateral)


def _integral(form: fem.Form, comm: MPI.Comm) -> float:
    return comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)


def _tensor(e: np.ndarray) -> np.ndarray:
    """The 2×2 strain of a Voigt vector [ε11, ε22, γ12]."""
    return np.array([[e[0], 0.5 * e[2]], [0.5 * e[2], e[1]]])


@pytest.mark.parametrize("index", [0, 1])
def test_ufl_stress_equals_numpy_stiffness(unit_square: dmesh.Mesh, index: int) -> None:
    """σ' = κ ufl.inv(S) ε', assembled over the unit square, equals stiffness(layer) @ ε'."""
    layer = paper_layers()[index]
    mesh, comm = unit_square, unit_square.comm
    c = lambda a: fem.Constant(mesh, np.asarray(a, dtype=default_scalar_type))  # noqa: E731
    strain, pick = c(np.zeros((2, 2))), c(np.zeros(3))
    S, kappa = c(materials.compliance(layer)), c(layer.knockdown)
    form = fem.form(ufl.dot(pick, materials.stress_fibre(strain, S, kappa)) * ufl.dx)
    C = materials.stiffness(layer)
    rng = np.random.default_rng(7)
    for e in [np.eye(3)[0], np.eye(3)[1], np.eye(3)[2], *rng.normal(size=(3, 3)) * 1e-2]:
        strain.value[:] = _tensor(e)
        got = np.empty(3)
        for i in range(3):
            pick.value[:] = np.eye(3)[i]
            got[i] = _integral(form, comm)  # the area is 1
        np.testing.assert_allclose(got, C @ e, rtol=1e-12, atol=1e-12 * np.abs(C @ e).max())


ANGLES = [0.0, 17.0, 30.0, 45.0, 90.0, 137.0, -60.0]


@pytest.mark.parametrize("degrees", ANGLES)
def test_fibre_frame_strain_of_uniaxial_strain(unit_square: dmesh.Mesh, degrees: float) -> None:
    """A uniaxial strain s along R e1 is ε' = s e1⊗e1; along R e2 it is ε' = s e2⊗e2."""
    mesh, comm = unit_square, unit_square.comm
    theta = fem.Constant(mesh, default_scalar_type(math.radians(degrees)))
    strain = fem.Constant(mesh, np.zeros((2, 2), dtype=default_scalar_type))
    pick = fem.Constant(mesh, np.zeros((2, 2), dtype=default_scalar_type))
    R = materials.rotation(theta)
    form = fem.form(ufl.inner(pick, materials.fibre_strain(strain, R)) * ufl.dx)
    direction_form = fem.form(ufl.dot(pick[0, :], R * ufl.as_vector([1.0, 0.0])) * ufl.dx)
    t = math.radians(degrees)
    a = np.array([math.cos(t), math.sin(t)])  # the weft fibres, layer 1
    b = np.array([-math.sin(t), math.cos(t)])  # the warp fibres, layer 2
    s = 3.0e-3

    got_direction = np.empty(2)
    for i in range(2):
        pick.value[:] = np.outer(np.eye(2)[0], np.eye(2)[i])
        got_direction[i] = _integral(direction_form, comm)
    np.testing.assert_allclose(got_direction, a, rtol=0, atol=1e-14)

    for fibre, expected in ((a, s * np.diag([1.0, 0.0])), (b, s * np.diag([0.0, 1.0]))):
        strain.value[:] = s * np.outer(fibre, fibre)
        got = np.empty((2, 2))
        for i in range(2):
            for j in range(2):
                pick.value[:] = np.outer(np.eye(2)[i], np.eye(2)[j])
                got[i, j] = _integral(form, comm)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14 * s)
