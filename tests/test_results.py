"""The result folder (solver/results.py), in process, serially and under ``mpirun -n 2``.

The folder's guarantees: a commit swaps one run's result set for the previous one, a failed run
keeps no fields (or only ``*.FAILED.*`` ones), bad input leaves nothing behind, one run at a
time; and the time series writer."""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

import pytest
from dolfinx import fem, io, mesh
from mpi4py import MPI

from solver import ownership, results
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
    """An earlier warpweft result holding ``names`` (committed, so in the manifest)."""
    od = results.OutputDir(folder, comm)
    if comm.rank == 0:
        for name in names:
            (od.tmp / name).write_text(f"earlier {name}\n")
    od.commit(failed=results.SUMMARY_FILE not in names)


def _user_file(path: Path, comm: MPI.Comm, text: str = "the user's\n") -> None:
    if comm.rank == 0:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    comm.barrier()


MANIFEST = ownership.MANIFEST_FILE


def test_commit_replaces_the_result_set(shared: Path, comm: MPI.Comm) -> None:
    out = shared / "out"
    _earlier(out, comm, ["summary.json", "fields.FAILED.xdmf", "fields.FAILED.h5"])
    _user_file(out / "notes.txt", comm)
    f, domain = _field(comm)
    od = results.OutputDir(out, comm)
    od.write_fields([f], domain)
    od.write_json(results.SUMMARY_FILE, {"converged": True})
    od.commit()
    # the stale failed fields are gone, the user's own file is kept, no .partial-* remains
    assert _listing(out, comm) == [
        MANIFEST,
        "fields.h5",
        "fields.xdmf",
        "notes.txt",
        "summary.json",
    ]
    with io.XDMFFile(comm, out / "fields.xdmf", "r") as xdmf:
        back = xdmf.read_mesh()
    cells = back.topology.index_map(2).size_global
    assert cells == domain.topology.index_map(2).size_global == 12
    entries = ownership.read_manifest(out)
    assert sorted(entries) == ["fields.h5", "fields.xdmf", "summary.json"]


def test_a_folder_of_the_users_is_refused(shared: Path, comm: MPI.Comm) -> None:
    """A non-empty folder that holds no warpweft result: one line naming it and what is in
    it, nothing written, nothing removed (the user's restart/ and pictures stay)."""
    out = shared / "userproj"
    _user_file(out / "restart" / "notes.txt", comm)
    _user_file(out / "adapted_mesh.png", comm, "png")
    _user_file(out / "mydata.csv", comm, "1,2\n")
    with pytest.raises(InputError, match=r"not empty and holds no warpweft result \(adapted_mesh"):
        results.OutputDir(out, comm)
    assert _listing(out, comm) == ["adapted_mesh.png", "mydata.csv", "restart"]
    if comm.rank == 0:
        assert (out / "restart" / "notes.txt").read_text() == "the user's\n"


def test_a_replaced_or_edited_file_is_the_users(shared: Path, comm: MPI.Comm) -> None:
    """A result file that the user edited after the run is theirs: the next commit refuses to
    replace it, in one line, and leaves the folder as it was."""
    out = shared / "out"
    _earlier(out, comm, ["summary.json", "fields.xdmf"])
    _user_file(out / "fields.xdmf", comm, "my own edit\n")
    with pytest.raises(InputError, match="holds fields.xdmf, which warpweft did not write"):
        results.OutputDir(out, comm)
    if comm.rank == 0:
        assert (out / "fields.xdmf").read_text() == "my own edit\n"
        assert (out / "summary.json").read_text() == "earlier summary.json\n"


def test_a_file_added_to_a_result_folder_of_ours_is_kept(shared: Path, comm: MPI.Comm) -> None:
    """A file the user put inside one of our folders makes that folder theirs: a later
    result neither removes nor replaces it."""
    out = shared / "out"
    od = results.OutputDir(out, comm)
    if comm.rank == 0:
        (od.tmp / results.RESTART_DIR).mkdir()
        (od.tmp / results.RESTART_DIR / "state.json").write_text("{}")
        (od.tmp / "summary.json").write_text("{}")
    od.commit()
    _user_file(out / results.RESTART_DIR / "notes.txt", comm)
    with pytest.raises(InputError, match="holds restart"):
        results.OutputDir(out, comm)
    if comm.rank == 0:
        assert (out / results.RESTART_DIR / "notes.txt").is_file()


def test_foreign_markers_are_not_removed(shared: Path, comm: MPI.Comm) -> None:
    """A .partial-* or a .lock that warpweft did not make is never removed, however old; a
    .lock folder gets a line that names it."""
    out = shared / "out"
    _earlier(out, comm, ["summary.json"])
    _user_file(out / ".partial-mine" / "data.txt", comm)
    if comm.rank == 0:
        old = time.time() - 3600
        os.utime(out / ".partial-mine", (old, old))
    comm.barrier()
    od = results.OutputDir(out, comm)
    od.write_json(results.SUMMARY_FILE, {"converged": True})
    od.commit()
    assert ".partial-mine" in _listing(out, comm)
    if comm.rank == 0:
        (out / ".lock").mkdir()
    comm.barrier()
    with pytest.raises(InputError, match=r"\.lock is a folder that warpweft did not make"):
        results.OutputDir(out, comm)
    assert ".lock" in _listing(out, comm)


def test_a_stale_partial_of_ours_is_removed(shared: Path, comm: MPI.Comm) -> None:
    """A run killed with -9 leaves its marked .partial-*: the next run removes it."""
    out = shared / "out"
    dead = results.OutputDir(out, comm)
    name = dead.tmp.name
    if comm.rank == 0:  # what kill -9 leaves: the partial folder, its lock released
        os.close(dead._lock)
        os.close(dead._folder_lock)
        dead._lock = dead._folder_lock = None
    comm.barrier()
    again = results.OutputDir(out, comm)
    assert name not in _listing(out, comm)
    again.discard()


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
    first.commit()
    assert _listing(out, comm) == [MANIFEST, "summary.json"]
    second = results.OutputDir(out, comm)
    second.discard()
    assert _listing(out, comm) == [MANIFEST, "summary.json"]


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


@pytest.mark.serial_only
def test_no_commit_after_the_launcher_died(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The launcher holds its lease locked while it lives: with the lease free (kill -9 of
    the launcher), nothing is committed and the earlier result stays; with it held, the
    commit goes through."""
    import fcntl

    out = tmp_path / "out"
    _earlier(out, MPI.COMM_SELF, ["summary.json"])
    lease = tmp_path / "lease"
    lease.write_text("")
    monkeypatch.setenv(results.LEASE_ENV, str(lease))
    od = results.OutputDir(out, MPI.COMM_SELF)
    od.write_json(results.SUMMARY_FILE, {"converged": True, "new": 1})
    with pytest.raises(results.LauncherGone):
        od.commit()
    assert (out / "summary.json").read_text() == "earlier summary.json\n"
    assert not [p for p in out.iterdir() if p.name.startswith(".partial-")]
    with open(lease) as held:
        fcntl.flock(held, fcntl.LOCK_SH)  # as the living launcher holds it
        od = results.OutputDir(out, MPI.COMM_SELF)
        od.write_json(results.SUMMARY_FILE, {"converged": True, "new": 2})
        od.commit()
    assert '"new": 2' in (out / "summary.json").read_text()


def test_outside_the_host_mounts_is_refused(shared: Path, comm: MPI.Comm, monkeypatch) -> None:
    """In ./warpweft shell, a folder that is not on a host mount would vanish with the
    container: refused in one line (with the mounts named), nothing written."""
    monkeypatch.setenv(results.MOUNTS_ENV, f"{shared / 'mounted'}\n")
    with pytest.raises(InputError, match="not in a host folder mounted into this container"):
        results.OutputDir(shared / "elsewhere", comm)
    assert not (shared / "elsewhere").exists()
    od = results.OutputDir(shared / "mounted" / "res", comm)
    od.discard()
