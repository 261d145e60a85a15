"""Post-processing (solver/postprocess.py), in process, serially and under ``mpirun -n 2``.

The a-posteriori check of Coulomb's law (eqs. 7–8) on the solutions of the shipped cases: σ_T is
the friction force per unit area on layer 1; at every quadrature point of the friction integral
|σ_T| ≤ μ p(u), and where the layers slide the slip opposes it (ū = −γ σ_T, γ > 0).  The fields'
stick/slip indicator is the model's."""

from __future__ import annotations

import numpy as np
import pytest
import ufl
from mpi4py import MPI

from solver import config, postprocess, simulation

SMALL = {"plate.nx": 12, "plate.ny": 6, "material.theta": 30.0}
# paper-slip with a tenth of its pressure: most of the small plate slides, some of it sticks
SLIDING = {**SMALL, "contact.eta": 0.187}
ONES = ufl.as_vector([1.0, 1.0])  # a scalar times ONES interpolates into the vector space W


def _solve(case: str, overrides: dict) -> simulation.Simulation:
    return simulation.run(config.load(case).with_overrides(overrides), quiet=True)


@pytest.mark.parametrize(
    ("case", "overrides"),
    [
        ("paper", SMALL),
        ("paper-slip", SMALL),
        ("paper-slip", SLIDING),
        ("paper-slip", {**SLIDING, "contact.friction": "exact"}),
        ("paper-slip", {**SLIDING, "contact.friction_quadrature": "vertex"}),
    ],
    ids=["paper", "paper-slip", "sliding", "sliding-exact", "sliding-vertex"],
)
def test_coulomb_law_holds(case: str, overrides: dict) -> None:
    sim = _solve(case, overrides)
    c = sim.summary["coulomb"]
    tol = sim.cfg["solver"]["outer_tol"]  # σ_T used the pressure of the last solve, not p(u)
    assert 0.0 <= c["max_traction_ratio"] <= 1.0 + tol
    assert c["stick_fraction"] + c["slip_fraction"] == pytest.approx(1.0, abs=1e-12)
    assert 0.0 <= c["slip_fraction"] <= 1.0
    assert c["slip_misalignment"] <= 1e-8
    if "contact.eta" in overrides:  # the sliding variant: both zones present
        assert 0.0 < c["slip_fraction"] < 1.0
        # where it slides, the traction is saturated: |σ_T| = μ p up to the pressure update
        assert c["max_traction_ratio"] == pytest.approx(1.0, abs=tol)
    if sim.model.exact:
        # stick rows of the semismooth Newton read r ū_i w_i = residual: ū = 0 to solver tol
        model = sim.model
        n = model.P.dofmap.index_map.size_local
        w_min = MPI.COMM_WORLD.allreduce(model.pressure_projection.mass.array[:n].min(), op=MPI.MIN)
        bound = sim.summary["history"][-1]["residual"] / (model.augmentation.value * w_min)
        assert c["max_stick_slip"] <= bound
    else:
        assert c["max_stick_slip"] < sim.cfg["contact"]["eps"]


def test_traction_is_written_and_opposes_the_slip() -> None:
    sim = _solve("paper-slip", SLIDING)
    by_name = {f.name: f for f in postprocess.fields(sim.model)}
    sigma = by_name["sigma_T"].x.array.reshape(-1, 2)
    slip = by_name["slip"].x.array.reshape(-1, 2)
    power = -np.einsum("ij,ij->i", sigma, slip)  # −σ_T·ū: the friction dissipates
    assert power.min(initial=0.0) >= -1e-12 * np.abs(power).max(initial=1.0)
    assert MPI.COMM_WORLD.allreduce(float(power.max(initial=0.0)), op=MPI.MAX) > 0.0


@pytest.mark.parametrize("friction", ["regularised", "exact"])
def test_sliding_field_is_the_model_s_test(friction: str) -> None:
    """The 'sliding' field holds model.sliding() at the nodes: for the regularised friction
    |ū| ≥ ε there, and some nodes slide and some stick on the sliding variant."""
    sim = _solve("paper-slip", {**SLIDING, "contact.friction": friction})
    model = sim.model
    by_name = {f.name: f for f in postprocess.fields(model)}
    n = model.N.dofmap.index_map.size_local
    field = by_name["sliding"].x.array[:n]
    expected = postprocess.interpolate(model.N, model.sliding(), "expected").x.array[:n]
    assert np.array_equal(field, expected)
    if friction == "regularised":
        slip = by_name["slip"].x.array.reshape(-1, 2)[:n]  # W and N number the nodes alike
        eps = float(model.params.eps.value)
        assert np.array_equal(field, (np.linalg.norm(slip, axis=1) >= eps).astype(float))
    comm = MPI.COMM_WORLD
    assert comm.allreduce(float(field.max(initial=0.0)), op=MPI.MAX) == 1.0
    assert comm.allreduce(float(field.min(initial=1.0)), op=MPI.MIN) == 0.0


@pytest.mark.parametrize("case", ["paper", "paper-slip"])
def test_reactions_are_the_residual_tested_with_a_unit_field(case: str) -> None:
    """One assembly of F gives every boundary's force: it equals ∫ F(u; w) with w = 1 on the
    boundary's dofs of one component (of both layers) and 0 elsewhere, and the forces of all
    boundaries balance (no body forces: the plate is in equilibrium)."""
    from dolfinx import fem

    sim = _solve(case, SLIDING)
    model = sim.model
    forces = postprocess.reactions(model, list(model.plate.tags))
    for name in model.plate.tags:
        for comp, axis in enumerate("xy"):
            w = fem.Function(model.V)
            for layer in (1, 2):
                sub = model.component_space(layer, comp)
                dofs = fem.locate_dofs_topological(
                    sub, model.mesh.topology.dim - 1, model.plate.facets(name)
                )
                w.x.array[dofs] = 1.0
            tested = MPI.COMM_WORLD.allreduce(
                fem.assemble_scalar(fem.form(ufl.action(model.residual_ufl, w))), op=MPI.SUM
            )
            assert forces[name][axis] == pytest.approx(tested, rel=1e-12, abs=1e-9)
    assert sim.summary["reactions"] == forces
    total = sum(forces[name]["x"] for name in model.plate.tags)
    assert abs(total) <= 1e-6 * abs(forces["loaded"]["x"])


# --- the area where the Coulomb bound is active ----------------------------------------------


def test_triangle_clipping_of_a_linear_field() -> None:
    """One triangle, values 0, 1, 2 at its vertices: the part below 1/2 is the corner triangle at
    the vertex of value 0, with edges a quarter and a half of the triangle's, so 1/8 of it."""
    coords = np.array([[[0.0, 0.0], [2.0, 0.0], [0.0, 4.0]]])  # area 4
    for order in ([0, 1, 2], [2, 0, 1], [1, 2, 0]):  # the vertices in any order
        values = np.array([[0.0, 1.0, 2.0]])[:, order]
        xyz = coords[:, order]
        assert postprocess.triangle_superlevel_area(values, xyz, 0.5)[0] == pytest.approx(3.5)
        # above 3/2: the corner at the vertex of value 2, a quarter and a half of its edges
        assert postprocess.triangle_superlevel_area(values, xyz, 1.5)[0] == pytest.approx(0.5)
        assert postprocess.triangle_superlevel_area(values, xyz, -1.0)[0] == 4.0
        assert postprocess.triangle_superlevel_area(values, xyz, 2.5)[0] == 0.0
    flat = postprocess.triangle_superlevel_area(np.ones((1, 3)), coords, 1.0)  # f = level
    assert flat[0] == 4.0


@pytest.mark.parametrize(
    "cell", ["quadrilateral", "triangle-right", "triangle-left", "triangle-crossed"]
)
def test_superlevel_area_is_exact_for_an_affine_field(cell: str) -> None:
    """r = x/L + 0.3 y/W ≥ 0.6 on the L × W plate is the trapezoid x ≥ L (0.6 − 0.3 y/W), of
    area 0.55 L W, crossing the cells obliquely; P1 on triangles and the four triangles of a
    quadrilateral (centre value the mean: exact for an affine field) give it to round-off, on
    any number of ranks."""
    from dolfinx import fem, mesh

    length, width = 450.0, 250.0
    kind, _, diagonal = cell.partition("-")
    options = {"diagonal": getattr(mesh.DiagonalType, diagonal)} if diagonal else {}
    domain = mesh.create_rectangle(
        MPI.COMM_WORLD,
        [[0.0, 0.0], [length, width]],
        [17, 10],
        getattr(mesh.CellType, kind),
        **options,
    )
    space = fem.functionspace(domain, ("Lagrange", 1))
    x = space.tabulate_dof_coordinates()
    values = x[:, 0] / length + 0.3 * x[:, 1] / width
    above, total = postprocess.superlevel_area(space, values, 0.6)
    assert total == pytest.approx(length * width, rel=1e-13)
    assert above / total == pytest.approx(0.55, rel=1e-12)
    # and a level outside the field's range counts all or nothing
    assert postprocess.superlevel_area(space, values, -0.1)[0] == pytest.approx(total, rel=1e-13)
    assert postprocess.superlevel_area(space, values, 1.5)[0] == 0.0


def test_active_area_same_on_all_ranks_as_serial() -> None:
    cfg = config.load("paper-slip").with_overrides(SLIDING)
    world = simulation.run(cfg, comm=MPI.COMM_WORLD, quiet=True).summary
    serial = simulation.run(cfg, comm=MPI.COMM_SELF, quiet=True).summary
    assert 0.0 < world["active_area_fraction"] < 1.0
    assert world["active_area_delta"] == postprocess.ACTIVE_AREA_DELTA
    assert world["active_area_fraction"] == pytest.approx(serial["active_area_fraction"], rel=1e-10)


def test_active_area_of_exact_friction_uses_the_vertex_multiplier() -> None:
    """With exact friction (the vertex rule) the recovered ratio is |λ|/(μ p) at each vertex,
    1 on the active set; the active area lies between the vertices' active set shrunk and
    grown by the level set, so it is positive and below 1."""
    sim = _solve("paper-slip", {**SLIDING, "contact.friction": "exact"})
    model = sim.model
    assert model.nodal
    ratio = postprocess.recovered_traction_ratio(model)
    lam = postprocess.interpolate(model.W, model.friction_law.lam, "lam").x.array.reshape(-1, 2)
    mu_p = postprocess.interpolate(
        model.W, model.params.mu * model.p_friction * ONES, "mu p"
    ).x.array.reshape(-1, 2)[:, 0]
    assert np.allclose(ratio, np.linalg.norm(lam, axis=1) / mu_p, rtol=1e-10, atol=1e-12)
    active = postprocess.interpolate(model.W, model.sliding() * ONES, "a").x.array
    on = active.reshape(-1, 2)[:, 0] > 0.5
    tol = sim.cfg["solver"]["outer_tol"]  # λ is bounded by the pressure of the last solve
    comm = model.mesh.comm
    assert comm.allreduce(bool(np.any(on)), op=MPI.LOR)  # an active set on some rank
    assert np.allclose(ratio[on], 1.0, rtol=0.0, atol=tol)
    assert 0.0 < sim.summary["active_area_fraction"] < 1.0
