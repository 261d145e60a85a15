"""The pressure coupling (solver/coupling.py): p = Π p(u) inside Newton against the outer loop."""

from __future__ import annotations

import math

import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from solver import config, nonlinear, simulation


def _norm(comm: MPI.Comm, form: fem.Form) -> float:
    return math.sqrt(comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM))


SMALL = {"plate.nx": 12, "plate.ny": 6, "material.theta": 30.0}


@pytest.mark.parametrize(
    ("case", "overrides"),
    [("paper", SMALL), ("paper-slip", SMALL), ("paper-slip", {**SMALL, "contact.eta": 0.187})],
    ids=["paper", "paper-slip", "sliding"],
)
def test_coupled_pressure_matches_the_outer_loop(case: str, overrides: dict) -> None:
    """p = Π p(u) inside Newton is the fixed point of the outer loop: the same discrete problem,
    so the solutions differ by less than the loop's tolerance ε_p."""
    comm = MPI.COMM_WORLD
    cfg = config.load(case).with_overrides(overrides)
    plate = simulation.build_model(cfg).plate
    outer = simulation.run(cfg, plate=plate, quiet=True)
    coupled_cfg = cfg.with_overrides({"contact.pressure": "coupled"})
    coupled = simulation.run(coupled_cfg, plate=plate, quiet=True)
    assert coupled.summary["pressure_coupling"] == {"requested": "coupled", "used": "coupled"}
    assert coupled.summary["outer_iterations"] == 1
    a, b = coupled.model, outer.model
    diff = fem.form((ufl.dot(a.u1 - b.u1, a.u1 - b.u1) + ufl.dot(a.u2 - b.u2, a.u2 - b.u2)) * a.dx)
    size = fem.form((ufl.dot(b.u1, b.u1) + ufl.dot(b.u2, b.u2)) * a.dx)
    eps_p = cfg["solver"]["outer_tol"]
    assert _norm(comm, diff) / _norm(comm, size) < eps_p
    dp = fem.form((a.p - b.p) ** 2 * a.dx)
    assert _norm(comm, dp) / _norm(comm, fem.form(b.p**2 * a.dx)) < eps_p
    rx = outer.summary["reaction_right"]["x"]
    assert coupled.summary["reaction_right"]["x"] == pytest.approx(rx, rel=eps_p)


def test_coupled_failure_falls_back_to_the_outer_loop(monkeypatch) -> None:
    def fail(model, newton, *, log):
        raise nonlinear.ConvergenceError("coupled Newton did not converge: forced", [])

    monkeypatch.setattr(simulation, "coupled_solve", fail)
    cfg = config.load("paper-slip").with_overrides({**SMALL, "contact.pressure": "coupled"})
    sim = simulation.run(cfg, quiet=True)
    assert sim.summary["pressure_coupling"] == {
        "requested": "coupled",
        "used": "outer",
        "coupled_failure": "coupled Newton did not converge: forced",
    }
    assert not sim.model.coupled and sim.summary["converged"]
    reference = simulation.run(cfg.with_overrides({"contact.pressure": "outer"}), quiet=True)
    rx = reference.summary["reaction_right"]["x"]
    assert sim.summary["reaction_right"]["x"] == pytest.approx(rx, rel=1e-12)  # round-off
