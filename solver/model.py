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
from dolfinx import default_scalar_type, fem, la
from dolfinx import mesh as dmesh
from mpi4py import MPI

from . import linear, materials
from .config import Config, InputError, layer_of
from .meshing import Plate

QUADRATURE = {"quadrature_degree": 2}
VERTEX_QUADRATURE = {"quadrature_rule": "vertex", "quadrature_degree": 1}  # lumped, nodal


# --- the paper's equations, once each -------------------------------------------------------


def strain(u: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """ε(u) = (∇u + ∇uᵀ)/2 (eq. 2)."""
    return ufl.sym(ufl.grad(u))


def elastic_energy_density(u, *, S, kappa, R, thickness) -> ufl.core.expr.Expr:
    """(e/2) σ : ε of one layer (eqs. 1, 14), evaluated in the fibre frame (σ:ε = σ':ε')."""
    eps_f = materials.fibre_strain(strain(u), R)
    return (
        0.5 * thickness * ufl.dot(materials.stress_fibre(eps_f, S, kappa), materials.voigt(eps_f))
    )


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


def fibre_image(u, a) -> ufl.core.expr.Expr:
    """F a, the current image of the material direction a: F = I + ∇u for an in-plane u, and
    F = [I₂; 0] + ∇u (3 × 2, a membrane in space) for a u with three components."""
    if ufl.shape(u)[0] == 2:
        return (ufl.Identity(2) + ufl.grad(u)) * a
    return ufl.as_vector([a[0], a[1], 0.0]) + ufl.grad(u) * a


def shear_angle(u1, u2, *, R) -> ufl.core.expr.Expr:
    """φ, in degrees: the change of the angle between the weft and warp yarns (§6).

    The yarns start along a₁ = R e₁ (layer 1) and a₂ = R e₂ (layer 2), at 90°; they end along
    F¹a₁ and F²a₂ (:func:`fibre_image`).  φ = 90° − ∠(F¹a₁, F²a₂); positive when they close up.
    """
    a1 = fibre_image(u1, R * ufl.as_vector([1.0, 0.0]))
    a2 = fibre_image(u2, R * ufl.as_vector([0.0, 1.0]))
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


@dataclass
class PrimalDual:
    """The friction force λ of primal–dual Newton, its update and the Jacobian that uses it."""

    u: fem.Function
    u_prev: fem.Function  # the iterate of the previous update
    lam: fem.Function  # λ, projected onto |λ| ≤ μp
    trial_lam: fem.Function  # λ before the projection
    first: fem.Expression
    linearised: fem.Expression
    projected: fem.Expression
    jacobian: fem.Form

    def update(self, *, first: bool) -> None:
        """λ ← P(λ linearised at the previous iterate, evaluated at the current one)."""
        self.trial_lam.interpolate(self.first if first else self.linearised)
        self.lam.interpolate(self.projected)
        self.u_prev.x.array[:] = self.u.x.array


class TwoLayerModel:
    """Spaces, unknowns, boundary conditions and forms of Koko's two-layer plate."""

    def __init__(
        self, plate: Plate, cfg: Config, *, body_forces=None, boundary_values=None
    ) -> None:
        """``body_forces`` = (f¹, f²) and ``boundary_values`` = (g¹, g²), UFL expressions of x
        (for manufactured solutions): g^α replaces loading.dirichlet on the whole boundary."""
        self.plate = plate
        self.cfg = cfg
        self.boundary_values = boundary_values
        mesh = plate.mesh
        self.mesh = mesh
        cell = mesh.topology.cell_name()
        vec = basix.ufl.element("Lagrange", cell, 1, shape=(2,))
        contact = cfg["contact"]
        self.exact = contact["friction"] == "exact"  # λ, the friction traction, is an unknown
        self.coupled = contact["pressure"] == "coupled"  # p is an unknown, p = p(u) in the residual
        rule = contact["friction_quadrature"]
        # nodal: the friction law holds at the vertices (lumped quadrature) with a P1 pressure
        self.nodal = rule == "vertex" or (rule == "auto" and self.exact)
        p_elem = basix.ufl.element("Lagrange" if self.nodal else "DG", cell, 1 if self.nodal else 0)
        extra = [vec] * self.exact + [p_elem] * self.coupled
        # the layout: blocked (one 4-component field, (u¹ₓ, u¹ᵧ, u²ₓ, u²ᵧ) per node) for the
        # iterative linear solver, else the mixed space (u¹, u²[, λ][, p]); see solver/linear.py
        dofs = 4 * mesh.topology.index_map(0).size_global
        self.linear = linear.resolve(cfg["solver"]["linear"], dofs)
        self.blocked = (
            self.linear == "iterative"
            and self.BLOCKED_LAYOUT
            and linear.eligible(cfg)
            and boundary_values is None
        )
        if self.blocked:
            self.V = fem.functionspace(mesh, basix.ufl.element("Lagrange", cell, 1, shape=(4,)))
        else:
            self.V = fem.functionspace(mesh, basix.ufl.mixed_element([vec, vec, *extra]))
        self.W = fem.functionspace(mesh, vec)  # one layer's displacement, for output
        self.Q = fem.functionspace(mesh, ("DG", 0))  # cell values
        self.P = fem.functionspace(mesh, p_elem)  # the pressure: Q, or P1 if nodal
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
                fem.Constant(
                    mesh, np.asarray(materials.compliance(layer), dtype=default_scalar_type)
                )
                for layer in layers
            ),
        )
        prm = self.params
        self.R = materials.rotation(prm.theta)

        self.u = fem.Function(self.V, name="u")
        self.p = fem.Function(self.P, name="p")
        self.p.x.array[:] = cfg["contact"]["eta"]  # p¹ = p(0) = η (§5.2, step 0)
        parts = self.split(self.u)
        self.u1, self.u2 = parts[0], parts[1]
        self.slip = self.u1 - self.u2  # ū = u¹ − u²
        self.p_friction = parts[-1] if self.coupled else self.p  # the p of the friction term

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
        self.dx_friction = (
            ufl.Measure("dx", domain=mesh, metadata=VERTEX_QUADRATURE) if self.nodal else self.dx
        )
        pf = self.p_friction
        if self.exact:
            self.friction = prm.mu * pf * ufl.sqrt(ufl.dot(self.slip, self.slip)) * self.dx_friction
        else:
            self.friction = prm.mu * pf * rho_eps(self.slip, prm.eps) * self.dx_friction  # eq. (21)
        self.external = self._external_work(body_forces)
        self.energy = self.elastic + self.friction - self.external

        v = ufl.TestFunction(self.V)
        du = ufl.TrialFunction(self.V)
        if self.exact or self.coupled:
            self.residual_ufl = self._nonpotential_residual(v)
        else:
            self.residual_ufl = ufl.derivative(self.energy, self.u, v)
        self.jacobian_ufl = ufl.derivative(self.residual_ufl, self.u, du)
        self.residual = fem.form(self.residual_ufl)
        self.jacobian = fem.form(self.jacobian_ufl)

        self.pressure_ufl = contact_pressure(self.u1, self.u2, eta=prm.eta, R=self.R)
        self.pressure_expr = fem.Expression(
            self.pressure_ufl, self.P.element.interpolation_points()
        )
        if self.nodal:  # the lumped projection onto P1: p_i = ∫ p(u) φ_i dx / ∫ φ_i dx
            phi = ufl.TestFunction(self.P)
            self._lumped_rhs = fem.form(self.pressure_ufl * phi * self.dx)
            self._lumped_mass = fem.assemble_vector(fem.form(phi * self.dx_friction))
            self._lumped_mass.scatter_reverse(la.InsertMode.add)
        self.bcs = self._dirichlet()

    # ------------------------------------------------------------------------------------------

    def substitution_jacobian(self) -> fem.Form:
        """The matrix of one successive-substitution step (eq. 25) at the current u: the elastic
        operator plus μ p times the lagged friction operator (compiled on first use)."""
        if getattr(self, "_substitution_jacobian", None) is None:
            v, du = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
            dv1, dv2 = self.split(v)[:2]
            dd1, dd2 = self.split(du)[:2]
            elastic = ufl.derivative(ufl.derivative(self.elastic, self.u, v), self.u, du)
            prm = self.params
            lagged = lagged_friction_operator(dd1 - dd2, dv1 - dv2, self.slip, prm.eps)
            friction = prm.mu * self.p_friction * lagged * self.dx_friction
            self._substitution_jacobian = fem.form(elastic + friction)
        return self._substitution_jacobian

    def primal_dual(self) -> PrimalDual:
        """The forms of primal–dual Newton (see :func:`dual_friction_tangent`): the friction
        force λ lives at the quadrature points of the friction term."""
        prm = self.params
        qe = basix.ufl.quadrature_element(
            self.mesh.topology.cell_name(), value_shape=(2,), degree=QUADRATURE["quadrature_degree"]
        )
        L = fem.functionspace(self.mesh, qe)
        lam, trial_lam = fem.Function(L, name="lambda"), fem.Function(L)
        u_prev = fem.Function(self.V)
        mu_p, eps = prm.mu * self.p_friction, prm.eps
        slip, prev = self.slip, self.split(u_prev)[0] - self.split(u_prev)[1]
        slides = lambda x: ufl.gt(ufl.dot(x, x), eps**2)  # noqa: E731
        # λ linearised at the previous iterate; at the first iterate λ = μ p ∂ρ_ε(ū) (Newton)
        stick = mu_p * slip / eps
        first = ufl.conditional(slides(slip), mu_p * slip / safe_norm(slip, eps), stick)
        tangent = dual_friction_tangent(slip - prev, prev, lam, mu_p=mu_p, eps=eps)
        linearised = ufl.conditional(
            slides(prev), mu_p * prev / safe_norm(prev, eps) + tangent, stick
        )
        size = ufl.sqrt(ufl.dot(trial_lam, trial_lam))
        shrunk = mu_p * trial_lam / ufl.max_value(size, 1e-300)
        projected = ufl.conditional(ufl.gt(size, mu_p), shrunk, trial_lam)  # onto |λ| ≤ μp
        points = L.element.interpolation_points()
        v, du = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
        dv, dd = self.split(v), self.split(du)
        v_bar, d_bar = dv[0] - dv[1], dd[0] - dd[1]
        sliding = ufl.conditional(slides(slip), 1.0, 0.0)
        friction = sliding * ufl.dot(
            dual_friction_tangent(d_bar, slip, lam, mu_p=mu_p, eps=eps), v_bar
        ) + (1.0 - sliding) * (mu_p / eps) * ufl.dot(d_bar, v_bar)
        elastic = ufl.derivative(ufl.derivative(self.elastic, self.u, v), self.u, du)
        return PrimalDual(
            u=self.u,
            u_prev=u_prev,
            lam=lam,
            trial_lam=trial_lam,
            first=fem.Expression(first, points),
            linearised=fem.Expression(linearised, points),
            projected=fem.Expression(projected, points),
            jacobian=fem.form(elastic + friction * self.dx),
        )

    def _nonpotential_residual(self, v) -> ufl.core.expr.Expr:
        """The residual of exact friction or of the coupled pressure, which derive from no energy.

        Exact friction (Alart–Curnier): λ, the friction force per unit area on layer 2 (−λ on
        layer 1), solves the complementarity λ = P_{B(μp)}(λ + r ū): (20), i.e. (18) with p frozen;
        the coupled pressure: μ p ∂ρ_ε(ū)·v̄ with p the unknown p = Π p(u) (not the derivative of
        an energy with p(u) inside, which would add the spurious term μ ρ_ε(ū) p'(u)v).
        """
        prm = self.params
        parts = ufl.split(v)
        v_bar = parts[0] - parts[1]
        pf = self.p_friction
        smooth = ufl.derivative(self.elastic - self.external, self.u, v)
        if self.exact:
            self.lam = ufl.split(self.u)[2]
            self.augmentation = fem.Constant(self.mesh, default_scalar_type(self._augmentation()))
            r = self.augmentation
            projected = disc_projection(self.lam + r * self.slip, prm.mu * pf)
            friction = ufl.dot(self.lam, v_bar) + ufl.dot(self.lam - projected, parts[2])
        else:
            friction = prm.mu * pf * ufl.dot(rho_eps_gradient(self.slip, prm.eps), v_bar)
        residual = smooth + friction * self.dx_friction
        if self.coupled:  # ∫ (p − p(u)) q dx = 0: p is Π p(u), Π the projection of update_pressure
            q = parts[-1]
            p_of_u = contact_pressure(self.u1, self.u2, eta=prm.eta, R=self.R)
            mass = self.dx_friction if self.nodal else self.dx
            residual = residual + pf * q * mass - p_of_u * q * self.dx
        return residual

    def _augmentation(self) -> float:
        """r of the Alart–Curnier function, the stiffness of a layer per unit area, e E / h²."""
        comm = self.mesh.comm
        area = comm.allreduce(fem.assemble_scalar(fem.form(1.0 * self.dx)), op=MPI.SUM)
        cells = self.mesh.topology.index_map(self.mesh.topology.dim).size_global
        modulus = max(max(layer.E1, layer.E2) * layer.knockdown for layer in self.layers)
        return self.cfg["material"]["thickness"] * modulus * cells / area

    def coulomb_traction(self) -> ufl.core.expr.Expr:
        """σ_T, the friction force per unit area on layer 1 (eqs. 7–8): −μ p ∂ρ_ε(ū), or −λ.

        It opposes the slip: −σ_T·ū ≥ 0; on layer 2 the force is −σ_T.
        """
        if self.exact:
            return -self.lam
        prm = self.params
        return -prm.mu * self.p_friction * rho_eps_gradient(self.slip, prm.eps)

    def sliding(self) -> ufl.core.expr.Expr:
        """1 where the layers slide, 0 where they stick: |ū| ≥ ε (§5.1), or, for exact friction,
        the active set |λ + r ū| > μp of the semismooth Newton method."""
        prm = self.params
        if self.exact:
            x = self.lam + self.augmentation * self.slip
            return ufl.conditional(ufl.gt(ufl.dot(x, x), (prm.mu * self.p_friction) ** 2), 1.0, 0.0)
        return ufl.conditional(ufl.ge(ufl.dot(self.slip, self.slip), prm.eps**2), 1.0, 0.0)

    # the class may take the blocked layout (a subclass with other forms may say no)
    BLOCKED_LAYOUT = True

    def split(self, w) -> tuple:
        """The parts of a function, test or trial function of V: (w¹, w², ...) as in ufl.split,
        for the blocked layout the views (w₀, w₁) and (w₂, w₃) of its 4 components."""
        if self.blocked:
            return (ufl.as_vector([w[0], w[1]]), ufl.as_vector([w[2], w[3]]))
        return ufl.split(w)

    def component_space(self, layer: int, comp: int) -> fem.FunctionSpace:
        """The subspace of component ``comp`` (0: x, 1: y) of layer 1 or 2."""
        if self.blocked:
            return self.V.sub(2 * (layer - 1) + comp)
        return self.V.sub(layer - 1).sub(comp)

    def layer_space(self, layer: int) -> fem.FunctionSpace:
        """The subspace of layer 1 or 2 (mixed layout; see :meth:`component_space`)."""
        if self.blocked:
            raise ValueError("the blocked layout has no subspace per layer: use component_space")
        return self.V.sub(layer - 1)

    def _dirichlet(self) -> list[fem.DirichletBC]:
        fdim = self.mesh.topology.dim - 1
        if self.boundary_values is not None:
            return self._boundary_value_dirichlet()
        bcs = []
        for item in self.cfg["loading"]["dirichlet"]:
            facets = self.plate.facets(item["boundary"])
            for layer in item["layers"]:
                for comp, value in enumerate(item["value"]):
                    if value is None:  # "free"
                        continue
                    sub = self.component_space(layer, comp)
                    dofs = fem.locate_dofs_topological(sub, fdim, facets)
                    bcs.append(fem.dirichletbc(default_scalar_type(value), dofs, sub))
        if self.exact:
            bcs.extend(self._multiplier_dirichlet())
        return bcs

    def _boundary_value_dirichlet(self) -> list[fem.DirichletBC]:
        """u^α = g^α on the whole boundary, g^α interpolated into the layer's space."""
        fdim = self.mesh.topology.dim - 1
        self.mesh.topology.create_connectivity(fdim, fdim + 1)
        facets = dmesh.exterior_facet_indices(self.mesh.topology)
        bcs = []
        for layer, g in enumerate(self.boundary_values, start=1):
            sub = self.layer_space(layer)
            space, _ = sub.collapse()
            values = fem.Function(space)
            values.interpolate(fem.Expression(g, space.element.interpolation_points()))
            dofs = fem.locate_dofs_topological((sub, space), fdim, facets)
            bcs.append(fem.dirichletbc(values, dofs, sub))
        return bcs

    def _multiplier_dirichlet(self) -> list[fem.DirichletBC]:
        """λ_j = 0 where both layers' component j is prescribed: there ū_j is given, and the
        friction force is indistinguishable from the support reaction (λ_j is undetermined)."""
        fdim = self.mesh.topology.dim - 1
        bcs = []
        for comp in range(2):
            fixed = [set(), set()]
            for item in self.cfg["loading"]["dirichlet"]:
                if item["value"][comp] is None:
                    continue
                for layer in item["layers"]:
                    fixed[layer - 1].update(self.plate.facets(item["boundary"]).tolist())
            facets = np.array(sorted(fixed[0] & fixed[1]), dtype=np.int32)
            sub = self.V.sub(2).sub(comp)
            dofs = fem.locate_dofs_topological(sub, fdim, facets)
            bcs.append(fem.dirichletbc(default_scalar_type(0.0), dofs, sub))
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
        for bc in self.bcs:
            bc.set(self.u.x.array)
        self.u.x.scatter_forward()

    def update_pressure(self, target: fem.Function) -> None:
        """target ← p(u), interpolated into DG0 (§5.2), or its lumped projection onto P1."""
        if self.nodal:
            b = fem.assemble_vector(self._lumped_rhs)
            b.scatter_reverse(la.InsertMode.add)
            n = self.P.dofmap.index_map.size_local
            target.x.array[:n] = b.array[:n] / self._lumped_mass.array[:n]
            target.x.scatter_forward()
            return
        target.interpolate(self.pressure_expr)
        target.x.scatter_forward()

    def layer_displacement(self, layer: int, name: str) -> fem.Function:
        """u¹ or u² as a Function of the vector P1/Q1 space W."""
        out = fem.Function(self.W, name=name)
        out.interpolate(
            fem.Expression((self.u1, self.u2)[layer - 1], self.W.element.interpolation_points())
        )
        return out


# --- supports ---------------------------------------------------------------------------------

RIGID_MOTIONS = ("translation along x", "translation along y", "rotation")


def free_rigid_motions(model: TwoLayerModel) -> list[str]:
    """The rigid motions that the Dirichlet conditions leave free, in words (empty if none).

    A rigid motion r (a translation, or the rotation about the plate's centre) is blocked when
    it is non-zero on some constrained dof: the Gram matrix G = Σ r_i r_j over the constrained
    dofs must be non-singular.  With friction (μ > 0) the layers hold each other, so the motions
    of the laminate (both layers alike) are tested; with μ = 0 each layer's own.
    """
    mesh = model.mesh
    comm = mesh.comm
    x = mesh.geometry.x[:, :2]
    lo, hi = np.empty(2), np.empty(2)
    comm.Allreduce(x.min(axis=0, initial=np.inf), lo, op=MPI.MIN)
    comm.Allreduce(x.max(axis=0, initial=-np.inf), hi, op=MPI.MAX)
    centre, size = 0.5 * (lo + hi), float(max(hi - lo))
    motions = (
        lambda y: np.vstack([np.ones(y.shape[1]), np.zeros(y.shape[1])]),
        lambda y: np.vstack([np.zeros(y.shape[1]), np.ones(y.shape[1])]),
        lambda y: np.vstack([-(y[1] - centre[1]), y[0] - centre[0]]) / size,
    )
    together = model.cfg["contact"]["mu"] > 0
    groups = [(1, 2)] if together else [(1,), (2,)]
    constrained = np.zeros(model.u.x.array.size, dtype=bool)
    for bc in model.bcs:  # the motions vanish on other fields' dofs (λ, p): no need to sort
        dofs, _ = bc.dof_indices()
        constrained[dofs] = True
    owned = model.V.dofmap.index_map.size_local * model.V.dofmap.index_map_bs
    constrained[owned:] = False
    free = []
    for layers in groups:
        vectors = []
        for motion in motions:
            r = fem.Function(model.V)
            for layer in layers:
                if model.blocked:  # the layer's two components of the 4 per node
                    xs = model.V.tabulate_dof_coordinates().T
                    c = 2 * (layer - 1)
                    r.x.array.reshape(-1, 4)[:, c : c + 2] = motion(xs).T
                else:
                    r.sub(layer - 1).interpolate(motion)
            vectors.append(np.where(constrained, r.x.array, 0.0))
        gram = np.empty((3, 3))
        comm.Allreduce(np.array([[a @ b for b in vectors] for a in vectors]), gram, op=MPI.SUM)
        values, modes = np.linalg.eigh(gram)
        scale = max(float(values.max()), 1.0)
        for value, mode in zip(values, modes.T, strict=True):
            if value <= 1e-10 * scale:
                parts = [RIGID_MOTIONS[i] for i in np.flatnonzero(np.abs(mode) > 1e-6)]
                whose = "both layers" if together else f"layer {layers[0]}"
                free.append(f"{' with '.join(parts)} of {whose}")
    return free


def refuse_rigid_motions(model: TwoLayerModel) -> None:
    """InputError naming the missing support when the plate can move rigidly (u = 0 would be
    reported as a solution of a singular problem); the drivers call it before they solve."""
    free = free_rigid_motions(model)
    if free:
        alone = model.cfg["contact"]["mu"] == 0
        hint = " (with mu = 0 the layers do not hold each other)" if alone else ""
        raise InputError(
            f"loading.dirichlet: the plate can still move rigidly ({'; '.join(free)}){hint}: "
            "fix that motion on some boundary"
        )
