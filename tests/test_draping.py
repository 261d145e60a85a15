"""Draping (solver/draping.py): the two-layer membrane in space, its tools and its checks.

Every expected value comes from theory or from an independent computation: the in-plane forming
model, a rigid motion, the mould's symmetry, the serial run, the pin-jointed net.
"""

from __future__ import annotations

import json
import math
import re
from importlib import resources

import numpy as np
import pytest
import ufl
from conftest import cli
from dolfinx import fem, la
from mpi4py import MPI

from solver import config, draping, forming, simulation


def _component(model, expr, comm) -> np.ndarray:
    """A scalar UFL expression at the owned nodes of a P1 space of ``model``."""
    V = fem.functionspace(model.mesh, ("Lagrange", 1))
    f = fem.Function(V)
    f.interpolate(fem.Expression(expr, V.element.interpolation_points()))
    return f.x.array[: V.dofmap.index_map.size_local].copy()


def _quiet(message: str) -> None:
    pass


def test_flat_limit_equals_in_plane_forming(comm):
    """No punch, in-plane loading: the membrane in space is the 2D forming model (the bias
    extension, two load steps into sliding) to round-off, with no out-of-plane motion."""
    cfg = config.load("bias-extension").with_overrides(
        {
            "plate.nx": 8,
            "plate.ny": 4,
            "forming.steps": 3,
            "draping.viscosity": 0.0,  # the proximal term moves u by the outer tolerance
            "loading.dirichlet": [
                {"boundary": "clamped", "layers": [1, 2], "value": [0.0, 0.0]},
                {"boundary": "loaded", "layers": [1, 2], "value": [24.0, 0.0]},
            ],
        }
    )
    plate = draping.blank(cfg, comm=comm)  # one mesh for both models
    flat = forming.FormingModel(plate, cfg)
    a = simulation.solve_steps(forming.Steps(flat), log=_quiet)
    space = draping.DrapingModel(plate, cfg)
    b = simulation.solve_steps(draping.Steps(space), log=_quiet)
    assert max(s["slip_fraction"] for s in a.steps) > 0.05  # friction is really at work
    scale = max(np.max(np.abs(_component(flat, flat.u1[0], comm))), 1.0)
    for k in range(2):
        for u2d, u3d in ((flat.u1, space.u1), (flat.u2, space.u2)):
            diff = _component(flat, u2d[k], comm) - _component(space, u3d[k], comm)
            err = comm.allreduce(float(np.max(np.abs(diff), initial=0.0)), op=MPI.MAX)
            assert err < 1e-9 * scale
    for u3d in (space.u1, space.u2):
        w = comm.allreduce(float(np.max(np.abs(_component(space, u3d[2], comm)))), op=MPI.MAX)
        assert w < 1e-12 * scale
    for sa, sb in zip(a.steps, b.steps, strict=True):
        assert sb["slip_fraction"] == pytest.approx(sa["slip_fraction"], abs=1e-12)
        assert sb["max_shear_angle_deg"] == pytest.approx(sa["max_shear_angle_deg"], rel=1e-8)
        assert sb["elastic_energy"] == pytest.approx(sa["elastic_energy"], rel=1e-8)


def _hemisphere(**overrides):
    base = {"plate.nx": 11, "plate.ny": 11, "forming.steps": 4, "draping.stroke": 8.0}
    return config.load("hemisphere").with_overrides({**base, **overrides})


def test_rigid_motion_is_stress_and_slip_free(comm):
    """A large rigid motion of the blank (both layers): no strain, no stress, no bending, no
    slip, the natural pressure η; the residual of the forces vanishes."""
    cfg = _hemisphere(**{"draping.stroke": 0.0})
    cfg = cfg.with_overrides({"loading.dirichlet": []})
    model = draping.DrapingModel(draping.blank(cfg, comm=comm), cfg)
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    angle = math.radians(70.0)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    Q = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
    shift = np.array([3.0, -4.0, 12.0])
    for layer in range(2):
        space, dofs = model.V.sub(layer).collapse()
        X = space.tabulate_dof_coordinates()
        X[:, 2] = 0.0
        rigid = (X @ Q.T + shift - X).ravel()
        assert len(rigid) == len(dofs)
        model.u.x.array[dofs] = rigid
    model.u.x.scatter_forward()
    model.u_old.x.array[:] = model.u.x.array  # at rest in that position

    def total(form):
        return comm.allreduce(fem.assemble_scalar(fem.form(form)), op=MPI.SUM)

    assert abs(total(model.elastic)) < 1e-18 * 1e6
    assert abs(total(model.stabilisation)) < 1e-12
    assert abs(total(ufl.dot(model.slip, model.slip) * model.dx)) < 1e-20
    e1, e2 = model.fibre_strains()
    assert abs(total((e1**2 + e2**2) * model.dx)) < 1e-24
    assert abs(total(model.shear_ufl**2 * model.dx)) < 1e-16
    p = fem.Function(model.P)
    model.update_pressure(p)
    assert np.allclose(p.x.array, cfg["contact"]["eta"], rtol=1e-13)

    def residual_norm() -> float:
        b = fem.assemble_vector(model.residual)
        b.scatter_reverse(la.InsertMode.add)
        n = model.V.dofmap.index_map.size_local * model.V.dofmap.index_map_bs
        return math.sqrt(comm.allreduce(float(np.sum(b.array[:n] ** 2)), op=MPI.SUM))

    rigid_residual = residual_norm()
    # the same motion after a uniform 0.1 % stretch: the forces of a real strain, for scale
    for layer in range(2):
        space, dofs = model.V.sub(layer).collapse()
        X = space.tabulate_dof_coordinates()
        X[:, 2] = 0.0
        model.u.x.array[dofs] = ((1.001 * X) @ Q.T + shift - X).ravel()
    model.u.x.scatter_forward()
    assert rigid_residual < 1e-10 * residual_norm()  # round-off: ε_mach times the stiffness


def test_force_holder_presses_the_flat_flange_with_its_force(comm):
    """holder = "force" closes the rigid holder onto the flat blank with the squeeze of
    holder_force: the blank lifted by half the squeeze (its equilibrium between the two equal
    penalties) is pressed with holder_force by the holder and by the die."""
    cfg = _hemisphere()
    model = draping.DrapingModel(draping.blank(cfg, comm=comm), cfg)
    gap = float(model.holder_gap.value)
    assert gap < 0.0  # the holder's face above the die's: a squeeze
    for layer in range(2):
        _, dofs = model.V.sub(layer).sub(2).collapse()
        model.u.x.array[dofs] = -0.5 * gap
    model.u.x.scatter_forward()
    die = model.tools[1]
    die_force = comm.allreduce(
        fem.assemble_scalar(fem.form(die["p"] * die["n"][2] * model.dx)), op=MPI.SUM
    )
    force = cfg["draping"]["holder_force"]
    assert model.holder_force() == pytest.approx(force, rel=1e-9)
    assert die_force == pytest.approx(-force, rel=1e-9)


def _drape(cfg, comm):
    """The draping run of ``cfg`` (no pin-jointed net), quietly."""
    steps = draping.Steps(draping.build_model(cfg, comm=comm), kinematics=False)
    return simulation.run_steps(steps, quiet=True)


@pytest.fixture(scope="module")
def hemisphere_run():
    cfg = _hemisphere()
    comm = MPI.COMM_WORLD
    sim = _drape(cfg, comm)
    return cfg, sim


def _cell_map(model, values):
    """(centroid x, y relative to the centre, value) of the owned cells, gathered everywhere."""
    comm = model.mesh.comm
    n = model.mesh.topology.index_map(2).size_local
    X = model.Q.tabulate_dof_coordinates()[:n, :2] - np.array(model.centre)
    rows = comm.allgather(np.column_stack([X, values[:n]]))
    return np.concatenate(rows)


def test_hemisphere_0_90_shear_map_has_the_four_fold_symmetry(hemisphere_run):
    """0/90 over the hemisphere: |γ| is unchanged by the quarter turn and by x ↔ y, and γ = 0
    on the cells along the fibre lines through the pole (the mirror lines of the set-up)."""
    cfg, sim = hemisphere_run
    model = sim.model
    gamma = draping.Probes(model)
    gamma.measure(90.0)
    cells = _cell_map(model, gamma.gamma.x.array)
    key = {tuple(np.round(c[:2], 6)): abs(c[2]) for c in cells}
    big = max(key.values())
    assert big > 1.0  # the blank is really sheared
    for (x, y), g in key.items():
        for image in ((-y, x), (y, x), (-x, y)):
            assert abs(key[tuple(np.round(image, 6) + 0.0)] - g) < 1e-6 * big
    axis = [g for (x, y), g in key.items() if abs(x) < 1e-9 or abs(y) < 1e-9]
    assert len(axis) > 0 and max(axis) < 1e-6 * big
    d = sim.summary["draping"]
    assert len(d["punch_stroke_mm"]) == len(d["punch_force_N"]) >= 4
    assert d["punch_stroke_mm"][-1] == pytest.approx(8.0)
    assert all(f > 0 for f in d["punch_force_N"])
    assert d["max_tool_penetration_mm"] < 0.05


def test_stabilisation_share_is_below_one_percent(hemisphere_run):
    """The issue's bound: stabilisation (hinge bending + proximal term) < 1 % of the energy at
    every converged step, reported per step in the draping block; each step ends with its
    proximal force below 1e-3 of the elastic forces."""
    _, sim = hemisphere_run
    d = sim.summary["draping"]
    assert d["stabilisation_energy_fraction"] < 0.01
    per_step = d["stabilisation_energy_fraction_per_step"]
    assert len(per_step) == len(sim.result.steps) and max(per_step) < 0.01
    assert max(per_step) == d["stabilisation_energy_fraction"]
    assert all(s["proximal_force_ratio"] <= draping.PROXIMAL_RTOL for s in sim.result.steps)


def test_steps_converge_in_few_newton_iterations(hemisphere_run):
    """Pseudo-transient continuation from the preform (issue 27): the 8 mm stroke in 4 steps
    on 11 × 11 takes a few linear solves per step (the proximal outer loop took 500 for the
    first step on 16 × 16), and the pressure loop that follows finds each step converged."""
    _, sim = hemisphere_run
    steps = sim.result.steps
    assert sim.summary["newton_iterations"] <= 15 * len(steps)
    assert all(s["outer_iterations"] == 1 and s["newton_iterations"] == 0 for s in steps)


def test_probe_samples_both_fields_alike(comm):
    """A uniform simple shear u¹ = u² = (s Y, 0, 0) has γ = atan s everywhere: the probe's
    point value and its disc average (the same samples as the net's) both give it, and so does
    the Gauss disc average of the former key."""
    cfg = _hemisphere()
    model = draping.DrapingModel(draping.blank(cfg, comm=comm), cfg)
    s = 0.2
    X = ufl.SpatialCoordinate(model.mesh)
    shear = ufl.as_vector([s * X[1], 0.0, 0.0])
    for layer in range(2):
        space, dofs = model.V.sub(layer).collapse()
        f = fem.Function(space)
        f.interpolate(fem.Expression(shear, space.element.interpolation_points()))
        model.u.x.array[dofs] = f.x.array
    model.u.x.scatter_forward()
    probes = draping.Probes(model)
    point, disc = probes.probe_values()
    expected = math.degrees(math.atan(s))
    assert point == pytest.approx(expected, rel=1e-10)
    assert disc == pytest.approx(expected, rel=1e-10)
    out = probes.measure(90.0)
    assert out["shear_angle_at_probe_gauss_disc_deg"] == pytest.approx(expected, rel=1e-10)
    assert probes.disc_samples > 100


def test_parallel_equals_serial(comm, hemisphere_run):
    """The run on all ranks gives the serial run's punch forces and shear angles."""
    cfg, sim = hemisphere_run
    alone = _drape(cfg, MPI.COMM_SELF)
    a, b = sim.summary["draping"], alone.summary["draping"]
    assert a["punch_force_N"] == pytest.approx(b["punch_force_N"], rel=1e-7)
    for key in ("max_shear_angle_deg", "shear_angle_at_probe_deg"):
        assert a[key] == pytest.approx(b[key], rel=1e-7)
    assert a["slip_area_fraction"] == pytest.approx(b["slip_area_fraction"], abs=1e-12)


@pytest.fixture(scope="module")
def deep_run():
    """A soft fabric (G₁₂ = 1 MPa, E/G = 10⁴) formed to 20 mm, where 13 cells touch the punch."""
    cfg = _hemisphere(
        **{
            "draping.stroke": 20.0,
            "forming.steps": 5,
            "material.layer1.G12": 1.0,
            "material.layer2.G12": 1.0,
        }
    )
    return _drape(cfg, MPI.COMM_WORLD)


def test_shear_map_on_the_punch_is_the_pin_jointed_nets(deep_run):
    """Mechanics against kinematics: where the blank lies on the punch, its shear angle is the
    pin-jointed net's at the same fibre coordinates.  The tolerance, 1° RMS and 2° at any cell,
    is a third of the net's own change across one cell here (about 3°), and 3–7 times the
    difference measured on this mesh (docs/draping.md); without tool friction the blank does
    not stay on the punch and the difference was 1.8–4.6°."""
    r = draping.kinematic_map_difference(deep_run.model, spacing=0.25)
    assert r["contact_cells"] >= 9
    assert r["net_max_deg"] > 5.0  # the net is really sheared there
    assert r["l2_deg"] < 1.0
    assert r["max_deg"] < 2.0 and r["diagonal_max_deg"] < 2.0


def test_map_difference_on_a_material_disc(deep_run):
    """``radius`` keeps the contact cells whose centre lies in that disc of the flat blank: a
    disc that holds them all changes nothing, a smaller one keeps fewer cells, and its largest
    difference is one of those of the whole map."""
    model = deep_run.model
    full = draping.kinematic_map_difference(model, spacing=0.25)
    wide = draping.kinematic_map_difference(model, spacing=0.25, radius=1e6)
    assert wide == full
    pl = deep_run.cfg["plate"]
    h = pl["length"] / pl["nx"]
    core = draping.kinematic_map_difference(model, spacing=0.25, radius=1.5 * h)
    assert 0 < core["contact_cells"] < full["contact_cells"]
    assert core["max_deg"] <= full["max_deg"]
    assert core["net_max_deg"] <= full["net_max_deg"]


@pytest.mark.serial_only
def test_cli_hemisphere(tmp_path):
    """The shipped case on a small mesh and a short stroke: progress lines, keys and files;
    --series writes every outer step of every load step (the blank's own fields)."""
    text = (resources.files("solver") / "cases" / "hemisphere.toml").read_text()
    case = tmp_path / "short.toml"
    case.write_text(re.sub(r"(?m)^stroke = [0-9.]+", "stroke = 6.0", text))
    out = tmp_path / "h"
    args = ("--nx", "11", "--ny", "11", "--steps", "3", "--series", "--out", str(out))
    proc = cli("run", str(case), *args)
    assert proc.returncode == 0, proc.stderr
    lines = re.findall(r"^step +\d+: stroke .*punch force .*max gamma .*slip", proc.stdout, re.M)
    assert len(lines) >= 3
    s = json.loads((out / "summary.json").read_text())
    keys = {
        "punch_stroke_mm",
        "punch_force_N",
        "max_shear_angle_deg",
        "shear_angle_at_probe_deg",
        "kinematic_shear_angle_at_probe_deg",
        "max_tool_penetration_mm",
        "wrinkling_area_fraction",
        "slip_area_fraction",
        "stabilisation_energy_fraction",
        "kinematic_map_difference",
        # beside them (issue 27): the probe sampled alike for both fields, the share per step
        "shear_angle_at_probe_disc_deg",
        "kinematic_shear_angle_at_probe_disc_deg",
        "shear_angle_at_probe_gauss_disc_deg",
        "probe_disc_radius_mm",
        "probe_disc_samples",
        "stabilisation_energy_fraction_per_step",
    }
    assert set(s["draping"]) == keys
    assert set(s["draping"]["kinematic_map_difference"]) >= {"l2_deg", "max_deg", "contact_cells"}
    assert len(s["draping"]["punch_stroke_mm"]) == len(lines)
    for name in ("draping.xdmf", "fields.xdmf", "punch_force.png", "formed_shear_angle.png"):
        assert (out / name).is_file()
    series = (out / "outer_iterations.xdmf").read_text()
    times = {float(t) for t in re.findall(r'<Time Value="([^"]+)"', series)}
    assert times == {float(k) for k in range(1, len(times) + 1)}  # numbered through the steps
    assert len(times) == s["outer_iterations"] or s["step_cuts"] > 0  # a cut step's too
    assert 'Attribute Name="mean_u"' in series
