"""Materials: the waviness knock-down κ and the rotated orthotropic plane-stress stiffness.

Koko's layers are orthotropic plane-stress membranes (eq. 1), their straight-fibre stiffness
reduced by the Cox–Dadkhah factor κ (eqs. 3–4) and their axes rotated by the fibre angle θ (§5.3).
Strains are written in Voigt form ``[ε11, ε22, γ12]`` with the engineering shear γ12 = 2ε12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import ufl


@dataclass(frozen=True)
class Layer:
    """One layer's moduli in the plate's axes before rotation (MPa), and its weave (mm)."""

    E1: float
    E2: float
    nu12: float
    G12: float
    fibre_axis: int  # 0: fibres along x1 (weft, layer 1); 1: along x2 (warp, layer 2)
    wavelength: float = 10.0
    amplitude: float = 0.7
    fibre_poisson: float = 0.3
    kappa: float | None = None  # set to override the Cox–Dadkhah value

    @property
    def fibre_modulus(self) -> float:
        """The axial modulus E^α of the fibres, the one along the layer's fibre direction."""
        return self.E1 if self.fibre_axis == 0 else self.E2

    @property
    def knockdown(self) -> float:
        """κ^α: the override if given, else the Cox–Dadkhah factor (eq. 3)."""
        if self.kappa is not None:
            return self.kappa
        return waviness_factor(
            E=self.fibre_modulus,
            G=self.G12,
            nu=self.fibre_poisson,
            amplitude=self.amplitude,
            wavelength=self.wavelength,
        )


def waviness_factor(*, E: float, G: float, nu: float, amplitude: float, wavelength: float) -> float:
    """Cox–Dadkhah knock-down for a sinusoidal fibre path (eq. 3).

    Read with the square of the waviness ratio, κ = {1 + (π d/l)² [E/G − 2(1 + ν)]}⁻¹, as in
    Cox & Dadkhah's small-slope expansion of the compliance of a wavy fibre; with the paper's
    E = 13800, G = 1870 MPa, d = 0.7, l = 10 mm and the glass-fibre ν = 0.3 it gives the
    paper's κ = 0.812248.  Eq. (3) as printed, with (d/l) unsquared, would give 0.2197.
    """
    denominator = 1.0 + (math.pi * amplitude / wavelength) ** 2 * (E / G - 2.0 * (1.0 + nu))
    if not denominator > 0:
        raise ValueError("the waviness data give a non-positive knock-down")
    return 1.0 / denominator


def compliance(layer: Layer) -> np.ndarray:
    """Plane-stress compliance S (Voigt, engineering shear) in the layer's unrotated axes."""
    E1, E2, nu12, G12 = layer.E1, layer.E2, layer.nu12, layer.G12
    return np.array(
        [
            [1.0 / E1, -nu12 / E1, 0.0],
            [-nu12 / E1, 1.0 / E2, 0.0],
            [0.0, 0.0, 1.0 / G12],
        ]
    )


def stiffness(layer: Layer) -> np.ndarray:
    """The reduced stiffness a^α = κ^α ã^α (eq. 4), as a 3×3 Voigt matrix (numbers)."""
    return layer.knockdown * np.linalg.inv(compliance(layer))


def positive_definite(matrix: np.ndarray) -> bool:
    """True when a symmetric matrix is positive definite (its Cholesky factor exists)."""
    try:
        np.linalg.cholesky(0.5 * (matrix + matrix.T))
    except np.linalg.LinAlgError:
        return False
    return bool(np.allclose(matrix, matrix.T, rtol=1e-12, atol=0.0))


# --- the same law in UFL, for the forms ------------------------------------------------------


def rotation(theta: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """The rotation R(θ) of §5.3: the fibre frame's first axis is R e1 = (cos θ, sin θ)."""
    c, s = ufl.cos(theta), ufl.sin(theta)
    return ufl.as_matrix([[c, -s], [s, c]])


def fibre_strain(strain: ufl.core.expr.Expr, R: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """ε' = Rᵀ ε R, the strain in the fibre frame (§5.3)."""
    return R.T * strain * R


def voigt(strain: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """[ε11, ε22, 2ε12] of a 2×2 strain tensor."""
    return ufl.as_vector([strain[0, 0], strain[1, 1], 2.0 * strain[0, 1]])


def stress_fibre(
    strain_fibre: ufl.core.expr.Expr, S: ufl.core.expr.Expr, kappa: ufl.core.expr.Expr
) -> ufl.core.expr.Expr:
    """σ' = κ S⁻¹ ε' in the fibre frame (eqs. 1, 4): the compliance matrix, then ufl.inv."""
    return kappa * ufl.dot(ufl.inv(S), voigt(strain_fibre))
