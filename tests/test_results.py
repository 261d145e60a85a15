"""The result folder (solver/results.py), in process, serially and under ``mpirun -n 2``.

The folder's guarantees: a commit swaps one run's result set for the previous one, a failed run
keeps no fields (or only ``*.FAILED.*`` ones), bad input leaves nothing behind, one run at a
time; and the time series writer."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
from dolfinx import fem, io, mesh
from mpi4py import MPI

from solver import results
from solver.config import InputError


@pytest.fixture
def shared(tmp_path: Path, comm: MPI.Comm) -> Path:
    """One folder for all ranks: rank 0's tmp_path."""
    return Path(comm.bcast(str(tmp_path), root=0))


def _listing(folder: Path, comm: MPI.Comm) -> list[str]:
    """The folder's names as every rank sees them once all are here, before any goes on (a
    rank that ran ahead would change the folder under a slower one's listing)."""
    comm.barrier()
    names = sorted(os.listdir(folder)) if folder.exists() else []
    comm.barrier()
    return names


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
    od = results.OutputDir(out, comm)
    od.write_fields([f], domain)
    od.write_json(results.SUMMARY_FILE, {"converged": True})
    od.commit(replaces=results.RESULT_FILES)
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
    od = results.OutputDir(out, comm)
    od.write_fields([f], domain, name=results.SERIES_FILE)
    od.write_json(results.FAILED_SUMMARY_FILE, {"converged": False})
    od.commit(failed=True, keep_failed=keep, replaces=results.FAILED_FILES)
    series_failed = results.failed_name(results.SERIES_FILE)
    expected = ["summary.json", "fields.xdmf", "fields.h5", results.FAILED_SUMMARY_FILE]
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
    od = results.OutputDir(out, comm)
    assert _listing(out, comm) == [results.LOCK_FILE, od.tmp.name]  # the folder's lock
    od.discard()
    comm.barrier()
    assert not top.exists()


def test_unwritable_folder_on_every_rank(shared: Path, comm: MPI.Comm) -> None:
    blocker = shared / "file.txt"
    if comm.rank == 0:
        blocker.write_text("x")
    comm.barrier()
    with pytest.raises(InputError, match="cannot be written"):
        results.OutputDir(blocker / "sub", comm)


def test_one_run_at_a_time(shared: Path, comm: MPI.Comm) -> None:
    """A second OutputDir on a folder in use is refused on every rank; the first one's commit
    releases the folder (and removes its lock file)."""
    out = shared / "out"
    first = results.OutputDir(out, comm)
    with pytest.raises(InputError, match="in use by another run"):
        results.OutputDir(out, comm)
    first.write_json(results.SUMMARY_FILE, {"converged": True})
    first.commit(replaces=results.RESULT_FILES)
    assert _listing(out, comm) == ["summary.json"]
    second = results.OutputDir(out, comm)
    second.discard()
    assert _listing(out, comm) == ["summary.json"]


def test_series_writer_writes_one_time_per_call(shared: Path, comm: MPI.Comm) -> None:
    """SeriesWriter(path, fields=...)(model, t): the mesh once, the fields at each t."""
    f, domain = _field(comm)

    class Model:  # what the writer needs of a model: its mesh
        mesh = domain

    path = shared / "series.xdmf"
    writer = results.SeriesWriter(path, fields=lambda model: [f])
    for t in (0.25, 0.5, 1.0):
        f.x.array[:] *= 2.0
        writer(Model(), t)
    writer.close()
    text = path.read_text() if comm.rank == 0 else ""
    text = comm.bcast(text, root=0)
    assert [float(t) for t in re.findall(r'<Time Value="([^"]+)"', text)] == [0.25, 0.5, 1.0]
    assert text.count('Attribute Name="x0"') == 3 and text.count("<Topology") == 1
