"""The variational model: two layers, their energy, the contact pressure and the friction.

Unknowns ``u = (u¹, u²)`` live in a UFL mixed space of two vector Lagrange fields of degree 1
(Q1 on quadrilaterals, P1 on triangles).  The total energy of the reduced problem (§5.1), with
the pressure p frozen as a DG0 function, is

    Π(u) = Σ_α (e/2) ∫ σ^α : ε(u^α) dx − Σ_α ∫ f^α·u^α dx − Σ_α ∫_Γ t^α·u^α ds
           + μ ∫ p ρ_ε(u¹ − u²) dx,

whose first variation is the regularised equation (23); Newton applies its second variation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import basix.ufl
import numpy as np
import ufl
from dolfinx import default_scalar_type, fem
from petsc4py import PETSc

from . import materials
from .config import Config, layer_of
from .mesh import Plate

QUADRATURE = {"quadrature_degree": 2}


# --- the paper's equations, once each -------------------------------------------------------


def strain(u: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """ε(u) = (∇u + ∇uᵀ)/2 (eq. 2)."""
    return ufl.sym(ufl.grad(u))


def elastic_energy_density(u, *, S, kappa, R, thickness) -> ufl.core.expr.Expr:
    """(e/2) σ : ε of one layer (eqs. 1, 14), evaluated in the fibre frame (σ:ε = σ':ε')."""
    eps_f = materials.fibre_strain(strain(u), R)
    return 0.5 * thickness * ufl.dot(materials.stress_fibre(eps_f, S, kappa), materials.voigt(eps_f))


def contact_pressure(u1, u2, *, eta, R) -> ufl.core.expr.Expr:
    """p(u) = η/2 (2 + ε'₁₁(u¹) + ε'₂₂(u²)) (eq. 13, fibre-frame strains of §5.3)."""
    e1 = materials.fibre_strain(strain(u1), R)
    e2 = materials.fibre_strain(strain(u2), R)
    return 0.5 * eta * (2.0 + e1[0, 0] + e2[1, 1])


def safe_norm(x, eps) -> ufl.core.expr.Expr:
    """|x|, kept away from the 0/0 of its derivative at x = 0 (used where |x| > ε only)."""
    return ufl.sqrt(ufl.max_value(ufl.dot(x, x), eps**2))


def rho_eps(x, eps) -> ufl.core.expr.Expr:
    """ρ_ε(x) = |x| − ε/2 if |x| > ε, |x|²/(2ε) otherwise (eq. 21)."""
    return ufl.conditional(
        ufl.gt(ufl.dot(x, x), eps**2), safe_norm(x, eps) - 0.5 * eps, ufl.dot(x, x) / (2.0 * eps)
    )


def rho_eps_gradient(x, eps) -> ufl.core.expr.Expr:
    """∂ρ_ε/∂x = x/|x| if |x| > ε, x/ε otherwise (§5.1)."""
    return ufl.conditional(ufl.gt(ufl.dot(x, x), eps**2), x / safe_norm(x, eps), x / eps)


def shear_angle(u1, u2, *, R) -> ufl.core.expr.Expr:
    """φ, in degrees: the change of the angle between the weft and warp yarns (§6).

    The yarns start along a₁ = R e₁ (layer 1) and a₂ = R e₂ (layer 2), at 90°; they end along
    F¹a₁ and F²a₂ with F^α = I + ∇u^α.  φ = 90° − ∠(F¹a₁, F²a₂); positive when they close up.
    """
    Id = ufl.Identity(2)
    a1 = (Id + ufl.grad(u1)) * R * ufl.as_vector([1.0, 0.0])
    a2 = (Id + ufl.grad(u2)) * R * ufl.as_vector([0.0, 1.0])
    cos = ufl.dot(a1, a2) / ufl.sqrt(ufl.dot(a1, a1) * ufl.dot(a2, a2))
    return ufl.asin(cos) * (180.0 / math.pi)


# --- the discrete problem ---------------------------------------------------------------------


@dataclass
class Parameters:
    """The scalar data of the forms, as fem.Constant so that sweeps do not recompile."""

    mu: fem.Constant
    eta: fem.Constant
    eps: fem.Constant
    theta: fem.Constant  # radians
    thickness: fem.Constant
    kappa: tuple[fem.Constant, fem.Constant]
    S: tuple[fem.Constant, fem.Constant]


class TwoLayerModel:
    """Spaces, unknowns, boundary conditions and forms of Koko's two-layer plate."""

    def __init__(self, plate: Plate, cfg: Config, *, body_forces=None) -> None:
        self.plate = plate
        self.cfg = cfg
        mesh = plate.mesh
        self.mesh = mesh
        cell = mesh.topology.cell_name()
        vec = basix.ufl.element("Lagrange", cell, 1, shape=(2,))
        self.V = fem.functionspace(mesh, basix.ufl.mixed_element([vec, vec]))
        self.W = fem.functionspace(mesh, vec)  # one layer's displacement, for output
        self.Q = fem.functionspace(mesh, ("DG", 0))  # the pressure
        self.N = fem.functionspace(mesh, ("Lagrange", 1))  # nodal scalars

        c = lambda value: fem.Constant(mesh, default_scalar_type(value))  # noqa: E731
        layers = (layer_of(cfg.data, 1), layer_of(cfg.data, 2))
        self.layers = layers
        self.params = Parameters(
            mu=c(cfg["contact"]["mu"]),
            eta=c(cfg["contact"]["eta"]),
            eps=c(cfg["contact"]["eps"]),
            theta=c(math.radians(cfg["material"]["theta"])),
            thickness=c(cfg["material"]["thickness"]),
            kappa=tuple(c(layer.knockdown) for layer in layers),
            S=tuple(
                fem.Constant(mesh, np.asarray(materials.compliance(layer), dtype=default_scalar_type))
                for layer in layers
            ),
        )
        prm = self.params
        self.R = materials.rotation(prm.theta)

        self.u = fem.Function(self.V, name="u")
        self.p = fem.Function(self.Q, name="p")
        self.p.x.array[:] = cfg["contact"]["eta"]  # p¹ = p(0) = η (§5.2, step 0)
        self.u1, self.u2 = ufl.split(self.u)
        self.slip = self.u1 - self.u2  # ū = u¹ − u²

        self.dx = ufl.Measure("dx", domain=mesh, metadata=QUADRATURE)
        self.ds = ufl.Measure(
            "ds", domain=mesh, subdomain_data=plate.facet_tags, metadata=QUADRATURE
        )

        self.elastic = sum(
            elastic_energy_density(
                ui, S=prm.S[a], kappa=prm.kappa[a], R=self.R, thickness=prm.thickness
            )
            * self.dx
            for a, ui in enumerate((self.u1, self.u2))
        )
        self.friction = prm.mu * self.p * rho_eps(self.slip, prm.eps) * self.dx  # eq. (21)
        self.external = self._external_work(body_forces)
        self.energy = self.elastic + self.friction - self.external

        v = ufl.TestFunction(self.V)
        du = ufl.TrialFunction(self.V)
        self.residual_ufl = ufl.derivative(self.energy, self.u, v)
        self.jacobian_ufl = ufl.derivative(self.residual_ufl, self.u, du)
        self.residual = fem.form(self.residual_ufl)
        self.jacobian = fem.form(self.jacobian_ufl)

        self.pressure_ufl = contact_pressure(self.u1, self.u2, eta=prm.eta, R=self.R)
        self.pressure_expr = fem.Expression(
            self.pressure_ufl, self.Q.element.interpolation_points()
        )
        self.bcs = self._dirichlet()

    # ------------------------------------------------------------------------------------------

    def layer_space(self, layer: int) -> fem.FunctionSpace:
        """The subspace of layer 1 or 2."""
        return self.V.sub(layer - 1)

    def _dirichlet(self) -> list[fem.DirichletBC]:
        fdim = self.mesh.topology.dim - 1
        bcs = []
        for item in self.cfg["loading"]["dirichlet"]:
            facets = self.plate.facets(item["boundary"])
            for layer in item["layers"]:
                for comp, value in enumerate(item["value"]):
                    if value is None:  # "free"
                        continue
                    sub = self.layer_space(layer).sub(comp)
                    dofs = fem.locate_dofs_topological(sub, fdim, facets)
                    bcs.append(fem.dirichletbc(default_scalar_type(value), dofs, sub))
        return bcs

    def _external_work(self, body_forces) -> ufl.core.expr.Expr:
        zero = fem.Constant(self.mesh, default_scalar_type(0.0))
        work = zero * ufl.dot(self.u1, self.u1) * self.dx  # keeps the form non-empty
        if body_forces is not None:
            for f, ui in zip(body_forces, (self.u1, self.u2), strict=True):
                work = work + ufl.dot(f, ui) * self.dx
        for item in self.cfg["loading"]["traction"]:
            if item["boundary"] not in self.plate.tags:
                continue
            t = ufl.as_vector([float(item["value"][0]), float(item["value"][1])])
            for layer in item["layers"]:
                ui = (self.u1, self.u2)[layer - 1]
                work = work + ufl.dot(t, ui) * self.ds(self.plate.tags[item["boundary"]])
        return work

    def lift_boundary_values(self) -> None:
        """Set u to its Dirichlet values on the boundary (the starting point of Newton)."""
        fem.set_bc(self.u.x.array, self.bcs)
        self.u.x.scatter_forward()

    def update_pressure(self, target: fem.Function) -> None:
        """target ← p(u), interpolated into DG0 (§5.2)."""
        target.interpolate(self.pressure_expr)
        target.x.scatter_forward()

    def layer_displacement(self, layer: int, name: str) -> fem.Function:
        """u¹ or u² as a Function of the vector P1/Q1 space W."""
        out = fem.Function(self.W, name=name)
        out.interpolate(fem.Expression((self.u1, self.u2)[layer - 1], self.W.element.interpolation_points()))
        return out


def petsc_scalar(x: float) -> PETSc.ScalarType:
    return PETSc.ScalarType(x)
