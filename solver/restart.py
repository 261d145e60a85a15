"""Restart of a forming run: its state after the last completed load step, and reading it back.

A forming run keeps, after every accepted step (:func:`solver.simulation.run_steps`, through a
:class:`Writer`), ``DIR/restart/``:

- ``fields-NNNNNN.bp``: the fields that carry the loading history after step N (u, u at the
  last two steps, the irreversible slip ū_p, the pressure p), an adios4dolfinx checkpoint;
- ``steps.jsonl`` and ``history.jsonl``: the step records and the outer steps, one JSON line
  each, *appended* as the run goes;
- ``shots/shot-K.npz``: the shear-angle maps' snapshots, each written once;
- ``state.json``, replaced last and atomically: the driver's scalars (load factor, increment,
  cuts), the case, how many lines of each log and which fields folder make the state, and the
  size and SHA-256 of every file of it.

A step's save writes the new fields, its own lines and ``state.json`` (whose size does not grow
with the steps), so its cost does not depend on how many steps came before.  Whatever a signal
or a crash interrupts, ``state.json`` names a complete state: lines appended after it are
ignored, the older fields folder is removed only once it no longer names it.

The folder lives beside the run's temporary folder, not in it, so that it survives an interrupt
(SIGTERM, Ctrl-C, a crash); the commit of a finished run removes it.  ``warpweft run CASE
--restart DIR`` continues from it on a mesh built as the first run's (the same case, the same
gmsh call), on any number of ranks.  Every file is checked against the sizes and checksums of
``state.json`` before anything is read, so that a damaged state is one line (InputError), not a
traceback or a reader that blocks on a truncated ADIOS2 file.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import shutil
import signal
import stat
from pathlib import Path
from typing import Any

import numpy as np
from dolfinx import fem

from . import checkpoint, ownership, results
from .config import Config, InputError

STOP_ENV = "WARPWEFT_STOP_AFTER_STEP"  # test hook: SIGTERM to itself after that step's state
STATE_FILE = "state.json"
STEPS_FILE = "steps.jsonl"
HISTORY_FILE = "history.jsonl"
SHOTS_DIR = "shots"
FORMAT = 2
# the names this module makes in the folder: while it holds only these, it is warpweft's
# (solver/ownership.py); a file a user adds makes it theirs, and it is never removed then
NAMES = (STATE_FILE, f"{STATE_FILE}.partial", STEPS_FILE, HISTORY_FILE, SHOTS_DIR, "fields-*.bp")
# format 1 (earlier versions): the whole state in state.json, the fields in state.bp
LEGACY_FIELDS = "state.bp"
LEGACY_SHOTS = "shots.npz"
# the driver's scalars in state.json and what they must be
SCALARS: dict[str, str] = {
    "t": "number",
    "dt": "number",
    "dt_prev": "number",
    "scale": "number",
    "warned": "boolean",
    "cuts": "integer",
    "newton_iterations": "integer",
}
_KINDS: dict[str, tuple[type, ...]] = {
    "number": (int, float),
    "boolean": (bool,),
    "integer": (int,),
}


def _fields_dir(step: int) -> str:
    return f"fields-{step:06d}.bp"


def _parts(model) -> list[tuple[fem.Function, str]]:
    return [(model.u, "u"), (model.u_old, "u_old"), (model.u_older, "u_older")]


def _split(model) -> tuple[list[fem.Function], list[tuple[fem.Function, np.ndarray, fem.Function]]]:
    """The restart fields as Functions of non-mixed spaces (adios4dolfinx reads those), and for
    each piece of a mixed Function (whole, dofs of the piece, piece)."""
    maps = [model.V.sub(i).collapse() for i in range(model.V.num_sub_spaces)]
    pieces = []
    for whole, name in _parts(model):
        for i, (space, dofs) in enumerate(maps):
            piece = fem.Function(space, name=f"{name}_{i + 1}")
            piece.x.array[:] = whole.x.array[dofs]
            pieces.append((whole, np.asarray(dofs), piece))
    plastic = model.slip_plastic.copy()
    plastic.name = "slip_plastic"
    p = model.p.copy()
    p.name = "p"
    return [*(piece for _, _, piece in pieces), plastic, p], pieces


def _line(record: Any) -> bytes:
    return (json.dumps(record, default=results._jsonable) + "\n").encode()


def _digest(path: Path, size: int | None = None) -> str:
    """SHA-256 of the file ``path`` (of its first ``size`` bytes)."""
    h = hashlib.sha256()
    left = math.inf if size is None else size
    with open(path, "rb") as f:
        while left > 0:
            chunk = f.read(int(min(left, 1 << 20)))
            if not chunk:
                break
            h.update(chunk)
            left -= len(chunk)
    return h.hexdigest()


def _tree(folder: Path, prefix: str) -> dict[str, dict[str, Any]]:
    """Size and SHA-256 of every file below ``folder``, by its path from the restart folder."""
    out = {}
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        name = f"{prefix}/{path.relative_to(folder).as_posix()}"
        out[name] = {"size": path.stat().st_size, "sha256": _digest(path)}
    return out


class Writer:
    """Keeps a forming run's restart state in ``folder`` (``DIR/restart``), one
    :meth:`save` per accepted step.  The first save of a run builds the folder afresh (beside
    it, then renamed into place); later ones add the step's files to it."""

    def __init__(self, folder: str | Path, cfg: Config) -> None:
        self.folder = Path(folder)
        self.cfg = cfg
        self.started = False  # whether the folder is this run's (its first save is done)
        self.counts = {"steps": 0, "history": 0, "shots": 0}  # what the folder holds (rank 0)
        self.logs: dict[str, Any] = {}  # per log: its size and running SHA-256
        self.shots: dict[str, dict[str, Any]] = {}  # the snapshots' files, size and checksum
        self.fields: str | None = None

    def save(self, model, state: dict[str, Any], shots: list) -> None:
        """Write the state after the step just accepted (collective).  ``state``: the
        driver's scalars with the lists ``steps`` and ``history``; ``shots``: the snapshots
        so far, (record, {"polygons", "gamma"}) on rank 0."""
        comm = model.mesh.comm
        first = not self.started
        where = self.folder.with_name(self.folder.name + ".new") if first else self.folder
        if comm.rank == 0 and first:
            ownership.claim_live(where.parent, where.name, NAMES)  # before it appears
            shutil.rmtree(where, ignore_errors=True)
            (where / SHOTS_DIR).mkdir(parents=True)
            self.logs = {
                name: {"size": 0, "hash": hashlib.sha256()} for name in (STEPS_FILE, HISTORY_FILE)
            }
            self.shots = {}
        comm.barrier()
        step = len(state["steps"])
        fields = _fields_dir(step)
        functions, _ = _split(model)
        checkpoint.write(where / fields, model.mesh, functions, input_order=True)
        comm.barrier()
        if comm.rank == 0:
            self._save_rank0(where, fields, state, shots)
            if first:
                with results._signals_deferred():
                    checkpoint.replace_dir(where, self.folder, live=NAMES)
        self.started = True
        comm.barrier()

    def _save_rank0(self, where: Path, fields: str, state: dict[str, Any], shots: list) -> None:
        counts = self.counts
        for name, key in ((STEPS_FILE, "steps"), (HISTORY_FILE, "history")):
            new = b"".join(_line(r) for r in state[key][counts[key] :])
            with open(where / name, "ab") as f:
                f.write(new)
            self.logs[name]["size"] += len(new)
            self.logs[name]["hash"].update(new)
            counts[key] = len(state[key])
        for i in range(counts["shots"], len(shots)):
            record, shot = shots[i]
            name = f"{SHOTS_DIR}/shot-{i}.npz"
            buffer = io.BytesIO()
            np.savez(buffer, step=record["step"], polygons=shot["polygons"], gamma=shot["gamma"])
            data = buffer.getvalue()
            (where / name).write_bytes(data)
            self.shots[name] = {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
        counts["shots"] = len(shots)
        files = {
            **_tree(where / fields, fields),
            **self.shots,
            **{
                name: {"size": log["size"], "sha256": log["hash"].hexdigest()}
                for name, log in self.logs.items()
            },
        }
        doc = {
            "format": FORMAT,
            "parameters": self.cfg.data,
            "state": {k: state[k] for k in SCALARS},
            "counts": dict(counts),
            "fields": fields,
            "files": files,
        }
        text = json.dumps(doc, default=results._jsonable) + "\n"
        partial = where / (STATE_FILE + ".partial")
        partial.write_text(text)
        with results._signals_deferred():
            os.replace(partial, where / STATE_FILE)
            old, self.fields = self.fields, fields
            if old is not None and old != fields:
                shutil.rmtree(where / old, ignore_errors=True)


def save(folder: Path, model, cfg: Config, state: dict[str, Any], shots: list) -> None:
    """Write the restart state into ``folder`` afresh (collective): one :class:`Writer`'s
    first save."""
    Writer(folder, cfg).save(model, state, shots)


def _found(folder: Path) -> Path | None:
    for candidate in (folder, folder.with_name(folder.name + ".old")):  # .old: between renames
        if (candidate / STATE_FILE).is_file():
            return candidate
    return None


class _Damaged(Exception):
    """What is wrong with a restart state (the message's tail)."""


def _read_doc(where: Path) -> dict[str, Any]:
    """state.json, checked for its structure (raises _Damaged)."""
    try:
        raw = (where / STATE_FILE).read_bytes()
        doc = json.loads(raw.decode())
    except OSError as err:
        raise _Damaged(f"{STATE_FILE} cannot be read ({err.strerror or err})") from None
    except UnicodeDecodeError:
        raise _Damaged(f"{STATE_FILE} is not text") from None
    except json.JSONDecodeError as err:
        raise _Damaged(f"{STATE_FILE} is not valid JSON ({err}; truncated?)") from None
    except RecursionError:
        raise _Damaged(f"{STATE_FILE} is nested too deeply") from None
    if not isinstance(doc, dict):
        raise _Damaged(f"{STATE_FILE} holds a JSON {type(doc).__name__}, not an object")
    if not isinstance(doc.get("parameters"), dict):
        raise _Damaged(f"{STATE_FILE} has no 'parameters' object (the case)")
    state = doc.get("state")
    if not isinstance(state, dict):
        raise _Damaged(f"{STATE_FILE} has no 'state' object")
    for key, kind in SCALARS.items():
        value = state.get(key)
        types = _KINDS[kind]
        if not isinstance(value, types) or (kind != "boolean" and isinstance(value, bool)):
            article = "an" if kind == "integer" else "a"
            raise _Damaged(f"state.{key} = {json.dumps(value)} is not {article} {kind}")
        if isinstance(value, float) and not math.isfinite(value):
            raise _Damaged(f"state.{key} = {value} is not finite")
    if not (0.0 <= state["t"] <= 1.0 and state["dt"] > 0 and state["dt_prev"] >= 0):
        raise _Damaged("the load factor t or the increments dt, dt_prev are out of range")
    fmt = doc.get("format", 1)
    if fmt == 1:  # the whole lists in state.json
        for key in ("steps", "history"):
            records = state.get(key)
            if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
                raise _Damaged(f"state.{key} is not a list of JSON objects")
        return doc
    if fmt != FORMAT:
        raise _Damaged(f"format {json.dumps(fmt)} is not {FORMAT}")
    counts, files, fields = doc.get("counts"), doc.get("files"), doc.get("fields")
    if not isinstance(counts, dict) or any(
        type(counts.get(k)) is not int or counts[k] < 0 for k in ("steps", "history", "shots")
    ):
        raise _Damaged("'counts' must give the steps, history and shots as integers >= 0")
    if not isinstance(fields, str) or fields != _fields_dir(counts["steps"]):
        raise _Damaged(f"'fields' = {json.dumps(fields)} is not the last step's folder")
    if not isinstance(files, dict) or not all(
        isinstance(v, dict)
        and type(v.get("size")) is int
        and v["size"] >= 0
        and isinstance(v.get("sha256"), str)
        for v in files.values()
    ):
        raise _Damaged("'files' must give each file's size and sha256")
    shots = [f"{SHOTS_DIR}/shot-{i}.npz" for i in range(counts["shots"])]
    needed = [STEPS_FILE, HISTORY_FILE, *shots]
    missing = [n for n in needed if n not in files]
    if missing or not any(n.startswith(fields + "/") for n in files):
        raise _Damaged(f"'files' does not list {(missing or [fields])[0]}")
    return doc


def _check_files(where: Path, files: dict[str, dict[str, Any]]) -> None:
    """Every file of the state has its recorded size (at least, for the appended logs) and
    checksum (of that many bytes)."""
    for name, entry in files.items():
        path = where / name
        if ".." in Path(name).parts or Path(name).is_absolute():
            raise _Damaged(f"'files' names {name!r}, outside the restart folder")
        try:
            info = os.stat(path)
        except OSError:
            raise _Damaged(f"{name} is missing") from None
        if not stat.S_ISREG(info.st_mode):  # a named pipe would block the reader
            raise _Damaged(f"{name} is not a regular file")
        size = info.st_size
        appended = name in (STEPS_FILE, HISTORY_FILE)
        if size < entry["size"] or (size != entry["size"] and not appended):
            raise _Damaged(f"{name} has {size} bytes, the state records {entry['size']}")
        if _digest(path, entry["size"]) != entry["sha256"]:
            raise _Damaged(f"{name} does not match its recorded checksum")


def _read_lines(path: Path, size: int, count: int) -> list[Any]:
    text = path.read_bytes()[:size].decode()
    lines = text.splitlines()
    if len(lines) != count:
        raise _Damaged(f"{path.name} holds {len(lines)} records, the state records {count}")
    try:
        out = [json.loads(line) for line in lines]
    except json.JSONDecodeError as err:
        raise _Damaged(f"{path.name} is not valid JSON lines ({err})") from None
    if not all(isinstance(r, dict) for r in out):
        raise _Damaged(f"{path.name} holds a record that is not a JSON object")
    return out


def _read_state(where: Path) -> tuple[dict[str, Any], Path, list[tuple[int, Path]]]:
    """state.json with the driver's state (and its lists), the fields' checkpoint and the
    snapshots' files (index, file; index -1: format 1's one file of all); raises _Damaged."""
    doc = _read_doc(where)
    state = dict(doc["state"])
    if doc.get("format", 1) == 1:
        if not (where / LEGACY_FIELDS).is_dir():
            raise _Damaged(f"{LEGACY_FIELDS} is missing")
        return doc, where / LEGACY_FIELDS, [(-1, where / LEGACY_SHOTS)]
    _check_files(where, doc["files"])
    counts, files = doc["counts"], doc["files"]
    state["steps"] = _read_lines(where / STEPS_FILE, files[STEPS_FILE]["size"], counts["steps"])
    state["history"] = _read_lines(
        where / HISTORY_FILE, files[HISTORY_FILE]["size"], counts["history"]
    )
    if [s.get("step") for s in state["steps"]] != list(range(1, counts["steps"] + 1)):
        raise _Damaged(f"{STEPS_FILE}: the steps are not numbered 1 to {counts['steps']}")
    shots = [(i, where / f"{SHOTS_DIR}/shot-{i}.npz") for i in range(counts["shots"])]
    doc["state"] = state
    return doc, where / doc["fields"], shots


def _read_shots(
    places: list[tuple[int, Path]], steps: list[dict[str, Any]]
) -> list[tuple[dict[str, Any], dict[str, np.ndarray]]]:
    """The snapshots (record, maps) from their files; raises _Damaged."""
    by_step = {s.get("step"): s for s in steps}
    shots = []
    try:
        for index, path in places:
            with np.load(path) as data:
                if index < 0:  # format 1: all snapshots in one file
                    count = sum(1 for k in data.files if k.startswith("step"))
                    for i in range(count):
                        shots.append(
                            (
                                by_step[int(data[f"step{i}"])],
                                {"polygons": data[f"polygons{i}"], "gamma": data[f"gamma{i}"]},
                            )
                        )
                else:
                    record = by_step[int(data["step"])]
                    shots.append((record, {"polygons": data["polygons"], "gamma": data["gamma"]}))
    except (OSError, ValueError, KeyError, EOFError) as err:
        raise _Damaged(
            f"a shear-map snapshot cannot be read ({type(err).__name__}: {err})"
        ) from None
    return shots


def load(folder: str | Path, model, cfg: Config) -> tuple[dict[str, Any], list]:
    """Restore the model's fields from the restart state in the run folder ``folder``; return
    the driver's state and the snapshots (rank 0; empty elsewhere).  Raises InputError (one
    line) if there is none, it belongs to another case, or it is damaged."""
    comm = model.mesh.comm
    where = _found(Path(folder) / results.RESTART_DIR)
    error = None
    state = None
    fields_path = None
    shots: list = []
    if comm.rank == 0:
        if where is None:
            error = (
                f"--restart {str(folder)!r}: no checkpoint ({results.RESTART_DIR}/{STATE_FILE}) "
                "there; a forming run writes one after each load step, and removes it when it "
                "finishes"
            )
        else:
            try:
                doc, fields_path, places = _read_state(where)
                diff = _first_difference(doc["parameters"], _json(cfg.data))
                if diff is not None:
                    error = (
                        f"--restart {str(folder)!r}: the checkpoint is of another case "
                        f"({diff} differs); restart with the same case and options"
                    )
                else:
                    state = doc["state"]
                    shots = _read_shots(places, state["steps"])
            except _Damaged as err:
                error = f"--restart {str(folder)!r}: restart state {where} is damaged: {err}"
    error, state, fields_path = comm.bcast((error, state, fields_path), root=0)
    if error:
        raise InputError(error)
    functions, pieces = _split(model)
    try:
        checkpoint.read_into(fields_path, functions)
    except (KeyError, RuntimeError, ValueError, OSError) as err:  # a format-1 state, unchecked
        raise InputError(
            f"--restart {str(folder)!r}: restart state {where} is damaged: its fields cannot "
            f"be read ({err})"
        ) from None
    for whole, dofs, piece in pieces:
        whole.x.array[dofs] = piece.x.array
    model.slip_plastic.x.array[:] = functions[-2].x.array
    model.p.x.array[:] = functions[-1].x.array
    for f in (model.u, model.u_old, model.u_older, model.slip_plastic, model.p):
        f.x.scatter_forward()
    return state, shots


def _json(data: Any) -> Any:
    return json.loads(json.dumps(data, default=results._jsonable))


def _first_difference(a: Any, b: Any, where: str = "") -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            found = _first_difference(a.get(key), b.get(key), f"{where}{key}.")
            if found:
                return found
        return None
    return None if a == b else where.rstrip(".") or "the case"


def stop_hook(step: int) -> None:
    """Test hook: with $WARPWEFT_STOP_AFTER_STEP = step, each rank sends itself SIGTERM once
    that step's restart state is written."""
    if os.environ.get(STOP_ENV, "").strip() == str(step):
        os.kill(os.getpid(), signal.SIGTERM)
