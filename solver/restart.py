"""Restart of a forming run: its state after the last completed load step, and reading it back.

A forming run writes, after every accepted step (:func:`solver.simulation.run_steps`),
``DIR/restart/``: the fields that carry the loading history (u, u at the last two steps, the
irreversible slip ū_p, the pressure p) as an adios4dolfinx checkpoint ``state.bp``, and the
driver's scalars (load factor, increment, the step records and outer steps) in ``state.json``,
written last.  The folder lives beside the
run's temporary folder, not in it, so that it survives an interrupt (SIGTERM, Ctrl-C, a crash);
the commit of a finished run removes it.  ``warpweft run CASE --restart DIR`` continues from it
on a mesh built as the first run's (the same case, the same gmsh call), on any number of ranks.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
from pathlib import Path
from typing import Any

import numpy as np
from dolfinx import fem

from . import checkpoint, results
from .config import Config, InputError

STOP_ENV = "WARPWEFT_STOP_AFTER_STEP"  # test hook: SIGTERM to itself after that step's state
STATE_FIELDS = "state.bp"
STATE_FILE = "state.json"
SHOTS_FILE = "shots.npz"  # the shear-angle maps' snapshots so far (rank 0)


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


def _jsonable(data: Any) -> Any:
    return json.loads(json.dumps(data, default=results._jsonable))


def save(folder: Path, model, cfg: Config, state: dict[str, Any], shots: list) -> None:
    """Write the restart state into ``folder`` (replacing it; collective)."""
    comm = model.mesh.comm
    new = folder.with_name(folder.name + ".new")
    if comm.rank == 0:
        shutil.rmtree(new, ignore_errors=True)
        new.mkdir(parents=True)
    comm.barrier()
    functions, _ = _split(model)
    checkpoint.write(new / STATE_FIELDS, model.mesh, functions, input_order=True)
    if comm.rank == 0:
        arrays = {}
        for i, (record, shot) in enumerate(shots):
            arrays[f"step{i}"] = np.array(record["step"])
            arrays[f"polygons{i}"] = shot["polygons"]
            arrays[f"gamma{i}"] = shot["gamma"]
        np.savez(new / SHOTS_FILE, **arrays)
        doc = {"parameters": cfg.data, "state": state, "ranks": comm.size}
        (new / STATE_FILE).write_text(json.dumps(_jsonable(doc)) + "\n")
        with results._signals_deferred():
            checkpoint.replace_dir(new, folder)
    comm.barrier()


def _found(folder: Path) -> Path | None:
    for candidate in (folder, folder.with_name(folder.name + ".old")):  # .old: between renames
        if (candidate / STATE_FILE).is_file():
            return candidate
    return None


def load(folder: str | Path, model, cfg: Config) -> tuple[dict[str, Any], list]:
    """Restore the model's fields from the restart state in the run folder ``folder``; return
    the driver's state and the snapshots (rank 0; empty elsewhere).  Raises InputError if there
    is none or it belongs to another case."""
    comm = model.mesh.comm
    where = _found(Path(folder) / results.RESTART_DIR)
    error = None
    doc = None
    if comm.rank == 0:
        if where is None:
            error = (
                f"--restart {str(folder)!r}: no checkpoint ({results.RESTART_DIR}/{STATE_FILE}) "
                "there; a forming run writes one after each load step, and removes it when it "
                "finishes"
            )
        else:
            doc = json.loads((where / STATE_FILE).read_text())
            diff = _first_difference(doc["parameters"], _jsonable(cfg.data))
            if diff is not None:
                error = (
                    f"--restart {str(folder)!r}: the checkpoint is of another case "
                    f"({diff} differs); restart with the same case and options"
                )
    error, doc, where = comm.bcast((error, doc, where), root=0)
    if error:
        raise InputError(error)
    functions, pieces = _split(model)
    checkpoint.read_into(where / STATE_FIELDS, functions)
    for whole, dofs, piece in pieces:
        whole.x.array[dofs] = piece.x.array
    model.slip_plastic.x.array[:] = functions[-2].x.array
    model.p.x.array[:] = functions[-1].x.array
    for f in (model.u, model.u_old, model.u_older, model.slip_plastic, model.p):
        f.x.scatter_forward()
    shots = []
    if comm.rank == 0:
        steps = {s["step"]: s for s in doc["state"]["steps"]}
        with np.load(where / SHOTS_FILE) as data:
            for i in range(sum(1 for k in data.files if k.startswith("step"))):
                record = steps[int(data[f"step{i}"])]
                shots.append(
                    (record, {"polygons": data[f"polygons{i}"], "gamma": data[f"gamma{i}"]})
                )
    return doc["state"], shots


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
