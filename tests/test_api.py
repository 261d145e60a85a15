"""The Python API: solver.run, Result (summary, fields, save, plot) and solver.load."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import ufl
from conftest import ROOT
from dolfinx import fem
from mpi4py import MPI

import solver
from solver import config, postprocess, results, simulation

SMALL = {"theta": 30, "eta": 1.0, "nx": 8, "ny": 4}
TIMES = {"wall_time_s", "time_s", "setup_s", "solve_s", "output_s", "created", "peak_memory_mb"}


def shared_tmp(tmp_path: Path, comm: MPI.Comm) -> Path:
    """One folder for all ranks (each rank's tmp_path differs)."""
    return Path(comm.bcast(str(tmp_path), root=0))


def without_times(summary):
    """The summary without what differs between two runs of the same case (times, dates)."""
    if isinstance(summary, dict):
        return {
            k: without_times(v)
            for k, v in summary.items()
            if k not in TIMES and not k.endswith("_s")
        }
    if isinstance(summary, list):
        return [without_times(v) for v in summary]
    return summary


def norm2(f: fem.Function) -> float:
    form = fem.form(ufl.inner(f, f) * ufl.dx(domain=f.function_space.mesh))
    return f.function_space.mesh.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)


def moment(f: fem.Function) -> float:
    """∫ f·(1 + x + 2y) dx: moves when values move between cells or nodes, unlike a norm."""
    mesh = f.function_space.mesh
    x = ufl.SpatialCoordinate(mesh)
    weight = 1.0 + x[0] + 2.0 * x[1]
    integrand = (f[0] + 3.0 * f[1]) * weight if f.ufl_shape else f * weight
    form = fem.form(integrand * ufl.dx(domain=mesh))
    return mesh.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)


@pytest.fixture(scope="module")
def result() -> solver.Result:
    return solver.run("paper-slip", **SMALL)


@pytest.mark.serial_only
def test_import_is_light():
    """`import solver` (the launcher's, on a host without DOLFINx) imports no DOLFINx."""
    heavy = "('dolfinx', 'mpi4py', 'ufl', 'petsc4py')"
    code = f"import sys, solver; print(sorted(m for m in {heavy} if m in sys.modules))"
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_run_equals_the_simulation_with_the_same_keys(result, comm):
    cfg = config.load("paper-slip").with_overrides(
        {"material.theta": 30, "contact.eta": 1.0, "plate.nx": 8, "plate.ny": 4}
    )
    sim = simulation.run(cfg, comm=comm, quiet=True)
    assert without_times(result.summary) == without_times(sim.summary)
    assert result.summary["parameters"]["material"]["theta"] == 30.0
    assert 0 < result.summary["slip_area_fraction"] < 1
    assert list(result.fields) == list(postprocess.FIELD_UNITS)
    assert all(isinstance(f, fem.Function) and f.name == n for n, f in result.fields.items())


def test_dotted_keys_equal_flag_names(result, comm):
    dotted = solver.run(
        "paper-slip",
        **{"material.theta": 30, "contact.eta": 1.0, "plate.nx": 8, "plate.ny": 4},
    )
    assert without_times(dotted.summary) == without_times(result.summary)
    assert np.isclose(norm2(dotted.fields["slip"]), norm2(result.fields["slip"]), rtol=1e-12)


def test_run_from_a_toml_path(tmp_path, comm):
    folder = shared_tmp(tmp_path, comm)
    path = folder / "mine.toml"
    if comm.rank == 0:
        text = (ROOT / "solver" / "cases" / "paper.toml").read_text()
        path.write_text(text.replace('name = "paper"', 'name = "mine"'))
    comm.barrier()
    res = solver.run(str(path), nx=4, ny=2)
    assert res.summary["parameters"]["case"]["name"] == "mine"
    assert res.summary["dofs"] == 4 * 5 * 3


@pytest.mark.parametrize(
    ("case", "overrides", "message"),
    [
        ("paper", {"contactt.eta": 1}, "did you mean 'contact.eta'?"),
        ("paper", {"thetaa": 1}, "unknown option 'thetaa'; did you mean 'theta'?"),
        ("paper", {"eta": -1.0}, "contact.eta = -1.0: must be > 0"),
        ("no-such-case", {}, "unknown case 'no-such-case'"),
        ("missing.toml", {}, "configuration file 'missing.toml' not found"),
    ],
)
def test_bad_input_raises_input_error_with_the_cli_message(case, overrides, message):
    with pytest.raises(solver.InputError) as err:
        solver.run(case, **overrides)
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_save_then_load_gives_the_same_summary_and_fields(result, tmp_path, comm):
    folder = shared_tmp(tmp_path, comm) / "saved"
    result.save(folder)
    names = set(os.listdir(folder))
    assert {results.SUMMARY_FILE, results.FIELDS_FILE, results.CHECKPOINT_FILE} <= names
    assert set(results.VTX_FILES.values()) <= names
    assert not [n for n in names if n.startswith(".partial")]
    on_disk = json.loads((folder / results.SUMMARY_FILE).read_text())
    mine = json.loads(json.dumps(result.summary, default=results._jsonable))
    assert without_times(on_disk) == without_times(mine)  # rank 0's times on disk
    assert on_disk["created"] == mine["created"]
    loaded = solver.load(folder)
    assert loaded.summary == on_disk
    assert list(loaded.fields) == list(result.fields)
    for name, f in result.fields.items():
        g = loaded.fields[name]
        assert g.function_space.ufl_element() == f.function_space.ufl_element(), name
        assert np.isclose(norm2(g), norm2(f), rtol=1e-12, atol=0), name
        assert np.isclose(moment(g), moment(f), rtol=1e-12, atol=1e-12 * abs(moment(f))), name
    assert norm2(result.fields["slip"]) > 0
    # a loaded result saves again, and loads back once more
    loaded.save(folder)
    again = solver.load(folder)
    assert np.isclose(moment(again.fields["u1"]), moment(result.fields["u1"]), rtol=1e-12)


def test_load_refuses_a_folder_that_is_not_a_run(tmp_path, comm):
    folder = shared_tmp(tmp_path, comm)
    with pytest.raises(solver.InputError, match="holds no summary.json"):
        solver.load(folder)


def test_load_checks_before_it_reads(result, tmp_path, comm):
    """A truncated checkpoint.bp (ADIOS2 blocks on one) and a summary that is not an object
    are one line each, on every rank, before anything is read."""
    folder = shared_tmp(tmp_path, comm) / "saved"
    result.save(folder)
    data = sorted((folder / results.CHECKPOINT_FILE).glob("data.*"))[0]
    if comm.rank == 0:
        with open(data, "r+b") as f:
            f.truncate(data.stat().st_size // 2)
    comm.barrier()
    with pytest.raises(solver.InputError, match="checkpoint .* is damaged"):
        solver.load(folder)
    if comm.rank == 0:
        (folder / results.SUMMARY_FILE).write_text("[1, 2]\n")
    comm.barrier()
    with pytest.raises(solver.InputError, match="the summary .* is damaged"):
        solver.load(folder)


def test_save_refuses_a_folder_of_the_users(result, tmp_path, comm):
    folder = shared_tmp(tmp_path, comm) / "mine"
    if comm.rank == 0:
        folder.mkdir()
        (folder / "notes.txt").write_text("the user's\n")
    comm.barrier()
    with pytest.raises(solver.InputError, match="holds no warpweft result"):
        result.save(folder)
    assert sorted(os.listdir(folder)) == ["notes.txt"]


@pytest.mark.parametrize(
    "options, message",
    [
        ({"ksp_type": "nonexistent"}, "PETSc rejected the options"),
        ({"ksp_view": "ascii:/tmp/elsewhere.txt"}, "has no output folder"),
    ],
)
def test_petsc_options_are_input(options, message, comm):
    with pytest.raises(solver.InputError, match=message):
        solver.run("paper", nx=4, ny=2, comm=comm, petsc_options=options)


def test_plot_leaves_the_caller_s_display_alone(result, tmp_path, comm):
    import pyvista

    from solver import figures

    saved = os.environ.get("DISPLAY"), pyvista.OFF_SCREEN
    try:
        os.environ.pop("DISPLAY", None)
        pyvista.OFF_SCREEN = False
        pl = result.plot("p", off_screen=True)
        assert isinstance(pl, pyvista.Plotter)
        assert pl.mesh is not None and "p" in pl.mesh.cell_data
        pl.close()
        if comm.rank == 0:  # local, and one X server is enough
            image = result.plot("u1", screenshot=tmp_path / "u1.png")
            assert image.ndim == 3 and image.shape[2] == 3 and image.std() > 0
            assert (tmp_path / "u1.png").stat().st_size > 1000
        assert "DISPLAY" not in os.environ and pyvista.OFF_SCREEN is False
        with figures.offscreen():  # what figures.render draws in
            figures._pv()
            assert os.environ["DISPLAY"] and pyvista.OFF_SCREEN is True
        assert "DISPLAY" not in os.environ and pyvista.OFF_SCREEN is False
    finally:
        if saved[0] is not None:
            os.environ["DISPLAY"] = saved[0]
        pyvista.OFF_SCREEN = saved[1]
    with pytest.raises(solver.InputError, match="no field 'pp'"):
        result.plot("pp")


@pytest.mark.serial_only
def test_the_api_demo_runs(tmp_path):
    out = tmp_path / "demo"
    done = subprocess.run(
        [sys.executable, str(ROOT / "demos" / "api.py"), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
        env={**os.environ, "CI": "1", "PYTHONPATH": str(ROOT)},
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "results in" in done.stdout
    assert (out / "slip.png").stat().st_size > 1000
    assert solver.load(out / "theta45").summary["parameters"]["material"]["theta"] == 45.0
