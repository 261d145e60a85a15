"""The linear solver inside Newton (solver/linear.py): the iterative path (CG + GAMG on the
blocked layout) gives plain Newton + MUMPS's answer, its near-nullspace is the layers' rigid
motions, and summary.json says what ran, how long each part took and the peak memory."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import ufl
from conftest import ROOT, cli
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc
from mpi4py import MPI

from solver import config, linear, simulation
from solver import model as model_module
from solver.nonlinear import progress_monitor

SMALL = {"plate.nx": 12, "plate.ny": 6}
# the tolerances of tests/test_nonlinear.py (paper-slip at |F| ≤ 1e-11 |F(u₀)|)
TIGHT = {"paper-slip": {"solver.atol_factor": 1e-11}, "paper": {}}
FIGURES = ("max_slip", "slip_area_fraction", "elastic_energy", "friction_dissipation")


def _solve(case: str, **overrides):
    cfg = config.load(case).with_overrides({**SMALL, **TIGHT[case], **overrides})
    return simulation.run(cfg, quiet=True)


@pytest.fixture(scope="module")
def newton_lu():
    """Plain Newton with MUMPS LU, the reference of tests/test_nonlinear.py."""
    return {c: _solve(c, **{"solver.inner": "newton"}).summary for c in ("paper-slip", "paper")}


@pytest.mark.parametrize("case", ["paper-slip", "paper"])
@pytest.mark.parametrize("inner", ["auto", "substitution"])
def test_iterative_gives_newtons_answer(newton_lu, case, inner):
    sim = _solve(case, **{"solver.linear": "iterative", "solver.inner": inner})
    s, ref = sim.summary, newton_lu[case]
    assert sim.model.blocked and sim.model.V.dofmap.index_map_bs == 4
    assert s["converged"] and s["dofs"] == ref["dofs"]
    ls = s["linear_solver"]
    assert (ls["kind"], ls["layout"], ls["ksp"], ls["pc"]) == ("iterative", "blocked", "cg", "gamg")
    assert ls["pc_variables"] == "u"
    assert ls["iterations"] > 0
    reaction = np.array([s["reaction_right"][k] for k in "xy"])
    expected = np.array([ref["reaction_right"][k] for k in "xy"])
    assert np.linalg.norm(reaction - expected) <= 1e-7 * np.linalg.norm(expected)
    assert s["elastic_energy"] == pytest.approx(ref["elastic_energy"], rel=1e-7)
    if case == "paper":  # everything sticks
        assert s["slip_area_fraction"] == ref["slip_area_fraction"] == 0.0
        return
    assert ref["slip_area_fraction"] > 0.0
    for key in FIGURES:
        assert s[key] == pytest.approx(ref[key], rel=1e-6), key


def test_direct_summary_says_what_ran():
    s = _solve("paper").summary
    ls = s["linear_solver"]
    assert (ls["kind"], ls["layout"], ls["pc"], ls["factor_package"]) == (
        "direct",
        "blocked",
        "cholesky",
        "mumps",
    )
    assert s["inner_solver"] == "PrimalDualNewtonSolver"
    assert 0 < s["setup_s"] and 0 < s["solve_s"] and s["setup_s"] + s["solve_s"] <= s["wall_time_s"]
    assert 0 <= s["assembly_s"] <= s["solve_s"]
    # the peak resident set of the largest rank: at least this process's arrays
    assert s["peak_memory_mb"] > 50.0
    assert s["peak_memory_mb"] == MPI.COMM_WORLD.bcast(s["peak_memory_mb"])


def test_rigid_motions_are_the_elastic_nullspace():
    """The 6 vectors are orthonormal, and the elastic operator (no supports) maps them to 0."""
    cfg = config.load("paper").with_overrides({**SMALL, "solver.linear": "iterative"})
    model = simulation.build_model(cfg)
    assert model.blocked
    space = linear.rigid_motions(model.V)
    vectors = space.getVecs()
    assert len(vectors) == 6
    gram = np.array([[a.dot(b) for b in vectors] for a in vectors])
    assert np.allclose(gram, np.eye(6), atol=1e-10)
    v, du = ufl.TestFunction(model.V), ufl.TrialFunction(model.V)
    hessian = ufl.derivative(ufl.derivative(model.elastic, model.u, v), model.u, du)
    A = fem_petsc.assemble_matrix(fem.form(hessian))
    A.assemble()
    y = A.createVecLeft()
    for z in vectors:
        A.mult(z, y)
        assert y.norm() <= 1e-10 * A.norm()
    assert space.test(A)  # PETSc's own check


def test_change_of_variables():
    """T maps (w, d) to (u¹, u²) = (w + d/2, w − d/2) node by node; Tᵀ J T keeps the Dirichlet
    rows decoupled (both layers are fixed on the same dofs); the rigid motions are still the
    elastic nullspace of Tᵀ K T (the near-nullspace of J serves J_wd)."""
    cfg = config.load("paper-slip").with_overrides({**SMALL, "solver.linear": "iterative"})
    model = simulation.build_model(cfg)
    v, du = ufl.TestFunction(model.V), ufl.TrialFunction(model.V)
    K = fem_petsc.assemble_matrix(
        fem.form(ufl.derivative(ufl.derivative(model.elastic, model.u, v), model.u, du))
    )
    K.assemble()
    T = linear.change_of_variables(K)
    assert T.getBlockSize() == 4
    z, u = K.createVecRight(), K.createVecLeft()
    z.setRandom()
    T.mult(z, u)
    wd, u12 = z.getArray().reshape(-1, 4), u.getArray().reshape(-1, 4)
    assert np.allclose(u12[:, :2], wd[:, :2] + wd[:, 2:] / 2, rtol=1e-14, atol=1e-14)
    assert np.allclose(u12[:, 2:], wd[:, :2] - wd[:, 2:] / 2, rtol=1e-14, atol=1e-14)
    K_wd = K.ptap(T)
    assert K_wd.getBlockSize() == 4
    y = K_wd.createVecLeft()
    for r in linear.rigid_motions(model.V).getVecs():
        K_wd.mult(r, y)
        assert y.norm() <= 1e-10 * K_wd.norm()
    # the Jacobian with its Dirichlet rows: on them Tᵀ J T is diagonal, 2 on w and 1/2 on d
    J = fem_petsc.assemble_matrix(model.jacobian, bcs=model.bcs)
    J.assemble()
    J_wd = J.ptap(T)
    lo, _ = J_wd.getOwnershipRange()
    fixed = np.zeros(model.u.x.array.size, dtype=bool)
    for bc in model.bcs:
        fixed[bc.dof_indices()[0]] = True
    owned = np.flatnonzero(fixed[: model.V.dofmap.index_map.size_local * 4])
    assert MPI.COMM_WORLD.allreduce(owned.size) > 0
    for i in owned:
        cols, vals = J_wd.getRow(lo + int(i))
        diagonal = vals[cols == lo + i]
        assert np.all(vals[cols != lo + i] == 0.0)
        assert diagonal == pytest.approx([2.0 if i % 4 < 2 else 0.5], rel=1e-14)


def test_wd_needs_the_iterative_path():
    """solver.pc_variables = 'wd' with the direct solver is refused before the solve."""
    with pytest.raises(config.InputError, match="pc_variables = 'wd' needs the iterative path"):
        _solve("paper-slip", **{"solver.pc_variables": "wd", "solver.linear": "direct"})


def test_wd_split_gives_the_u_preconditioners_answer():
    """CG + GAMG preconditioned in (w, d) (solver.pc_variables) and in u: the same Newton answer."""
    runs = {
        wd: _solve(
            "paper-slip", **{"solver.linear": "iterative", "solver.pc_variables": variables}
        ).summary
        for wd, variables in ((False, "u"), (True, "wd"))
    }
    u, wd = runs[False], runs[True]
    assert (u["linear_solver"]["pc_variables"], wd["linear_solver"]["pc_variables"]) == (
        "u",
        "w, d",
    )
    assert wd["linear_solver"]["pc"] == u["linear_solver"]["pc"] == "gamg"
    assert wd["converged"] and u["converged"] and wd["slip_area_fraction"] > 0.0
    reaction = np.array([wd["reaction_right"][k] for k in "xy"])
    expected = np.array([u["reaction_right"][k] for k in "xy"])
    assert np.linalg.norm(reaction - expected) <= 1e-7 * np.linalg.norm(expected)
    assert wd["elastic_energy"] == pytest.approx(u["elastic_energy"], rel=1e-7)
    for key in FIGURES:
        assert wd[key] == pytest.approx(u[key], rel=1e-6), key


def test_auto_chooses_by_size():
    assert linear.resolve("auto", linear.AUTO_CROSSOVER - 1) == "direct"
    assert linear.resolve("auto", linear.AUTO_CROSSOVER) == "iterative"
    assert linear.resolve("direct", 10**9) == "direct"
    cfg = config.load("paper").with_overrides({**SMALL, "solver.linear": "auto"})
    model = simulation.build_model(cfg)
    assert model.linear == "direct" and model.blocked  # a small mesh: direct, on the blocks


def test_iterative_needs_the_energy():
    cfg = config.load("paper").with_overrides(
        {**SMALL, "solver.linear": "iterative", "contact.friction": "exact"}
    )
    model = simulation.build_model(cfg)
    assert not model.blocked
    with pytest.raises(config.InputError, match="solver.linear"):
        simulation.inner_solver(model, cfg, options={})
    with pytest.raises(config.InputError, match="solver.linear"):
        config.load("paper").with_overrides({"solver.linear": "gmres"})


def test_progress_lines():
    """Newton's progress: iteration, |F|, the step, the slip area (here at every iteration)."""
    cfg = config.load("paper-slip").with_overrides(SMALL)
    model = simulation.build_model(cfg)
    newton = simulation.inner_solver(model, cfg, options={})
    lines: list[str] = []
    progress_monitor(newton, model, lines.append, every=0.0)
    model.lift_boundary_values()
    its, reason, _ = newton.solve()
    newton.destroy()
    assert reason > 0 and len(lines) == its
    assert all("|F| =" in line and "|du| =" in line and "slip area" in line for line in lines)


@pytest.mark.serial_only
def test_cli_summary_timings(tmp_path):
    proc = cli("run", "paper", "--nx", "8", "--ny", "4", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["output_s"] > 0 and s["setup_s"] > 0 and s["solve_s"] > 0
    assert s["linear_solver"]["kind"] == "direct" and s["peak_memory_mb"] > 0


@pytest.mark.serial_only
def test_bench_quick_keeps_committed_results():
    """bench --quick without --out writes benchmarks/runs/quick.json, not results.json."""
    committed = ROOT / "benchmarks" / "results.json"
    before = committed.read_bytes() if committed.exists() else None
    proc = cli_bench("--quick", "--meshes", "12x6", "--runs", "floor,floor-it", "--ranks", "1")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "run 1/2" in proc.stdout and "run 2/2" in proc.stdout and "min left" in proc.stdout
    data = json.loads((ROOT / "benchmarks" / "runs" / "quick.json").read_text())
    assert [r["run"] for r in data["results"]] == ["floor", "floor-it"]
    assert all(r["converged"] for r in data["results"])
    direct, iterative = data["results"]
    assert iterative["linear_solver"]["pc"] == "gamg"
    assert iterative["summary"]["reaction_right"]["x"] == pytest.approx(
        direct["summary"]["reaction_right"]["x"], rel=1e-7
    )
    assert (committed.read_bytes() if committed.exists() else None) == before


def cli_bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "run.py"), *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )


def test_blocked_layout_refuses_rigid_motions():
    """The supports check sees the blocked layout's components as the mixed one's."""
    free_y = [
        {"boundary": "clamped", "layers": [1, 2], "value": [0.0, "free"]},
        {"boundary": "loaded", "layers": [1, 2], "value": [5.0, "free"]},
    ]
    cfg = config.load("paper").with_overrides(
        {**SMALL, "solver.linear": "iterative", "loading.dirichlet": free_y}
    )
    model = simulation.build_model(cfg)
    assert model_module.free_rigid_motions(model) == ["translation along y of both layers"]
    with pytest.raises(config.InputError, match="translation along y of both layers"):
        simulation.run(cfg, quiet=True)
