"""Adaptive refinement (solver/adaptivity.py): the estimate, Dörfler marking, the Coulomb check
on the adapted mesh, the command line, and 2 ranks against 1."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import cli
from mpi4py import MPI

from solver import adaptivity, config

MAX_DOFS = 3000


def _case() -> config.Config:
    return config.load("paper-slip").with_overrides({"plate.nx": 17, "plate.ny": 10})


# three levels of each indicator on 17 × 10: dwr refines fewer cells per level than zz, and
# dwr-front more (the whole front with dwr's cells)
LIMITS = {"zz": MAX_DOFS, "dwr": MAX_DOFS // 2, "dwr-front": 4000}
# what each indicator marks on and stops at, besides the energy estimate
GOALS = {
    "zz": [],
    "dwr": ["estimate_dissipation"],
    "dwr-front": ["estimate_dissipation", "estimate_slip_area"],
}


@pytest.fixture(scope="module", params=adaptivity.INDICATORS)
def adapted(request):
    """Each indicator, refining its whole Dörfler set at every level (growth unbounded)."""
    limit = LIMITS[request.param]
    return adaptivity.run(
        _case(), quiet=True, tol=1e-6, max_dofs=limit, indicator=request.param, growth=math.inf
    )


def test_the_goals_stop_the_run_and_carry_their_estimates() -> None:
    """The default run stops on the goals: each level's goals hold a value and (from level 1)
    an estimated error; the run converges where all are at most tol, the last level is the
    answer, and no level grows the unknowns by more than MAX_GROWTH (a little more: the
    conforming closure)."""
    sim = adaptivity.run(_case(), quiet=True, tol=0.05, max_dofs=20_000)
    block = sim.summary["adaptivity"]
    assert block["converged"] is True and block["goals"] == list(adaptivity.GOALS)
    levels = block["levels"]
    assert levels[0]["goals"]["reaction"]["error_estimate"] is None  # no estimate on level 0
    assert levels[0]["goals"]["dissipation"]["error_estimate"] > 0.0  # |Σ η_i|
    last = levels[-1]["goals"]
    assert block["answer"] == last
    assert all(g["relative_error"] <= 0.05 for g in last.values())
    d = last["dissipation"]
    assert d["value"] == pytest.approx(d["uncorrected"] + d["dwr_error_estimate"])
    for a, b in zip(levels, levels[1:], strict=False):
        assert b["dofs"] <= 1.6 * a["dofs"], (a["dofs"], b["dofs"])
    only = adaptivity.run(_case(), quiet=True, tol=0.05, max_dofs=20_000, goals="reaction")
    assert list(only.summary["adaptivity"]["answer"]) == ["reaction"]
    assert len(only.summary["adaptivity"]["levels"]) <= len(levels)


@pytest.mark.parametrize("goals", ["", "energy", "dissipation,slip"])
def test_unknown_goals_are_refused_in_one_line(goals) -> None:
    with pytest.raises(config.InputError, match="--adapt-goal") as err:
        adaptivity.parse_goals(goals)
    assert "\n" not in str(err.value)
    assert adaptivity.parse_goals("active_area,dissipation") == ("dissipation", "active_area")


def test_estimate_decreases_monotonically(adapted) -> None:
    levels = adapted.summary["adaptivity"]["levels"]
    assert len(levels) >= 3
    keys = ["estimate", *GOALS[adapted.summary["adaptivity"]["indicator"]]]
    for key in keys:
        estimates = [row[key] for row in levels]
        assert all(b < a for a, b in zip(estimates, estimates[1:], strict=False)), estimates
    cells = [row["cells"] for row in levels]
    assert all(b > a for a, b in zip(cells, cells[1:], strict=False))
    assert (
        levels[-1]["dofs"] == adapted.summary["dofs"] <= adapted.summary["adaptivity"]["max_dofs"]
    )
    assert adapted.summary["adaptivity"]["converged"] is False  # stopped by max_dofs
    keys = {"cells", "dofs", "estimate", "friction_dissipation", "reaction_right_x"}
    assert all(keys | {"slip_area_fraction"} <= set(row) for row in levels)


def test_coulomb_holds_on_the_adapted_mesh(adapted) -> None:
    c = adapted.summary["coulomb"]
    eps = adapted.cfg["contact"]["eps"]
    assert c["max_traction_ratio"] <= 1.0 + 1e-12
    assert c["slip_misalignment"] < 1e-9
    assert c["max_stick_slip"] < eps
    assert 0.0 < c["slip_fraction"] < 1.0
    assert adapted.model.mesh.topology.cell_name() == "triangle"


def test_dorfler_marks_the_smallest_set() -> None:
    comm = MPI.COMM_WORLD
    values = np.array([1.0, 4.0, 0.5, 2.0, 0.25]) * (1.0 + 0.37 * comm.rank)  # no ties
    marked = adaptivity.dorfler(values, comm, fraction=0.5)
    everything = np.concatenate(comm.allgather(values))
    chosen = np.concatenate(comm.allgather(values[marked]))
    assert chosen.sum() >= 0.5 * everything.sum()
    # dropping the smallest marked value would fall short: the set is minimal
    assert chosen.sum() - chosen.min() < 0.5 * everything.sum()


@pytest.mark.parametrize("indicator", adaptivity.INDICATORS)
def test_two_ranks_equal_one(indicator) -> None:
    limit = 2000 if indicator == "dwr-front" else 1200  # two levels
    kwargs = {"quiet": True, "tol": 1e-6, "max_dofs": limit, "indicator": indicator}
    world = adaptivity.run(_case(), comm=MPI.COMM_WORLD, **kwargs).summary
    serial = adaptivity.run(_case(), comm=MPI.COMM_SELF, **kwargs).summary
    a, b = world["adaptivity"]["levels"], serial["adaptivity"]["levels"]
    assert len(a) >= 2
    assert [r["cells"] for r in a] == [r["cells"] for r in b]
    keys = ["estimate", "friction_dissipation", "reaction_right_x", "slip_area_fraction"]
    if indicator != "zz":
        keys += ["dissipation_error_estimate", *GOALS[indicator]]
    for ra, rb in zip(a, b, strict=True):
        for key in keys:
            assert ra[key] == pytest.approx(rb[key], rel=1e-9, abs=1e-12), key


@pytest.mark.serial_only
@pytest.mark.parametrize("indicator", [None, "zz", "dwr"])  # None: the default, dwr-front
def test_adapt_command(tmp_path, indicator) -> None:
    out = tmp_path / "adapt"
    choice = () if indicator is None else ("--adapt-indicator", indicator)
    r = cli(
        "run",
        "paper-slip",
        "--nx",
        "8",
        "--ny",
        "4",
        "--adapt",
        *choice,
        "--adapt-max-dofs",
        "800",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert "switches from quadrilaterals to triangles" in r.stdout
    summary = json.loads((out / "summary.json").read_text())
    block = summary["adaptivity"]
    assert {"levels", "converged"} <= set(block) and len(block["levels"]) >= 2
    assert block["indicator"] == (indicator or "dwr-front")
    for row in block["levels"]:
        if indicator != "zz":
            assert row["estimate_dissipation"] > 0.0
        if indicator is None:  # dwr-front; no front where nothing slides (8 x 4 may stick)
            assert row["estimate_slip_area"] >= 0.0
            assert (row["estimate_slip_area"] > 0.0) == (row["slip_area_fraction"] > 0.0)
    assert (out / adaptivity.ADAPTED_MESH_PICTURE).stat().st_size > 10_000
    assert (out / "fields.xdmf").is_file()


@pytest.mark.serial_only
@pytest.mark.parametrize(
    "extra",
    [
        ("--adapt-tol", "0"),
        ("--friction", "exact"),
        ("--steps", "2"),
        ("--adapt-indicator", "energy"),
    ],
)
def test_adapt_bad_input(tmp_path, extra) -> None:
    out = tmp_path / "bad"
    r = cli("run", "paper-slip", "--adapt", *extra, "--out", str(out))
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not out.exists()


# --- the dual-weighted residual of the friction dissipation (--adapt-indicator dwr) -----------


@pytest.fixture(scope="module")
def solved():
    """paper-slip (θ = 30°) on 34 × 20 triangles: bands about one element wide."""
    from solver import simulation

    cfg = config.load("paper-slip").with_overrides(
        {"plate.nx": 34, "plate.ny": 20, "plate.cell": "triangle"}
    )
    return simulation.run(cfg, quiet=True)


def test_dual_weight_vanishes_at_vertices_and_where_u_is_prescribed(solved) -> None:
    from dolfinx import fem

    model = solved.model
    w = adaptivity.dual_weight(model)
    values = w.x.array.reshape(-1, 4)
    cells = w.function_space.dofmap.list
    assert np.all(values[cells[:, :3]] == 0.0)  # z − i_h z at the vertices
    for name in ("clamped", "loaded"):  # both layers, both components, prescribed there
        dofs = fem.locate_dofs_topological(w.function_space, 1, model.plate.facets(name))
        assert np.all(values[dofs] == 0.0), name
    free = fem.locate_dofs_topological(w.function_space, 1, model.plate.facets("bottom"))
    comm = model.mesh.comm
    assert comm.allreduce(float(np.abs(values[free]).max(initial=0.0)), op=MPI.MAX) > 0.0


def test_dwr_localisation_adds_up(solved) -> None:
    import ufl
    from dolfinx import fem

    model = solved.model
    comm = model.mesh.comm
    cells, nodal, signed = adaptivity.dual_weighted_residual(model)
    w = adaptivity.dual_weight(model)
    v = ufl.TestFunction(model.V)
    whole = fem.assemble_scalar(fem.form(-ufl.replace(model.residual_ufl, {v: w})))
    assert signed == pytest.approx(comm.allreduce(whole, op=MPI.SUM), rel=1e-10)
    n, nq = model.N.dofmap.index_map.size_local, model.Q.dofmap.index_map.size_local
    total = comm.allreduce(float(np.abs(nodal.x.array[:n]).sum()), op=MPI.SUM)
    assert comm.allreduce(float(cells.x.array[:nq].sum()), op=MPI.SUM) == pytest.approx(total)
    assert np.all(cells.x.array[:nq] >= 0.0)


def test_dwr_sits_in_the_sliding_bands(solved) -> None:
    """The dissipation comes from the bands at the free edges y = 0 and y = W: the goal-oriented
    indicator puts nearly all of its weight within 30 mm of them (a quarter of the plate)."""
    model = solved.model
    comm = model.mesh.comm
    nq = model.Q.dofmap.index_map.size_local
    y = model.Q.tabulate_dof_coordinates()[:nq, 1]
    near = np.minimum(y, 250.0 - y) < 30.0
    cells, _, _ = adaptivity.dual_weighted_residual(model)
    values = cells.x.array[:nq]
    inside = comm.allreduce(float(values[near].sum()), op=MPI.SUM)
    assert inside > 0.95 * comm.allreduce(float(values.sum()), op=MPI.SUM)


@pytest.fixture(scope="module")
def finer(solved):
    """The same on the mesh twice as fine, 68 × 40."""
    from solver import simulation

    return simulation.run(solved.cfg.with_overrides({"plate.nx": 68, "plate.ny": 40}), quiet=True)


def test_dwr_estimate_points_at_the_finer_mesh(solved, finer) -> None:
    """J(u_h) + Σ η_i is closer to the dissipation on the mesh twice as fine than J(u_h) is, and
    the estimate has the sign of the change."""
    _, _, signed = adaptivity.dual_weighted_residual(solved.model)
    coarse = solved.summary["friction_dissipation"]
    fine = finer.summary["friction_dissipation"]
    assert np.sign(signed) == np.sign(fine - coarse)
    assert abs(coarse + signed - fine) < 0.6 * abs(coarse - fine), (coarse, signed, fine)


def test_dwr_same_with_the_iterative_solver(solved) -> None:
    """CG + GAMG gives the indicator of the direct solver, to the linear solver's tolerance."""
    from solver import simulation

    blocked = simulation.run(solved.cfg.with_overrides({"solver.linear": "iterative"}), quiet=True)
    assert (blocked.model.linear, solved.model.linear) == ("iterative", "direct")
    comm = solved.model.mesh.comm
    results = []
    for sim in (solved, blocked):
        # each run builds its own mesh, so the local arrays need not line up: compare the sums
        nq = sim.model.Q.dofmap.index_map.size_local
        cells, _, signed = adaptivity.dual_weighted_residual(sim.model)
        results.append((signed, comm.allreduce(float(cells.x.array[:nq].sum()), op=MPI.SUM)))
    assert results[1] == pytest.approx(results[0], rel=1e-6)


# --- the slip-area indicator of dwr-front ------------------------------------------------------


def test_front_indicator_bounds_the_slip_area_change(solved, finer) -> None:
    """The front cells' area bounds how far the slip area moves when h halves, and is a small
    part of the plate: the cells the front crosses and their neighbours, not the bands."""
    _, bound = adaptivity.front_indicator(solved.model)
    area = solved.summary["area"]
    change = abs(finer.summary["slip_area_fraction"] - solved.summary["slip_area_fraction"])
    assert 0.0 < change * area <= bound < 0.25 * area, (change * area, bound)


def test_front_indicator_marks_where_the_state_changes(solved) -> None:
    """η_A,K is |K| on every cell with both sliding and sticking friction points and 0 on most
    others; the marked cells lie between the band and the stuck interior, within two of the
    starting cells (13.2 mm) of the 12.6 mm band's edge (away from the clamped and loaded edges)."""
    import ufl
    from dolfinx import fem

    model = solved.model
    front, _ = adaptivity.front_indicator(model)
    nq = model.Q.dofmap.index_map.size_local
    w = ufl.TestFunction(model.Q)
    size = fem.assemble_vector(fem.form(w * model.dx_friction)).array[:nq]
    sliding = fem.assemble_vector(fem.form(model.sliding() * w * model.dx_friction)).array[:nq]
    share = sliding / size
    mixed = (share > 1e-6) & (share < 1.0 - 1e-6)
    values = front.x.array[:nq]
    marked = values > 0.0
    comm = model.mesh.comm
    assert comm.allreduce(int(mixed.sum()), op=MPI.SUM) > 0
    assert np.all(marked[mixed])
    assert np.allclose(values[marked], size[marked], rtol=1e-12)
    total = comm.allreduce(nq, op=MPI.SUM)
    assert comm.allreduce(int(marked.sum()), op=MPI.SUM) < 0.3 * total
    x, y = model.Q.tabulate_dof_coordinates()[:nq, :2].T
    middle = (x > 50.0) & (x < 400.0)
    assert np.all(np.minimum(y, 250.0 - y)[marked & middle] < 12.6 + 2 * 13.2)
