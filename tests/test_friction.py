"""The friction laws (solver/friction.py): exact (unregularised) friction, and the convergence
of the regularised solutions to it.

Both problems are solved on one mesh with the nodal (vertex) friction rule, so that they differ
only by ε: at a stick point with |σ_T| < μp the regularised slip is ε|σ_T|/(μp), at a slip point
the two laws agree; hence ‖u_ε − u‖ = O(ε) when the stick/slip partition is strict.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import ufl
from conftest import cli, mpirun
from dolfinx import fem
from mpi4py import MPI

from solver import config, friction, nonlinear, postprocess, simulation
from solver.model import TwoLayerModel

TIGHT = {"solver.outer_tol": 1e-12, "solver.atol_factor": 1e-12}
SLIDING = {"plate.nx": 12, "plate.ny": 6, "material.theta": 30.0, "contact.eta": 0.187, **TIGHT}


def _norm(comm: MPI.Comm, form: fem.Form) -> float:
    return math.sqrt(comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM))


@pytest.fixture(scope="module")
def epsilon_study():
    """(ε, ‖u_ε − u‖/‖u‖, summary) for ε = 1e-3 … 1e-6, by continuation in ε."""
    comm = MPI.COMM_WORLD
    base = config.load("paper-slip").with_overrides(SLIDING)
    plate = simulation.build_model(base).plate
    exact_cfg = base.with_overrides({"contact.friction": "exact"})
    exact = simulation.run(exact_cfg, plate=plate, quiet=True)
    model = TwoLayerModel(plate, base.with_overrides({"contact.friction_quadrature": "vertex"}))
    newton = nonlinear.NewtonSolver(
        model.residual, model.jacobian, model.u, model.bcs, atol_factor=TIGHT["solver.atol_factor"]
    )
    e = exact.model
    diff = fem.form(
        (ufl.dot(model.u1 - e.u1, model.u1 - e.u1) + ufl.dot(model.u2 - e.u2, model.u2 - e.u2))
        * model.dx
    )
    size = _norm(comm, fem.form((ufl.dot(e.u1, e.u1) + ufl.dot(e.u2, e.u2)) * model.dx))
    rows = []
    try:
        for eps in (1e-3, 1e-4, 1e-5, 1e-6):
            model.params.eps.value = eps
            nonlinear.outer_loop(model, newton, tol=1e-12, max_outer=30, log=lambda _: None)
            rows.append((eps, _norm(comm, diff) / size, postprocess.summarise(model)))
    finally:
        newton.destroy()
    return exact, rows


def test_regularised_converges_to_exact_at_rate_one(epsilon_study) -> None:
    exact, rows = epsilon_study
    eps = np.array([r[0] for r in rows])
    err = np.array([r[1] for r in rows])
    rate = np.polyfit(np.log(eps), np.log(err), 1)[0]
    assert rate == pytest.approx(1.0, abs=0.1)
    assert np.all(np.diff(err) < 0)
    # the figures of merit converge too: reaction, dissipation and the slip zone
    rx = exact.summary["reaction_right"]["x"]
    gaps = [abs(r[2]["reaction_right"]["x"] - rx) for r in rows]
    assert np.all(np.diff(gaps) < 0)
    diss = [abs(r[2]["friction_dissipation"] - exact.summary["friction_dissipation"]) for r in rows]
    assert np.all(np.diff(diss) < 0)
    assert rows[-1][2]["coulomb"]["slip_fraction"] == pytest.approx(
        exact.summary["coulomb"]["slip_fraction"], abs=1e-12
    )


def test_exact_stick_is_exact(epsilon_study) -> None:
    """Exact friction: ū = 0 at stick vertices to solver tolerance, not merely |ū| < ε."""
    exact, rows = epsilon_study
    c = exact.summary["coulomb"]
    assert 0.0 < c["slip_fraction"] < 1.0
    assert c["max_stick_slip"] < 1e-9 * exact.summary["max_slip"]
    # the regularised stick zone slips by up to ε
    assert rows[0][2]["coulomb"]["max_stick_slip"] > 1e3 * c["max_stick_slip"]


def test_exact_rejects_gauss_quadrature() -> None:
    cfg = config.load("paper-slip").with_overrides(
        {
            "contact.friction": "exact",
            "contact.friction_quadrature": "gauss",
            "plate.nx": 4,
            "plate.ny": 2,
        }
    )
    with pytest.raises(config.InputError, match="friction_quadrature"):
        simulation.run(cfg, quiet=True)


@pytest.mark.serial_only
@pytest.mark.parametrize(
    ("flag", "key", "value"),
    [("--friction", "friction", "exact"), ("--pressure", "pressure", "coupled")],
)
def test_cli_reports_coulomb(tmp_path, flag: str, key: str, value: str) -> None:
    out = tmp_path / value
    proc = cli(
        "run",
        "paper-slip",
        "--theta",
        "30",
        flag,
        value,
        "--nx",
        "12",
        "--ny",
        "6",
        "--quiet",
        "--out",
        str(out),
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"]
    assert summary["parameters"]["contact"][key] == value
    assert set(summary["coulomb"]) >= {
        "max_traction_ratio",
        "stick_fraction",
        "slip_fraction",
        "slip_misalignment",
    }
    eps_p = summary["parameters"]["solver"]["outer_tol"]
    assert summary["coulomb"]["max_traction_ratio"] <= 1.0 + eps_p


@pytest.mark.serial_only
def test_exact_on_two_ranks_matches_serial(tmp_path) -> None:
    args = (
        "run",
        "paper-slip",
        "--theta",
        "30",
        "--friction",
        "exact",
        "--nx",
        "12",
        "--ny",
        "6",
        "--eta",
        "0.187",
        "--quiet",
    )
    runs = {}
    for n in (1, 2):
        out = tmp_path / f"np{n}"
        proc = cli(*args, "--out", str(out)) if n == 1 else mpirun(n, *args, "--out", str(out))
        assert proc.returncode == 0, proc.stderr
        runs[n] = json.loads((out / "summary.json").read_text())
    assert runs[2]["ranks"] == 2
    serial, parallel = runs[1], runs[2]
    assert parallel["reaction_right"]["x"] == pytest.approx(
        serial["reaction_right"]["x"], rel=1e-10
    )
    for key in ("stick_fraction", "slip_fraction", "max_traction_ratio"):
        assert parallel["coulomb"][key] == pytest.approx(serial["coulomb"][key], abs=1e-10), key


@pytest.mark.serial_only
def test_cli_bad_friction_is_input_error(tmp_path) -> None:
    proc = cli("run", "paper-slip", "--friction", "tresca", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--friction" in proc.stderr
    assert not (tmp_path / "x").exists()


def test_exact_with_coupled_pressure_is_refused() -> None:
    cfg = config.load("paper").with_overrides(
        {"contact.friction": "exact", "contact.pressure": "coupled", "plate.nx": 4, "plate.ny": 2}
    )
    with pytest.raises(config.InputError, match="contact.pressure"):
        simulation.run(cfg, quiet=True)


class _HalvedFriction(friction.RegularisedFriction):
    """A law a user writes: half the regularised friction (its energy, so its derivative)."""

    name = "regularised"

    def energy(self, model):
        return 0.5 * super().energy(model)


def test_a_users_law_gets_its_own_derivative_not_eq_21s() -> None:
    """Primal–dual Newton's Jacobian is eq. 21's; with a law of the user's, the default
    (auto) inner solver is Newton on the law's own derivative, and converges to the answer
    of that law (here: half μ, which the shipped law gives with μ halved); asking for
    primal–dual explicitly is one line."""
    from solver.config import InputError

    cfg = config.load("paper-slip").with_overrides(
        {"plate.nx": 16, "plate.ny": 8, "material.theta": 30.0}
    )
    law = _HalvedFriction(friction.GaussQuadrature())
    assert not friction.has_dual_tangent(law)
    assert friction.has_dual_tangent(friction.RegularisedFriction(friction.GaussQuadrature()))
    mine = simulation.run(cfg, model_options={"friction_law": law}, quiet=True)
    halved = cfg.with_overrides({"contact.mu": 0.5 * cfg["contact"]["mu"]})
    reference = simulation.run(halved, quiet=True)
    assert mine.summary["converged"] and mine.summary["slip_area_fraction"] > 0
    rx, ry = mine.summary["reaction_right"]["x"], reference.summary["reaction_right"]["x"]
    assert abs(rx - ry) <= 1e-6 * abs(ry)
    explicit = cfg.with_overrides({"solver.inner": "primal-dual"})
    with pytest.raises(InputError, match="not that of the friction law _HalvedFriction"):
        simulation.run(explicit, model_options={"friction_law": _HalvedFriction(
            friction.GaussQuadrature())}, quiet=True)  # fmt: skip


@pytest.mark.serial_only
def test_the_custom_law_demo_runs_serially_and_on_two_ranks() -> None:
    """demos/custom_law.py: its law with mu1 = 0 is the shipped one (it asserts so), mu1 > 0
    changes the answer; 1 and 2 ranks print the same table."""
    import os
    import subprocess
    import sys

    from conftest import ROOT

    outputs = []
    for ranks in (1, 2):
        cmd = [sys.executable, str(ROOT / "demos" / "custom_law.py")]
        if ranks > 1:
            cmd = ["mpirun", "-n", str(ranks), *cmd]
        env = {**os.environ, "CI": "1", "PYTHONPATH": str(ROOT)}
        done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900, cwd=ROOT)
        assert done.returncode == 0, done.stderr[-3000:]
        outputs.append(done.stdout)
    tables = [
        [line for line in out.splitlines() if line[:11].strip()[:1].isdigit()] for out in outputs
    ]
    assert len(tables[0]) == 3 and tables[0] == tables[1]
    dissipation = [float(row.split()[-1]) for row in tables[0]]
    assert dissipation[0] != dissipation[1] != dissipation[2]
