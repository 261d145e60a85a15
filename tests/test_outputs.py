"""Post-processing and the output folder (solver/outputs.py), in process, serially and under
``mpirun -n 2``.

The a-posteriori check of Coulomb's law (eqs. 7–8) on the solutions of the shipped cases: σ_T is
the friction force per unit area on layer 1; at every quadrature point of the friction integral
|σ_T| ≤ μ p(u), and where the layers slide the slip opposes it (ū = −γ σ_T, γ > 0).  The folder's
guarantees: a commit swaps one run's result set for the previous one, a failed run keeps no
fields (or only ``*.FAILED.*`` ones), bad input leaves nothing behind; and unknown PETSc
options are detected."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from dolfinx import fem, io, mesh
from mpi4py import MPI
from petsc4py import PETSc

from solver import config, outputs, simulation
from solver.config import InputError

SMALL = {"plate.nx": 12, "plate.ny": 6, "material.theta": 30.0}
# paper-slip with a tenth of its pressure: most of the small plate slides, some of it sticks
SLIDING = {**SMALL, "contact.eta": 0.187}


def _solve(case: str, overrides: dict) -> simulation.Simulation:
    return simulation.run(config.load(case).with_overrides(overrides), quiet=True)


@pytest.mark.parametrize(
    ("case", "overrides"),
    [
        ("paper", SMALL),
        ("paper-slip", SMALL),
        ("paper-slip", SLIDING),
        ("paper-slip", {**SLIDING, "contact.friction": "exact"}),
        ("paper-slip", {**SLIDING, "contact.friction_quadrature": "vertex"}),
    ],
    ids=["paper", "paper-slip", "sliding", "sliding-exact", "sliding-vertex"],
)
def test_coulomb_law_holds(case: str, overrides: dict) -> None:
    sim = _solve(case, overrides)
    c = sim.summary["coulomb"]
    tol = sim.cfg["solver"]["outer_tol"]  # σ_T used the pressure of the last solve, not p(u)
    assert 0.0 <= c["max_traction_ratio"] <= 1.0 + tol
    assert c["stick_fraction"] + c["slip_fraction"] == pytest.approx(1.0, abs=1e-12)
    assert 0.0 <= c["slip_fraction"] <= 1.0
    assert c["slip_misalignment"] <= 1e-8
    if "contact.eta" in overrides:  # the sliding variant: both zones present
        assert 0.0 < c["slip_fraction"] < 1.0
        # where it slides, the traction is saturated: |σ_T| = μ p up to the pressure update
        assert c["max_traction_ratio"] == pytest.approx(1.0, abs=tol)
    if sim.model.exact:
        # stick rows of the semismooth Newton read r ū_i w_i = residual: ū = 0 to solver tol
        model = sim.model
        n = model.P.dofmap.index_map.size_local
        w_min = MPI.COMM_WORLD.allreduce(model.pressure_projection.mass.array[:n].min(), op=MPI.MIN)
        bound = sim.summary["history"][-1]["residual"] / (model.augmentation.value * w_min)
        assert c["max_stick_slip"] <= bound
    else:
        assert c["max_stick_slip"] < sim.cfg["contact"]["eps"]


def test_traction_is_written_and_opposes_the_slip() -> None:
    sim = _solve("paper-slip", SLIDING)
    by_name = {f.name: f for f in outputs.fields(sim.model)}
    sigma = by_name["sigma_T"].x.array.reshape(-1, 2)
    slip = by_name["slip"].x.array.reshape(-1, 2)
    power = -np.einsum("ij,ij->i", sigma, slip)  # −σ_T·ū: the friction dissipates
    assert power.min(initial=0.0) >= -1e-12 * np.abs(power).max(initial=1.0)
    assert MPI.COMM_WORLD.allreduce(float(power.max(initial=0.0)), op=MPI.MAX) > 0.0


@pytest.fixture
def shared(tmp_path: Path, comm: MPI.Comm) -> Path:
    """One folder for all ranks: rank 0's tmp_path."""
    return Path(comm.bcast(str(tmp_path), root=0))


def _listing(folder: Path, comm: MPI.Comm) -> list[str]:
    comm.barrier()
    return sorted(os.listdir(folder)) if folder.exists() else []


def _field(comm: MPI.Comm) -> tuple[fem.Function, mesh.Mesh]:
    domain = mesh.create_unit_square(comm, 4, 3, mesh.CellType.quadrilateral)
    f = fem.Function(fem.functionspace(domain, ("Lagrange", 1)), name="x0")
    f.interpolate(lambda x: x[0])
    return f, domain


def _earlier(folder: Path, comm: MPI.Comm, names: list[str]) -> None:
    if comm.rank == 0:
        folder.mkdir(parents=True, exist_ok=True)
        for name in names:
            (folder / name).write_text(f"earlier {name}\n")
    comm.barrier()


def test_commit_replaces_the_result_set(shared: Path, comm: MPI.Comm) -> None:
    out = shared / "out"
    _earlier(out, comm, ["summary.json", "fields.FAILED.xdmf", "fields.FAILED.h5", "notes.txt"])
    f, domain = _field(comm)
    od = outputs.OutputDir(out, comm)
    od.write_fields([f], domain)
    od.write_json(outputs.SUMMARY_FILE, {"converged": True})
    od.commit(replaces=outputs.RESULT_FILES)
    # the stale failed fields are gone, the user's own file is kept, no .partial-* remains
    assert _listing(out, comm) == ["fields.h5", "fields.xdmf", "notes.txt", "summary.json"]
    with io.XDMFFile(comm, out / "fields.xdmf", "r") as xdmf:
        back = xdmf.read_mesh()
    cells = back.topology.index_map(2).size_global
    assert cells == domain.topology.index_map(2).size_global == 12


@pytest.mark.parametrize("keep", [False, True], ids=["dropped", "kept"])
def test_failed_commit(shared: Path, comm: MPI.Comm, keep: bool) -> None:
    """Fields written during a failed run (e.g. the series) never appear under their own name;
    with keep_failed they become *.FAILED.xdmf, still readable (the HDF5 name rewritten).  The
    earlier run's results stay as they were, and the failure's record lands beside them."""
    out = shared / "out"
    _earlier(out, comm, ["summary.json", "fields.xdmf", "fields.h5"])
    f, domain = _field(comm)
    od = outputs.OutputDir(out, comm)
    od.write_fields([f], domain, name=outputs.SERIES_FILE)
    od.write_json(outputs.FAILED_SUMMARY_FILE, {"converged": False})
    od.commit(failed=True, keep_failed=keep, replaces=outputs.FAILED_FILES)
    series_failed = outputs.failed_name(outputs.SERIES_FILE)
    expected = ["summary.json", "fields.xdmf", "fields.h5", outputs.FAILED_SUMMARY_FILE]
    if keep:
        expected += [series_failed, series_failed.replace(".xdmf", ".h5")]
    assert _listing(out, comm) == sorted(expected)
    if comm.rank == 0:
        assert (out / "summary.json").read_text() == "earlier summary.json\n"
    if keep:
        text = (out / series_failed).read_text()
        assert "outer_iterations.FAILED.h5:" in text and "outer_iterations.h5:" not in text
        with io.XDMFFile(comm, out / series_failed, "r") as xdmf:
            back = xdmf.read_mesh()
        assert back.topology.index_map(2).size_global == 12


@pytest.mark.parametrize("depth", [1, 3])
def test_discard_leaves_nothing(shared: Path, comm: MPI.Comm, depth: int) -> None:
    """Bad input found after the folder was opened: the folders this run created go too."""
    top = shared / "new"
    out = top.joinpath(*["sub"] * (depth - 1)) if depth > 1 else top
    od = outputs.OutputDir(out, comm)
    assert _listing(out, comm) == [outputs.LOCK_FILE, od.tmp.name]  # the folder's lock
    od.discard()
    comm.barrier()
    assert not top.exists()


def test_unwritable_folder_on_every_rank(shared: Path, comm: MPI.Comm) -> None:
    blocker = shared / "file.txt"
    if comm.rank == 0:
        blocker.write_text("x")
    comm.barrier()
    with pytest.raises(InputError, match="cannot be written"):
        outputs.OutputDir(blocker / "sub", comm)


def test_unused_petsc_options(comm: MPI.Comm) -> None:
    """Options PETSc reads are used; a misspelt one, and one for a solver not in use, are not."""
    prefix = "wwreliability_"
    options = {"snes_max_it": "3", "snes_rtoll": "1e-3", "ksp_type": "preonly",
               "pc_hypre_type": "boomeramg"}  # fmt: skip
    db = PETSc.Options()
    for key, value in options.items():
        db[prefix + key] = value
    snes = PETSc.SNES().create(comm)
    try:
        snes.setOptionsPrefix(prefix)
        snes.setFromOptions()
        snes.getKSP().setFromOptions()
        assert snes.getTolerances()[3] == 3
        assert simulation.unused_petsc_options(prefix, options) == ["snes_rtoll", "pc_hypre_type"]
    finally:
        snes.destroy()
        for key in options:
            db.delValue(prefix + key)


def test_one_run_at_a_time(shared: Path, comm: MPI.Comm) -> None:
    """A second OutputDir on a folder in use is refused on every rank; the first one's commit
    releases the folder (and removes its lock file)."""
    out = shared / "out"
    first = outputs.OutputDir(out, comm)
    with pytest.raises(InputError, match="in use by another run"):
        outputs.OutputDir(out, comm)
    first.write_json(outputs.SUMMARY_FILE, {"converged": True})
    first.commit(replaces=outputs.RESULT_FILES)
    assert _listing(out, comm) == ["summary.json"]
    second = outputs.OutputDir(out, comm)
    second.discard()
    assert _listing(out, comm) == ["summary.json"]
