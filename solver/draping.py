"""Draping: the two-layer frictional fabric formed over a rigid punch, through a die.

The blank is the flat plate Ω ⊂ R² of the core, centred on the punch axis; each layer's
displacement u^α is a 3-vector field on it.  This is a third kinematics for the same model:

* **Membrane.**  F^α = [I₂; 0] + ∇u^α (3 × 2), E = ½(FᵀF − I₂) (:func:`kinematics.green_lagrange`),
  the rotated orthotropic law of the layers (:func:`kinematics.svk_energy_density`), the pressure
  p = η/2 (λ¹ + λ²) with the complete stretch λ^α = |F^α a_α| (eqs. 10–11,
  :func:`kinematics.finite_contact_pressure`), frozen inside Newton and updated by the outer loop of
  §5.2 at every load step.
* **Interlayer friction** on ū = u¹ − u² ∈ R³, with the spring–slider of :mod:`solver.forming`
  (ρ_ε of eq. 21 on ū − ū_p, ū_p the irreversible slip at the quadrature points).  Both layers
  lie on one surface: a penalty on the normal part ū·n̄ keeps the relative motion tangential.
* **Tools** are rigid analytic surfaces given by signed distances g (positive outside):
  a hemispherical punch of radius R_p on a cylindrical shaft, rising by the stroke s; a die
  above the blank, a plane with a circular opening of radius R_d whose edge is rounded with the
  entry radius r_d; a blank holder below it, a second ring tool, held at a gap or closed onto
  the flat blank with the squeeze that presses it with a force (and then held there: a dead
  load on the flange would let it wrinkle away from the die, a loss of stability).  Normal
  contact is a penalty (k/2)⟨−g(x̄)⟩² on the mean surface x̄ = X + (u¹ + u²)/2;
  blank–tool friction is regularised, μ_t p_t ∂ρ_ε(w_T)·δx̄ with w_T the tangential motion of
  x̄ relative to the tool during the step and p_t the current contact pressure (a residual that
  derives from no energy, so Newton runs with LU on the full Jacobian).
* **Stabilisation.**  A membrane has no bending stiffness: at the flat start the out-of-plane
  displacement of the free part has no stiffness at all, and in compression it is a mechanism.
  We add a small bending energy, the hinge (C⁰ interior-penalty) form
  (D/2) Σ_F ∫_F ((⟦∇u^α n_F⟧ · ⟨n^α⟩)² / h_F) ds, which for a smooth surface is (D/2)∫ κ² dA, κ
  the normal curvature across the facet: it vanishes on every flat or rigidly moved state (it
  is objective), sees only the kink (not the in-plane strain jumps, so the flat limit is the 2D
  model exactly) and stays small where the blank is stretched.  Rather than a viscous pseudo-time
  term, which vanishes only when each step is iterated to a steady state and does nothing for
  a wrinkle that is an equilibrium, it is a physical (if small) fabric bending rigidity.  The
  flat start is still nearly singular (the hinge is weak against the punch's point load), so
  each Newton solve also carries a proximal (viscous pseudo-time) term (c/2)|u − u_ref|², u_ref
  the previous outer iterate: it regularises Newton, and a step is accepted only once its force
  is negligible (:meth:`DrapingModel.settle`), so that the state is an equilibrium without it.
  The share of both in the energy is reported at every step.
* **Wrinkling** is reported where a fibre direction is in compression, E'_αα < −10⁻⁴ for the
  layer's own yarns, as an area fraction and a cell field, whatever the stabilisation does.

The punch stroke is applied in ``forming.steps`` load steps by
:func:`solver.simulation.solve_steps` (its predictor, step cutting and outer pressure loop).

**How a step converges** (issue 27).  At the early strokes the blank between the punch and the
die is slack (only the holder's friction tensions it), and Newton stalls on its near-mechanism.
Two parts replace the proximal outer loop as the way a step converges (``inner = "ptc"``, the
default; ``"proximal"`` keeps the old way):

* the **preform** (:meth:`DrapingModel.preform`): at the first step the flat blank is lifted onto
  the tools as a tensioned membrane (a scalar obstacle problem);
* **pseudo-transient continuation** (:mod:`solver.draping_newton`): (J + σM)δu = −F with σ
  driven to 0 as |F| falls, the pressure p(u) updated at every iteration.  F has no proximal
  term, so the state accepted is the equilibrium of the stated problem to the driver's
  tolerance, and the driver's pressure loop then finds it converged (no Newton iteration).

Both run from :meth:`DrapingModel.lift_boundary_values`, which the driver calls at the start of
the pressure loop (solver/simulation.py has no hook of its own for a model's step solver).  The
step's linear solves are counted in its record (``ptc_iterations``) and in the summary's
``newton_iterations``.

**The probe** (summary keys).  ``shear_angle_at_probe_deg`` is γ of the blank at the probe
point (the material point ``probe`` mm from the centre along the diagonal), evaluated exactly
there in the cell that holds it, and ``kinematic_shear_angle_at_probe_deg`` is the net's γ at
the same point: the two are point values.  ``shear_angle_at_probe_disc_deg`` and
``kinematic_shear_angle_at_probe_disc_deg`` average both fields over the disc of
``probe_disc_radius_mm`` (0.75 of a cell) at the same ``probe_disc_samples`` points (12 × 12
sub-cell centres per cell).  ``shear_angle_at_probe_gauss_disc_deg`` is what
``shear_angle_at_probe_deg`` was before issue 27: the disc average sampled at the 2 × 2 Gauss
points of the cells.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import ufl
from dolfinx import default_scalar_type, fem, la
from mpi4py import MPI

from . import figures, fishnet, forming, materials, meshing, postprocess, results
from .config import Config
from .kinematics import Membrane, fibre_image, green_lagrange
from .loading import LoadFactor
from .meshing import Plate
from .model import QUADRATURE, TwoLayerModel, coupling_from_config, rho_eps_gradient

WRINKLE_STRAIN = -1e-4  # a fibre Green strain below this counts as compression
TINY = 1e-12  # mm², keeps the distance to the axis off 0 (its derivative there)
# a load step ends once the proximal force of its last solve is below PROXIMAL_RTOL times the
# elastic forces (norms of the assembled vectors); until then c is halved at each further outer
# step, down to PROXIMAL_MIN times draping.viscosity (a smaller c gives longer proximal steps)
PROXIMAL_RTOL = 1e-3
PROXIMAL_MIN = 0.1
# the preform (DrapingModel.preform): the lift w of the start of a step's Newton solve onto the
# tools, a membrane under the isotropic tension PREFORM_TENSION (N/mm) pressed by the tools'
# penalties, solved by Newton to PREFORM_RTOL of its first residual in at most PREFORM_MAX_IT
PREFORM_TENSION = 1.0
PREFORM_RTOL = 1e-8
PREFORM_MAX_IT = 50
# when the preform lifts the start of a step: "first" (the steps from the flat blank, stroke 0),
# "every" step, or "never"
PREFORM = "first"
PROBE_SUBCELLS = 12  # the probe's disc is sampled at 12 × 12 points per cell
# how a load step converges: "ptc", pseudo-transient continuation with the pressure inside it
# (solver/draping_newton.py), or "proximal", SNES Newton on the proximal problem in the outer
# pressure loop until the proximal force is negligible (settle)
INNER = "ptc"
PTC_MAX_IT = 40
# whether a step starts from the driver's predictor (the extrapolated increment) or from u_old:
# from u_old the 16 × 16 run needed more than 120 steps (cut) to 25 mm
EXTRAPOLATE = True  # Ψtc's iterations in a step before it is cut


# --- the tools: signed distances, positive outside the solid ------------------------------------


def _axis_distance(x) -> ufl.core.expr.Expr:
    return ufl.sqrt(x[0] ** 2 + x[1] ** 2 + TINY)


def punch_distance(x, *, radius, top) -> ufl.core.expr.Expr:
    """g of a hemispherical punch of radius R whose pole is at z = top, on a cylindrical shaft."""
    zc = top - radius
    to_centre = ufl.sqrt(x[0] ** 2 + x[1] ** 2 + (x[2] - zc) ** 2 + TINY)
    return ufl.conditional(ufl.ge(x[2], zc), to_centre - radius, _axis_distance(x) - radius)


def ring_distance(x, *, face, inner_radius, edge_radius, side: float) -> ufl.core.expr.Expr:
    """g of a flat ring tool: its face the plane z = face, the solid on the side ``side`` (+1:
    above, −1: below) for ρ ≥ inner_radius, its inner edge rounded with the radius edge_radius."""
    rho = _axis_distance(x)
    zeta = side * (x[2] - face)  # the depth into the solid's side of the face
    rc = inner_radius + edge_radius
    torus = ufl.sqrt((rho - rc) ** 2 + (zeta - edge_radius) ** 2 + TINY) - edge_radius
    return ufl.conditional(
        ufl.ge(rho, rc),
        -zeta,
        ufl.conditional(ufl.ge(zeta, edge_radius), inner_radius - rho, torus),
    )


def penalty_energy(g, k) -> ufl.core.expr.Expr:
    """(k/2)⟨−g⟩², the penalty energy density of normal contact."""
    return 0.5 * k * ufl.max_value(-g, 0.0) ** 2


def tangential(w, n) -> ufl.core.expr.Expr:
    """w − (w·n) n."""
    return w - ufl.dot(w, n) * n


def surface_normal(u) -> ufl.core.expr.Expr:
    """The unit normal F e₁ × F e₂ / |·| of the deformed layer u."""
    t1 = fibre_image(u, ufl.as_vector([1.0, 0.0]))
    t2 = fibre_image(u, ufl.as_vector([0.0, 1.0]))
    n = ufl.cross(t1, t2)
    return n / ufl.sqrt(ufl.dot(n, n))


def hinge_bending(u, *, D, h, facet_normal) -> ufl.core.expr.Expr:
    """(D/2)(⟦∇u n_F⟧·⟨n⟩)²/⟨h⟩ on an interior facet: the bending stabilisation's density, the
    kink of the surface across the facet (n the unit normal of the deformed layer)."""
    kink = ufl.dot(ufl.jump(ufl.grad(u), facet_normal), ufl.avg(surface_normal(u)))
    return 0.5 * D * kink**2 / ufl.avg(h)


# --- the model -----------------------------------------------------------------------------------


class DrapingModel(TwoLayerModel):
    """Spaces, unknowns, tools and forms of the blank formed in space (see the module doc): the
    two-layer model composed of :class:`kinematics.Membrane` (u^α ∈ R³), the incremental
    friction and the load factor, with the tools, the layer gap and the stabilisation added.

    It has what :func:`solver.simulation.solve_steps` and :func:`solver.nonlinear.outer_loop` need:
    ``u``, ``u_old``, ``u_older``, ``p``, ``bcs``, ``residual``, ``jacobian``, ``set_load``,
    ``lift_boundary_values``, ``update_pressure`` and ``accept_step``.
    """

    BLOCKED_LAYOUT = False
    proportional = True  # the predictor extrapolates the last increment

    def __init__(
        self,
        plate: Plate,
        cfg: Config,
        *,
        preform: str | None = None,
        inner: str | None = None,
        ptc_options: dict[str, float] | None = None,
    ) -> None:
        """``preform``: when a step's Newton solve starts from the preform (see
        :meth:`preform`): "first", "every" or "never"; by default :data:`PREFORM`.  ``inner``:
        how a step converges, "ptc" or "proximal" (:data:`INNER`); ``ptc_options``: keywords of
        :class:`draping_newton.PseudoTransient` (max_it, shrink, growth)."""
        dcfg = cfg["draping"]
        self.dcfg = dcfg
        self.inner = INNER if inner is None else inner
        if self.inner not in ("ptc", "proximal"):
            raise ValueError(f"inner = {self.inner!r}: 'ptc' or 'proximal'")
        self.ptc = None
        self.ptc_iterations = 0  # Ψtc's accepted iterations in the current step
        self.ptc_rejected = 0
        self._scale = 0.0
        self.preform_mode = PREFORM if preform is None else preform
        self.extrapolate = EXTRAPOLATE
        if self.preform_mode not in ("first", "every", "never"):
            raise ValueError(f"preform = {self.preform_mode!r}: 'first', 'every' or 'never'")
        self._lifts = 0
        self.preform_iterations = 0  # the preform's Newton iterations in the current step
        self.preform_total = 0  # and in the whole run (cut steps too)
        self.tools_on = dcfg["stroke"] > 0
        self.last_viscous = 0.0
        self.last_proximal_force = 0.0
        super().__init__(
            plate,
            cfg,
            kinematics=Membrane(),
            friction_law=forming.forming_friction(cfg),
            coupling=coupling_from_config(cfg),
            supports=LoadFactor(components=3),
        )
        law = self.friction_law
        self.Lq, self.slip_plastic = law.Lq, law.slip_plastic
        self.slip_trial, self.plastic_update = law.slip_trial, law.plastic_update
        self.g, self.g_final = self.supports.g, self.supports.g_final
        self._viscous_form = fem.form(self.viscous)
        test = ufl.TestFunction(self.V)
        self._proximal_force = fem.form(ufl.derivative(self.viscous, self.u, test))
        self._elastic_force = fem.form(ufl.derivative(self.elastic, self.u, test))
        if self.tools_on and self.inner == "ptc":
            from .draping_newton import PseudoTransient

            options = {"max_it": PTC_MAX_IT, **(ptc_options or {})}
            self.ptc = PseudoTransient(self, sigma0=dcfg["viscosity"] or 1e-2, **options)

    # --- the terms the plane model does not have -------------------------------------------------

    def applied_work(self) -> None:
        """None: the blank is loaded by the tools only."""
        return None

    def extra_energy(self) -> ufl.Form:
        """The layer gap, the hinge stabilisation, the viscous term and the tools' penalty; sets
        up the tools (their motion needs u at the last accepted step)."""
        mesh = self.mesh
        c = lambda value: fem.Constant(mesh, default_scalar_type(value))  # noqa: E731
        dcfg = self.dcfg
        self.u_old = fem.Function(self.V, name="u at the last accepted step")
        self.u_older = fem.Function(self.V)
        u1_old, u2_old = ufl.split(self.u_old)
        self.slip_increment = self.slip - (u1_old - u2_old)
        self.dS = ufl.Measure("dS", domain=mesh, metadata=QUADRATURE)

        # the reference configuration in space, origin on the punch axis
        X = ufl.SpatialCoordinate(mesh)
        pl = self.cfg["plate"]
        self.centre = (0.5 * pl["length"], 0.5 * pl["width"])
        self.X3 = ufl.as_vector([X[0] - self.centre[0], X[1] - self.centre[1], 0.0])
        self.mean = 0.5 * (self.u1 + self.u2)
        self.x = self.X3 + self.mean
        self.x_old = self.X3 + 0.5 * (u1_old + u2_old)
        self.stroke = c(0.0)
        self.stroke_old = c(0.0)
        self.k = c(dcfg["penalty"])
        self.mu_tool = c(dcfg["mu_tool"])
        self.eps_tool = c(dcfg["eps_tool"])
        self.D = c(dcfg["bending"])
        self.c_visc = c(dcfg["viscosity"])
        self.u_ref = fem.Function(self.V, name="u at the last outer iteration")

        n_mean = surface_normal(self.mean)
        self.layer_gap = 0.5 * self.k * ufl.dot(self.slip, n_mean) ** 2 * self.dx
        h = ufl.CellDiameter(mesh)
        nF = ufl.FacetNormal(mesh)
        self.stabilisation = sum(
            hinge_bending(ui, D=self.D, h=h, facet_normal=nF) * self.dS for ui in (self.u1, self.u2)
        )
        r1, r2 = ufl.split(self.u_ref)
        self.viscous = (
            0.5
            * self.c_visc
            * (ufl.dot(self.u1 - r1, self.u1 - r1) + ufl.dot(self.u2 - r2, self.u2 - r2))
            * self.dx
        )
        self.holder_gap = c(dcfg["holder_gap"])
        self.tools = self._tools() if self.tools_on else []
        zero = fem.Constant(mesh, default_scalar_type(0.0))
        contact = zero * ufl.dot(self.u1, self.u1) * self.dx
        for tool in self.tools:
            contact = contact + penalty_energy(tool["g"], self.k) * self.dx
        self.contact = contact
        if self.tools_on:
            self._set_up_holder()
            self._set_up_preform()
        return self.layer_gap + self.stabilisation + self.viscous + self.contact

    def complete_residual(self, residual: ufl.Form, v) -> ufl.Form:
        """+ the tools' friction on the mean surface (a force that derives from no energy)."""
        v1, v2 = ufl.split(v)
        self.dx_mean = 0.5 * (v1 + v2)
        for tool in self.tools:
            residual = residual + ufl.dot(self._tool_friction(tool), self.dx_mean) * self.dx
        return residual

    # --- tools ---------------------------------------------------------------------------------

    def _tools(self, x=None) -> list[dict[str, Any]]:
        """Each tool: its gap g(x̄), the unit normal n = ∇g, the contact pressure p_t and the
        tool's displacement during the step (at the point x, by default the mean surface x̄)."""
        d = self.dcfg
        xv = ufl.variable(self.x if x is None else x)
        zero3 = ufl.as_vector([0.0, 0.0, 0.0])
        up = ufl.as_vector([0.0, 0.0, 1.0])
        Rd, rd = d["die_opening_radius"], d["die_entry_radius"]
        tools = []
        g = punch_distance(xv, radius=d["punch_radius"], top=self.stroke)
        tools.append(
            {
                "name": "punch",
                "g": g,
                "n": ufl.diff(g, xv),
                "p": self.k * ufl.max_value(-g, 0.0),
                "motion": (self.stroke - self.stroke_old) * up,
            }
        )
        g = ring_distance(xv, face=0.0, inner_radius=Rd, edge_radius=rd, side=1.0)
        tools.append(
            {
                "name": "die",
                "g": g,
                "n": ufl.diff(g, xv),
                "p": self.k * ufl.max_value(-g, 0.0),
                "motion": zero3,
            }
        )
        # the blank holder: a rigid ring below the blank, its face at z = −gap, rounded like the
        # die's edge; with holder = "force" its gap is the squeeze that presses the flat flange
        # with holder_force (see _set_up_holder), and the holder stays there
        g = ring_distance(xv, face=-self.holder_gap, inner_radius=Rd, edge_radius=rd, side=-1.0)
        tools.append(
            {
                "name": "holder",
                "g": g,
                "n": ufl.diff(g, xv),
                "p": self.k * ufl.max_value(-g, 0.0),
                "motion": zero3,
            }
        )
        return tools

    def _set_up_preform(self) -> None:
        """The forms of the preform: a lift w (P1) of the current mean surface along z, the
        minimiser of (T/2)∫|∇w|² + Σ_tools (k/2)⟨−g(x̄ + w e_z)⟩² (see :meth:`preform`)."""
        from dolfinx.fem import petsc as fem_petsc
        from petsc4py import PETSc

        N = self.N
        self.w_pre = fem.Function(N, name="preform lift")
        w = self.w_pre
        x = self.x + w * ufl.as_vector([0.0, 0.0, 1.0])
        T = fem.Constant(self.mesh, default_scalar_type(PREFORM_TENSION))
        energy = 0.5 * T * ufl.dot(ufl.grad(w), ufl.grad(w)) * self.dx
        for tool in self._tools(x):
            energy = energy + penalty_energy(tool["g"], self.k) * self.dx
        v, dw = ufl.TestFunction(N), ufl.TrialFunction(N)
        F = ufl.derivative(energy, w, v)
        self._pre_energy = fem.form(energy)
        self._pre_F = fem.form(F)
        self._pre_J = fem.form(ufl.derivative(F, w, dw))
        self._pre_A = fem_petsc.create_matrix(self._pre_J)
        self._pre_b = fem_petsc.create_vector(self._pre_F)
        self._pre_dw = self._pre_b.duplicate()
        ksp = self._pre_ksp = PETSc.KSP().create(self.mesh.comm)
        ksp.setOperators(self._pre_A)
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        ksp.getPC().setFactorSolverType("mumps")
        # where w goes in u: the z component of each layer
        self._pre_z = []
        for layer in range(2):
            space, dofs = self.V.sub(layer).sub(2).collapse()
            self._pre_z.append((fem.Function(space), np.asarray(dofs)))

    def preform(self) -> int:
        """Lift the current u onto the tools: both layers by the same w e_z, w the minimiser of
        a membrane under an isotropic tension T pressed by the tools' penalties (a convex
        obstacle problem of the mean surface, by Newton with a backtracking line search on its
        energy).  The step's Newton solve then starts from a tensioned surface that fits the
        tools, not from the flat blank, whose out-of-plane stiffness is nil.  The preform is
        only a starting point: the state accepted is the equilibrium of the stated problem.
        Returns its Newton iterations."""
        from dolfinx.fem import petsc as fem_petsc
        from petsc4py import PETSc

        w, b, A, dw = self.w_pre, self._pre_b, self._pre_A, self._pre_dw
        w.x.array[:] = 0.0
        comm = self.mesh.comm

        def residual() -> float:
            with b.localForm() as local:
                local.set(0.0)
            fem_petsc.assemble_vector(b, self._pre_F)
            b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            return b.norm()

        def energy() -> float:
            return comm.allreduce(fem.assemble_scalar(self._pre_energy), op=MPI.SUM)

        f0 = fnorm = residual()
        its = 0
        while its < PREFORM_MAX_IT and fnorm > PREFORM_RTOL * f0 and fnorm > 0:
            A.zeroEntries()
            fem_petsc.assemble_matrix(A, self._pre_J)
            A.assemble()
            self._pre_ksp.solve(b, dw)
            its += 1
            start, e0 = w.x.petsc_vec.copy(), energy()
            step = 1.0
            for _ in range(30):  # backtracking on the energy (the penalties switch on and off)
                start.copy(w.x.petsc_vec)
                w.x.petsc_vec.axpy(-step, dw)
                w.x.scatter_forward()
                if energy() <= e0:
                    break
                step *= 0.5
            start.destroy()
            fnorm = residual()
        for f, dofs in self._pre_z:
            f.interpolate(w)
            self.u.x.array[dofs] += f.x.array
        self.u.x.scatter_forward()
        return its

    def _tool_friction(self, tool: dict[str, Any]) -> ufl.core.expr.Expr:
        """The friction force density on the blank from a tool, μ_t p_t ∂ρ_ε(w_T) (it opposes
        w_T, the tangential motion of x̄ relative to the tool in the step)."""
        w = self.x - self.x_old - tool["motion"]
        wT = tangential(w, tool["n"])
        return self.mu_tool * tool["p"] * rho_eps_gradient(wT, self.eps_tool)

    def _set_up_holder(self) -> None:
        """The holder's force (a form); for holder = "force" its gap: the squeeze −2F/(k A)
        that presses a flat flange of area A (the blank beyond the die's rounded edge) between
        the two penalties k with the force F = holder_force."""
        holder = self.tools[-1]
        self.holder_force_form = fem.form(holder["p"] * holder["n"][2] * self.dx)
        if self.dcfg["holder"] != "force":
            return
        d = self.dcfg
        X = ufl.SpatialCoordinate(self.mesh)
        rho0 = _axis_distance(ufl.as_vector([X[0] - self.centre[0], X[1] - self.centre[1]]))
        rim = d["die_opening_radius"] + d["die_entry_radius"]
        flange = self._sum(fem.form(ufl.conditional(ufl.ge(rho0, rim), 1.0, 0.0) * self.dx))
        self.holder_gap.value = -2.0 * d["holder_force"] / (d["penalty"] * flange)

    def holder_force(self) -> float:
        """The holder's vertical contact force on the blank (N)."""
        return self._sum(self.holder_force_form)

    def punch_force_form(self) -> fem.Form:
        """The vertical force of the punch on the blank: normal pressure and friction."""
        punch = self.tools[0]
        force = punch["p"] * punch["n"] - self._tool_friction(punch)
        return fem.form(force[2] * self.dx)

    def penetration_expr(self) -> fem.Expression:
        """max over the tools of ⟨−g⟩ at the nodes."""
        worst = fem.Constant(self.mesh, default_scalar_type(0.0))
        for tool in self.tools:
            worst = ufl.max_value(worst, -tool["g"])
        return fem.Expression(worst, self.N.element.interpolation_points())

    # --- boundary values and steps ---------------------------------------------------------------

    def set_load(self, t: float) -> None:
        """The punch at stroke t s_max, the boundary values at t times their final values, the
        proximal weight c at draping.viscosity (the pressure loop may lower it)."""
        self.stroke.value = t * self.dcfg["stroke"]
        self.supports.set(t)
        self.c_visc.value = 0.0 if self.ptc is not None else self.dcfg["viscosity"]
        self._lifts = 0
        self.preform_iterations = 0
        self.ptc_iterations = 0
        self.ptc_rejected = 0

    def lift_boundary_values(self) -> None:
        """The boundary values into u, and u as the viscous term's reference (a solve's start).

        :func:`solver.simulation.solve_steps` calls it twice per attempt at a step: on u_old,
        to measure the step's load (its tolerance), then at the start of the pressure loop on
        the predicted u.  At that second call, the preform lifts u onto the tools (at the steps
        that ``preform`` names)."""
        super().lift_boundary_values()
        self._lifts += 1
        first = float(self.stroke_old.value) == 0.0
        wanted = self.preform_mode == "every" or (self.preform_mode == "first" and first)
        if self.tools_on and self._lifts == 2 and not self.extrapolate:
            self.u.x.array[:] = self.u_old.x.array  # the step starts from the last state
            super().lift_boundary_values()
        if self.tools_on and self._lifts == 2 and wanted:
            its = self.preform()
            self.preform_iterations += its
            self.preform_total += its
        self.u_ref.x.array[:] = self.u.x.array
        if self.ptc is not None and self._lifts == 1:  # the driver's load scale, as it has it
            self._scale = max(self._scale, self.ptc.residual())
        if self.ptc is not None and self._lifts == 2:
            self._solve_ptc()

    def _solve_ptc(self) -> None:
        """The step by pseudo-transient continuation (:mod:`solver.draping_newton`) to the
        driver's tolerance, atol_factor times the load scale; the pressure loop that follows
        then finds the state converged (no Newton iteration, p unchanged)."""
        from .draping_newton import StepFailed
        from .nonlinear import ConvergenceError

        scfg = self.cfg["solver"]
        atol = scfg["atol_factor"] * max(self._scale, 1e-300)
        try:
            out = self.ptc.solve(atol=atol, outer_tol=scfg["outer_tol"])
        except StepFailed as err:
            raise ConvergenceError(str(err), []) from None
        self.ptc_iterations += out["iterations"]
        self.ptc_rejected += out["rejected"]

    def update_pressure(self, target: fem.Function) -> None:
        """target ← p(u) (eqs. 10–11), in DG0; the viscous term's reference moves to u (its
        energy and force in the solve just done are kept)."""
        super().update_pressure(target)
        self.last_viscous = self._sum(self._viscous_form)
        self.last_proximal_force = self._norm(self._proximal_force)
        self.u_ref.x.array[:] = self.u.x.array

    def settle(self) -> bool:
        """Called by the pressure loop once p has converged: True if the state is an
        equilibrium of the stated problem, else False (one more outer step, a further
        proximal-point step).  The proximal force c(u − u_ref) of the last solve, which the
        equilibrium of the step must not contain, has to be below PROXIMAL_RTOL times the
        elastic forces; until it is, c is halved (down to PROXIMAL_MIN of its value)."""
        elastic = self.elastic_force_norm()
        if self.last_proximal_force <= PROXIMAL_RTOL * elastic:
            return True
        self.unsettled = (
            f"the proximal force is {self.last_proximal_force:.3e}, above {PROXIMAL_RTOL:g} "
            f"times the elastic forces ({elastic:.3e})"
        )
        c = max(0.5 * float(self.c_visc.value), PROXIMAL_MIN * self.dcfg["viscosity"])
        self.c_visc.value = c
        return False

    def elastic_force_norm(self) -> float:
        """|∂Π_el/∂u|, the l² norm of the elastic forces at u."""
        return self._norm(self._elastic_force)

    def _sum(self, form: fem.Form) -> float:
        return float(self.mesh.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM))

    def _norm(self, form: fem.Form) -> float:
        """The l² norm of an assembled vector (owned entries)."""
        b = fem.assemble_vector(form)
        b.scatter_reverse(la.InsertMode.add)
        n = self.V.dofmap.index_map.size_local * self.V.dofmap.index_map_bs
        return math.sqrt(self.mesh.comm.allreduce(float(np.dot(b.array[:n], b.array[:n]))))

    def accept_step(self) -> None:
        self.friction_law.accept()
        self.u_older.x.array[:] = self.u_old.x.array
        self.u_old.x.array[:] = self.u.x.array
        self.stroke_old.value = float(self.stroke.value)

    # --- output --------------------------------------------------------------------------------

    def fibre_strains(self) -> tuple[ufl.core.expr.Expr, ufl.core.expr.Expr]:
        """E'₁₁ of layer 1 and E'₂₂ of layer 2: each layer's strain along its own yarns."""
        e1 = materials.fibre_strain(green_lagrange(self.u1), self.R)
        e2 = materials.fibre_strain(green_lagrange(self.u2), self.R)
        return e1[0, 0], e2[1, 1]

    def output_fields(self) -> list[fem.Function]:
        """The fields for ParaView (fields.xdmf); Warp By Vector with 'mean_u' (mm);
        u1, u2, slip in mm, p in MPa, shear_angle in degrees, wrinkling 1 where a fibre
        direction is in compression."""
        f = postprocess.interpolate
        e1, e2 = self.fibre_strains()
        out = [
            f(self.W, self.u1, "u1"),
            f(self.W, self.u2, "u2"),
            f(self.W, self.mean, "mean_u"),
            f(self.W, self.slip, "slip"),
            f(self.Q, self.shear_ufl, "shear_angle"),
            f(self.Q, ufl.min_value(e1, e2), "min_fibre_strain"),
            f(
                self.Q,
                ufl.conditional(ufl.lt(ufl.min_value(e1, e2), WRINKLE_STRAIN), 1.0, 0.0),
                "wrinkling",
            ),
        ]
        p = self.p.copy()
        p.name = "p"
        out.append(p)
        return out


# --- measurements --------------------------------------------------------------------------------


class Probes:
    """Global quantities of the current state, the same on every rank."""

    bias = False

    def __init__(self, model: DrapingModel) -> None:
        m = self.model = model
        self.comm = m.mesh.comm
        prm = m.params
        one = fem.Constant(m.mesh, default_scalar_type(1.0))
        self.area = self._sum(fem.form(one * m.dx))
        dp = forming.slip_return(m.slip_trial, prm.eps)  # the irreversible slip of the step
        # sliding during the step: the friction law's test (it adds irreversible slip)
        self.sliding = fem.form(m.friction_law.step_sliding(m) * m.dx)
        self.dissipation = fem.form(prm.mu * m.p * ufl.sqrt(ufl.dot(dp, dp)) * m.dx)
        self.elastic = fem.form(m.elastic)
        self.stabilisation = fem.form(m.stabilisation)
        e1, e2 = m.fibre_strains()
        compressed = ufl.conditional(ufl.lt(ufl.min_value(e1, e2), WRINKLE_STRAIN), 1.0, 0.0)
        self.wrinkled = fem.form(compressed * m.dx)
        self.gamma = fem.Function(m.Q, name="shear_angle")
        self.gamma_expr = fem.Expression(m.shear_ufl, m.Q.element.interpolation_points())
        self.n_owned = m.Q.dofmap.index_map.size_local
        self.n_cells = m.Q.dofmap.index_map.size_global
        # the probe: a disc of radius ~ one cell around the point at the distance `probe` from
        # the centre along the diagonal (1, 1)/√2 of the reference blank
        X = ufl.SpatialCoordinate(m.mesh)
        pl = m.cfg["plate"]
        s = m.dcfg["probe"] / math.sqrt(2.0)
        self.probe_point = (m.centre[0] + s, m.centre[1] + s)
        radius = 0.75 * max(pl["length"] / pl["nx"], pl["width"] / pl["ny"])
        r2 = (X[0] - self.probe_point[0]) ** 2 + (X[1] - self.probe_point[1]) ** 2
        disc = ufl.conditional(ufl.le(r2, radius**2), 1.0, 0.0)
        self.disc_area = self._sum(fem.form(disc * m.dx))
        self.disc_gamma = fem.form(disc * m.shear_ufl * m.dx)
        self.disc_radius = radius
        self._set_up_sampling(radius)
        if m.tools_on:
            self.punch_force = m.punch_force_form()
            self.penetration = fem.Function(m.N)
            self.penetration_expr = m.penetration_expr()

    def _sum(self, form: fem.Form) -> float:
        return float(self.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM))

    def _set_up_sampling(self, radius: float) -> None:
        """The samples of γ at the probe, the same for the mechanics and the net: the probe
        point itself (in the cell of lowest global index that holds it), and the disc of
        ``radius`` around it, sampled at the centres of a PROBE_SUBCELLS × PROBE_SUBCELLS grid
        of sub-cells of every cell (each sample weighted with its sub-cell's area)."""
        from dolfinx import geometry

        m = self.model
        mesh = m.mesh
        tdim = mesh.topology.dim
        cmap = mesh.geometry.cmap
        gdim = mesh.geometry.dim
        n_local = mesh.topology.index_map(tdim).size_local
        to_global = mesh.topology.index_map(tdim).local_to_global
        point = np.array([[*self.probe_point, 0.0]])
        tree = geometry.bb_tree(mesh, tdim)
        hits = geometry.compute_colliding_cells(
            mesh, geometry.compute_collisions_points(tree, point), point
        ).links(0)
        hits = np.asarray([c for c in hits if c < n_local], dtype=np.int32)
        big = np.iinfo(np.int64).max
        mine = int(to_global(hits).min()) if hits.size else big
        owner = self.comm.allreduce(mine, op=MPI.MIN)
        ref = np.zeros(tdim)
        self.point_cell = None
        if owner != big and mine == owner:
            cell = int(hits[np.argmin(to_global(hits))])
            nodes = mesh.geometry.x[mesh.geometry.dofmap[cell]][:, :gdim]
            ref = cmap.pull_back(point[:, :gdim], nodes)[0][:tdim]
            self.point_cell = np.array([cell], dtype=np.int32)
        ref = self.comm.allreduce(ref, op=MPI.SUM)  # the owner's reference coordinates
        self.point_expr = fem.Expression(m.shear_ufl, ref.reshape(1, tdim))
        # the disc: sub-cell centres in the reference cell, mapped to the owned cells near it
        n = PROBE_SUBCELLS
        t = (np.arange(n) + 0.5) / n
        sub = np.array([[a, b] for a in t for b in t])
        self.disc_expr = fem.Expression(m.shear_ufl, sub)
        area = fem.assemble_vector(fem.form(ufl.TestFunction(m.Q) * m.dx)).array[:n_local]
        cells, xs, ws = [], [], []
        for cell in range(n_local):
            nodes = mesh.geometry.x[mesh.geometry.dofmap[cell]][:, :gdim]
            if np.min(np.hypot(*(nodes[:, :2] - self.probe_point).T)) > radius + np.ptp(
                nodes[:, 0]
            ) + np.ptp(nodes[:, 1]):
                continue
            x = cmap.push_forward(sub, nodes)[:, :2]
            inside = np.hypot(*(x - self.probe_point).T) <= radius
            if inside.any():
                cells.append(cell)
                xs.append(np.where(inside[:, None], x, np.nan))
                ws.append(np.where(inside, area[cell] / n**2, 0.0))
        self.disc_cells = np.array(cells, dtype=np.int32)
        self.disc_points = np.concatenate(xs) if xs else np.zeros((0, 2))  # NaN: outside
        self.disc_weights = np.concatenate(ws) if ws else np.zeros(0)
        self.disc_samples = self.comm.allreduce(int(np.count_nonzero(self.disc_weights)))

    def probe_values(self) -> tuple[float, float]:
        """γ of the blank (degrees) at the probe point and its average over the disc, both
        from the same field evaluated at the sample points."""
        m = self.model
        point = 0.0
        if self.point_cell is not None:
            point = float(self.point_expr.eval(m.mesh, self.point_cell).ravel()[0])
        point = self.comm.allreduce(point, op=MPI.SUM)
        total = 0.0
        if self.disc_cells.size:
            values = self.disc_expr.eval(m.mesh, self.disc_cells).ravel()
            total = float(np.sum(self.disc_weights * values))
        weight = self.comm.allreduce(float(np.sum(self.disc_weights)), op=MPI.SUM)
        return point, self.comm.allreduce(total, op=MPI.SUM) / weight

    def kinematic_probe_values(self, cfg: Config) -> tuple[float, float]:
        """γ of the pin-jointed net (degrees) draped over the punch at full stroke, at the
        same material points as :meth:`probe_values`: the probe point and the disc average."""
        th = math.radians(cfg["material"]["theta"])
        rot = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])  # Rᵀ
        inside = self.disc_weights > 0
        local = (self.disc_points[inside] - np.array(self.model.centre)) @ rot.T
        q = (np.array(self.probe_point) - np.array(self.model.centre)) @ rot.T
        reach = max(float(np.max(np.abs(q))) + self.disc_radius, 0.0)
        net = _probe_net(cfg, reach)
        point = net.shear_at(*q)
        total = float(np.sum(self.disc_weights[inside] * [net.shear_at(a, b) for a, b in local]))
        weight = self.comm.allreduce(float(np.sum(self.disc_weights)), op=MPI.SUM)
        return point, self.comm.allreduce(total, op=MPI.SUM) / weight

    def measure(self, locking_angle: float) -> dict[str, Any]:
        m = self.model
        self.gamma.interpolate(self.gamma_expr)
        self.gamma.x.scatter_forward()
        owned = np.abs(self.gamma.x.array[: self.n_owned])
        elastic = self._sum(self.elastic)
        stab = self._sum(self.stabilisation) + m.last_viscous
        out: dict[str, Any] = {
            "punch_stroke_mm": float(m.stroke.value),
            "slip_fraction": self._sum(self.sliding) / self.area,
            "dissipation_step": self._sum(self.dissipation),
            "max_shear_angle_deg": self.comm.allreduce(float(owned.max(initial=0.0)), MPI.MAX),
            "locked_cells": int(
                self.comm.allreduce(int(np.count_nonzero(owned > locking_angle)), op=MPI.SUM)
            ),
            "elastic_energy": elastic,
            "stabilisation_energy": stab,
            "stabilisation_energy_fraction": stab / (elastic + stab) if elastic + stab > 0 else 0.0,
            "proximal_force_ratio": m.last_proximal_force / max(m.elastic_force_norm(), 1e-300),
            "wrinkling_area_fraction": self._sum(self.wrinkled) / self.area,
            "shear_angle_at_probe_gauss_disc_deg": self._sum(self.disc_gamma) / self.disc_area,
            "preform_iterations": m.preform_iterations,
            "ptc_iterations": m.ptc_iterations,
            "ptc_rejected": m.ptc_rejected,
        }
        point, disc = self.probe_values()
        out["shear_angle_at_probe_deg"] = point
        out["shear_angle_at_probe_disc_deg"] = disc
        if m.tools_on:
            out["punch_force_N"] = self._sum(self.punch_force)
            self.penetration.interpolate(self.penetration_expr)
            n = m.N.dofmap.index_map.size_local
            local = float(self.penetration.x.array[:n].max(initial=0.0))
            out["max_tool_penetration_mm"] = self.comm.allreduce(local, op=MPI.MAX)
            out["holder_force_N"] = m.holder_force()
        else:
            out["punch_force_N"] = 0.0
            out["max_tool_penetration_mm"] = 0.0
        out["force"] = {"x": out["punch_force_N"]}  # as a forming step's record has it
        return out


def progress(record: dict[str, Any]) -> str:
    """One line per accepted step: stroke, Newton iterations, punch force, shear, slip."""
    return (
        f"step {record['step']:3d}: stroke {record['punch_stroke_mm']:7.3f} mm, newton "
        f"{record['newton_iterations'] + record.get('ptc_iterations', 0):3d} its "
        f"({record['outer_iterations']} outer), punch force "
        f"{record['punch_force_N']:9.4g} N, max gamma {record['max_shear_angle_deg']:6.2f} deg, "
        f"slip {100 * record['slip_fraction']:6.2f} %"
    )


# --- the kinematic reference ---------------------------------------------------------------------


def _probe_net(cfg: Config, reach: float):
    """The pin-jointed net draped over the punch at full stroke from its pole, reaching the
    fibre coordinates |u|, |v| ≤ reach."""
    d = cfg["draping"]
    R, s = d["punch_radius"], d["stroke"]
    spacing = d["fishnet_spacing"]
    return fishnet.drape(
        fishnet.Mould.sphere(R, (0.0, 0.0, s - R)),
        start=(0.0, 0.0, s),
        d=spacing,
        n=int(math.ceil(reach / spacing)) + 2,
        theta_deg=cfg["material"]["theta"],
    )


def kinematic_shear_at_probe(cfg: Config) -> float:
    """γ (degrees) of the pin-jointed net draped over the punch at full stroke, from its pole,
    at the probe's fibre coordinates (the same material point as the mechanical probe)."""
    d = cfg["draping"]
    th = math.radians(cfg["material"]["theta"])
    q = d["probe"] / math.sqrt(2.0) * np.array([1.0, 1.0])
    u = math.cos(th) * q[0] + math.sin(th) * q[1]  # Rᵀ q
    v = -math.sin(th) * q[0] + math.cos(th) * q[1]
    return _probe_net(cfg, max(abs(u), abs(v))).shear_at(u, v)


def kinematic_map_difference(
    model: DrapingModel, *, spacing: float | None = None, radius: float | None = None
) -> dict:
    """The blank's shear map against the pin-jointed net draped over the punch at the model's
    current stroke, on the cells whose centre is in contact with the punch (g < 0 at the cell's
    centre): γ of a cell against the net's γ at the cell's fibre coordinates (Rᵀ X, the same
    material point).  Returns the area-weighted RMS ``l2_deg`` and the largest ``max_deg`` of
    the difference there, ``diagonal_max_deg`` on the cells along the diagonal X = Y,
    ``contact_cells`` and ``net_max_deg`` (the largest |γ| of the net there).  ``radius``: only
    the contact cells whose centre lies within this distance of the axis in the flat blank (a
    region of the material that is the same on every mesh).  Collective."""
    m = model
    comm = m.mesh.comm
    d = m.dcfg
    n_cells = m.mesh.topology.index_map(m.mesh.topology.dim).size_local
    X = m.Q.tabulate_dof_coordinates()[:n_cells, :2] - np.array(m.centre)
    gamma = postprocess.interpolate(m.Q, m.shear_ufl, "gamma").x.array[:n_cells]
    gap = postprocess.interpolate(m.Q, m.tools[0]["g"], "g").x.array[:n_cells]
    area = fem.assemble_vector(fem.form(ufl.TestFunction(m.Q) * m.dx)).array[:n_cells]
    th = math.radians(m.cfg["material"]["theta"])
    u = math.cos(th) * X[:, 0] + math.sin(th) * X[:, 1]
    v = -math.sin(th) * X[:, 0] + math.cos(th) * X[:, 1]
    on = gap < 0.0
    if radius is not None:
        on &= np.hypot(X[:, 0], X[:, 1]) <= radius
    reach = comm.allreduce(float(np.max(np.abs(np.r_[u[on], v[on]]), initial=0.0)), op=MPI.MAX)
    R, s = d["punch_radius"], float(m.stroke.value)
    h = spacing or d["fishnet_spacing"]
    net = fishnet.drape(
        fishnet.Mould.sphere(R, (0.0, 0.0, s - R)),
        start=(0.0, 0.0, s),
        d=h,
        n=int(math.ceil(reach / h)) + 2,
        theta_deg=m.cfg["material"]["theta"],
    )
    kin = np.array([net.shear_at(a, b) for a, b in zip(u[on], v[on], strict=True)])
    diff = gamma[on] - kin
    w = area[on]
    pl = m.cfg["plate"]
    cell = min(pl["length"] / pl["nx"], pl["width"] / pl["ny"])
    diagonal = np.abs(X[on, 0] - X[on, 1]) < 0.25 * cell
    total = comm.allreduce(float(np.sum(w)), op=MPI.SUM)
    sq = comm.allreduce(float(np.sum(w * diff**2)), op=MPI.SUM)

    def largest(values) -> float:
        return comm.allreduce(float(np.max(np.abs(values), initial=0.0)), op=MPI.MAX)

    return {
        "l2_deg": math.sqrt(sq / total) if total > 0 else math.nan,
        "max_deg": largest(diff),
        "diagonal_max_deg": largest(diff[diagonal]),
        "contact_cells": comm.allreduce(int(np.count_nonzero(on)), op=MPI.SUM),
        "net_max_deg": largest(kin),
    }


# --- outputs -------------------------------------------------------------------------------------


def snapshot(model: DrapingModel, probes: Probes) -> dict[str, np.ndarray] | None:
    """The formed blank on rank 0: node positions (3D), cells, and per-cell γ, slip and p."""
    m = model
    comm = m.mesh.comm
    n_cells = m.mesh.topology.index_map(m.mesh.topology.dim).size_local
    n_nodes = m.W.dofmap.index_map.size_local
    mean = postprocess.interpolate(m.W, m.mean, "mean")
    slip = postprocess.interpolate(m.Q, ufl.sqrt(ufl.dot(m.slip, m.slip)), "slip")
    X = m.W.tabulate_dof_coordinates()
    pos = X.copy()
    pos[:, 0] -= m.centre[0]
    pos[:, 1] -= m.centre[1]
    pos[:, 2] = 0.0
    pos += mean.x.array.reshape(-1, 3)
    imap = m.W.dofmap.index_map
    glob = imap.local_to_global(np.arange(len(pos), dtype=np.int32))
    cells = glob[m.W.dofmap.list[:n_cells]]
    if m.mesh.topology.cell_name() == "quadrilateral":
        cells = cells[:, [0, 1, 3, 2]]
    # the tools' contact pressure p_t (summed over the tools) and the punch's, per cell
    tool_p = np.zeros(n_cells)
    punch_p = np.zeros(n_cells)
    for k, tool in enumerate(m.tools):
        p_t = postprocess.interpolate(m.Q, tool["p"], "p_t").x.array[:n_cells]
        tool_p += p_t
        if k == 0:  # the punch
            punch_p = p_t.copy()
    data = (
        glob[:n_nodes],
        pos[:n_nodes],
        cells,
        probes.gamma.x.array[:n_cells].copy(),
        slip.x.array[:n_cells].copy(),
        m.p.x.array[:n_cells].copy(),
        tool_p,
        punch_p > 0.0,
    )
    gathered = comm.gather(data, root=0)
    if comm.rank != 0:
        return None
    ids = np.concatenate([g[0] for g in gathered])
    points = np.zeros((imap.size_global, 3))
    points[ids] = np.concatenate([g[1] for g in gathered])
    return {
        "points": points,
        "cells": np.concatenate([g[2] for g in gathered]),
        "gamma": np.concatenate([g[3] for g in gathered]),
        "slip": np.concatenate([g[4] for g in gathered]),
        "pressure": np.concatenate([g[5] for g in gathered]),
        "tool_pressure": np.concatenate([g[6] for g in gathered]),
        "contact": np.concatenate([g[7] for g in gathered]),
    }


# --- the driver ----------------------------------------------------------------------------------


def blank(cfg: Config, *, comm: MPI.Comm = MPI.COMM_WORLD) -> Plate:
    """The blank of ``cfg``: the plate, with the shared facets of the hinge stabilisation (it
    integrates over interior facets, also those between ranks)."""
    return meshing.from_config(cfg["plate"], comm=comm, shared_facet=True)


def build_model(cfg: Config, *, comm: MPI.Comm = MPI.COMM_WORLD, plate: Plate | None = None):
    """Mesh the blank of ``cfg`` (or take ``plate``) and set up its draping model."""
    forming.check_supported(cfg)
    return DrapingModel(blank(cfg, comm=comm) if plate is None else plate, cfg)


class Steps:
    """What a draping run measures, writes and reports at each load step, for
    :func:`solver.simulation.solve_steps` (its :class:`~solver.simulation.Steps` contract).
    ``kinematics``: compare with the pin-jointed net draped over the punch (the summary's
    ``kinematic_shear_angle_at_probe_deg``; NaN without)."""

    series_file = results.STEP_SERIES_FILES["draping"]
    restartable = False  # the tools' motion in the step is not part of the restart state

    def __init__(self, model: DrapingModel, *, kinematics: bool = True) -> None:
        self.model = model
        self.cfg = model.cfg
        self.kinematics = kinematics
        self.shots: list = []
        self.probes = Probes(model)
        self.n_cells = self.probes.n_cells
        self.d_final = forming.loaded_displacement(model.cfg)
        m = model
        pts = m.W.element.interpolation_points()
        self._vectors = [
            (fem.Function(m.W, name=name), fem.Expression(expr, pts))
            for name, expr in (
                ("mean_u", m.mean),
                ("u1", m.u1),
                ("u2", m.u2),
                ("slip", m.slip),
                ("slip_increment", m.slip_increment),
            )
        ]
        self._p = fem.Function(m.P, name="p")

    def header(self, *, dofs: int, ranks: int) -> str:
        cfg, d = self.cfg, self.cfg["draping"]
        return (
            f"warpweft: draping case {cfg.name}, {dofs} unknowns on {ranks} rank(s), "
            f"{cfg['forming']['steps']} load steps to a stroke of {d['stroke']:g} mm, "
            f"theta = {cfg['material']['theta']:g} deg, punch radius {d['punch_radius']:g} mm, "
            f"holder {d['holder']}"
        )

    def displacement(self, t: float) -> float:
        return t * self.d_final

    def measure(self, t: float) -> dict[str, Any]:
        return self.probes.measure(self.cfg["forming"]["locking_angle"])

    def progress(self, record: dict[str, Any]) -> str:
        return progress(record)

    def series_time(self, record: dict[str, Any]) -> float:
        return record["punch_stroke_mm"]

    def series_fields(self) -> list[fem.Function]:
        """The mean displacement, u1, u2, the slip, the step's slip change, p and γ."""
        for f, e in self._vectors:
            f.interpolate(e)
        self._p.x.array[:] = self.model.p.x.array
        return [*(f for f, _ in self._vectors), self._p, self.probes.gamma]

    def accepted(self, record: dict[str, Any], *, snapshots: bool) -> None:
        pass

    def restore(self, shots: list, t: float) -> None:
        raise NotImplementedError("a draping run cannot be restarted")

    def summary(self, result) -> dict[str, Any]:
        steps = result.steps
        last = steps[-1]
        cfg = self.cfg
        kin = kin_disc = math.nan
        if self.kinematics and self.model.tools_on:
            kin, kin_disc = self.probes.kinematic_probe_values(cfg)
        self.draping = {
            "punch_stroke_mm": [s["punch_stroke_mm"] for s in steps],
            "punch_force_N": [s["punch_force_N"] for s in steps],
            "max_shear_angle_deg": last["max_shear_angle_deg"],
            # the probe: γ at the probe point, of the blank and of the net (like with like),
            # and both averaged over the same disc with the same samples
            "shear_angle_at_probe_deg": last["shear_angle_at_probe_deg"],
            "kinematic_shear_angle_at_probe_deg": kin,
            "shear_angle_at_probe_disc_deg": last["shear_angle_at_probe_disc_deg"],
            "kinematic_shear_angle_at_probe_disc_deg": kin_disc,
            "shear_angle_at_probe_gauss_disc_deg": last["shear_angle_at_probe_gauss_disc_deg"],
            "probe_disc_radius_mm": self.probes.disc_radius,
            "probe_disc_samples": self.probes.disc_samples,
            "max_tool_penetration_mm": max(s["max_tool_penetration_mm"] for s in steps),
            "wrinkling_area_fraction": last["wrinkling_area_fraction"],
            "slip_area_fraction": last["slip_fraction"],
            "stabilisation_energy_fraction": max(s["stabilisation_energy_fraction"] for s in steps),
            "stabilisation_energy_fraction_per_step": [
                s["stabilisation_energy_fraction"] for s in steps
            ],
        }
        if self.kinematics and self.model.tools_on:  # the whole map on the punch, at full stroke
            self.draping["kinematic_map_difference"] = kinematic_map_difference(self.model)
        ptc = self.model.ptc
        # the linear solves of the whole system: SNES's Newton steps, and Ψtc's (every attempt)
        linear_solves = sum(result.newton_iterations) + (ptc.linear_solves if ptc else 0)
        return {
            "outer_iterations": sum(s["outer_iterations"] for s in steps),
            "newton_iterations": linear_solves,
            "step_cuts": result.cuts,
            "steps": steps,
            "draping": self.draping,
            "probe_point_mm": list(self.probes.probe_point),
        }

    def report(self, summary: dict[str, Any]) -> str | None:
        d = summary["draping"]
        return (
            f"shear angle at the probe {d['shear_angle_at_probe_deg']:.2f} deg (pin-jointed net "
            f"{d['kinematic_shear_angle_at_probe_deg']:.2f} deg), over the "
            f"{d['probe_disc_radius_mm']:.3g} mm disc {d['shear_angle_at_probe_disc_deg']:.2f} "
            f"deg (net {d['kinematic_shear_angle_at_probe_disc_deg']:.2f} deg); max "
            f"{d['max_shear_angle_deg']:.2f} deg; wrinkling "
            f"{100 * d['wrinkling_area_fraction']:.2f} %; stabilisation "
            f"{100 * d['stabilisation_energy_fraction']:.3f} % of the energy"
            + (
                f"; on the punch ({k['contact_cells']} cells) the shear map differs from the "
                f"net's by {k['l2_deg']:.3f} deg RMS, {k['max_deg']:.3f} deg at most"
                if (k := d.get("kinematic_map_difference"))
                else ""
            )
        )

    def figures(self, result, folder) -> None:
        """punch_force.png and the formed blank (formed_*.png) into ``folder``.  Collective."""
        cfg, d = self.cfg, self.cfg["draping"]
        shot = snapshot(self.model, self.probes)
        title = f"{cfg.name}: θ = {cfg['material']['theta']:g}°, stroke {d['stroke']:g} mm"
        tools = None
        if self.model.tools_on:
            pl = cfg["plate"]
            tools = figures.hemisphere_tools(
                punch_radius=d["punch_radius"],
                stroke=d["stroke"],
                die_opening_radius=d["die_opening_radius"],
                die_entry_radius=d["die_entry_radius"],
                extent=0.5 * max(pl["length"], pl["width"]),
                holder_gap=float(self.model.holder_gap.value),
            )
        figures.on_rank0(
            self.model.mesh.comm,
            figures.draping_figures,
            result.steps,
            shot,
            folder,
            title=title,
            shear_range=d.get("shear_range"),  # --shear-range (degrees), once it exists
            tools=tools,
        )
