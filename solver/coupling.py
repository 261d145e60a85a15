"""Pressure coupling: how the contact pressure p of the friction term meets p(u).

* :class:`OuterLoop`, §5.2: p is a frozen function inside each Newton solve, updated by the
  fixed point p ← Π p(u) between solves (:func:`solver.nonlinear.outer_loop`);
* :class:`CoupledPressure`: p is an unknown of the mixed space and the residual holds
  p = Π p(u) (:func:`solver.nonlinear.coupled_solve`).  It is μ p ∂ρ_ε(ū)·v̄ with p the unknown,
  not the derivative of an energy with p(u) inside (that would add the spurious force
  μ ρ_ε(ū) p'(u)v), so the residual derives from no energy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import ufl

if TYPE_CHECKING:
    from .model import TwoLayerModel


class OuterLoop:
    """p frozen inside Newton, updated between the solves (§5.2)."""

    name = "outer"
    potential = True  # adds nothing to the residual: an energy stays an energy

    def extra_elements(self, p_elem) -> list:
        """The elements of the coupling's own unknowns, last in the mixed space."""
        return []

    def friction_pressure(self, model: TwoLayerModel, parts) -> ufl.core.expr.Expr:
        """The p of the friction term."""
        return model.p

    def residual(self, model: TwoLayerModel, residual, tests) -> ufl.Form:
        """``residual`` with the coupling's equations added."""
        return residual


class CoupledPressure(OuterLoop):
    """p an unknown, with ∫ (p − p(u)) q = 0 in the residual: p = Π p(u)."""

    name = "coupled"
    potential = False

    def extra_elements(self, p_elem) -> list:
        return [p_elem]

    def friction_pressure(self, model: TwoLayerModel, parts) -> ufl.core.expr.Expr:
        return parts[-1]

    def residual(self, model: TwoLayerModel, residual, tests) -> ufl.Form:
        """``residual`` plus ∫ (p − p(u)) q, the mass of p by the friction's rule (lumped at the
        vertices), so that Π is the projection of ``model.update_pressure``."""
        q = tests[-1]
        p_of_u = model.kinematics.pressure(model.u1, model.u2, eta=model.params.eta, R=model.R)
        mass = model.dx_friction if model.nodal else model.dx
        return residual + model.p_friction * q * mass - p_of_u * q * model.dx
