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
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from dolfinx import fem, io
from mpi4py import MPI

from . import ownership
from .config import InputError
from .postprocess import solution_fields

LEASE_ENV = "WARPWEFT_LEASE"  # the launcher's lease file: locked while the launcher lives
MOUNTS_ENV = "WARPWEFT_MOUNTS"  # in the container: the host folders mounted read-write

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
    last.  The folder's manifest (solver/ownership.py) says what warpweft wrote there: a
    folder that is not empty and holds no warpweft result is refused, and only warpweft's own
    files are ever replaced or removed.  A run that failed commits only its record,
    ``summary.FAILED.json`` (and ``*.FAILED.*`` fields with ``--keep-failed``), and leaves the
    earlier results as they were.  A folder without ``summary.json`` holds no result.
    :meth:`discard` (bad input) and :meth:`abandon` (interrupt) remove the temporary folder and
    any folder this run created.  A ``.partial-*`` left by ``kill -9`` is removed by the next
    run in the folder, and is ignorable meanwhile.

    Args:
        path: the output folder (``~`` is expanded; missing folders are created).
        comm: the communicator of the run.
        writes: names beyond :data:`RESULT_FILES` that the run may write (pictures), refused
            up front if something that is not warpweft's has one of them.
        command: the command whose result this is (``run``, ``converge``, ``figures``,
            ``docs``): a folder holding another command's result is refused.
    """

    def __init__(
        self,
        path: str | Path,
        comm: MPI.Comm,
        *,
        writes: tuple[str, ...] = (),
        command: str = "run",
    ) -> None:
        self.path = Path(os.path.abspath(os.path.expanduser(str(path))))
        self.comm = comm
        self.command = command
        self._created: list[Path] = []
        self._lock: int | None = None
        self._folder_lock: int | None = None
        error = None
        token = None
        if comm.rank == 0:
            try:
                _check_mounted(self.path)
                self._created = _mkdirs(self.path)
                self._folder_lock = _folder_lock(self.path)
                if self._folder_lock is None:
                    self._remove_created()
                    error = (
                        f"output folder {str(path)!r} is in use by another run; "
                        "wait for it to finish, or choose another --out"
                    )
                    raise _Busy()
                ownership.check_folder(self.path, writes=(*RESULT_FILES, *writes), command=command)
                remove_stale_partials(self.path)
                tmp = Path(tempfile.mkdtemp(prefix=PARTIAL_PREFIX, dir=self.path))
                token = tmp.name
                self._lock = _hold_lock(tmp / LOCK_FILE)
                ownership.mark(tmp)
            except _Busy:
                pass
            except (ownership.OwnershipError, InputError) as err:
                self._release()
                self._remove_created()
                error = str(err)
            except OSError as err:
                self._release()
                self._remove_created()
                error = _os_message(err, path)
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
        self, *, failed: bool = False, keep_failed: bool = False, petsc: tuple[str, ...] = ()
    ) -> None:
        """Rename everything into place (the summary last) and remove the temporary folder.

        Only what warpweft wrote is replaced or removed (solver/ownership.py): a converged
        commit removes the files of an earlier result that it does not bring again, a failed
        one (``failed``) only the record of an earlier failure; its fields (e.g. the series)
        are dropped, or with ``keep_failed`` renamed to ``*.FAILED.xdmf``.  Signals wait until
        the renaming is done, and then the new result stands: the commit is the run's end.
        If the launcher that started the run is gone (``kill -9``), nothing is committed.
        ``petsc``: names in the folder that PETSc options write (a log, a viewer's file),
        recorded as warpweft's so that the next run may write them again."""
        self.comm.barrier()
        error = None
        if self.comm.rank == 0:
            try:
                if _launcher_gone():
                    error = "gone"
                else:
                    with _signals_deferred(redeliver=False) as held:
                        self._commit(failed=failed, keep_failed=keep_failed, petsc=petsc)
                    if held:
                        name = signal.Signals(held[0]).name
                        sys.stderr.write(
                            f"warpweft: note: {name} arrived while the result was being "
                            "committed; the new result is complete\n"
                        )
            except (ownership.OwnershipError, InputError) as err:
                error = str(err)
            except OSError as err:
                error = _os_message(err, self.path)
            if error:
                self.abandon()
        error = self.comm.bcast(error, root=0)
        if error == "gone":
            raise LauncherGone()
        if error:
            raise InputError(error)

    def _commit(self, *, failed: bool, keep_failed: bool, petsc: tuple[str, ...]) -> None:
        if failed:
            _mark_failed(self.tmp, keep=keep_failed)
        names = sorted(
            (n for n in os.listdir(self.tmp) if n not in (LOCK_FILE, ownership.MARKER_FILE)),
            key=lambda n: (n == SUMMARY_FILE, n.endswith(".xdmf"), n),
        )
        old = ownership.read_manifest(self.path) or {}
        mine = {n: fp for n, fp in old.items() if ownership.owned(self.path, n, old)}
        for name in names:
            there = self.path / name
            if (there.exists() or there.is_symlink()) and name not in mine:
                raise ownership.OwnershipError(
                    f"output folder {str(self.path)!r} holds {name}, which warpweft did not "
                    "write (or which was changed since); nothing was replaced"
                )
        new = {n: ownership.fingerprint(self.tmp / n) for n in names}
        new.update({n: ownership.PETSC_ENTRY for n in petsc if n not in new})
        stale = [n for n in mine if n not in new and (not failed or n in FAILED_FILES)]
        ownership.write_manifest(self.path, {**mine, **new}, command=self.command)  # first
        if SUMMARY_FILE in names:  # incomplete from here on, until the new one lands
            (self.path / SUMMARY_FILE).unlink(missing_ok=True)
        for name in names:
            if name != SUMMARY_FILE:
                if (self.path / name).is_dir() and not (self.path / name).is_symlink():
                    _remove(self.path / name)  # an ADIOS2 .bp folder of ours
                os.replace(self.tmp / name, self.path / name)
        for name in stale:
            _remove(self.path / name)
        if SUMMARY_FILE in names:
            os.replace(self.tmp / SUMMARY_FILE, self.path / SUMMARY_FILE)
        kept = {n: fp for n, fp in mine.items() if n not in stale}
        ownership.write_manifest(self.path, {**kept, **new}, command=self.command)
        shutil.rmtree(self.tmp, ignore_errors=True)
        self._release()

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


class LauncherGone(KeyboardInterrupt):
    """The launcher that started this run died (``kill -9``): nothing may be committed."""

    signum = signal.SIGHUP


def _launcher_gone() -> bool:
    """Whether the launcher's lease (``$WARPWEFT_LEASE``, flocked while it lives) is free."""
    lease = os.environ.get(LEASE_ENV)
    if not lease:
        return False
    try:
        fd = os.open(lease, os.O_RDONLY)
    except OSError:
        return True  # the launcher removed it on its way out
    try:  # the launcher holds a shared lock while it lives: an exclusive one fails then
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    finally:
        os.close(fd)
    return True


def _check_mounted(path: Path) -> None:
    """In the launcher's container, a folder outside its host mounts would not reach the host."""
    mounts = [m for m in os.environ.get(MOUNTS_ENV, "").split("\n") if m]
    if not mounts:
        return
    real = Path(os.path.realpath(path))
    if not any(real == Path(m) or Path(m) in real.parents for m in mounts):
        raise InputError(
            f"{str(path)!r} is not in a host folder mounted into this container, so nothing "
            f"written there would reach the host; save below {' or '.join(mounts)}"
        )


def no_space(err: BaseException, folder: str | Path) -> bool:
    """Whether writing into ``folder`` failed for want of space: an ENOSPC anywhere in the
    chain of ``err`` (HDF5 and ADIOS2 say it in their own words), or a full file system."""
    import errno

    seen = set()
    e: BaseException | None = err
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        if "No space left on device" in str(e):
            return True
        e = e.__cause__ or e.__context__
    try:
        return shutil.disk_usage(folder).free < 1 << 20
    except OSError:
        return False


def _os_message(err: OSError, path: str | Path) -> str:
    """One line for an OSError while writing into the output folder."""
    import errno

    if err.errno == errno.ENOSPC:
        return f"no space left on device in output folder {str(path)!r}; earlier results kept"
    if err.errno == errno.EDQUOT:
        return f"disk quota exceeded in output folder {str(path)!r}; earlier results kept"
    why = err.strerror or str(err)
    return f"output folder {str(path)!r} cannot be written: {why}"


PARTIAL_PREFIX = ".partial-"
LOCK_FILE = ".lock"
STALE_UNLOCKED_S = 60.0  # a .partial-* without a lock file this old is a crashed run's


def failed_name(name: str) -> str:
    """fields.xdmf -> fields.FAILED.xdmf: the last iterate of a run that did not converge."""
    stem, ext = os.path.splitext(name)
    return f"{stem}.FAILED{ext}"


def _h5(name: str) -> str:
    return os.path.splitext(name)[0] + ".h5"


# Every file a run may leave in its folder: one of these names that is there and is not
# warpweft's refuses the folder up front (solver/ownership.py), before anything is solved.
RESULT_FILES = tuple(
    [SUMMARY_FILE, FAILED_SUMMARY_FILE, CHECKPOINT_FILE, *VTX_FILES.values()]
    + [RESTART_DIR, f"{RESTART_DIR}.new", f"{RESTART_DIR}.old"]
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

    The lock file carries warpweft's text (:data:`ownership.LOCK_TEXT`), written before it
    appears (a hard link of a finished file), so a ``.lock`` without it is someone else's and
    is refused.  The holder unlinks the file when it is done; a run that locked a file just
    unlinked (its inode no longer the one at the path) tries again on the new file."""
    path = folder / LOCK_FILE
    for _ in range(100):
        if not (path.exists() or path.is_symlink()):
            fd_new, draft = tempfile.mkstemp(prefix=".lock-", dir=folder)
            try:
                os.write(fd_new, ownership.LOCK_TEXT.encode())
                os.close(fd_new)
                with contextlib.suppress(FileExistsError):
                    os.link(draft, path)
            finally:
                os.unlink(draft)
        if not ownership.is_lock(path):
            if not (path.exists() or path.is_symlink()):
                continue  # unlinked by its holder just now
            kind = "a folder" if path.is_dir() and not path.is_symlink() else "a file"
            raise InputError(
                f"{path} is {kind} that warpweft did not make (its runs' lock file has that "
                "name); move it away or choose another --out"
            )
        try:
            fd = os.open(path, os.O_RDWR | os.O_NOFOLLOW)
        except FileNotFoundError:
            continue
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
    """Remove the ``.partial-*`` folders of warpweft runs that died (their marker proves them
    warpweft's, and their lock is free), and the folder's ``.lock`` if it is warpweft's and no
    run holds it; keep a live run's, and anything without the marker."""
    removed = []
    folder_lock = Path(path) / LOCK_FILE
    if ownership.is_lock(folder_lock):
        try:
            fd = _folder_lock(Path(path))  # None while a run (this one included) holds it
        except (InputError, OSError):
            fd = None
        if fd is not None:
            folder_lock.unlink(missing_ok=True)
            os.close(fd)
    for tmp in Path(path).glob(f"{PARTIAL_PREFIX}*"):
        try:
            if not ownership.is_marked(tmp):
                continue  # not one of ours (or one whose marker is still being written)
            lock = tmp / LOCK_FILE
            if lock.exists():
                fd = os.open(lock, os.O_RDWR | os.O_NOFOLLOW)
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
def _signals_deferred(*, redeliver: bool = True):
    """SIGINT, SIGTERM and SIGHUP are held back inside this block (it yields the list of
    those that arrived).  With ``redeliver`` they are handled as usual afterwards; without, the
    block's work stands and the caller says so (a commit that completed is the run's end).

    Python-level handlers, not a signal mask: MPI's threads would take a masked signal."""
    held: list[int] = []
    old = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            handler = signal.getsignal(sig)
            if handler not in (signal.SIG_IGN, None):
                old[sig] = signal.signal(sig, lambda signum, frame: held.append(signum))
    except ValueError:  # not the main thread: nothing to defer
        pass
    try:
        yield held
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if held and redeliver:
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
