"""Forming (solver/forming.py): finite strains, incremental friction, load stepping, bias extension.

Every expected value comes from theory or from an independent computation: the core's linear
model, a rigid motion, a finer load stepping, the serial run, the pin-jointed-net kinematics.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
import ufl
from conftest import cli
from dolfinx import fem
from mpi4py import MPI

from solver import config, forming, meshing, simulation
from solver.model import elastic_energy_density


def _solve(model):
    """The load steps of a forming model, quietly (simulation.solve_steps)."""
    return simulation.solve_steps(forming.Steps(model), log=lambda m: None)


def _norm(comm, x: np.ndarray) -> float:
    return math.sqrt(comm.allreduce(float(x @ x), op=MPI.SUM))


def _owned(model) -> np.ndarray:
    im = model.V.dofmap.index_map
    return model.u.x.array[: im.size_local * model.V.dofmap.index_map_bs]


def _layers(model) -> np.ndarray:
    """The owned values of u¹ and u² on W, the same numbering whatever the model's layout."""
    n = model.W.dofmap.index_map.size_local * model.W.dofmap.index_map_bs
    return np.concatenate([model.layer_displacement(a, f"u{a}").x.array[:n] for a in (1, 2)])


def _bias(**overrides):
    """The shipped bias-extension case on a coarse mesh (tests stay fast)."""
    base = {"plate.nx": 20, "plate.ny": 10}
    return config.load("bias-extension").with_overrides({**base, **overrides})


# --- the model ----------------------------------------------------------------------------------


@pytest.mark.parametrize("theta", [0.0, 30.0])
def test_small_load_equals_linear_model(comm, theta):
    """One load step of the finite-strain model minus the core's linear model is O(load²)."""
    cfg0 = config.load("paper").with_overrides(
        {"plate.nx": 12, "plate.ny": 6, "material.theta": theta, "solver.outer_tol": 1e-10}
    )
    plate = meshing.from_config(cfg0["plate"], comm=comm)
    differences = []
    for d in (8.0, 4.0):
        cfg = cfg0.with_overrides(
            {
                "loading.dirichlet": [
                    {"boundary": "clamped", "layers": [1, 2], "value": [0.0, 0.0]},
                    {"boundary": "loaded", "layers": [1, 2], "value": [d, 0.0]},
                ]
            }
        )
        linear = simulation.run(cfg, comm=comm, plate=plate, quiet=True).model
        finite = forming.build_model(cfg.with_overrides({"forming.steps": 1}), plate=plate)
        _solve(finite)
        diff = _norm(comm, _layers(finite) - _layers(linear))
        differences.append((diff, _norm(comm, _layers(linear))))
    (e1, size1), (e2, size2) = differences
    assert e1 < 0.05 * size1  # the same solution to first order
    order = math.log2(e1 / e2)
    assert abs(order - 2.0) < 0.1, f"difference ratio {e1 / e2:.3f}, order {order:.3f}"


def test_rigid_rotation_is_stress_and_slip_free(comm):
    """A rigid rotation by 40° imposed on both ends: zero strain energy, zero slip, zero force,
    and the rotation everywhere; the linear strain of the same motion is far from zero."""
    cfg = config.load("paper").with_overrides(
        {
            "plate.nx": 12,
            "plate.ny": 6,
            "material.theta": 30.0,
            "forming.steps": 4,
            "solver.outer_tol": 1e-10,
        }
    )
    L, W = cfg["plate"]["length"], cfg["plate"]["width"]
    omega = math.radians(40.0)

    def rotation(t, x):
        c, s = math.cos(t * omega), math.sin(t * omega)
        X, Y = x[0] - 0.5 * L, x[1] - 0.5 * W
        return np.vstack([(c - 1) * X - s * Y, s * X + (c - 1) * Y])

    model = forming.build_model(cfg, comm=comm, path=rotation)
    result = _solve(model)
    last = result.steps[-1]
    # the exact motion, interpolated: the solution must be it
    exact = fem.Function(model.V)
    for a in range(2):
        exact.sub(a).interpolate(lambda x: rotation(1.0, x))
    size = _norm(comm, exact.x.array[: len(_owned(model))])
    assert _norm(comm, _owned(model) - exact.x.array[: len(_owned(model))]) < 1e-8 * size
    # the linear (small-strain) energy of the same displacement: the scale of "not zero"
    prm = model.params
    linear = sum(
        elastic_energy_density(
            ui, S=prm.S[a], kappa=prm.kappa[a], R=model.R, thickness=prm.thickness
        )
        * model.dx
        for a, ui in enumerate((model.u1, model.u2))
    )
    linear_energy = comm.allreduce(fem.assemble_scalar(fem.form(linear)), op=MPI.SUM)
    assert linear_energy > 1e3
    assert abs(last["elastic_energy"]) < 1e-12 * linear_energy
    slip = comm.allreduce(
        fem.assemble_scalar(fem.form(ufl.dot(model.slip, model.slip) * model.dx)), op=MPI.SUM
    )
    assert math.sqrt(slip / (L * W)) < 1e-9 * size
    assert all(s["slip_fraction"] == 0.0 for s in result.steps)
    assert abs(last["max_shear_angle_deg"]) < 1e-6


def test_holding_the_load_changes_nothing(comm):
    """Pull to 30 mm over half the steps, then hold: the sliding stops and nothing creeps (the
    spring of ρ_ε is not reset at each step: the irreversible slip is the state variable)."""
    cfg = _bias(**{"plate.nx": 12, "plate.ny": 6, "forming.steps": 8})
    L = cfg["plate"]["length"]
    d = forming.loaded_displacement(cfg)

    def pull_then_hold(t, x):
        return np.vstack([min(2.0 * t, 1.0) * d * x[0] / L, 0.0 * x[0]])

    model = forming.build_model(cfg, comm=comm, path=pull_then_hold)
    states = []
    result = simulation.solve_steps(
        forming.Steps(model),
        log=lambda m: None,
        on_accept=lambda record, state: states.append(_owned(model).copy()),
    )
    t = [s["load_factor"] for s in result.steps]
    end = next(i for i, ti in enumerate(t) if ti >= 0.5 - 1e-12)  # the pull is complete
    assert len(t) - end - 1 >= 3
    assert result.steps[end]["slip_fraction"] > 0.05
    dissipated = sum(s["dissipation_step"] for s in result.steps[: end + 1])
    assert dissipated > 0
    size = _norm(comm, states[end])
    for s, state in zip(result.steps[end + 1 :], states[end + 1 :], strict=True):
        assert s["slip_fraction"] == 0.0
        assert s["dissipation_step"] < 1e-12 * dissipated
        assert _norm(comm, state - states[end]) < 1e-12 * size


# --- the bias-extension test ---------------------------------------------------------------------


def test_kinematic_formula():
    """γ = π/2 − 2 arccos((D + d)/(√2 D)): 0 at d = 0, 90° at the locking limit (√2 − 1) D,
    and 2d/D radians for small d."""
    H, W = 200.0, 100.0
    D = H - W
    assert forming.kinematic_shear_angle(length=H, width=W, displacement=0.0) == pytest.approx(
        0.0, abs=1e-12
    )
    limit = (math.sqrt(2.0) - 1.0) * D
    locked = forming.kinematic_shear_angle(length=H, width=W, displacement=limit)
    assert locked == pytest.approx(90.0)
    assert forming.kinematic_shear_angle(length=H, width=W, displacement=limit + 1.0) is None
    d = 1e-4
    small = forming.kinematic_shear_angle(length=H, width=W, displacement=d)
    assert small == pytest.approx(math.degrees(2 * d / D), rel=1e-3)


@pytest.mark.parametrize(("length", "nx"), [(200.0, 20), (300.0, 30)])
def test_central_shear_angle_matches_kinematics(comm, length, nx):
    """In the pin-jointed regime (E/G = 1000, sticking layers, γ ≤ 15°) the central-zone shear
    angle follows the kinematic prediction to 1° at every step, for length/width = 2 and 3.

    The continuum is not a pin-jointed net: on Q1 meshes of 20 to 120 cells along the length
    its central angle differs from the kinematic one by 0.04° to 0.9° at γ = 4.7° to 14.7°,
    in both directions, without a trend in the mesh size; 1° bounds that spread.
    """
    D = length - 100.0
    d = 0.12 * D  # γ_kinematic = 14.7°
    cfg = _bias(
        **{
            "plate.length": length,
            "plate.nx": nx,
            "forming.steps": 3,
            "loading.dirichlet": [
                {"boundary": "clamped", "layers": [1, 2], "value": [0.0, 0.0]},
                {"boundary": "loaded", "layers": [1, 2], "value": [d, 0.0]},
            ],
        }
    )
    model = forming.build_model(cfg, comm=comm)
    result = _solve(model)
    for s in result.steps:
        assert s["slip_fraction"] == 0.0  # the crossovers are pinned
        kin = s["kinematic_shear_angle_deg"]
        assert s["central_shear_angle_deg"] == pytest.approx(kin, abs=1.0)
    assert result.steps[-1]["kinematic_shear_angle_deg"] == pytest.approx(14.74, abs=0.01)


def test_load_step_convergence(comm):
    """With sliding layers the answer depends on the path: as the load steps halve, the final
    displacements approach those of 64 steps, and the force-displacement curve does not move."""
    cfg = _bias(**{"plate.nx": 12, "plate.ny": 6, "solver.atol_factor": 1e-10})
    plate = meshing.from_config(cfg["plate"], comm=comm)
    runs = {}
    for steps in (8, 16, 32, 64):
        model = forming.build_model(cfg.with_overrides({"forming.steps": steps}), plate=plate)
        result = _solve(model)
        runs[steps] = (_owned(model).copy(), result.steps)
    reference, ref_steps = runs[64]
    assert ref_steps[-1]["slip_fraction"] > 0.05  # friction is active: the path matters
    errors = [_norm(comm, runs[n][0] - reference) / _norm(comm, reference) for n in (8, 16, 32)]
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] < 1e-4
    for n in (8, 16, 32):  # the same curve at the common load levels
        for s in runs[n][1]:
            k = round(s["load_factor"] * 64) - 1
            assert s["force"]["x"] == pytest.approx(ref_steps[k]["force"]["x"], rel=1e-4)


def test_parallel_equals_serial(comm):
    """The run on all ranks gives the serial run's forces and angles (each rank redoes it alone)."""
    cfg = _bias(**{"plate.nx": 12, "plate.ny": 6, "forming.steps": 4})
    here = _solve(forming.build_model(cfg, comm=comm))
    alone = _solve(forming.build_model(cfg, comm=MPI.COMM_SELF))
    for a, b in zip(here.steps, alone.steps, strict=True):
        assert a["force"]["x"] == pytest.approx(b["force"]["x"], rel=1e-7)
        assert a["central_shear_angle_deg"] == pytest.approx(b["central_shear_angle_deg"], rel=1e-7)
        assert a["max_shear_angle_deg"] == pytest.approx(b["max_shear_angle_deg"], rel=1e-7)
        assert a["slip_fraction"] == pytest.approx(b["slip_fraction"], abs=1e-12)


# --- the command line --------------------------------------------------------------------------


@pytest.mark.serial_only
def test_cli_bias_extension(tmp_path):
    out = tmp_path / "be"
    args = ("--nx", "16", "--ny", "8", "--steps", "12", "--out", str(out))
    proc = cli("run", "bias-extension", *args)
    assert proc.returncode == 0, proc.stderr
    steps = re.findall(r"^step +\d+: load .*max gamma", proc.stdout, flags=re.M)
    assert len(steps) >= 12  # one line per accepted step
    assert "locking angle" in proc.stdout  # 40° is passed at the end
    s = json.loads((out / "summary.json").read_text())
    assert len(s["steps"]) == len(steps)
    assert s["force_displacement"][-1][0] == pytest.approx(30.0)
    assert s["force_displacement"][-1][1] == pytest.approx(s["steps"][-1]["force"]["x"])
    assert s["kinematic_shear_angle_deg"] == pytest.approx(
        forming.kinematic_shear_angle(length=200.0, width=100.0, displacement=30.0)
    )
    assert abs(s["central_shear_angle_deg"] - s["kinematic_shear_angle_deg"]) < 5.0
    figures = ("force_displacement.png", "shear_angle_maps.png", "central_shear_angle.png")
    for name in (*figures, "forming.xdmf", "fields.xdmf"):
        assert (out / name).is_file()
    times = re.findall(r'<Time Value="([^"]+)"', (out / "forming.xdmf").read_text())
    assert len(set(times)) == len(steps)


@pytest.mark.serial_only
def test_cli_forming_refuses_exact_friction(tmp_path):
    proc = cli("run", "bias-extension", "--friction", "exact", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "forming" in proc.stderr
    assert not (tmp_path / "x" / "summary.json").exists()
