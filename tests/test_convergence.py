"""Mesh convergence (solver/convergence.py): observed orders, Richardson, the converge command.

The shear-lag closed form comes from solver/reference.py (``shear_lag``,
``pull_out_case``), not copied.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import cli
from dolfinx import fem
from mpi4py import MPI

from solver import config, convergence, nonlinear, postprocess, reference, simulation
from solver.reference import pull_out_case, shear_lag

L, U = reference.PULL_OUT_LENGTH, reference.PULL_OUT_DISPLACEMENT

# --- observed orders and Richardson on sequences of known order ------------------------------


@pytest.mark.parametrize("p", [1.0, 2.0])
def test_richardson_recovers_a_known_limit(p: float) -> None:
    h = 10.0 / 2.0 ** np.arange(4)
    values = list(3.0 + 0.7 * h**p)
    assert convergence.observed_orders(values) == pytest.approx([p, p], rel=1e-12)
    e = convergence.extrapolate(values)
    assert e["asymptotic"] is True
    assert e["value"] == pytest.approx(3.0, rel=1e-12)
    assert e["error_estimate"] == pytest.approx(1.25 * 0.7 * h[-1] ** p, rel=1e-12)


def test_non_asymptotic_sequences_get_no_value() -> None:
    alternating = [1.0, 1.2, 1.1, 1.15]
    e = convergence.extrapolate(alternating)
    assert e["asymptotic"] is False and e["value"] is None
    assert "alternate" in e["note"]
    assert e["finest"] == 1.15 and e["last_change"] == pytest.approx(0.05)
    drifting = [1.0, 1.5, 1.75, 1.775]  # orders 1 then 3.3: not asymptotic
    e = convergence.extrapolate(drifting)
    assert e["asymptotic"] is False and e["value"] is None
    assert "disagree" in e["note"]
    three = convergence.extrapolate([1.0, 1.5, 1.75])
    assert three["asymptotic"] is False and "not confirmed" in three["note"]


def test_band_from_edge_interpolates_the_crossing() -> None:
    d = np.linspace(0.0, 10.0, 11)
    slip = np.maximum(5.0 - d, 0.0) ** 2  # crosses 4 at d = 3
    assert convergence.band_from_edge(d, slip, 4.0) == pytest.approx(3.0)
    assert convergence.band_from_edge(d, slip, 100.0) == 0.0
    assert convergence.band_from_edge(d, slip + 1.0, 0.5) == 10.0
    # a second band beyond the first crossing does not count
    assert convergence.band_from_edge(d, np.where(d > 7, 9.0, slip), 4.0) == pytest.approx(3.0)


# --- the shear-lag closed form: observed orders ----------------------------------------------


def _pull_out(nx: int) -> dict[str, float]:
    """The regularised pull-out (p = η frozen) on nx × 2 quadrilaterals: errors of Rx, the
    dissipation, the largest slip and the slip length against the closed form."""
    cfg = pull_out_case("quadrilateral", "regularised").with_overrides({"plate.nx": nx})
    model = simulation.build_model(cfg)
    newton = nonlinear.NewtonSolver(
        model.residual,
        model.jacobian,
        model.u,
        model.bcs,
        atol_factor=1e-10,
        objective=fem.form(model.energy),
    )
    try:
        model.lift_boundary_values()
        _, reason, _ = newton.solve()
    finally:
        newton.destroy()
    assert reason > 0, nonlinear.reason_name(reason)
    e, eta, mu = cfg["material"]["thickness"], cfg["contact"]["eta"], cfg["contact"]["mu"]
    width = cfg["plate"]["width"]
    k1, k2 = (e * layer.knockdown * layer.E1 for layer in model.layers)
    tau = mu * eta
    ell, _, _ = shear_lag(k1=k1, k2=k2, tau=tau, length=L, pull=U)
    compliance = 1.0 / k1 + 1.0 / k2
    exact = {  # N₁(L) = k₁c + τℓ with c = τℓ/k₂; ū = τξ²(1/k₁ + 1/k₂)/2 on the slip length
        "reaction_right_x": width * (k1 * tau * ell / k2 + tau * ell),
        "friction_dissipation": width * tau**2 * compliance * ell**3 / 6.0,
        "max_slip": tau * ell**2 * compliance / 2.0,
        "slip_length": ell,
    }
    s = postprocess.summarise(model)
    comm = MPI.COMM_WORLD
    slip = postprocess.interpolate(model.W, model.slip, "slip")
    n = model.W.dofmap.index_map.size_local
    x = model.W.tabulate_dof_coordinates()[:n]
    size = np.linalg.norm(slip.x.array.reshape(-1, 2)[:n], axis=1)
    row = np.abs(x[:, 1]) < 1e-9  # the nodes of the edge y = 0, from x = L inwards
    xs = np.concatenate(comm.allgather(x[row, 0]))
    ss = np.concatenate(comm.allgather(size[row]))
    order = np.argsort(-xs)
    ell_h = convergence.band_front(L - xs[order], ss[order], eps=cfg["contact"]["eps"])
    found = {
        "reaction_right_x": s["reaction_right"]["x"],
        "friction_dissipation": s["friction_dissipation"],
        "max_slip": s["max_slip"],
        "slip_length": ell_h,
    }
    return {k: abs(found[k] - exact[k]) for k in exact}


def test_shear_lag_orders() -> None:
    """P1 is nodally exact for a bar under a given load; the load error sits in the element
    that holds the stick/slip front, O(τh) over a length h, so the nodal values, Rx, the
    dissipation, the largest slip and the slip length err by O(h²), with a constant that
    depends on where the front falls in its element (so that errors on meshes of ratio 2 need
    not decrease monotonically).  Over a ratio of 4 in h the observed order is at least 1.5."""
    coarse, fine = _pull_out(45), _pull_out(180)
    for q in coarse:
        order = math.log(coarse[q] / fine[q]) / math.log(4.0)
        assert order >= 1.5, (q, coarse[q], fine[q], order)


# --- a slip measure that converges ------------------------------------------------------------


def _summaries(base, meshes) -> list[dict]:
    """The summaries of ``base`` solved on each (nx, ny) of ``meshes``."""
    return [
        simulation.run(base.with_overrides({"plate.nx": nx, "plate.ny": ny}), quiet=True).summary
        for nx, ny in meshes
    ]


def test_clear_slip_area_converges_faster_than_the_eps_count() -> None:
    """paper-slip at η = 0.5 MPa (a band of about 50 mm, resolved by the third mesh): the area
    where |ū| ≥ 10ε settles at order > 1.5, while the count of |ū| ≥ ε still moves by more."""
    base = config.load("paper-slip").with_overrides({"contact.eta": 0.5})
    rows = _summaries(base, ((9, 5), (18, 10), (36, 20)))
    clear = [r["clear_slip_area_fraction"] for r in rows]
    eps_count = [r["slip_area_fraction"] for r in rows]
    (order,) = convergence.observed_orders(clear)
    assert order is not None and order > 1.5
    assert abs(clear[2] - clear[1]) < abs(eps_count[2] - eps_count[1])
    assert all(r["slip_area_points"] == "quadrature" for r in rows)
    assert all(r["clear_slip_threshold_mm"] == pytest.approx(1e-4) for r in rows)


def test_active_area_converges_under_refinement() -> None:
    """paper-slip at θ = 30° on 34 × 19, 68 × 38, 136 × 76 (the front inside the first row of
    elements on the first mesh): the area where the recovered Coulomb bound is active changes
    monotonically and by at least 2.5 times less per halving (order > 1.3), while the count of
    |ū| ≥ ε at the Gauss points still moves by more than twice as much as it does."""
    base = config.load("paper-slip").with_overrides({"material.theta": 30.0})
    rows = _summaries(base, ((34, 19), (68, 38), (136, 76)))
    active = [r["active_area_fraction"] for r in rows]
    eps_count = [r["slip_area_fraction"] for r in rows]
    (order,) = convergence.observed_orders(active)
    assert order is not None and order > 1.3, active
    assert abs(active[2] - active[1]) < 0.5 * abs(eps_count[2] - eps_count[1])


def test_exact_friction_reports_one_point_set() -> None:
    cfg = config.load("paper-slip").with_overrides(
        {"plate.nx": 17, "plate.ny": 10, "contact.friction": "exact"}
    )
    s = simulation.run(cfg, quiet=True).summary
    assert s["slip_area_points"] == s["coulomb"]["points"] == "vertices"
    assert s["slip_area_fraction"] == pytest.approx(s["coulomb"]["slip_fraction"], abs=1e-12)
    assert 0.0 < s["slip_area_fraction"] < 1.0


# --- the study, on 1 and 2 ranks, and the command ------------------------------------------


def _small() -> config.Config:
    return config.load("paper-slip").with_overrides({"plate.nx": 6, "plate.ny": 4})


def test_study_same_on_all_ranks_as_serial() -> None:
    world = convergence.study(_small(), levels=3, comm=MPI.COMM_WORLD)
    serial = convergence.study(_small(), levels=3, comm=MPI.COMM_SELF)
    for a, b in zip(world["levels"], serial["levels"], strict=True):
        for q in ("cells", "dofs", "nx", "ny"):
            assert a[q] == b[q]
        for q in convergence.QUANTITIES:
            assert a[q] == pytest.approx(b[q], rel=1e-9, abs=1e-12), q
    assert world["observed_order"].keys() == set(convergence.QUANTITIES)


def test_study_levels_start_from_the_previous_level() -> None:
    """By default each level starts from the previous level's solution (nested iteration), with
    the cold-start answers to the solver's tolerance and fewer Newton steps on the fine levels;
    solver.grid_sequence = 0 asks for cold starts."""
    cfg = config.load("paper-slip").with_overrides({"plate.nx": 17, "plate.ny": 10})
    nested = convergence.study(cfg, levels=3)
    cold = convergence.study(cfg.with_overrides({"solver.grid_sequence": 0}), levels=3)
    assert nested["nested"] is True and cold["nested"] is False
    assert [r["initial"] for r in nested["levels"]] == ["cold", "previous level", "previous level"]
    assert {r["initial"] for r in cold["levels"]} == {"cold"}
    tol = cfg["solver"]["outer_tol"]
    for a, b in zip(nested["levels"], cold["levels"], strict=True):
        assert a["reaction_right_x"] == pytest.approx(b["reaction_right_x"], rel=tol / 10)
        assert a["friction_dissipation"] == pytest.approx(b["friction_dissipation"], rel=tol)
    fine = [
        sum(np.atleast_1d(r["newton_iterations"]))
        for r in (nested, cold)
        for r in [r["levels"][-1]]
    ]
    assert fine[0] < fine[1], fine


@pytest.mark.serial_only
def test_converge_command(tmp_path) -> None:
    out = tmp_path / "conv"
    args = ("converge", "paper-slip", "--nx", "6", "--ny", "4", "--levels", "3", "--out")
    r = cli(*args, str(out))
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("level ") == 3
    record = json.loads((out / convergence.CONVERGENCE_FILE).read_text())
    assert (out / convergence.CONVERGENCE_PICTURE).stat().st_size > 10_000
    keys = {"nx", "ny", "cells", "dofs", "h_mm", "reaction_right_x", "friction_dissipation"}
    keys |= {"slip_area_fraction", "max_slip", "slip_band_width_mm", "wall_time_s"}
    assert [(row["nx"], row["ny"]) for row in record["levels"]] == [(6, 4), (12, 8), (24, 16)]
    assert all(keys <= set(row) for row in record["levels"])
    for q in convergence.QUANTITIES:
        e = record["extrapolated"][q]
        assert {"value", "error_estimate", "asymptotic"} <= set(e)
        if not e["asymptotic"]:  # said on the screen too, with no precise-looking number
            assert e["value"] is None and f"{q}: not asymptotic" in r.stdout


@pytest.mark.serial_only
@pytest.mark.parametrize(
    "extra", [("--levels", "2"), ("--mesh", "x.msh"), ("--eta", "-1"), ("--levels", "40")]
)
def test_converge_bad_input(tmp_path, extra) -> None:
    out = tmp_path / "bad"
    r = cli("converge", "paper-slip", *extra, "--out", str(out))
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not out.exists()


def test_band_front_from_the_quadratic_growth() -> None:
    d = np.linspace(0.0, 40.0, 4001)
    slip = 0.01 * np.maximum(12.5 - d, 0.0) ** 2 + 1e-7  # a front at 12.5 mm
    assert convergence.band_front(d, slip, eps=1e-5) == pytest.approx(12.5, abs=1e-3)
    assert convergence.band_front(d, slip, eps=2.0) == 0.0  # the edge does not slide


# --- convergence in the load step ----------------------------------------------------------------


def _return_map(eps: float):
    """friction.slip_return as a function of the trial slip x (numpy, 2 components): the UFL
    expression evaluated on one cell with x a Constant."""
    from dolfinx import default_scalar_type
    from dolfinx import mesh as dmesh

    from solver import friction

    square = dmesh.create_unit_square(MPI.COMM_SELF, 1, 1)
    x = fem.Constant(square, np.zeros(2, dtype=default_scalar_type))
    expr = fem.Expression(friction.slip_return(x, eps), np.zeros((1, 2)))
    cells = np.zeros(1, dtype=np.int32)

    def slip(trial: np.ndarray) -> np.ndarray:
        x.value[:] = trial
        return expr.eval(square, cells).reshape(2)

    return slip


def test_return_map_is_first_order_through_the_switch() -> None:
    """One spring–slider (tangential spring of stiffness μp/ε, Coulomb slider) whose end moves
    along a half circle of radius R = 10ε: it sticks until |ū| = ε, then slides with |x| = ε and
    x turning towards the motion, ẋ = u̇ − (x·u̇) x/ε².  The return map is backward Euler on this
    flow rule, so the irreversible slip at the end errs by O(Δt), through the stick→slip switch
    inside a step and for steps that slide by 4ε to 0.5ε alike.  The reference is RK4 on the
    flow rule from the exact switch time (2 asin(ε/2R)/ω)."""
    eps, radius, omega = 0.01, 0.1, math.pi

    def path(t: float) -> np.ndarray:
        return radius * np.array([math.sin(omega * t), 1.0 - math.cos(omega * t)])

    def rate(t: float) -> np.ndarray:
        return radius * omega * np.array([math.cos(omega * t), math.sin(omega * t)])

    def flow(t: float, x: np.ndarray) -> np.ndarray:
        return rate(t) - max(float(x @ rate(t)), 0.0) * x / eps**2

    t_on = 2.0 * math.asin(eps / (2.0 * radius)) / omega
    x, t, m = path(t_on), t_on, 20000
    h = (1.0 - t_on) / m
    for _ in range(m):
        k1 = flow(t, x)
        k2 = flow(t + h / 2, x + h / 2 * k1)
        k3 = flow(t + h / 2, x + h / 2 * k2)
        k4 = flow(t + h, x + h * k3)
        x, t = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + h
    exact = path(1.0) - x
    slip_return = _return_map(eps)
    errors = []
    for n in (8, 16, 32, 64):
        up = np.zeros(2)
        for k in range(1, n + 1):
            up = up + slip_return(path(k / n) - up)
        errors.append(float(np.linalg.norm(up - exact)))
    orders = [math.log2(a / b) for a, b in zip(errors, errors[1:], strict=False)]
    assert orders == pytest.approx([1.0, 1.0, 1.0], abs=0.03), (errors, orders)


def _bias_small(**overrides) -> config.Config:
    """The shipped bias-extension case on 8 × 4 cells."""
    base = {"plate.nx": 8, "plate.ny": 4, "forming.steps": 2, "solver.atol_factor": 1e-10}
    return config.load("bias-extension").with_overrides({**base, **overrides})


def test_step_study_of_a_stuck_plate_is_exact() -> None:
    """μ = 100: the interlayer shear stays far below μp, every point sticks, the friction term is
    the spring μp|ū|²/2ε with no irreversible slip, and the state at the last step is the
    equilibrium at the final load whatever the path: the step error vanishes (order ∞), so the
    levels agree to round-off and nothing dissipates.  (Without friction, μ = 0, each layer is a
    single yarn family over a soft matrix, a near-mechanism whose equilibrium the path selects:
    the force then moves by several % with the step count, so μ = 0 is not a reference.)"""
    record = convergence.step_study(_bias_small(**{"contact.mu": 100.0}), steps_levels=3)
    rows = record["steps_levels"]
    assert [row["steps"] for row in rows] == [2, 4, 8]
    for q in ("force", "central_shear_angle_deg", "max_shear_angle_deg"):
        values = [row[q] for row in rows]
        assert max(values) - min(values) <= 1e-9 * abs(values[-1]), (q, values)
    assert all(row["friction_dissipation"] == 0.0 for row in rows)
    assert all(row["slip_fraction"] == 0.0 for row in rows)
    e = record["extrapolated"]["friction_dissipation"]
    assert e["asymptotic"] is True and e["value"] == 0.0


def test_step_study_same_on_all_ranks_as_serial() -> None:
    cfg = _bias_small()
    world = convergence.step_study(cfg, steps_levels=3, comm=MPI.COMM_WORLD)
    serial = convergence.step_study(cfg, steps_levels=3, comm=MPI.COMM_SELF)
    assert world["quantities"] == serial["quantities"]
    for a, b in zip(world["steps_levels"], serial["steps_levels"], strict=True):
        assert a["steps"] == b["steps"] and a["step_cuts"] == b["step_cuts"]
        for q in world["quantities"]:
            assert a[q] == pytest.approx(b[q], rel=1e-7, abs=1e-12), q
        for q in ("points", "sliding_points", "onset_steps"):
            assert a[q] == b[q], q
    last = world["steps_levels"][-1]
    assert last["friction_dissipation"] > 0.0  # friction is active
    assert 0 < last["sliding_points"] < last["points"] == 8 * 4 * 4  # 2 × 2 Gauss points
    assert 1 <= last["onset_steps"] <= last["steps"]


@pytest.mark.serial_only
def test_converge_steps_levels_command(tmp_path) -> None:
    out = tmp_path / "steps"
    args = ("converge", "bias-extension", "--nx", "8", "--ny", "4", "--steps", "2")
    r = cli(*args, "--steps-levels", "3", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert len([line for line in r.stdout.splitlines() if line.startswith("level ")]) == 3
    record = json.loads((out / convergence.CONVERGENCE_FILE).read_text())
    assert (out / convergence.CONVERGENCE_PICTURE).stat().st_size > 10_000
    assert "levels" not in record and record["study"] == "steps"
    rows = record["steps_levels"]
    assert [row["steps"] for row in rows] == [2, 4, 8]
    assert [row["dt"] for row in rows] == [0.5, 0.25, 0.125]
    keys = {"steps", "dt", "force", "central_shear_angle_deg", "max_shear_angle_deg"}
    keys |= {"slip_fraction", "friction_dissipation", "wall_time_s"}
    assert all(keys <= set(row) for row in rows)
    assert (
        set(record["observed_order"])
        == set(record["quantities"])
        == keys
        - {
            "steps",
            "dt",
            "wall_time_s",
        }
    )
    for q in record["quantities"]:
        e = record["extrapolated"][q]
        assert {"value", "error_estimate", "asymptotic", "note"} <= set(e) or e["asymptotic"]
        if not e["asymptotic"]:  # said on the screen too, with no precise-looking number
            assert e["value"] is None and f"{q}: not asymptotic" in r.stdout


@pytest.mark.serial_only
@pytest.mark.parametrize(
    "case, extra",
    [
        ("bias-extension", ("--steps-levels", "3", "--levels", "3")),  # two studies at once
        ("bias-extension", ("--steps-levels", "2")),  # no order from two step sizes
        ("bias-extension", ("--steps-levels", "7")),  # 30 * 64 steps: below forming.min_step
        ("paper-slip", ("--steps-levels", "3")),  # a static case has no load step
    ],
)
def test_converge_steps_levels_bad_input(tmp_path, case, extra) -> None:
    out = tmp_path / "bad"
    r = cli("converge", case, *extra, "--out", str(out))
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not out.exists()
