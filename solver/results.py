"""The result folder: its file names, and writing them atomically.

Everything is written under a temporary name in the output folder and renamed into place at
the end, so that an interrupted or failed run leaves earlier results intact (:class:`OutputDir`:
the folder's lock, the commit, signals held back during it, the names of a failed run's files).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import signal
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from dolfinx import fem, io
from mpi4py import MPI

from .config import InputError
from .postprocess import solution_fields

FIELDS_FILE = "fields.xdmf"
CHECKPOINT_FILE = "checkpoint.bp"  # adios4dolfinx: the fields that solver.load reads back
RESTART_DIR = "restart"  # a forming run's state after its last completed step (solver/restart.py)
# VTX (ADIOS2) for ParaView, one file per element shared by its fields
VTX_FILES = {"vector": "fields_vector.bp", "nodal": "fields_nodal.bp", "cell": "fields_cell.bp"}
SERIES_FILE = "outer_iterations.xdmf"  # output.series = true: one time value per outer step
# a stepped run's time series, one time value per load step (the load factor, or the stroke)
STEP_SERIES_FILES = {"forming": "forming.xdmf", "draping": "draping.xdmf"}
SUMMARY_FILE = "summary.json"
FAILED_SUMMARY_FILE = "summary.FAILED.json"  # a run that did not converge: beside the results

# --- writing, atomically ----------------------------------------------------------------------


class OutputDir:
    """An output folder whose files appear only when :meth:`commit` renames them into place.

    One run at a time: rank 0 holds an flock on ``DIR/.lock`` from the start to the end of the
    run, and a second run into the same folder is refused (:class:`InputError`).  A run writes
    into ``DIR/.partial-XXXXXXXX``; :meth:`commit` swaps the new files in, ``summary.json``
    last, and removes the result files of an earlier run that this one did not write, so the
    folder always holds one run's results.  A run that failed commits only its record,
    ``summary.FAILED.json`` (and ``*.FAILED.*`` fields with ``--keep-failed``), and leaves the
    earlier results as they were.  A folder without ``summary.json`` holds no result.
    :meth:`discard` (bad input) and :meth:`abandon` (interrupt) remove the temporary folder and
    any folder this run created.  A ``.partial-*`` left by ``kill -9`` is removed by the next
    run in the folder, and is ignorable meanwhile.
    """

    def __init__(self, path: str | Path, comm: MPI.Comm) -> None:
        self.path = Path(path)
        self.comm = comm
        self._created: list[Path] = []
        self._lock: int | None = None
        self._folder_lock: int | None = None
        error = None
        token = None
        if comm.rank == 0:
            try:
                self._created = _mkdirs(self.path)
                self._folder_lock = _folder_lock(self.path)
                if self._folder_lock is None:
                    self._remove_created()
                    error = (
                        f"output folder {str(path)!r} is in use by another run; "
                        "wait for it to finish, or choose another --out"
                    )
                    raise _Busy()
                remove_stale_partials(self.path)
                tmp = Path(tempfile.mkdtemp(prefix=PARTIAL_PREFIX, dir=self.path))
                token = tmp.name
                self._lock = _hold_lock(tmp / LOCK_FILE)
            except _Busy:
                pass
            except OSError as err:
                self._release()
                self._remove_created()
                why = err.strerror or str(err)
                error = f"output folder {str(path)!r} cannot be written: {why}"
        error, token = comm.bcast((error, token), root=0)
        if error:
            raise InputError(error)
        self.tmp = self.path / token

    def write_fields(self, functions: list[fem.Function], mesh, *, name: str = FIELDS_FILE) -> None:
        """XDMF (with its HDF5 heavy data), written collectively."""
        with io.XDMFFile(self.comm, self.tmp / name, "w") as xdmf:
            xdmf.write_mesh(mesh)
            for f in functions:
                xdmf.write_function(f)

    def write_solution(self, functions: list[fem.Function], mesh) -> None:
        """The fields of a solution in every format: :data:`FIELDS_FILE` (XDMF), the VTX files
        of :func:`vtx_groups` and the checkpoint :data:`CHECKPOINT_FILE`.  Collective."""
        from . import checkpoint

        self.write_fields(functions, mesh)
        for name, group in vtx_groups(functions).items():
            with io.VTXWriter(self.comm, self.tmp / name, group, engine="BP4") as vtx:
                vtx.write(0.0)
        checkpoint.write(self.tmp / CHECKPOINT_FILE, mesh, functions)

    def series(self) -> SeriesWriter:
        """A writer of the outer iterations into :data:`SERIES_FILE` (pass it as ``on_step``)."""
        return SeriesWriter(self.tmp / SERIES_FILE)

    def write_json(self, name: str, data: dict[str, Any]) -> None:
        if self.comm.rank == 0:
            (self.tmp / name).write_text(json.dumps(data, indent=2, default=_jsonable) + "\n")

    def commit(
        self, *, failed: bool = False, keep_failed: bool = False, replaces: tuple[str, ...] = ()
    ) -> None:
        """Rename everything into place (the summary last) and remove the temporary folder.

        ``replaces``: earlier files (e.g. :data:`RESULT_FILES`) removed if this commit does not
        bring them.  ``failed``: the run did not converge; fields written during it (e.g. the
        series) are dropped, or with ``keep_failed`` renamed to ``*.FAILED.xdmf``.  SIGINT and
        SIGTERM wait until the renaming is done."""
        self.comm.barrier()
        if self.comm.rank == 0:
            with _signals_deferred():
                if failed:
                    _mark_failed(self.tmp, keep=keep_failed)
                names = sorted(
                    (n for n in os.listdir(self.tmp) if n != LOCK_FILE),
                    key=lambda n: (n == SUMMARY_FILE, n.endswith(".xdmf"), n),
                )
                if SUMMARY_FILE in names:  # incomplete from here on, until the new one lands
                    (self.path / SUMMARY_FILE).unlink(missing_ok=True)
                for name in names:
                    if name != SUMMARY_FILE:
                        if (self.path / name).is_dir():  # an ADIOS2 .bp folder
                            _remove(self.path / name)
                        os.replace(self.tmp / name, self.path / name)
                for stale in sorted(set(replaces) - set(names)):
                    _remove(self.path / stale)
                if SUMMARY_FILE in names:
                    os.replace(self.tmp / SUMMARY_FILE, self.path / SUMMARY_FILE)
                shutil.rmtree(self.tmp, ignore_errors=True)
                self._release()
        self.comm.barrier()

    def discard(self) -> None:
        """Remove what this run wrote (collective: bad input found on every rank)."""
        self.comm.barrier()
        self.abandon()

    def abandon(self) -> None:
        """Remove what this run wrote, on rank 0 alone (for an interrupt: no collectives)."""
        if self.comm.rank == 0:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self._release()
            self._remove_created()

    def _release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None
        if self._folder_lock is not None:
            (self.path / LOCK_FILE).unlink(missing_ok=True)  # still held: nobody else has it
            os.close(self._folder_lock)
            self._folder_lock = None

    def _remove_created(self) -> None:
        for folder in reversed(self._created):  # deepest first; only if still empty
            try:
                folder.rmdir()
            except OSError:
                break
        self._created = []


class _Busy(Exception):
    """Another run holds the output folder's lock."""


PARTIAL_PREFIX = ".partial-"
LOCK_FILE = ".lock"
STALE_UNLOCKED_S = 60.0  # a .partial-* without a lock file this old is a crashed run's


def failed_name(name: str) -> str:
    """fields.xdmf -> fields.FAILED.xdmf: the last iterate of a run that did not converge."""
    stem, ext = os.path.splitext(name)
    return f"{stem}.FAILED{ext}"


def _h5(name: str) -> str:
    return os.path.splitext(name)[0] + ".h5"


# Every file a converged run may leave in its folder; its commit removes those it did not write.
RESULT_FILES = tuple(
    [SUMMARY_FILE, FAILED_SUMMARY_FILE, CHECKPOINT_FILE, RESTART_DIR, *VTX_FILES.values()]
    + [
        f
        for x in (FIELDS_FILE, SERIES_FILE, *STEP_SERIES_FILES.values())
        for n in (x, failed_name(x))
        for f in (n, _h5(n))
    ]
)
# What a failed run replaces: only the record of an earlier failure, never a result.
FAILED_FILES = tuple(
    [FAILED_SUMMARY_FILE]
    + [f for x in (FIELDS_FILE, SERIES_FILE) for f in (failed_name(x), _h5(failed_name(x)))]
)


def _remove(path: Path) -> None:
    """Remove a result file, or a result folder (ADIOS2 writes folders)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def vtx_groups(functions: list[fem.Function]) -> dict[str, list[fem.Function]]:
    """The functions by VTX file: a VTX file holds fields of one element (vector P1/Q1 nodal
    fields, scalar nodal fields, cell fields)."""
    groups: dict[str, list[fem.Function]] = {}
    for f in functions:
        e = f.function_space.ufl_element()
        if e.embedded_superdegree == 0:
            kind = "cell"
        else:
            kind = "vector" if e.reference_value_shape else "nodal"
        groups.setdefault(VTX_FILES[kind], []).append(f)
    return groups


def _mkdirs(path: Path) -> list[Path]:
    """``mkdir -p``, returning the folders it created (outermost first)."""
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(0, "it is a file, not a folder")
    missing = []
    p = path
    while not p.exists():
        missing.append(p)
        p = p.parent
    created = []
    for folder in reversed(missing):
        folder.mkdir()
        created.append(folder)
    return created


def _folder_lock(folder: Path) -> int | None:
    """An exclusive flock on ``folder/.lock``, or None if another run holds it.

    The holder unlinks the file when it is done; a run that locked a file just unlinked (its
    inode no longer the one at the path) tries again on the new file."""
    path = folder / LOCK_FILE
    for _ in range(100):
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)
    raise OSError(0, f"{path} keeps changing")


def _hold_lock(path: Path) -> int:
    fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return fd


def remove_stale_partials(path: Path) -> list[Path]:
    """Remove the ``.partial-*`` folders of runs that died (their lock is free), and the
    folder's ``.lock`` if no run holds it; keep a live run's."""
    removed = []
    folder_lock = Path(path) / LOCK_FILE
    if folder_lock.is_file():
        fd = _folder_lock(Path(path))  # None while a run (this one included) holds it
        if fd is not None:
            folder_lock.unlink(missing_ok=True)
            os.close(fd)
    for tmp in Path(path).glob(f"{PARTIAL_PREFIX}*"):
        try:
            if not tmp.is_dir():
                continue
            lock = tmp / LOCK_FILE
            if lock.exists():
                fd = os.open(lock, os.O_RDWR)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    continue  # a live run
                finally:
                    os.close(fd)
            elif time.time() - tmp.stat().st_mtime < STALE_UNLOCKED_S:
                continue  # a run that is just starting
            shutil.rmtree(tmp, ignore_errors=True)
            removed.append(tmp)
        except OSError:
            continue
    return removed


def _mark_failed(tmp: Path, *, keep: bool) -> None:
    """Drop (or rename to *.FAILED.*) the fields written during a run that failed."""
    for xdmf in sorted(tmp.glob("*.xdmf")):
        if ".FAILED." in xdmf.name:
            continue
        h5 = tmp / _h5(xdmf.name)
        if keep:
            new = failed_name(xdmf.name)
            text = xdmf.read_text().replace(f"{h5.name}:", f"{_h5(new)}:")
            (tmp / new).write_text(text)
            if h5.exists():
                os.replace(h5, tmp / _h5(new))
        xdmf.unlink()
        h5.unlink(missing_ok=True)


@contextlib.contextmanager
def _signals_deferred():
    """SIGINT and SIGTERM are held back inside this block and handled as usual afterwards.

    Python-level handlers, not a signal mask: MPI's threads would take a masked signal."""
    held: list[int] = []
    old = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            handler = signal.getsignal(sig)
            if handler not in (signal.SIG_IGN, None):
                old[sig] = signal.signal(sig, lambda signum, frame: held.append(signum))
    except ValueError:  # not the main thread: nothing to defer
        pass
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if held:
            handler = old[held[0]]
            if callable(handler):
                handler(held[0], None)
            else:
                signal.raise_signal(held[0])


class SeriesWriter:
    """An XDMF time series for ParaView: ``writer(model, t)`` writes ``fields(model)`` (by
    default :func:`solution_fields`) at the time value t; collective.  As the driver's
    ``on_step`` it writes the fields after each outer step k at t = k, so that ParaView plays
    the convergence of p (output.series); a stepped run writes its load steps so."""

    def __init__(
        self, path: Path, *, fields: Callable[[Any], list[fem.Function]] | None = None
    ) -> None:
        self.path = path
        self.fields = fields
        self.xdmf: io.XDMFFile | None = None

    def __call__(self, model, t: float) -> None:
        if self.xdmf is None:
            self.xdmf = io.XDMFFile(model.mesh.comm, self.path, "w")
            self.xdmf.write_mesh(model.mesh)
        for f in (self.fields or solution_fields)(model):
            self.xdmf.write_function(f, float(t))

    def close(self) -> None:
        if self.xdmf is not None:
            self.xdmf.close()
            self.xdmf = None


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x)}")
