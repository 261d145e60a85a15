"""Friction laws between the layers, and the quadrature rules the friction term is integrated by.

A friction law gives the friction part of the energy and of the residual (and any field of its
own: the multiplier λ of exact friction, with its Dirichlet rows), the friction traction σ_T on
layer 1 and the sliding indicator (the one stick/slip test of a model, ``model.sliding()``):

* :class:`RegularisedFriction`, μ p ρ_ε(ū) (eq. 21, the paper);
* :class:`IncrementalFriction`, ρ_ε on ū − ū_p with an irreversible slip ū_p (forming);
* :class:`ExactFriction`, Coulomb's law (18) by the Alart–Curnier complementarity.

A quadrature rule gives the measure of the friction term, the pressure's element and the
projection p ← Π p(u): :class:`GaussQuadrature` (DG0 pressure, interpolated) or
:class:`VertexQuadrature` (the law holds at the vertices: lumped quadrature, P1 pressure).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import basix.ufl
import ufl
from dolfinx import default_scalar_type, fem, la
from mpi4py import MPI

if TYPE_CHECKING:
    from .loading import Loading
    from .model import TwoLayerModel

QUADRATURE = {"quadrature_degree": 2}  # the Gauss rule of every integral of the model
VERTEX_QUADRATURE = {"quadrature_rule": "vertex", "quadrature_degree": 1}  # lumped, at vertices

# a step slides where it adds more than SLIDING ε of irreversible slip (incremental friction)
SLIDING = 1e-6


# --- the paper's equations, once each -------------------------------------------------------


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


def lagged_friction_operator(dx_bar, v_bar, x_prev, eps) -> ufl.core.expr.Expr:
    """(∂ρ_ε frozen at ū^{k-1}) d̄·v̄ = d̄·v̄ / max(|ū^{k-1}|, ε): the operator of the successive
    substitution (eq. 25); at ū = ū^{k-1} it reproduces ∂ρ_ε(ū)·v̄ exactly (§5.1)."""
    return ufl.dot(dx_bar, v_bar) / safe_norm(x_prev, eps)


def dual_friction_tangent(d, x, lam, *, mu_p, eps) -> ufl.core.expr.Expr:
    """The friction tangent of primal–dual Newton where |ū| > ε, applied to d:
    (μp d − ½(λ (n·d) + n (λ·d)))/|ū| with n = ū/|ū| and λ the friction force, |λ| ≤ μp, carried
    as its own iterate (Chan, Golub & Mulet's method for the same |·|_ε in total variation).
    λ = μp n gives Newton's tangent of μ p ρ_ε, λ = 0 the substitution operator of eq. (25)."""
    r = safe_norm(x, eps)
    n = x / r
    return (mu_p * d - 0.5 * (lam * ufl.dot(n, d) + n * ufl.dot(lam, d))) / r


def disc_projection(x, radius) -> ufl.core.expr.Expr:
    """P_B(x): the projection onto the disc |x| ≤ radius (Alart–Curnier: λ = P_B(λ + r ū))."""
    return ufl.conditional(ufl.le(ufl.dot(x, x), radius**2), x, radius * x / safe_norm(x, radius))


def slip_return(x: ufl.core.expr.Expr, eps) -> ufl.core.expr.Expr:
    """Δū_p = (1 − ε/|x|) x if |x| > ε, else 0: the irreversible part of the trial slip x, the
    minimiser Δū_p of (μp/2ε)|x − Δū_p|² + μp|Δū_p|, whose minimum is μp ρ_ε(x) (eq. 21)."""
    inelastic = (1.0 - eps / safe_norm(x, eps)) * x
    return ufl.conditional(ufl.gt(ufl.dot(x, x), eps**2), inelastic, 0.0 * x)


# --- quadrature of the friction term --------------------------------------------------------


class GaussQuadrature:
    """The friction term at the Gauss points of every integral, with a DG0 pressure."""

    name = "gauss"
    metadata = QUADRATURE

    def pressure_element(self, cell: str):
        """The element of the pressure P."""
        return basix.ufl.element("DG", cell, 0)

    def measure(self, mesh) -> ufl.Measure:
        """The measure of the friction term."""
        return ufl.Measure("dx", domain=mesh, metadata=self.metadata)

    def projection(self, model: TwoLayerModel) -> PressureProjection:
        """p ← Π p(u) into P."""
        return Interpolation(model.pressure_expr)


class VertexQuadrature(GaussQuadrature):
    """The friction law at the vertices (lumped quadrature), with a P1 pressure."""

    name = "vertex"
    metadata = VERTEX_QUADRATURE

    def pressure_element(self, cell: str):
        return basix.ufl.element("Lagrange", cell, 1)

    def projection(self, model: TwoLayerModel) -> PressureProjection:
        dx, lumped = model.dx, model.dx_friction
        return LumpedProjection(model.pressure_ufl, model.P, dx=dx, dx_lumped=lumped)


class PressureProjection:
    """target ← Π p(u)."""

    def __call__(self, target: fem.Function) -> None:
        raise NotImplementedError


class Interpolation(PressureProjection):
    """Π = interpolation (into DG0: the cell midpoint values)."""

    def __init__(self, expr: fem.Expression) -> None:
        self.expr = expr

    def __call__(self, target: fem.Function) -> None:
        target.interpolate(self.expr)
        target.x.scatter_forward()


class LumpedProjection(PressureProjection):
    """Π = the lumped L² projection onto P1: p_i = ∫ p(u) φ_i dx / ∫ φ_i dx (vertex rule)."""

    def __init__(self, pressure, P: fem.FunctionSpace, *, dx, dx_lumped) -> None:
        phi = ufl.TestFunction(P)
        self.P = P
        self.rhs = fem.form(pressure * phi * dx)
        self.mass = fem.assemble_vector(fem.form(phi * dx_lumped))
        self.mass.scatter_reverse(la.InsertMode.add)

    def __call__(self, target: fem.Function) -> None:
        b = fem.assemble_vector(self.rhs)
        b.scatter_reverse(la.InsertMode.add)
        n = self.P.dofmap.index_map.size_local
        target.x.array[:n] = b.array[:n] / self.mass.array[:n]
        target.x.scatter_forward()


# --- the friction laws ----------------------------------------------------------------------


class RegularisedFriction:
    """μ p ρ_ε(ū) (eq. 21): the paper's regularised Coulomb friction, an energy."""

    name = "regularised"
    potential = True  # its residual is the derivative of its energy

    def __init__(self, quadrature: GaussQuadrature) -> None:
        self.quadrature = quadrature

    def extra_elements(self, vec) -> list:
        """The elements of the law's own unknowns, after (u¹, u²) in the mixed space."""
        return []

    def bind(self, model: TwoLayerModel) -> None:
        """Set up the law's fields on ``model`` (its unknowns u, p, ū exist; no forms yet)."""

    def slip(self, model: TwoLayerModel) -> ufl.core.expr.Expr:
        """The argument of ρ_ε."""
        return model.slip

    def coefficient(self, model: TwoLayerModel, p) -> ufl.core.expr.Expr:
        """μ, the friction coefficient at the pressure ``p`` (a law of one's own may make it
        depend on p: ``demos/custom_law.py``)."""
        return model.params.mu

    def bound(self, model: TwoLayerModel, p=None) -> ufl.core.expr.Expr:
        """μ p, the Coulomb bound of the friction force, at the friction's pressure (or ``p``).
        Every use of the bound goes through here."""
        p = model.p_friction if p is None else p
        return self.coefficient(model, p) * p

    def energy(self, model: TwoLayerModel) -> ufl.Form:
        """The friction part of the energy."""
        return self.bound(model) * rho_eps(self.slip(model), model.params.eps) * model.dx_friction

    def residual(self, model: TwoLayerModel, v_bar, tests) -> ufl.core.expr.Expr:
        """The friction integrand of a residual that derives from no energy (coupled p)."""
        gradient = rho_eps_gradient(self.slip(model), model.params.eps)
        return self.bound(model) * ufl.dot(gradient, v_bar)

    def traction(self, model: TwoLayerModel) -> ufl.core.expr.Expr:
        """σ_T, the friction force per unit area on layer 1: −μ p ∂ρ_ε(ū)."""
        return -self.bound(model) * rho_eps_gradient(model.slip, model.params.eps)

    def dissipation(self, model: TwoLayerModel, slip=None) -> ufl.Form:
        """μ p |ū| over the friction's quadrature, with the pressure field p (summary.json's
        ``friction_dissipation``); ``slip`` (default ū) for a load step's increment."""
        slip = model.slip if slip is None else slip
        return self.bound(model, model.p) * ufl.sqrt(ufl.dot(slip, slip)) * model.dx_friction

    def sliding(self, model: TwoLayerModel) -> ufl.core.expr.Expr:
        """1 where the layers slide, 0 where they stick: |ū| ≥ ε (§5.1)."""
        slip, eps = model.slip, model.params.eps
        return ufl.conditional(ufl.ge(ufl.dot(slip, slip), eps**2), 1.0, 0.0)

    def dirichlet(self, model: TwoLayerModel, loading: Loading) -> list[fem.DirichletBC]:
        """Dirichlet rows of the law's own unknowns."""
        return []


def has_dual_tangent(law: RegularisedFriction) -> bool:
    """Whether primal–dual Newton's Jacobian (:func:`dual_friction_tangent`, eq. 21's) is the
    tangent of ``law``: true for the shipped laws only.  A law a user writes (a subclass that
    changes its energy, its slip or its bound) brings its own derivative, which plain Newton
    uses (solver/simulation.py: ``inner_solver``)."""
    return type(law) in (RegularisedFriction, IncrementalFriction, ExactFriction)


class IncrementalFriction(RegularisedFriction):
    """ρ_ε on the trial slip ū − ū_p: a spring μp/ε in series with a Coulomb slider whose slip
    ū_p is irreversible (forming's loading path; see :mod:`solver.forming`)."""

    name = "incremental"

    def bind(self, model: TwoLayerModel) -> None:
        mesh = model.mesh
        # ū_p, the irreversible slip, lives at the quadrature points of the friction term
        points = basix.ufl.quadrature_element(
            mesh.topology.cell_name(),
            value_shape=(model.kinematics.components,),
            degree=QUADRATURE["quadrature_degree"],
        )
        self.Lq = fem.functionspace(mesh, points)
        self.slip_plastic = fem.Function(self.Lq, name="irreversible slip")
        self.slip_trial = model.slip - self.slip_plastic  # x = ū − ū_p,n
        self.plastic_update = fem.Expression(
            self.slip_plastic + slip_return(self.slip_trial, model.params.eps),
            self.Lq.element.interpolation_points(),
        )

    def slip(self, model: TwoLayerModel) -> ufl.core.expr.Expr:
        return self.slip_trial

    # sliding and traction are those of the total slip ū (the summary's "has slid"); the step's
    # own test is step_sliding

    def step_sliding(self, model: TwoLayerModel) -> ufl.core.expr.Expr:
        """1 where the step adds irreversible slip (more than round-off on |x| = ε)."""
        dp = slip_return(self.slip_trial, model.params.eps)
        return ufl.conditional(ufl.gt(ufl.dot(dp, dp), (SLIDING * model.params.eps) ** 2), 1.0, 0.0)

    def accept(self) -> None:
        """ū_p ← ū_p + Δū_p: the step's irreversible slip is kept."""
        self.slip_plastic.interpolate(self.plastic_update)
        self.slip_plastic.x.scatter_forward()


class ExactFriction(RegularisedFriction):
    """Coulomb's law (18) with p frozen, by the Alart–Curnier function: λ, the friction force
    per unit area on layer 2 (−λ on layer 1), is an unknown with λ = P_{B(μp)}(λ + r ū) (20)."""

    name = "exact"
    potential = False

    def extra_elements(self, vec) -> list:
        return [vec]

    def bind(self, model: TwoLayerModel) -> None:
        self.lam = ufl.split(model.u)[2]
        self.augmentation = fem.Constant(model.mesh, default_scalar_type(augmentation(model)))

    def energy(self, model: TwoLayerModel) -> ufl.Form:
        """μ p |ū|: the dissipation of exact friction (the residual does not derive from it)."""
        slip = model.slip
        return self.bound(model) * ufl.sqrt(ufl.dot(slip, slip)) * model.dx_friction

    def residual(self, model: TwoLayerModel, v_bar, tests) -> ufl.core.expr.Expr:
        r = self.augmentation
        projected = disc_projection(self.lam + r * model.slip, self.bound(model))
        return ufl.dot(self.lam, v_bar) + ufl.dot(self.lam - projected, tests[2])

    def traction(self, model: TwoLayerModel) -> ufl.core.expr.Expr:
        """σ_T = −λ."""
        return -self.lam

    def sliding(self, model: TwoLayerModel) -> ufl.core.expr.Expr:
        """The active set |λ + r ū| > μp of the semismooth Newton method."""
        x = self.lam + self.augmentation * model.slip
        return ufl.conditional(ufl.gt(ufl.dot(x, x), self.bound(model) ** 2), 1.0, 0.0)

    def dirichlet(self, model: TwoLayerModel, loading: Loading) -> list[fem.DirichletBC]:
        """λ_j = 0 where both layers' component j is prescribed: there ū_j is given, and the
        friction force is indistinguishable from the support reaction (λ_j is undetermined)."""
        fdim = model.mesh.topology.dim - 1
        bcs = []
        for comp in range(2):
            facets = loading.fixed_by_both_layers(model.plate, comp)
            sub = model.V.sub(2).sub(comp)
            dofs = fem.locate_dofs_topological(sub, fdim, facets)
            bcs.append(fem.dirichletbc(default_scalar_type(0.0), dofs, sub))
        return bcs


def augmentation(model: TwoLayerModel) -> float:
    """r of the Alart–Curnier function, the stiffness of a layer per unit area, e E / h²."""
    mesh = model.mesh
    comm = mesh.comm
    area = comm.allreduce(fem.assemble_scalar(fem.form(1.0 * model.dx)), op=MPI.SUM)
    cells = mesh.topology.index_map(mesh.topology.dim).size_global
    modulus = max(max(layer.E1, layer.E2) * layer.knockdown for layer in model.layers)
    return model.cfg["material"]["thickness"] * modulus * cells / area
