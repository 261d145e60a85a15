"""The variational model: two layers, their energy, the contact pressure and the friction.

The model composes three parts, each with one small interface:

* a **kinematics** (:mod:`solver.kinematics`): small strain (eq. 2), finite strain (SVK), or a
  membrane in space;
* a **friction law** (:mod:`solver.friction`): ε-regularised (eq. 21), incremental, or exact
  (Alart–Curnier), each with its quadrature (Gauss, or at the vertices with a P1 pressure);
* a **pressure coupling** (:mod:`solver.coupling`): the outer loop of §5.2, or p = Π p(u) in
  the residual;

with the loading specs of :mod:`solver.loading`.  Unknowns ``u = (u¹, u²)`` live in a UFL
mixed space of two vector Lagrange fields of degree 1 (Q1 on quadrilaterals, P1 on triangles),
followed by the fields of the friction law and of the coupling.  The total energy of the
reduced problem (§5.1), with the pressure p frozen as a DG0 function, is

    Π(u) = Σ_α (e/2) ∫ σ^α : ε(u^α) dx − Σ_α ∫ f^α·u^α dx − Σ_α ∫_Γ t^α·u^α ds
           + μ ∫ p ρ_ε(u¹ − u²) dx,

whose first variation is the regularised equation (23); Newton applies its second variation.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import basix.ufl
import numpy as np
import ufl
from dolfinx import default_scalar_type, fem
from dolfinx import mesh as dmesh
from mpi4py import MPI

from . import linear, materials
from .config import Config, InputError, layer_of
from .coupling import CoupledPressure, OuterLoop
from .friction import (  # noqa: F401  (the equations, importable from the model as before)
    QUADRATURE,
    VERTEX_QUADRATURE,
    ExactFriction,
    GaussQuadrature,
    RegularisedFriction,
    VertexQuadrature,
    disc_projection,
    dual_friction_tangent,
    lagged_friction_operator,
    rho_eps,
    rho_eps_gradient,
    safe_norm,
)
from .kinematics import (  # noqa: F401
    SmallStrain,
    contact_pressure,
    elastic_energy_density,
    fibre_image,
    shear_angle,
    strain,
)
from .loading import FixedValues, Loading
from .meshing import Plate

# --- the composition --------------------------------------------------------------------------


def refusal(kinematics, friction_law, coupling) -> str | None:
    """Why the parts cannot be composed (one line naming the setting), or None if they can."""
    quadrature = friction_law.quadrature
    if friction_law.name == "exact" and quadrature.name == "gauss":
        return (
            "contact.friction_quadrature = 'gauss': exact friction holds at the nodes "
            "('vertex' or 'auto')"
        )
    if friction_law.name == "exact" and coupling.name == "coupled":
        return (
            "contact.pressure = 'coupled' needs contact.friction = 'regularised': exact friction "
            "solves its complementarity (20) with the disc radius μp frozen at each outer step"
        )
    if kinematics.name != "small" and friction_law.name in ("regularised", "exact"):
        return (
            f"contact.friction = {friction_law.name!r}: forming (finite strain, loaded along a "
            "path) takes the incremental friction, which keeps the irreversible slip "
            "('regularised' only)"
        )
    if kinematics.name != "small" and coupling.name != "outer":
        return (
            f"contact.pressure = {coupling.name!r}: forming (forming.steps >= 1) supports "
            "'outer' only (its driver runs the pressure loop of §5.2 at every load step)"
        )
    if friction_law.name == "incremental" and quadrature.name != "gauss":
        return (
            f"contact.friction_quadrature = {quadrature.name!r}: forming supports 'gauss' (or "
            "'auto') only (the irreversible slip lives at the Gauss points)"
        )
    return None


def friction_from_config(cfg: Config) -> RegularisedFriction:
    """The friction law and quadrature that ``[contact]`` names ('auto': vertex for exact)."""
    contact = cfg["contact"]
    rule = contact["friction_quadrature"]
    exact = contact["friction"] == "exact"
    vertex = rule == "vertex" or (rule == "auto" and exact)
    quadrature = VertexQuadrature() if vertex else GaussQuadrature()
    return ExactFriction(quadrature) if exact else RegularisedFriction(quadrature)


def coupling_from_config(cfg: Config) -> OuterLoop:
    """The pressure coupling that ``contact.pressure`` names."""
    return CoupledPressure() if cfg["contact"]["pressure"] == "coupled" else OuterLoop()


def compose(kinematics, friction_law, coupling) -> None:
    """Raise InputError (one line, the reason) if the parts cannot be composed."""
    reason = refusal(kinematics, friction_law, coupling)
    if reason is not None:
        raise InputError(reason)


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

    @classmethod
    def from_config(cls, mesh, cfg: Config, layers) -> Parameters:
        c = lambda value: fem.Constant(mesh, default_scalar_type(value))  # noqa: E731
        return cls(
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


class TwoLayerModel:
    """Spaces, unknowns, boundary conditions and forms of Koko's two-layer plate, composed of
    a kinematics, a friction law (with its quadrature), a pressure coupling and a loading."""

    # the class may take the blocked layout (a subclass with other forms may say no)
    BLOCKED_LAYOUT = True

    def __init__(
        self,
        plate: Plate,
        cfg: Config,
        *,
        body_forces=None,
        boundary_values=None,
        kinematics: SmallStrain | None = None,
        friction_law: RegularisedFriction | None = None,
        coupling: OuterLoop | None = None,
        supports: FixedValues | None = None,
    ) -> None:
        """``body_forces`` = (f¹, f²) and ``boundary_values`` = (g¹, g²), UFL expressions of x
        (for manufactured solutions): g^α replaces loading.dirichlet on the whole boundary.
        The parts default to those ``cfg`` names (small strain, fixed boundary values)."""
        self.plate = plate
        self.cfg = cfg
        self.body_forces = body_forces
        self.boundary_values = boundary_values
        self.kinematics = kinematics or SmallStrain()
        self.friction_law = friction_law or friction_from_config(cfg)
        self.coupling = coupling or coupling_from_config(cfg)
        self.supports = supports or FixedValues()
        self.loading = Loading.from_config(cfg["loading"])
        compose(self.kinematics, self.friction_law, self.coupling)
        law, quadrature = self.friction_law, self.friction_law.quadrature
        mesh = plate.mesh
        self.mesh = mesh
        cell = mesh.topology.cell_name()
        vec = basix.ufl.element("Lagrange", cell, 1, shape=(self.kinematics.components,))
        p_elem = quadrature.pressure_element(cell)
        extra = [*law.extra_elements(vec), *self.coupling.extra_elements(p_elem)]
        # the layout: blocked (one 4-component field, (u¹ₓ, u¹ᵧ, u²ₓ, u²ᵧ) per node) wherever
        # the unknowns are the two displacements alone, else the mixed space (u¹, u²[, λ][, p]);
        # see solver/linear.py.  Either linear solver works on the blocked layout; its block
        # size 4 makes the sparsity pattern and the insertion 16 times cheaper than the mixed
        # space's scalar dofs.
        dofs = 2 * self.kinematics.components * mesh.topology.index_map(0).size_global
        self.blocked = (
            self.BLOCKED_LAYOUT
            and self.potential
            and self.kinematics.components == 2
            and boundary_values is None
        )
        choice = cfg["solver"]["linear"]
        self.linear = linear.resolve(choice, dofs)
        if choice == "auto" and not self.blocked:  # CG + GAMG needs the blocked layout
            self.linear = "direct"
        if self.blocked:  # V: the unknowns
            self.V = fem.functionspace(mesh, basix.ufl.element("Lagrange", cell, 1, shape=(4,)))
        else:
            self.V = fem.functionspace(mesh, basix.ufl.mixed_element([vec, vec, *extra]))
        self.W = fem.functionspace(mesh, vec)  # one layer's displacement, for output
        self._component_spaces: dict[tuple[int, int], fem.FunctionSpace] = {}
        self.Q = fem.functionspace(mesh, ("DG", 0))  # cell values
        # the pressure: Q with the Gauss rule, P1 with the vertex rule
        self.P = self.Q if quadrature.name == "gauss" else fem.functionspace(mesh, p_elem)
        self.N = fem.functionspace(mesh, ("Lagrange", 1))  # nodal scalars

        self.layers = (layer_of(cfg.data, 1), layer_of(cfg.data, 2))
        self.params = prm = Parameters.from_config(mesh, cfg, self.layers)
        self.R = materials.rotation(prm.theta)

        self.u = fem.Function(self.V, name="u")
        self.p = fem.Function(self.P, name="p")
        self.p.x.array[:] = cfg["contact"]["eta"]  # p¹ = p(0) = η (§5.2, step 0)
        parts = self.split(self.u)
        self.u1, self.u2 = parts[0], parts[1]
        self.slip = self.u1 - self.u2  # ū = u¹ − u²
        self.p_friction = self.coupling.friction_pressure(self, parts)  # the p of the friction

        self.dx = ufl.Measure("dx", domain=mesh, metadata=QUADRATURE)
        self.ds = ufl.Measure(
            "ds", domain=mesh, subdomain_data=plate.facet_tags, metadata=QUADRATURE
        )
        self.dx_friction = quadrature.measure(mesh)
        law.bind(self)

        kin = self.kinematics
        self.elastic = sum(
            kin.energy_density(
                ui, S=prm.S[a], kappa=prm.kappa[a], R=self.R, thickness=prm.thickness
            )
            * self.dx
            for a, ui in enumerate((self.u1, self.u2))
        )
        self.friction = law.energy(self)
        self.bcs = self._dirichlet()  # before the energy: a load factor scales the work
        energy = self.elastic + self.friction
        extra = self.extra_energy()
        if extra is not None:
            energy = energy + extra
        work = self.applied_work()
        self.energy = energy if work is None else energy - work

        v = ufl.TestFunction(self.V)
        du = ufl.TrialFunction(self.V)
        if self.potential:
            residual = ufl.derivative(self.energy, self.u, v)
        else:
            residual = self._nonpotential_residual(v)
        self.residual_ufl = self.complete_residual(residual, v)
        self.jacobian_ufl = ufl.derivative(self.residual_ufl, self.u, du)
        self.residual = fem.form(self.residual_ufl)
        self.jacobian = fem.form(self.jacobian_ufl)

        self.pressure_ufl = kin.pressure(self.u1, self.u2, eta=prm.eta, R=self.R)
        self.pressure_expr = fem.Expression(
            self.pressure_ufl, self.P.element.interpolation_points()
        )
        self.pressure_projection = quadrature.projection(self)
        self.shear_ufl = kin.shear_angle(self.u1, self.u2, R=self.R)  # degrees

    # --- what the parts say -------------------------------------------------------------------

    @property
    def potential(self) -> bool:
        """Whether the residual is the derivative of :attr:`energy` (Newton on an energy)."""
        return self.friction_law.potential and self.coupling.potential

    @property
    def exact(self) -> bool:
        """Exact (Alart–Curnier) friction: λ, the friction traction, is an unknown."""
        return self.friction_law.name == "exact"

    @property
    def coupled(self) -> bool:
        """p is an unknown, p = Π p(u) in the residual."""
        return self.coupling.name == "coupled"

    @property
    def nodal(self) -> bool:
        """The friction law holds at the vertices (lumped quadrature) with a P1 pressure."""
        return self.friction_law.quadrature.name == "vertex"

    @property
    def lam(self) -> ufl.core.expr.Expr:
        """λ, the friction force on layer 2 (exact friction only)."""
        return self.friction_law.lam

    @property
    def augmentation(self) -> fem.Constant:
        """r of the Alart–Curnier function (exact friction only)."""
        return self.friction_law.augmentation

    # --- what a model with more terms adds (draping: the tools) ------------------------------

    def applied_work(self) -> ufl.Form | None:
        """The work of the applied loads as the energy takes it (None: no applied loads):
        body forces and tractions, scaled by the load factor if there is one."""
        self.external = self.loading.work(self)
        return self.supports.external(self.external)

    def extra_energy(self) -> ufl.Form | None:
        """Energy terms beyond elasticity, friction and the applied work (None: none)."""
        return None

    def complete_residual(self, residual: ufl.Form, v) -> ufl.Form:
        """The residual with forces that derive from no energy added (none here)."""
        return residual

    # ------------------------------------------------------------------------------------------

    def _nonpotential_residual(self, v) -> ufl.core.expr.Expr:
        """The residual of exact friction or of the coupled pressure, which derive from no
        energy: the smooth part's derivative, the friction law's term and the coupling's."""
        parts = ufl.split(v)
        v_bar = parts[0] - parts[1]
        smooth = ufl.derivative(self.elastic - self.external, self.u, v)
        residual = smooth + self.friction_law.residual(self, v_bar, parts) * self.dx_friction
        return self.coupling.residual(self, residual, parts)

    def coulomb_traction(self) -> ufl.core.expr.Expr:
        """σ_T, the friction force per unit area on layer 1 (eqs. 7–8): −μ p ∂ρ_ε(ū), or −λ.

        It opposes the slip: −σ_T·ū ≥ 0; on layer 2 the force is −σ_T.
        """
        return self.friction_law.traction(self)

    # why settle() last returned False
    unsettled = ""

    def settle(self) -> bool:
        """Called by the pressure loop once p has converged: whether the state is a solution
        of the stated problem.  A model with a stabilisation that must vanish at convergence
        (draping's proximal term) returns False, and adjusts it, until it has."""
        return True

    def sliding(self) -> ufl.core.expr.Expr:
        """1 where the layers slide, 0 where they stick: the friction law's test (|ū| ≥ ε, the
        active set of exact friction, or the irreversible slip of a load step)."""
        return self.friction_law.sliding(self)

    def split(self, w) -> tuple:
        """The parts of a function, test or trial function of V: (w¹, w², ...) as in ufl.split,
        for the blocked layout the views (w₀, w₁) and (w₂, w₃) of its 4 components."""
        if self.blocked:
            return (ufl.as_vector([w[0], w[1]]), ufl.as_vector([w[2], w[3]]))
        return ufl.split(w)

    def component_space(self, layer: int, comp: int) -> fem.FunctionSpace:
        """The subspace of component ``comp`` (0: x, 1: y) of layer 1 or 2 (built once: a
        subspace has its own dofmap, as costly as a vector's worth of work)."""
        key = (layer, comp)
        if key not in self._component_spaces:
            if self.blocked:
                space = self.V.sub(2 * (layer - 1) + comp)
            else:
                space = self.V.sub(layer - 1).sub(comp)
            self._component_spaces[key] = space
        return self._component_spaces[key]

    def layer_space(self, layer: int) -> fem.FunctionSpace:
        """The subspace of layer 1 or 2 (mixed layout; see :meth:`component_space`)."""
        if self.blocked:
            raise ValueError("the blocked layout has no subspace per layer: use component_space")
        return self.V.sub(layer - 1)

    def _dirichlet(self) -> list[fem.DirichletBC]:
        if self.boundary_values is not None:
            return self._boundary_value_dirichlet()
        bcs = self.supports.bcs(self, self.loading)
        return bcs + self.friction_law.dirichlet(self, self.loading)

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

    def lift_boundary_values(self) -> None:
        """Set u to its Dirichlet values on the boundary (the starting point of Newton)."""
        for bc in self.bcs:
            bc.set(self.u.x.array)
        self.u.x.scatter_forward()

    def update_pressure(self, target: fem.Function) -> None:
        """target ← Π p(u): interpolated into DG0 (§5.2), or its lumped projection onto P1."""
        self.pressure_projection(target)

    @functools.cached_property
    def shear_expr(self) -> fem.Expression:
        """φ in degrees at the cells (compiled on first use)."""
        return fem.Expression(self.shear_ufl, self.Q.element.interpolation_points())

    def update_shear_angle(self, target: fem.Function) -> None:
        """target ← φ in degrees, per cell (a function of Q)."""
        target.interpolate(self.shear_expr)
        target.x.scatter_forward()

    def set_layers(self, u1: ufl.core.expr.Expr, u2: ufl.core.expr.Expr) -> None:
        """u ← (u¹, u²) from two vector expressions on this mesh (Functions of W, another
        model's ``u1``/``u2``, or constants), whatever the layout; the other fields of the mixed
        space (λ, p) are left as they are."""
        points = self.W.element.interpolation_points()
        if self.blocked:  # (u¹ₓ, u¹ᵧ, u²ₓ, u²ᵧ) per node
            both = ufl.as_vector([u1[0], u1[1], u2[0], u2[1]])
            self.u.interpolate(fem.Expression(both, self.V.element.interpolation_points()))
        else:
            for i, value in enumerate((u1, u2)):
                layer = fem.Function(self.W)
                layer.interpolate(fem.Expression(ufl.as_vector(value), points))
                self.u.sub(i).interpolate(layer)
        self.u.x.scatter_forward()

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
    # Each in-plane component of a layer has the scalar element of W's components, so cell by
    # cell its dofs in V and W's nodes come in the same order: that gives every dof its point.
    points = model.W.tabulate_dof_coordinates()[:, :2].T
    nodes = model.W.dofmap.list.ravel()
    free = []
    for layers in groups:
        vectors = []
        for motion in motions:
            r = np.zeros_like(model.u.x.array)
            values = motion(points)
            for layer in layers:
                for comp in range(2):
                    dofs = model.component_space(layer, comp).dofmap.list.ravel()
                    r[dofs] = values[comp][nodes]
            vectors.append(np.where(constrained, r, 0.0))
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
