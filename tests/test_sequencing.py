"""Nested iteration (solver/sequencing.py) and the state carried between meshes
(solver/transfer.py): the same answer as a cold start, fewer Newton steps on the fine mesh,
refusals in one line, and 2 ranks equal to 1."""

from __future__ import annotations

import json
import math

import pytest
import ufl
from conftest import cli
from dolfinx import fem
from mpi4py import MPI

from solver import config, sequencing, simulation
from solver.config import InputError

COMM = MPI.COMM_WORLD


def test_coarse_sizes_halve_and_round_up() -> None:
    assert sequencing.coarse_sizes(34, 19, 2) == [(9, 5), (17, 10)]
    assert sequencing.coarse_sizes(8, 8, 0) == []


@pytest.fixture(scope="module")
def slip_runs() -> tuple[simulation.Simulation, simulation.Simulation]:
    """paper-slip on 68 × 38 from zero, and nested from 34 × 19 and 17 × 10."""
    cfg = config.load("paper-slip").with_overrides({"plate.nx": 68, "plate.ny": 38})
    cold = simulation.run(cfg, comm=COMM, quiet=True)
    nested = simulation.run(cfg.with_overrides({"solver.grid_sequence": 2}), comm=COMM, quiet=True)
    return cold, nested


def test_nested_iteration_gives_the_cold_start_answer(slip_runs) -> None:
    cold, nested = slip_runs
    a, b = cold.summary, nested.summary
    # Both are the answer of the pressure loop, which stops at ‖Δp‖/‖p‖ < solver.outer_tol
    # (1e-5): from another start it stops at another p within that tolerance, and the friction
    # terms (∝ p) move with it; Rx, set mostly by the elastic layers, moves much less.
    tol = config.load("paper-slip")["solver"]["outer_tol"]
    assert b["reaction_right"]["x"] == pytest.approx(a["reaction_right"]["x"], rel=tol / 10)
    assert b["friction_dissipation"] == pytest.approx(a["friction_dissipation"], rel=tol)
    assert b["max_slip"] == pytest.approx(a["max_slip"], rel=tol)
    assert b["slip_area_fraction"] == pytest.approx(a["slip_area_fraction"], abs=1e-3)
    # the fields, by their L² norms (the two runs' meshes are built apart: on several ranks their
    # dofs may be numbered differently)
    for field in ("u1", "u2", "slip"):
        assert _norm(nested.model, field) == pytest.approx(_norm(cold.model, field), rel=tol)


def _norm(model, field: str) -> float:
    f = getattr(model, field)
    local = fem.assemble_scalar(fem.form(ufl.dot(f, f) * model.dx))
    return math.sqrt(model.mesh.comm.allreduce(local, op=MPI.SUM))


def test_nested_iteration_needs_fewer_fine_newton_steps(slip_runs) -> None:
    cold, nested = slip_runs
    assert sum(nested.summary["newton_iterations"]) < sum(cold.summary["newton_iterations"])
    levels = nested.summary["grid_sequence"]["levels"]
    assert [(r["nx"], r["ny"]) for r in levels] == [(17, 10), (34, 19)]
    assert nested.summary["wall_time_s"] >= nested.summary["grid_sequence"]["coarse_s"]


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"forming.steps": 2}, "static runs"),
        ({"plate.nx": 6, "plate.ny": 3}, "at most 0 level"),
    ],
)
def test_what_nested_iteration_cannot_serve_is_refused(overrides, match) -> None:
    cfg = config.load("paper").with_overrides({"solver.grid_sequence": 1, **overrides})
    with pytest.raises(InputError, match=match):
        simulation.run(cfg, comm=COMM, quiet=True)


@pytest.mark.serial_only
def test_grid_sequence_flag_and_two_ranks(tmp_path) -> None:
    """--grid-sequence through the command line, serial and on 2 ranks: the same answer."""
    summaries = []
    for np_ in (1, 2):
        out = tmp_path / f"np{np_}"
        args = ["run", "paper-slip", "--nx", "34", "--ny", "19", "--grid-sequence", "1"]
        done = cli(*args, "--np", str(np_), "--out", str(out), "--quiet")
        assert done.returncode == 0, done.stderr
        summaries.append(json.loads((out / "summary.json").read_text()))
    one, two = summaries
    assert one["grid_sequence"]["levels"][0]["nx"] == 17
    assert two["reaction_right"]["x"] == pytest.approx(one["reaction_right"]["x"], rel=1e-9)
    assert two["friction_dissipation"] == pytest.approx(one["friction_dissipation"], rel=1e-8)
    done = cli("run", "paper", "--grid-sequence", "9", "--out", str(tmp_path / "bad"))
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "solver.grid_sequence = 9" in done.stderr and not (tmp_path / "bad").exists()


def test_auto_chooses_the_levels_by_size() -> None:
    """solver.grid_sequence = "auto" (the default): none below sequencing.AUTO_MIN_DOFS
    unknowns, on a mesh file, a stepped run or a mesh the caller gives; above it, down to the
    last mesh with at least COARSEST_DOFS unknowns (about 34 x 19)."""
    paper = config.load("paper")
    assert paper["solver"]["grid_sequence"] == "auto"
    small = sequencing.plan(paper)
    assert (small.requested, small.levels) == ("auto", 0) and "below" in small.reason
    sizes = {(272, 152): 3, (544, 304): 4, (816, 456): 4, (2720, 1520): 6}
    for (nx, ny), levels in sizes.items():
        plan = sequencing.plan(paper.with_overrides({"plate.nx": nx, "plate.ny": ny}))
        assert plan.levels == levels, (nx, ny, plan)
        coarsest = sequencing.coarse_sizes(nx, ny, levels)[0]
        assert sequencing.vertex_dofs(*coarsest) >= sequencing.COARSEST_DOFS
    large = paper.with_overrides({"plate.nx": 816, "plate.ny": 456})
    assert sequencing.plan(large, given="plate").levels == 0
    assert sequencing.plan(large.with_overrides({"forming.steps": 2})).levels == 0
    assert sequencing.plan(large.with_overrides({"solver.grid_sequence": 2})).levels == 2
    assert "grid sequence 4 levels (auto: " in sequencing.plan(large).describe()


@pytest.mark.parametrize(("case", "nested"), [("paper", False), ("paper-slip", True)])
def test_auto_probes_the_coarsest_mesh(monkeypatch, case, nested) -> None:
    """With the thresholds lowered to a small mesh: where the coarsest mesh slides (paper-slip)
    the defaults solve nested; where it sticks everywhere (paper), a cold start with the direct
    solver, and the probe is recorded (used = 0, one level)."""
    monkeypatch.setattr(sequencing, "AUTO_MIN_DOFS", 1000)
    cfg = config.load(case).with_overrides({"plate.nx": 68, "plate.ny": 38})
    lines: list[str] = []

    def logger(comm, quiet=False):  # the coarse solves are quiet
        return (lambda message: None) if quiet else lines.append

    monkeypatch.setattr(simulation, "logger", logger)
    s = simulation.run(cfg, comm=COMM).summary
    block = s["grid_sequence"]
    assert block["requested"] == "auto" and len(block["levels"]) == 1
    assert block["used"] == (1 if nested else 0)
    assert s["linear_solver"]["kind"] == "direct" and s["linear_solver"]["requested"] == "auto"
    first = lines[0]
    assert first.startswith(f"warpweft: case {case}, ") and "; linear solver direct (" in first
    assert ("grid sequence 1 level (auto" in first) == nested, first
    assert ("sticks everywhere: a cold start" in first) == (not nested), first
