"""Kinematics of the layers: the strain of the energy, the stretch of the pressure, the shear angle.

Three kinematics share one interface (:class:`SmallStrain`):

* :class:`SmallStrain`, the paper's: ε(u) (eq. 2) and the pressure of eq. (13) from the fibre
  strains;
* :class:`FiniteStrain`, Saint Venant–Kirchhoff: the Green–Lagrange strain E(u) in the same
  rotated orthotropic law, and the pressure of eq. (10) with the complete stretch of eq. (11);
* :class:`Membrane`, finite strain with u^α ∈ R³ on the flat reference plate (draping).
"""

from __future__ import annotations

import math

import ufl

from . import materials

# --- the paper's equations, once each -------------------------------------------------------


def strain(u: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """ε(u) = (∇u + ∇uᵀ)/2 (eq. 2)."""
    return ufl.sym(ufl.grad(u))


def green_lagrange(u: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """E(u) = ½(∇u + ∇uᵀ + ∇uᵀ∇u), the complete Saint-Venant–Kirchhoff strain (§6).

    For a membrane in space (u with three components on the plane, F = [I₂; 0] + ∇u) the same
    E = ½(FᵀF − I₂) = ½(∇ₚu + ∇ₚuᵀ + ∇uᵀ∇u), ∇ₚu the in-plane rows of ∇u."""
    G = ufl.grad(u)
    if ufl.shape(u)[0] == 2:
        return 0.5 * (G + G.T + G.T * G)
    Gp = ufl.as_matrix([[G[i, j] for j in range(2)] for i in range(2)])
    return 0.5 * (Gp + Gp.T + G.T * G)


def layer_energy_density(E, *, S, kappa, R, thickness) -> ufl.core.expr.Expr:
    """(e/2) σ'(E'):E' of one layer with the strain E, E' = Rᵀ E R and σ' = κ S⁻¹ E' in the
    fibre frame (eqs. 1, 4, 14; σ:ε = σ':ε')."""
    E_f = materials.fibre_strain(E, R)
    return 0.5 * thickness * ufl.dot(materials.stress_fibre(E_f, S, kappa), materials.voigt(E_f))


def elastic_energy_density(u, *, S, kappa, R, thickness) -> ufl.core.expr.Expr:
    """(e/2) σ : ε(u) of one layer at small strain (eqs. 1, 14)."""
    return layer_energy_density(strain(u), S=S, kappa=kappa, R=R, thickness=thickness)


def svk_energy_density(u, *, S, kappa, R, thickness) -> ufl.core.expr.Expr:
    """(e/2) σ'(E'):E' of one layer with the Green–Lagrange strain E(u) (eqs. 1, 4, §6)."""
    return layer_energy_density(green_lagrange(u), S=S, kappa=kappa, R=R, thickness=thickness)


def contact_pressure(u1, u2, *, eta, R) -> ufl.core.expr.Expr:
    """p(u) = η/2 (2 + ε'₁₁(u¹) + ε'₂₂(u²)) (eq. 13, fibre-frame strains of §5.3)."""
    e1 = materials.fibre_strain(strain(u1), R)
    e2 = materials.fibre_strain(strain(u2), R)
    return 0.5 * eta * (2.0 + e1[0, 0] + e2[1, 1])


def fibre_image(u, a) -> ufl.core.expr.Expr:
    """F a, the current image of the material direction a: F = I + ∇u for an in-plane u, and
    F = [I₂; 0] + ∇u (3 × 2, a membrane in space) for a u with three components."""
    if ufl.shape(u)[0] == 2:
        return (ufl.Identity(2) + ufl.grad(u)) * a
    return ufl.as_vector([a[0], a[1], 0.0]) + ufl.grad(u) * a


def stretch(u: ufl.core.expr.Expr, a: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """λ = |F a| = |a + (a·∇)u| (eq. 11, along the fibre direction a of the layer)."""
    Fa = fibre_image(u, a)
    return ufl.sqrt(ufl.dot(Fa, Fa))


def finite_contact_pressure(u1, u2, *, eta, R) -> ufl.core.expr.Expr:
    """p = η/2 (λ¹(u¹) + λ²(u²)) (eq. 10 with the complete stretch (11))."""
    a1 = R * ufl.as_vector([1.0, 0.0])
    a2 = R * ufl.as_vector([0.0, 1.0])
    return 0.5 * eta * (stretch(u1, a1) + stretch(u2, a2))


def shear_angle(u1, u2, *, R) -> ufl.core.expr.Expr:
    """φ, in degrees: the change of the angle between the weft and warp yarns (§6).

    The yarns start along a₁ = R e₁ (layer 1) and a₂ = R e₂ (layer 2), at 90°; they end along
    F¹a₁ and F²a₂ (:func:`fibre_image`).  φ = 90° − ∠(F¹a₁, F²a₂); positive when they close up.
    """
    a1 = fibre_image(u1, R * ufl.as_vector([1.0, 0.0]))
    a2 = fibre_image(u2, R * ufl.as_vector([0.0, 1.0]))
    cos = ufl.dot(a1, a2) / ufl.sqrt(ufl.dot(a1, a1) * ufl.dot(a2, a2))
    return ufl.asin(cos) * (180.0 / math.pi)


# --- the kinematics -------------------------------------------------------------------------


class SmallStrain:
    """Small strain (eq. 2), the pressure of eq. (13): the paper's static model."""

    name = "small"
    components = 2  # the components of each layer's displacement

    def strain(self, u) -> ufl.core.expr.Expr:
        """The layer strain of the energy."""
        return strain(u)

    def energy_density(self, u, *, S, kappa, R, thickness) -> ufl.core.expr.Expr:
        """The elastic energy density of one layer."""
        return elastic_energy_density(u, S=S, kappa=kappa, R=R, thickness=thickness)

    def pressure(self, u1, u2, *, eta, R) -> ufl.core.expr.Expr:
        """The contact pressure p(u) of the layers' strains."""
        return contact_pressure(u1, u2, eta=eta, R=R)

    def shear_angle(self, u1, u2, *, R) -> ufl.core.expr.Expr:
        """φ in degrees (:func:`shear_angle`)."""
        return shear_angle(u1, u2, R=R)


class FiniteStrain(SmallStrain):
    """Saint Venant–Kirchhoff layers: the Green–Lagrange strain, the pressure of eqs. (10)–(11)."""

    name = "finite"

    def strain(self, u) -> ufl.core.expr.Expr:
        return green_lagrange(u)

    def energy_density(self, u, *, S, kappa, R, thickness) -> ufl.core.expr.Expr:
        return svk_energy_density(u, S=S, kappa=kappa, R=R, thickness=thickness)

    def pressure(self, u1, u2, *, eta, R) -> ufl.core.expr.Expr:
        return finite_contact_pressure(u1, u2, eta=eta, R=R)


class Membrane(FiniteStrain):
    """Finite strain of a membrane in space: u^α ∈ R³ on the flat reference plate."""

    name = "membrane"
    components = 3
