"""The inner solvers (solver/nonlinear.py) and the benchmark: primal-dual Newton and the paper's
successive substitution (eq. 25) give plain Newton's answer; the primal-dual tangent is Newton's
where λ = μp ū/|ū| and the substitution operator where λ = 0; ``bench --quick`` writes its
JSON; Newton's tolerance and the outer loop's [solver] table."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
from conftest import cli
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI

from solver import config, nonlinear, simulation
from solver.nonlinear import NewtonSolver, PrimalDualNewtonSolver, SubstitutionSolver

SMALL = {"plate.nx": 12, "plate.ny": 6}
# paper-slip at |F| ≤ 1e-11 |F(u₀)|: along a slip direction only the elastic stiffness (~e E ≈ 1e4
# N/mm) holds a node, so the default 1e-9 leaves ~1e-8 mm in u, too coarse to compare slips of
# ~1e-5 mm.  The paper case (stiffness μp/ε ~ 1e11 N/mm per node) cannot go below ~1e-9: round-off.
TIGHT = {"paper-slip": {"solver.atol_factor": 1e-11}, "paper": {}}
FIGURES = ("max_slip", "slip_area_fraction", "elastic_energy", "friction_dissipation")


def _solve(case: str, inner: str):
    overrides = {**SMALL, **TIGHT[case], "solver.inner": inner}
    return simulation.run(config.load(case).with_overrides(overrides), quiet=True)


@pytest.fixture(scope="module")
def newton_lu():
    """Plain Newton with MUMPS LU, the reference: paper-slip (θ = 30°) and paper."""
    return {case: _solve(case, "newton").summary for case in ("paper-slip", "paper")}


@pytest.mark.parametrize("case", ["paper-slip", "paper"])
@pytest.mark.parametrize("inner", ["primal-dual", "substitution", "auto"])
def test_same_answer_as_newton(newton_lu, case, inner):
    s = _solve(case, inner).summary
    ref = newton_lu[case]
    assert s["converged"]
    reaction = np.array([s["reaction_right"][k] for k in "xy"])
    expected = np.array([ref["reaction_right"][k] for k in "xy"])
    assert np.linalg.norm(reaction - expected) <= 1e-7 * np.linalg.norm(expected)
    assert s["elastic_energy"] == pytest.approx(ref["elastic_energy"], rel=1e-7)
    if case == "paper":  # everything sticks: the slip is round-off, below ε
        eps = config.load(case)["contact"]["eps"]
        assert s["slip_area_fraction"] == ref["slip_area_fraction"] == 0.0
        assert s["max_slip"] < eps and ref["max_slip"] < eps
        return
    assert ref["slip_area_fraction"] > 0.0
    for key in FIGURES:
        assert s[key] == pytest.approx(ref[key], rel=1e-6), key


def test_primal_dual_needs_fewer_iterations():
    """paper-slip on the paper's 34×19 mesh: primal-dual Newton needs far fewer steps than
    Newton with the bt line search, and than the substitution of eq. (25)."""
    its = {}
    for inner in ("primal-dual", "newton", "substitution"):
        cfg = config.load("paper-slip").with_overrides({"solver.inner": inner})
        its[inner] = sum(simulation.run(cfg, quiet=True).summary["newton_iterations"])
    assert 3 * its["primal-dual"] < its["newton"]
    assert 10 * its["primal-dual"] < its["substitution"]


@pytest.mark.parametrize(
    ("overrides", "event"),
    [
        ({"solver.linear": "direct"}, "MatCholFctrNum"),  # the numeric factorisations
        ({"solver.linear": "iterative", "contact.mu": 0.0}, "MatLUFactorNum"),  # GAMG's coarse LU
    ],
)
def test_primal_dual_keeps_its_preconditioner(overrides, event):
    """Primal-dual Newton sets the preconditioner up only when its rule asks: fewer setups than
    Newton steps with MUMPS, one multigrid setup for the whole linear (μ = 0) solve.  SNES
    rebuilds it at every step unless its preconditioner lag says otherwise."""
    from petsc4py import PETSc

    PETSc.Log.begin()
    before = PETSc.Log.Event(event).getPerfInfo()["count"]
    cfg = config.load("paper-slip").with_overrides({"solver.inner": "primal-dual", **overrides})
    steps = sum(simulation.run(cfg, quiet=True).summary["newton_iterations"])
    setups = PETSc.Log.Event(event).getPerfInfo()["count"] - before
    assert steps >= 2
    if overrides["solver.linear"] == "iterative":
        assert setups == 1
    else:
        assert 1 <= setups < steps


def _matrix(form, bcs):
    A = fem_petsc.assemble_matrix(form, bcs=bcs)
    A.assemble()
    return A


@pytest.mark.parametrize("amplitude", [1e-7, 1e-3])  # all stick (|ū| < ε), all slide
def test_primal_dual_tangent_limits(amplitude):
    """λ = μp ∂ρ_ε(ū) gives Newton's Jacobian; λ = 0 the substitution operator of eq. (25)."""
    cfg = config.load("paper-slip").with_overrides(SMALL)
    model = simulation.build_model(cfg)
    rng = np.random.default_rng(MPI.COMM_WORLD.rank)
    model.u.x.array[:] = amplitude * (1.0 + rng.random(model.u.x.array.size))
    model.u.x.scatter_forward()
    pd = nonlinear.primal_dual(model)
    pd.update(first=True)  # λ = μ p ∂ρ_ε(ū): Newton
    newton = _matrix(model.jacobian, model.bcs)
    primal_dual = _matrix(pd.jacobian, model.bcs)
    primal_dual.axpy(-1.0, newton)
    assert primal_dual.norm() <= 1e-12 * newton.norm()
    pd.lam.x.array[:] = 0.0  # λ = 0: the lagged operator
    lagged = _matrix(nonlinear.substitution_jacobian(model), model.bcs)
    primal_dual = _matrix(pd.jacobian, model.bcs)
    primal_dual.axpy(-1.0, lagged)
    assert primal_dual.norm() <= 1e-12 * lagged.norm()
    stick = model.params.mu.value * cfg["contact"]["eta"] / cfg["contact"]["eps"]
    assert newton.norm() > (stick if amplitude < 1e-5 else 0.0) * 1e-6


def test_inner_solver_classes():
    cfg = config.load("paper-slip").with_overrides(SMALL)
    model = simulation.build_model(cfg)
    for inner, cls in (
        ("auto", PrimalDualNewtonSolver),
        ("primal-dual", PrimalDualNewtonSolver),
        ("substitution", SubstitutionSolver),
        ("newton", NewtonSolver),
    ):
        solver = simulation.inner_solver(
            model, cfg.with_overrides({"solver.inner": inner}), options={}
        )
        assert type(solver) is cls
        solver.destroy()


def test_bad_inner_is_input_error():
    with pytest.raises(config.InputError, match="solver.inner"):
        config.load("paper").with_overrides({"solver.inner": "gauss-seidel"})


@pytest.mark.serial_only
def test_cli_inner_substitution(tmp_path):
    proc = cli(
        "run",
        "paper-slip",
        "--nx",
        "12",
        "--ny",
        "6",
        "--inner",
        "substitution",
        "--quiet",
        "--out",
        str(tmp_path),
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["parameters"]["solver"]["inner"] == "substitution"
    bad = cli("run", "paper", "--inner", "jacobi", "--out", str(tmp_path / "bad"))
    assert bad.returncode == 2 and "Traceback" not in bad.stderr


@pytest.mark.serial_only
def test_bench_quick(tmp_path):
    from benchmarks.run import QUICK_MESHES, RESULT_KEYS

    proc = cli("bench", "--quick", "--out", str(tmp_path), timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    data = json.loads((tmp_path / "results.json").read_text())
    assert (tmp_path / "scaling.png").stat().st_size > 0
    runs = {(r["run"], r["nx"], r["ny"], r["ranks"]): r for r in data["results"]}
    for nx, ny in QUICK_MESHES:
        for ranks in (1, 2):
            for run in ("floor", "paper", "slip"):
                r = runs[(run, nx, ny, ranks)]
                assert set(RESULT_KEYS) <= set(r) and r["converged"]
                assert len(r["peak_memory_mb"]) == ranks
            serial, parallel = runs[("slip", nx, ny, 1)], runs[("slip", nx, ny, 2)]
            assert parallel["summary"]["reaction_right"]["x"] == pytest.approx(
                serial["summary"]["reaction_right"]["x"], rel=1e-7
            )
        assert runs[("floor", nx, ny, 1)]["factorisations"]["numeric"] == 1
    sub = runs[("substitution", *QUICK_MESHES[0], 1)]
    slip = runs[("slip", *QUICK_MESHES[0], 1)]
    assert sub["summary"]["max_slip"] == pytest.approx(slip["summary"]["max_slip"], rel=1e-6)
    for key in (
        "slip_over_floor",
        "paper_over_floor",
        "substitution_over_newton",
        "serial_over_2_ranks",
        "growth_exponent",
    ):
        assert key in data["targets"]
    over = data["targets"]["over_floor"]
    assert over["slip"] == data["targets"]["slip_over_floor"] and "floor" not in over


def test_bench_plan_substitution_meshes():
    """--substitution adds eq. (25) and the Newton runs it is compared with, serially, on its
    own meshes and nowhere else, without repeating a run the other flags planned."""
    from benchmarks.run import main, make_plan

    args = argparse.Namespace(
        meshes="68x38,272x152",
        runs="floor,slip",
        ranks="1,2",
        parallel_meshes="272x152",
        linear="both",
        quick=False,
        substitution="34x19,68x38",
    )
    plan = make_plan(args)
    specs = [(s["run"], s["nx"], s["ny"], k) for s, k in plan]
    assert len(specs) == len(set(specs))
    assert {(r, nx) for r, nx, _, _ in specs if r in ("substitution", "slip-gs")} == {
        (r, nx) for r in ("substitution", "slip-gs") for nx in (34, 68)
    }
    assert ("slip", 34, 19, 1) in specs and ("slip", 68, 38, 1) in specs
    assert {k for r, nx, _, k in specs if nx == 272} == {1, 2}
    assert all(k == 1 for r, nx, _, k in specs if nx in (34, 68))
    assert main(["--substitution", "34by19"]) == 2
    assert main(["--runs", "floor,slipp"]) == 2


def test_set_atol_and_the_solver_table():
    """NewtonSolver.set_atol sets SNES's absolute tolerance and keeps the others; outer_loop
    reads outer_tol and max_outer from the [solver] table, and tol= and max_outer= override
    them (max_outer = 1 on a case that needs more outer steps fails)."""
    from solver.nonlinear import ConvergenceError, outer_loop

    cfg = config.load("paper-slip").with_overrides(SMALL)
    model = simulation.build_model(cfg)
    newton = NewtonSolver(model.residual, model.jacobian, model.u, model.bcs)
    try:
        before = newton.snes.getTolerances()
        newton.set_atol(1e-7)
        rtol, atol, stol, max_it = newton.snes.getTolerances()
        assert newton.atol == atol == 1e-7
        assert (rtol, stol, max_it) == (before[0], before[2], before[3])
        result = outer_loop(model, newton, cfg["solver"], log=lambda _: None)
        assert result.converged and 1 < len(result.history) <= cfg["solver"]["max_outer"]
        assert result.history[-1]["pressure_change"] < cfg["solver"]["outer_tol"]
        model.u.x.array[:] = 0.0
        model.p.x.array[:] = cfg["contact"]["eta"]
        with pytest.raises(ConvergenceError, match="did not converge in 1 outer steps"):
            outer_loop(model, newton, cfg["solver"], max_outer=1, log=lambda _: None)
    finally:
        newton.destroy()


@pytest.mark.parametrize("inner", ["primal-dual", "newton"])
def test_mumps_out_of_workspace_is_factorised_again(inner):
    """A MUMPS factorisation that runs out of workspace (INFOG(1) = -9, here forced by a negative
    margin ICNTL(14)) is done again with a larger margin, and Newton then gives the answer of a
    run that never failed, from the same start."""
    cfg = config.load("paper-slip").with_overrides({**SMALL, "solver.inner": inner})
    ref = simulation.run(cfg, quiet=True)
    short = simulation.run(cfg, quiet=True, petsc_options={"mat_mumps_icntl_14": -50})
    retries = [step.get("workspace_retries", 0) for step in short.result.history]
    assert retries[0] == 1 and sum(retries) == 1
    assert short.result.newton_iterations == ref.result.newton_iterations
    assert short.summary["reaction_right"]["x"] == pytest.approx(
        ref.summary["reaction_right"]["x"], rel=1e-12
    )


def test_failed_factorisation_is_named():
    """A factorisation that fails for want of memory that a larger margin cannot give (here a
    cap on MUMPS's memory, ICNTL(23)) is named in the error, with MUMPS's code, rather than the
    NaN residual that follows it."""
    overrides = {"plate.nx": 68, "plate.ny": 38, "solver.inner": "newton"}
    cfg = config.load("paper-slip").with_overrides(overrides)
    named = r"linear solve failed: .*INFOG\(1\) = -19"
    with pytest.raises(nonlinear.ConvergenceError, match=named):
        simulation.run(cfg, quiet=True, petsc_options={"mat_mumps_icntl_23": 1})
