"""The two-layer model against theory and against independent solves.

Every test here runs serially and under ``mpirun -n 2``: global numbers are assembled integrals
or allreduced maxima, never rank-local values.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import ufl
from dolfinx import default_scalar_type, fem
from dolfinx import mesh as dmesh
from dolfinx.fem.petsc import LinearProblem
from mpi4py import MPI
from petsc4py import PETSc

from solver import config, coupling, friction, kinematics, materials, meshing
from solver.model import TwoLayerModel, refusal
from solver.nonlinear import NewtonSolver, outer_loop

COMM = MPI.COMM_WORLD
SMALL = {"plate.nx": 12, "plate.ny": 6}
LU = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}


# --- helpers ------------------------------------------------------------------------------------


def case(name: str = "paper", **overrides: Any) -> config.Config:
    """A shipped case on the small mesh, with ``{"section.key": value}`` overrides."""
    return config.load(name).with_overrides({**SMALL, **overrides})


def plate_of(cfg: config.Config) -> meshing.Plate:
    p = cfg["plate"]
    return meshing.build(
        length=p["length"], width=p["width"], nx=p["nx"], ny=p["ny"], cell=p["cell"], comm=COMM
    )


def solve(model: TwoLayerModel, bcs: list[fem.DirichletBC] | None = None) -> None:
    """The production path: SNES Newton inside the outer pressure loop of §5.2."""
    if bcs is not None:
        model.bcs = bcs
    newton = NewtonSolver(
        model.residual,
        model.jacobian,
        model.u,
        model.bcs,
        atol_factor=model.cfg["solver"]["atol_factor"],
    )
    try:
        result = outer_loop(
            model, newton, tol=model.cfg["solver"]["outer_tol"], max_outer=30, log=lambda _: None
        )
    finally:
        newton.destroy()
    assert result.converged


def integral(expr: ufl.core.expr.Expr, dx: ufl.Measure) -> float:
    return COMM.allreduce(fem.assemble_scalar(fem.form(expr * dx)), op=MPI.SUM)


def assembled(form: ufl.Form) -> float:
    return COMM.allreduce(fem.assemble_scalar(fem.form(form)), op=MPI.SUM)


def l2(expr: ufl.core.expr.Expr, dx: ufl.Measure) -> float:
    return math.sqrt(integral(ufl.dot(expr, expr), dx))


def owned_nodal(f: fem.Function) -> np.ndarray:
    """The owned nodal vectors (n × 2) of a vector P1/Q1 function."""
    n = f.function_space.dofmap.index_map.size_local
    return f.x.array.reshape(-1, 2)[:n]


def global_max(a: np.ndarray) -> float:
    return COMM.allreduce(float(np.abs(a).max(initial=0.0)), op=MPI.MAX)


def rotation_matrix(radians: float) -> np.ndarray:
    c, s = math.cos(radians), math.sin(radians)
    return np.array([[c, -s], [s, c]])


def plate_stiffness(layer: materials.Layer, radians: float) -> np.ndarray:
    """The layer's stiffness in the plate's axes, C_θ = Tᵀ C T, built from direction cosines.

    T maps plate-axis Voigt strains to the fibre frame of §5.3, whose axes are
    a = (cos θ, sin θ) and b = (−sin θ, cos θ): ε'11 = a·εa, ε'22 = b·εb, γ'12 = 2 a·εb.
    This is the textbook transformation, written independently of solver.materials' UFL.
    """
    c, s = math.cos(radians), math.sin(radians)
    T = np.array(
        [
            [c * c, s * s, c * s],
            [s * s, c * c, -c * s],
            [-2 * c * s, 2 * c * s, c * c - s * s],
        ]
    )
    return T.T @ materials.stiffness(layer) @ T


def voigt(eps: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    return ufl.as_vector([eps[0, 0], eps[1, 1], 2 * eps[0, 1]])


def linear_elastic_solve(
    plate: meshing.Plate, C: np.ndarray, thickness: float, dirichlet: list[dict]
) -> fem.Function:
    """An independent plane-stress solve: ∫ e ε(v)ᵀ C ε(u) dx = 0 with Dirichlet data.

    One vector P1/Q1 field and a Voigt matrix C in the plate's axes, by LinearProblem.  The
    quadrature degree 2 integrates the bilinear form exactly on the plate's affine cells.
    """
    mesh = plate.mesh
    W = fem.functionspace(mesh, ("Lagrange", 1, (2,)))
    u, v = ufl.TrialFunction(W), ufl.TestFunction(W)
    Cc = fem.Constant(mesh, np.asarray(C, dtype=default_scalar_type))
    dx = ufl.Measure("dx", domain=mesh, metadata={"quadrature_degree": 2})
    eps = lambda w: ufl.sym(ufl.grad(w))  # noqa: E731
    a = thickness * ufl.dot(voigt(eps(v)), Cc * voigt(eps(u))) * dx
    zero = fem.Constant(mesh, np.zeros(2, dtype=default_scalar_type))
    L = ufl.dot(zero, v) * dx
    fdim = mesh.topology.dim - 1
    bcs = []
    for item in dirichlet:
        dofs = fem.locate_dofs_topological(W, fdim, plate.facets(item["boundary"]))
        bcs.append(fem.dirichletbc(np.asarray(item["value"], dtype=default_scalar_type), dofs, W))
    problem = LinearProblem(a, L, bcs=bcs, petsc_options=LU)
    return problem.solve()


def affine_bcs(model: TwoLayerModel, G: np.ndarray, c: np.ndarray) -> list[fem.DirichletBC]:
    """u¹ = u² = G x + c on the whole boundary."""
    mesh = model.mesh
    fdim = mesh.topology.dim - 1
    mesh.topology.create_connectivity(fdim, mesh.topology.dim)
    facets = dmesh.exterior_facet_indices(mesh.topology)
    bcs = []
    for layer in (1, 2):
        for comp in (0, 1):
            sub = model.component_space(layer, comp)
            collapsed, _ = sub.collapse()
            g = fem.Function(collapsed)
            g.interpolate(lambda x, comp=comp: (G @ x[:2] + c[:, None])[comp])
            dofs = fem.locate_dofs_topological((sub, collapsed), fdim, facets)
            bcs.append(fem.dirichletbc(g, dofs, sub))
    return bcs


def energy_norm(
    w: ufl.core.expr.Expr, C: np.ndarray, thickness: float, model: TwoLayerModel
) -> float:
    """‖w‖_E = (∫ e ε(w)ᵀ C ε(w) dx)^½ with a plate-axes Voigt matrix C."""
    Cc = fem.Constant(model.mesh, np.asarray(C, dtype=default_scalar_type))
    eps = voigt(ufl.sym(ufl.grad(w)))
    return math.sqrt(integral(thickness * ufl.dot(eps, Cc * eps), model.dx))


# --- 3. rotation invariance ---------------------------------------------------------------------

G_GENERAL = np.array([[2.0e-3, 1.5e-3], [-0.5e-3, -1.0e-3]])  # stretch, shear and a rotation


@pytest.mark.parametrize("theta", [0.0, 30.0])
@pytest.mark.parametrize("alpha", [25.0, 45.0, 90.0, 160.0])
def test_energy_of_uniform_strain_is_rotation_invariant(theta: float, alpha: float) -> None:
    """Π(θ, u = Gx) = Π(θ + α, u = QGQᵀx): material and load rotated together (μ = 0).

    With the affine field on the whole boundary the solution is the affine field (patch test),
    so this compares energy densities W_θ(ε) and W_{θ+α}(QεQᵀ); both also equal the density
    ½ e εᵀ C_θ ε of the independent plate-axes stiffness.
    """
    Q = rotation_matrix(math.radians(alpha))
    square = {
        "plate.length": 200.0,
        "plate.width": 200.0,
        "plate.nx": 5,
        "plate.ny": 5,
        "contact.mu": 0.0,
        "loading.dirichlet": [],
    }
    plate = plate_of(case("paper", **square))
    energies = []
    for angle, G in ((theta, G_GENERAL), (theta + alpha, Q @ G_GENERAL @ Q.T)):
        cfg = case("paper", **square, **{"material.theta": angle})
        model = TwoLayerModel(plate, cfg)
        solve(model, affine_bcs(model, G, np.zeros(2)))
        energies.append(assembled(model.elastic))
    e = cfg["material"]["thickness"]
    eps = 0.5 * (G_GENERAL + G_GENERAL.T)
    ev = np.array([eps[0, 0], eps[1, 1], 2 * eps[0, 1]])
    t = math.radians(theta)
    density = sum(0.5 * e * ev @ plate_stiffness(layer, t) @ ev for layer in model.layers)
    assert energies[1] == pytest.approx(energies[0], rel=1e-12)
    assert energies[0] == pytest.approx(200.0 * 200.0 * density, rel=1e-12)


def _rotated_case(name: str, theta: float, alpha: float, **overrides: Any) -> config.Config:
    """The case at θ + α, its load Q(α)·(5, 0) on Γ₁, for a plate whose geometry is rotated by α."""
    Q = rotation_matrix(math.radians(alpha))
    base = case(name, **overrides)
    dirichlet = [
        {**item, "value": list(Q @ np.asarray(item["value"], dtype=float))}
        for item in base["loading"]["dirichlet"]
    ]
    return base.with_overrides({"material.theta": theta + alpha, "loading.dirichlet": dirichlet})


@pytest.mark.parametrize(
    ("name", "theta", "alpha", "overrides"),
    [
        ("paper", 0.0, 90.0, {"contact.mu": 0.0}),
        ("paper", 30.0, 37.0, {"contact.mu": 0.0}),
        ("paper", 30.0, -120.0, {"contact.mu": 0.0, "plate.cell": "triangle"}),
        # sliding on about a quarter of the plate at this mesh:
        ("paper-slip", 30.0, 37.0, {"plate.nx": 17, "plate.ny": 10}),
    ],
)
def test_rotating_plate_material_and_load_together(
    name: str, theta: float, alpha: float, overrides: dict
) -> None:
    """Rotating the whole plate (geometry, fibre angle and load) by α rotates the solution:
    u_α(Qx) = Q u(x), with the same energy.  The rotated mesh is the same mesh, so the
    comparison is node by node."""
    cfg = case(name, **{"material.theta": theta, **overrides})
    plate = plate_of(cfg)
    model = TwoLayerModel(plate, cfg)
    solve(model)
    before = [owned_nodal(model.layer_displacement(a, f"u{a}")).copy() for a in (1, 2)]
    energy = assembled(model.elastic)
    friction = assembled(model.friction)

    Q = rotation_matrix(math.radians(alpha))
    x = plate.mesh.geometry.x
    x[:, :2] = x[:, :2] @ Q.T
    rotated = TwoLayerModel(plate, _rotated_case(name, theta, alpha, **overrides))
    solve(rotated)
    after = [owned_nodal(rotated.layer_displacement(a, f"u{a}")) for a in (1, 2)]
    scale = global_max(before[0])
    for b, a in zip(before, after, strict=True):
        assert global_max(a - b @ Q.T) <= 1e-10 * scale
    assert assembled(rotated.elastic) == pytest.approx(energy, rel=1e-10)
    assert assembled(rotated.friction) == pytest.approx(friction, rel=1e-8, abs=1e-12 * energy)


# --- 4. patch test ------------------------------------------------------------------------------


@pytest.mark.parametrize("cell", ["quadrilateral", "triangle"])
@pytest.mark.parametrize("theta", [0.0, 30.0])
def test_patch_test_with_friction(cell: str, theta: float) -> None:
    """u¹ = u² = Gx + c on the whole boundary, friction on (no slip): both layers reproduce the
    affine field at every node, and the pressure is eq. (13) of the uniform strain."""
    G = np.array([[4.0e-3, 2.0e-3], [-1.0e-3, 3.0e-3]])
    c = np.array([0.3, -0.2])
    cfg = case("paper", **{"plate.cell": cell, "material.theta": theta, "loading.dirichlet": []})
    assert cfg["contact"]["mu"] > 0
    model = TwoLayerModel(plate_of(cfg), cfg)
    solve(model, affine_bcs(model, G, c))
    for layer in (1, 2):
        exact = fem.Function(model.W)
        exact.interpolate(lambda x: G @ x[:2] + c[:, None])
        got = owned_nodal(model.layer_displacement(layer, "u"))
        assert global_max(got - owned_nodal(exact)) <= 1e-10 * global_max(owned_nodal(exact))
    # p = η/2 (2 + a·εa + b·εb), a = R e1 (weft), b = R e2 (warp), for ε = sym G.
    t = math.radians(theta)
    a, b = np.array([math.cos(t), math.sin(t)]), np.array([-math.sin(t), math.cos(t)])
    eps = 0.5 * (G + G.T)
    p_exact = 0.5 * cfg["contact"]["eta"] * (2.0 + a @ eps @ a + b @ eps @ b)
    p = model.p.x.array[: model.Q.dofmap.index_map.size_local]
    assert global_max(p - p_exact) <= 1e-12 * p_exact


# --- 5. limits: no friction, and full adhesion --------------------------------------------------


@pytest.mark.parametrize(
    ("cell", "theta"), [("quadrilateral", 0.0), ("quadrilateral", 30.0), ("triangle", 45.0)]
)
def test_without_friction_each_layer_is_plain_linear_elasticity(cell: str, theta: float) -> None:
    cfg = case("paper", **{"contact.mu": 0.0, "material.theta": theta, "plate.cell": cell})
    plate = plate_of(cfg)
    model = TwoLayerModel(plate, cfg)
    solve(model)
    e = cfg["material"]["thickness"]
    layers = (model.u1, model.u2)
    for layer, u in zip(model.layers, layers, strict=True):
        C = plate_stiffness(layer, math.radians(theta))
        reference = linear_elastic_solve(plate, C, e, cfg["loading"]["dirichlet"])
        assert l2(u - reference, model.dx) <= 1e-8 * l2(reference, model.dx)
    # ... and the two layers, of different stiffness, do differ: the test can tell them apart.
    assert l2(model.slip, model.dx) > 1e-3 * l2(model.u1, model.dx)


@pytest.mark.parametrize(
    ("cell", "mu"), [("quadrilateral", 1.0), ("quadrilateral", 3.0), ("triangle", 1.0)]
)
def test_full_adhesion_is_the_bonded_laminate(cell: str, mu: float) -> None:
    """With the printed η and a large μ the layers stick everywhere; they then follow the bonded
    laminate (one sheet of stiffness C¹ + C²) up to the stick slip of the regularisation.

    How tight: in stick ρ_ε is quadratic, the friction traction is (μp/ε) ū, and it carries the
    interlayer shear τ that the bonded laminate needs, so ū = −ε τ / (μ p) to first order.  Each
    layer's distance from the bonded solution is bounded by that slip in the laminate's energy
    norm (the two layer equations sum to the laminate's: K¹δ¹ + K²δ² = 0, δ¹ − δ² = ū, so
    ‖δ^α‖_K ≤ ‖ū‖_K).  The tolerance is that predicted slip, computed below from the bonded
    solve alone, not a tuned number.
    """
    theta = 30.0
    cfg = case("paper", **{"contact.mu": mu, "material.theta": theta, "plate.cell": cell})
    plate = plate_of(cfg)
    model = TwoLayerModel(plate, cfg)
    solve(model)
    e, eps = cfg["material"]["thickness"], cfg["contact"]["eps"]
    C1, C2 = (plate_stiffness(layer, math.radians(theta)) for layer in model.layers)
    bonded = linear_elastic_solve(plate, C1 + C2, e, cfg["loading"]["dirichlet"])

    # Everything sticks: |ū| < ε at every quadrature point of the friction integral.
    slip = model.slip
    sliding = ufl.conditional(ufl.ge(ufl.dot(slip, slip), model.params.eps**2), 1.0, 0.0)
    assert integral(sliding, model.dx) == 0.0

    # The first-order stick slip: ∫ (μp/ε) ū·v = −∫ e ε(v)ᵀ C¹ ε(u_b), ū = 0 on Γ₀ and Γ₁.
    W = bonded.function_space
    w, v = ufl.TrialFunction(W), ufl.TestFunction(W)
    eps_ = lambda f: voigt(ufl.sym(ufl.grad(f)))  # noqa: E731
    C1c = fem.Constant(model.mesh, np.asarray(C1, dtype=default_scalar_type))
    a = (mu / eps) * model.p * ufl.dot(w, v) * model.dx
    L = -e * ufl.dot(eps_(v), C1c * eps_(bonded)) * model.dx
    fdim = model.mesh.topology.dim - 1
    zero = np.zeros(2, dtype=default_scalar_type)
    bcs = [
        fem.dirichletbc(zero, fem.locate_dofs_topological(W, fdim, plate.facets(name)), W)
        for name in ("clamped", "loaded")
    ]
    predicted = LinearProblem(a, L, bcs=bcs, petsc_options=LU).solve()
    # ū is a difference of displacements of 5 mm at the 1e-9 mm level: its round-off is about
    # 1e-6 relative; the pressure of the last solve differs from the final p by < outer_tol.
    assert l2(slip - predicted, model.dx) <= 1e-4 * l2(predicted, model.dx)

    K = C1 + C2
    bound = energy_norm(slip, K, e, model)
    for u in (model.u1, model.u2):
        assert energy_norm(u - bonded, K, e, model) <= bound * (1.0 + 1e-6)
    # 'Tight' is then ε τ/(μ p) against the displacement: ε/|u| ~ 1e-6 times τ/(μ p) ~ 1e-3,
    # here about 4e-9 (μ = 1) in the energy norm, and it falls like 1/μ.
    relative = energy_norm(predicted, K, e, model) / energy_norm(bonded, K, e, model)
    assert relative < 1e-8


@pytest.mark.parametrize("mu", [100.0, 1e4])
def test_very_large_friction_converges_to_the_bonded_laminate(mu: float) -> None:
    """Newton converges for μ up to 1e4 (the tolerance stays above the residual's round-off,
    which grows like μp/ε), and both layers are then the bonded laminate."""
    theta = 30.0
    cfg = case("paper", **{"contact.mu": mu, "material.theta": theta})
    plate = plate_of(cfg)
    model = TwoLayerModel(plate, cfg)
    solve(model)
    C1, C2 = (plate_stiffness(layer, math.radians(theta)) for layer in model.layers)
    e = cfg["material"]["thickness"]
    bonded = linear_elastic_solve(plate, C1 + C2, e, cfg["loading"]["dirichlet"])
    K = C1 + C2
    size = energy_norm(bonded, K, e, model)
    for u in (model.u1, model.u2):
        assert energy_norm(u - bonded, K, e, model) < 1e-6 * size


# --- 6. equilibrium -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("paper", {}),
        ("paper", {"material.theta": 30.0, "plate.cell": "triangle"}),
        ("paper-slip", {"material.theta": 30.0, "plate.nx": 17, "plate.ny": 10}),
        ("paper-slip", {"material.theta": 45.0, "plate.nx": 17, "plate.ny": 10}),
    ],
)
def test_reactions_balance(name: str, overrides: dict) -> None:
    """reaction_left = −reaction_right, x and y.

    The friction forces are equal and opposite on the two layers and cancel in the sum over
    both, so R_left + R_right is minus the sum of the residual over the free degrees of
    freedom: |R_left + R_right| ≤ √n |F| with n unknowns and |F| the last Newton residual.
    """
    from solver import simulation

    sim = simulation.run(case(name, **overrides), comm=COMM, quiet=True)
    s = sim.summary
    assert s["converged"]
    if name == "paper-slip":
        assert s["slip_area_fraction"] > 0.05  # a case with sliding, not only sticking
    residual = sim.result.history[-1]["residual"]
    scale = math.hypot(s["reaction_right"]["x"], s["reaction_right"]["y"])
    assert s["reaction_right"]["x"] > 0  # holding Γ₁ at +5 mm takes a force along +x
    for comp in "xy":
        left, right = s["reaction_left"][comp], s["reaction_right"][comp]
        assert abs(left + right) <= math.sqrt(s["dofs"]) * residual + 1e-12 * scale


# --- the composition: every combination is built or refused in one line -------------------------

KINEMATICS = {
    "small": kinematics.SmallStrain,
    "finite": kinematics.FiniteStrain,
    "membrane": kinematics.Membrane,
}
LAWS = {
    "regularised": friction.RegularisedFriction,
    "incremental": friction.IncrementalFriction,
    "exact": friction.ExactFriction,
}
RULES = {"gauss": friction.GaussQuadrature, "vertex": friction.VertexQuadrature}
COUPLINGS = {"outer": coupling.OuterLoop, "coupled": coupling.CoupledPressure}


def _smooth(a: float, b: float, n: int):
    """A smooth field of x with n components (the same on every rank, whatever the partition)."""
    return lambda x: np.vstack(
        [a * np.sin(x[0] / 97.0 + b), a * np.cos(x[1] / 53.0 - b), a * np.sin(x[1] / 61.0)][:n]
    )


def _directional_derivative_error(model: TwoLayerModel) -> float:
    """|J δ − (F(u + hδ) − F(u − hδ))/2h| / |J δ| at a smooth u, δ: the Jacobian is the
    derivative of the residual."""
    from dolfinx.fem import petsc as fem_petsc

    u0, du = fem.Function(model.V), fem.Function(model.V)
    if model.blocked:  # (u¹ₓ, u¹ᵧ, u²ₓ, u²ᵧ) per node: u¹ and u² as in the mixed space below
        u0.interpolate(lambda x: np.vstack([_smooth(0.3, 0.0, 2)(x), _smooth(0.6, 0.1, 2)(x)]))
        du.interpolate(lambda x: np.vstack([_smooth(1.0, 0.7, 2)(x), _smooth(1.0, 1.7, 2)(x)]))
    for i in range(0 if model.blocked else model.V.num_sub_spaces):
        n = model.V.sub(i).num_sub_spaces
        if n > 0:  # u¹, u², λ
            u0.sub(i).interpolate(_smooth(0.3 * (i + 1), 0.1 * i, n))
            du.sub(i).interpolate(_smooth(1.0, 0.7 + i, n))
        else:  # the pressure p: a value near η
            u0.sub(i).interpolate(lambda x: 1.0 + 0.0 * x[0])
            du.sub(i).interpolate(lambda x: np.sin(x[0] / 31.0))
    h = 1e-6

    def residual_at(s: float):
        model.u.x.array[:] = u0.x.array + s * du.x.array
        model.u.x.scatter_forward()
        b = fem_petsc.assemble_vector(model.residual)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return b

    plus, minus = residual_at(h), residual_at(-h)
    residual_at(0.0)
    A = fem_petsc.assemble_matrix(model.jacobian)
    A.assemble()
    jd = A.createVecLeft()
    A.mult(du.x.petsc_vec, jd)
    fd = plus.copy()
    fd.axpy(-1.0, minus)
    fd.scale(1.0 / (2 * h))
    fd.axpy(-1.0, jd)
    return fd.norm() / jd.norm()


@pytest.mark.parametrize("kin", KINEMATICS)
@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("pressure", COUPLINGS)
def test_every_combination_is_built_or_refused_in_one_line(kin, law, rule, pressure) -> None:
    parts = {
        "kinematics": KINEMATICS[kin](),
        "friction_law": LAWS[law](RULES[rule]()),
        "coupling": COUPLINGS[pressure](),
    }
    reason = refusal(*parts.values())
    cfg = case("paper-slip", **{"plate.nx": 4, "plate.ny": 2})
    plate = plate_of(cfg)
    if reason is not None:
        assert "\n" not in reason and reason.startswith("contact.")
        with pytest.raises(config.InputError, match=reason.split(":")[0]):
            TwoLayerModel(plate, cfg, **parts)
        return
    model = TwoLayerModel(plate, cfg, **parts)
    extras = (law == "exact") + (pressure == "coupled")
    assert model.blocked == (model.potential and model.kinematics.components == 2)
    assert model.V.num_sub_spaces == (4 if model.blocked else 2 + extras)
    assert model.potential == (law != "exact" and pressure == "outer")
    assert model.P.element.basix_element.degree == (1 if rule == "vertex" else 0)
    assert _directional_derivative_error(model) < 1e-6


def test_exact_friction_with_coupled_pressure_is_refused_by_the_model() -> None:
    """The model refuses what the configuration would, when its parts are given directly."""
    cfg = case("paper", **{"plate.nx": 2, "plate.ny": 1})
    with pytest.raises(config.InputError, match="contact.pressure = 'coupled'"):
        TwoLayerModel(
            plate_of(cfg),
            cfg,
            friction_law=friction.ExactFriction(friction.VertexQuadrature()),
            coupling=coupling.CoupledPressure(),
        )


def test_forming_model_compiles_its_forms_once(monkeypatch) -> None:
    """The finite-strain model builds its residual, Jacobian and pressure once (composed)."""
    from solver import forming

    counts = {"form": 0, "expression": 0}
    form, expression = fem.form, fem.Expression

    def counted_form(*args, **kwargs):
        counts["form"] += 1
        return form(*args, **kwargs)

    def counted_expression(*args, **kwargs):
        counts["expression"] += 1
        return expression(*args, **kwargs)

    monkeypatch.setattr(fem, "form", counted_form)
    monkeypatch.setattr(fem, "Expression", counted_expression)
    cfg = config.load("bias-extension").with_overrides({"plate.nx": 4, "plate.ny": 2})
    model = forming.FormingModel(plate_of(cfg), cfg)
    assert counts == {"form": 2, "expression": 2}  # F, J; p(u) and the slip return
    assert isinstance(model.kinematics, kinematics.FiniteStrain)
    assert model.friction_law.name == "incremental"
