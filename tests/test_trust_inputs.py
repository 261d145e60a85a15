"""Issue 25, "Trust": inputs that gave a traceback, a hang or silently wrong data are one line
(InputError; on the command line ``warpweft: error: ...``, exit 2, nothing written).

- ``bench``'s arguments, checked before anything is written or run (benchmarks/run.py);
- float parameters out of their range (θ = 1e308, tolerances >= 1, ...) and a load step below
  ``forming.min_step`` (solver/config.py), from the case file, the flag and the API alike;
- a named pipe, a symlink loop or a dangling symlink as the configuration or the mesh file, named
  as such and never opened blocking;
- the restart state: its per-step save does not grow with the steps (appended, not rewritten),
  and a damaged one (truncated, not an object, wrong types, a truncated file) is one line;
- ``slip_increment`` in ``forming.xdmf`` is the step's change of the slip, read back.
"""

from __future__ import annotations

import json
import os
import threading
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from conftest import cli
from mpi4py import MPI

from solver import config, forming, meshing, restart, results
from solver.config import InputError

SMALL_FORMING = {"plate.nx": 6, "plate.ny": 3, "forming.steps": 4}


def shared_tmp(tmp_path: Path) -> Path:
    """Rank 0's tmp_path on every rank (collective writes need one folder)."""
    return Path(MPI.COMM_WORLD.bcast(str(tmp_path), root=0))


def one_line(message: str) -> str:
    assert "\n" not in message.strip(), message
    return message


# --- 1. bench's arguments ------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["--ranks", "x,0,-1"], "--ranks"),
        (["--ranks", "0"], "--ranks"),
        (["--ranks", "1,1"], "--ranks"),
        (["--ranks", ""], "--ranks"),
        (["--meshes", "0x0"], "--meshes"),
        (["--meshes", "34x-19"], "--meshes"),
        (["--meshes", "34x19,"], "--meshes"),
        (["--parallel-meshes", "0x5"], "--parallel-meshes"),
        (["--substitution", "34x0"], "--substitution"),
        (["--budget", "nan"], "--budget"),
        (["--budget", "inf"], "--budget"),
        (["--budget", "0"], "--budget"),
        (["--budget", "-5"], "--budget"),
        (["--timeout", "nan"], "--timeout"),
        (["--runs", "floor,,slip"], "--runs"),
        (["--runs", "slipp"], "--runs"),
        (["--budget", "soon"], "--budget"),
        (["--meshes", "34x19", "--ranks", "2", "--parallel-meshes", "68x38"], "nothing to run"),
    ],
)
def test_bench_refuses_bad_arguments_before_anything(argv, expected, tmp_path, capsys, monkeypatch):
    """Each bad argument: exit 2, one line naming it, no output folder, no run started."""
    from benchmarks import run as bench

    def started(*args, **kwargs):
        raise AssertionError(f"a benchmark run started for {argv}")

    monkeypatch.setattr(bench, "run_child", started)
    monkeypatch.setattr(bench, "plot", started)
    out = tmp_path / "bench"
    try:
        code = bench.main([*argv, "--out", str(out)])
    except SystemExit as exit:  # argparse's own refusals
        code = exit.code
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warpweft: error: "), err
    assert expected in lines[0] and "Traceback" not in err
    assert not out.exists()


def test_bench_accepts_good_arguments(tmp_path):
    """The checks let the documented forms through (the plan they give)."""
    import argparse

    from benchmarks import run as bench

    args = argparse.Namespace(
        meshes="34x19, 68X38",
        runs="floor,slip-gs-it",
        ranks="2,1",
        parallel_meshes="68x38",
        linear="both",
        quick=False,
        substitution=None,
        timeout=60.0,
        budget=None,
        repeat=1,
    )
    assert bench.check_args(args) is None
    plan = bench.make_plan(args)
    assert {(s["nx"], k) for s, k in plan} == {(34, 1), (68, 1), (68, 2)}


# --- 2. float parameters: finite and in range ------------------------------------------------


@pytest.mark.parametrize(
    "key, value, expected",
    [
        ("material.theta", 1e308, "must be in [-360, 360]"),
        ("material.theta", -360.5, "must be in [-360, 360]"),
        ("material.theta", 10**400, "must be a finite number"),
        ("material.theta", float("nan"), "must be a finite number"),
        ("solver.outer_tol", 1.0, "must be in (0, 1)"),
        ("solver.outer_tol", 1e300, "must be in (0, 1)"),
        ("solver.atol_factor", 2.0, "must be in (0, 1)"),
        ("forming.min_step", 1.5, "must be in (0, 1]"),
        ("forming.locking_angle", 1e300, "must be in (0, 90]"),
        ("forming.locking_angle", 90.5, "must be in (0, 90]"),
    ],
)
def test_float_parameters_out_of_range(key, value, expected):
    """Each value was accepted (or raised OverflowError) before; now one InputError line."""
    with pytest.raises(InputError) as err:
        config.load("paper").with_overrides({key: value})
    assert expected in one_line(str(err.value))
    assert key.split(".")[0] in str(err.value)


def test_membrane_stiffness_must_not_overflow():
    with pytest.raises(InputError, match="material.layer1: the membrane stiffness .* overflows"):
        config.load("paper").with_overrides(
            {
                "material.layer1.E1": 1e308,
                "material.layer1.E2": 1e307,
                "material.layer1.kappa": 1.0,
                "material.thickness": 100,
            }
        )


def test_ranges_keep_the_shipped_cases_and_the_limits():
    for name in config.known_cases():
        config.load(name)
    cfg = config.load("paper").with_overrides(
        {"material.theta": -360.0, "forming.min_step": 1.0, "forming.locking_angle": 90.0}
    )
    assert cfg["material"]["theta"] == -360.0


def test_theta_through_the_api():
    import solver

    with pytest.raises(InputError, match=r"material.theta = 1e\+308: must be in \[-360, 360\]"):
        solver.run("paper", theta=1e308)


def test_case_file_theta(tmp_path):
    path = shared_tmp(tmp_path) / "wild.toml"
    if MPI.COMM_WORLD.rank == 0:
        text = resources.files("solver").joinpath("cases", "paper.toml").read_text()
        path.write_text(text.replace("theta = 0.0", "theta = 1e308"))
    MPI.COMM_WORLD.barrier()
    with pytest.raises(InputError, match=r"material.theta = 1e\+308"):
        config.load(str(path))


# --- 3. a load step below forming.min_step -------------------------------------------------


def test_steps_below_min_step():
    with pytest.raises(InputError) as err:
        config.load("bias-extension").with_overrides({"forming.steps": 10_000_000})
    message = one_line(str(err.value))
    assert "forming.steps = 10000000" in message and "1e-07" in message
    assert "forming.min_step = 0.001" in message and "at most 1000 steps" in message
    config.load("bias-extension").with_overrides({"forming.steps": 1000})  # 1e-3 itself: fine
    cfg = config.load("bias-extension").with_overrides(
        {"forming.steps": 10_000, "forming.min_step": 1e-4}
    )
    assert cfg["forming"]["steps"] == 10_000


@pytest.mark.serial_only
@pytest.mark.parametrize(
    "argv, expected",
    [
        (("paper", "--theta", "1e308"), "material.theta = 1e+308: must be in [-360, 360]"),
        (("bias-extension", "--steps", "10000000"), "below forming.min_step = 0.001"),
    ],
)
def test_command_line_refuses(argv, expected, tmp_path):
    out = tmp_path / "out"
    done = cli("run", *argv, "--out", str(out))
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warpweft: error: ") and expected in lines[0]
    assert not out.exists()


# --- 5. named pipes, symlink loops and dangling symlinks -----------------------------------


def _special_files(folder: Path) -> dict[str, Path]:
    """A named pipe, a symlink loop and a dangling symlink in ``folder`` (made on rank 0)."""
    paths = {
        "fifo": folder / "pipe.toml",
        "loop": folder / "loop.toml",
        "dangling": folder / "dangling.toml",
        "fifo-msh": folder / "pipe.msh",
        "loop-msh": folder / "loop.msh",
        "bare-loop": folder / "loop",
    }
    if MPI.COMM_WORLD.rank == 0:
        os.mkfifo(paths["fifo"])
        os.mkfifo(paths["fifo-msh"])
        os.symlink(folder / "loop2.toml", paths["loop"])
        os.symlink(paths["loop"], folder / "loop2.toml")
        os.symlink(folder / "loop2.msh", paths["loop-msh"])
        os.symlink(paths["loop-msh"], folder / "loop2.msh")
        os.symlink(folder / "gone.toml", paths["dangling"])
        os.symlink(folder / "loop3", paths["bare-loop"])
        os.symlink(paths["bare-loop"], folder / "loop3")
    MPI.COMM_WORLD.barrier()
    return paths


def _returns_in_time(call, timeout: float = 20.0):
    """call() in a daemon thread: what it raised or returned, failing if it blocks."""
    box: dict = {}

    def target():
        try:
            box["value"] = call()
        except Exception as err:  # noqa: BLE001 (the caller inspects it)
            box["error"] = err

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(timeout)
    assert not thread.is_alive(), "blocked (opening a named pipe?)"
    return box


@pytest.mark.parametrize(
    "which, expected",
    [
        ("fifo", "is a named pipe, not a file"),
        ("loop", "is a loop of symbolic links"),
        ("bare-loop", "is a loop of symbolic links"),
        ("dangling", "is a dangling symbolic link to "),
    ],
)
def test_configuration_file_kinds(which, expected, tmp_path):
    path = _special_files(shared_tmp(tmp_path))[which]
    box = _returns_in_time(lambda: config.load(str(path)))
    err = box.get("error")
    assert isinstance(err, InputError), box
    assert one_line(str(err)).startswith(f"configuration file {str(path)!r} {expected}")


@pytest.mark.parametrize(
    "which, expected",
    [("fifo-msh", "a named pipe, not a file"), ("loop-msh", "a loop of symbolic links")],
)
def test_mesh_file_kinds(which, expected, tmp_path):
    path = _special_files(shared_tmp(tmp_path))[which]
    box = _returns_in_time(
        lambda: config.load("paper").with_overrides({"plate.mesh_file": str(path)})
    )
    assert isinstance(box.get("error"), InputError), box
    assert str(box["error"]) == f"plate.mesh_file = {json.dumps(str(path))}: {expected}"
    # meshing reads it on its own too (a file changed after the configuration was checked)
    box = _returns_in_time(
        lambda: meshing.build(length=1, width=1, nx=1, ny=1, mesh_file=str(path))
    )
    assert isinstance(box.get("error"), InputError), box
    assert str(box["error"]) == f"mesh file {str(path)!r} is {expected}"


def test_file_names_with_a_nul_character():
    with pytest.raises(InputError, match="holds a NUL character"):
        config.load("paper").with_overrides({"plate.mesh_file": "plate\x00.msh"})
    with pytest.raises(InputError, match="holds a NUL character"):
        config.load("case\x00.toml")


def test_read_text_never_blocks_on_a_pipe(tmp_path):
    """A pipe put in place of a checked file: read_text raises, it does not wait for a writer."""
    path = _special_files(shared_tmp(tmp_path))["fifo"]
    box = _returns_in_time(lambda: config.read_text(path))
    assert isinstance(box.get("error"), OSError), box


# --- 3, 4. the restart state: appended per step, checked before it is read -----------------


def _state(k: int) -> dict:
    steps = [
        {"step": i, "load_factor": i / 50, "force": {"x": 1.5 * i}, "note": "x" * 300}
        for i in range(1, k + 1)
    ]
    history = [{"outer": j, "pressure_change": 0.1 / (j + 1)} for j in range(2 * k)]
    return {
        "t": k / 50,
        "dt": 0.02,
        "dt_prev": 0.02,
        "scale": 2.5,
        "warned": False,
        "cuts": 0,
        "newton_iterations": 3 * k,
        "steps": steps,
        "history": history,
    }


def _shot(record: dict, n: int) -> tuple:
    rng = np.random.default_rng(record["step"])
    return record, {"polygons": rng.random((n, 4, 2)), "gamma": rng.random(n)}


@pytest.fixture(scope="module")
def forming_model():
    cfg = config.load("bias-extension").with_overrides(SMALL_FORMING)
    return cfg, forming.build_model(cfg)


def _fill(model, seed: int) -> None:
    rng = np.random.default_rng(seed + MPI.COMM_WORLD.rank)
    for f in (model.u, model.u_old, model.u_older, model.slip_plastic, model.p):
        f.x.array[:] = rng.random(f.x.array.size)
        f.x.scatter_forward()


def _written_run(model, cfg, folder: Path, steps: int) -> list[dict]:
    """Save the restart state after each of ``steps`` synthetic steps; the size of state.json
    and the inode of steps.jsonl after each (rank 0)."""
    if MPI.COMM_WORLD.rank == 0:  # the run's output folder, as a run has it
        folder.parent.mkdir(parents=True, exist_ok=True)
    writer = restart.Writer(folder, cfg)
    seen = []
    shots: list = []
    for k in range(1, steps + 1):
        state = _state(k)
        if MPI.COMM_WORLD.rank == 0 and k in (1, 3, steps):
            shots.append(_shot(state["steps"][-1], 7))
        _fill(model, k)
        writer.save(model, state, shots)
        if MPI.COMM_WORLD.rank == 0:
            seen.append(
                {
                    "state": (folder / restart.STATE_FILE).stat().st_size,
                    "inode": (folder / restart.STEPS_FILE).stat().st_ino,
                    "first": (folder / restart.STEPS_FILE).read_bytes().splitlines()[0],
                    "fields": sorted(p.name for p in folder.glob("fields-*")),
                }
            )
    return seen


def test_restart_save_cost_does_not_grow_with_the_steps(forming_model, tmp_path):
    """40 steps: state.json stays the same size (the step records are appended to
    steps.jsonl, in place, not rewritten), one fields folder; the state reads back exactly."""
    cfg, model = forming_model
    folder = shared_tmp(tmp_path) / "run" / results.RESTART_DIR
    seen = _written_run(model, cfg, folder, 40)
    expected = {
        f.name: f.x.array.copy()
        for f in (model.u, model.u_old, model.u_older, model.slip_plastic, model.p)
    }
    if MPI.COMM_WORLD.rank == 0:
        # from step 4 to 39 (no snapshot taken between): only the digits of the counts
        assert abs(seen[38]["state"] - seen[3]["state"]) < 32
        assert len({s["inode"] for s in seen[1:]}) == 1  # appended, never rewritten
        assert len({s["first"] for s in seen}) == 1
        assert all(s["fields"] == [f"fields-{k:06d}.bp"] for k, s in enumerate(seen, 1))
        assert not folder.with_name(folder.name + ".new").exists()
    _fill(model, 999)
    state, shots = restart.load(folder.parent, model, cfg)
    for f in (model.u, model.u_old, model.u_older, model.slip_plastic, model.p):
        np.testing.assert_array_equal(f.x.array, expected[f.name])
    want = _state(40)
    assert state["steps"] == want["steps"] and state["history"] == want["history"]
    assert {k: state[k] for k in restart.SCALARS} == {k: want[k] for k in restart.SCALARS}
    if MPI.COMM_WORLD.rank == 0:
        assert [r["step"] for r, _ in shots] == [1, 3, 40]
        for (record, shot), k in zip(shots, (1, 3, 40), strict=True):
            assert record == want["steps"][k - 1]
            np.testing.assert_array_equal(shot["gamma"], _shot(want["steps"][k - 1], 7)[1]["gamma"])


def _damage(folder: Path, how: str) -> None:
    state = folder / restart.STATE_FILE
    doc = json.loads(state.read_text())
    if how == "truncated":
        text = state.read_text()
        state.write_text(text[: len(text) // 2])
    elif how == "list":
        state.write_text("[1, 2, 3]\n")
    elif how == "t-string":
        doc["state"]["t"] = "half"
        state.write_text(json.dumps(doc))
    elif how == "cuts-float":
        doc["state"]["cuts"] = 1.5
        state.write_text(json.dumps(doc))
    elif how == "counts":
        doc["counts"] = [1]
        state.write_text(json.dumps(doc))
    elif how == "fields-data":
        data = max((folder / doc["fields"]).rglob("data*"), key=lambda p: p.stat().st_size)
        data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    elif how == "steps-log":
        log = folder / restart.STEPS_FILE
        log.write_bytes(log.read_bytes()[:-10])
    elif how == "shot":
        shot = folder / restart.SHOTS_DIR / "shot-0.npz"
        shot.write_bytes(shot.read_bytes()[::-1])
    elif how == "binary":
        state.write_bytes(b"\xff\xfe\x00garbage")
    elif how == "fifo":
        log = folder / restart.HISTORY_FILE
        log.unlink()
        os.mkfifo(log)


@pytest.mark.parametrize(
    "how, expected",
    [
        ("truncated", "state.json is not valid JSON"),
        ("list", "state.json holds a JSON list, not an object"),
        ("t-string", 'state.t = "half" is not a number'),
        ("cuts-float", "state.cuts = 1.5 is not an integer"),
        ("counts", "'counts' must give"),
        ("fields-data", "bytes, the state records"),
        ("steps-log", "steps.jsonl has"),
        ("shot", "shots/shot-0.npz does not match its recorded checksum"),
        ("binary", "state.json is not text"),
        ("fifo", "history.jsonl is not a regular file"),
    ],
)
def test_damaged_restart_state_is_one_line(forming_model, tmp_path, how, expected):
    cfg, model = forming_model
    run = shared_tmp(tmp_path) / "run"
    folder = run / results.RESTART_DIR
    _written_run(model, cfg, folder, 3)
    if MPI.COMM_WORLD.rank == 0:
        _damage(folder, how)
    MPI.COMM_WORLD.barrier()
    box = _returns_in_time(lambda: restart.load(run, model, cfg), timeout=60)
    err = box.get("error")
    assert isinstance(err, InputError), box
    message = one_line(str(err))
    assert message.startswith(f"--restart {str(run)!r}: restart state {folder} is damaged: ")
    assert expected in message


def test_restart_reads_the_earlier_format(forming_model, tmp_path):
    """A state written by earlier versions (format 1: everything in state.json, the fields in
    state.bp, the snapshots in shots.npz) still restarts."""
    from solver import checkpoint

    cfg, model = forming_model
    run = shared_tmp(tmp_path) / "run"
    folder = run / results.RESTART_DIR
    if MPI.COMM_WORLD.rank == 0:
        folder.mkdir(parents=True)
    MPI.COMM_WORLD.barrier()
    _fill(model, 7)
    expected = model.u.x.array.copy()
    functions, _ = restart._split(model)
    checkpoint.write(folder / restart.LEGACY_FIELDS, model.mesh, functions, input_order=True)
    state = _state(5)
    if MPI.COMM_WORLD.rank == 0:
        record, shot = _shot(state["steps"][2], 4)
        np.savez(
            folder / restart.LEGACY_SHOTS, step0=3, polygons0=shot["polygons"], gamma0=shot["gamma"]
        )
        doc = {"parameters": restart._json(cfg.data), "state": state, "ranks": 1}
        (folder / restart.STATE_FILE).write_text(json.dumps(doc))
    MPI.COMM_WORLD.barrier()
    _fill(model, 8)
    got, shots = restart.load(run, model, cfg)
    np.testing.assert_array_equal(model.u.x.array, expected)
    assert got == state
    if MPI.COMM_WORLD.rank == 0:
        assert [r["step"] for r, _ in shots] == [3]
        np.testing.assert_array_equal(shots[0][1]["gamma"], shot["gamma"])


@pytest.mark.serial_only
def test_truncated_state_json_on_the_command_line(tmp_path):
    """The issue's case: one line, exit 2, nothing written."""
    folder = tmp_path / "old" / results.RESTART_DIR
    folder.mkdir(parents=True)
    (folder / restart.STATE_FILE).write_text('{"format": 2, "parameters": {"case": {"na')
    out = tmp_path / "new"
    done = cli(
        "run", "bias-extension", "--nx", "6", "--ny", "3", "--steps", "4", "--quiet",
        "--out", str(out), "--restart", str(tmp_path / "old"),
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "restart state" in lines[0] and "is damaged: " in lines[0], lines
    assert not out.exists()


# --- 6. slip_increment: the step's change of the slip --------------------------------------


def _series(h5: Path, name: str) -> list[np.ndarray]:
    import h5py

    with h5py.File(h5, "r") as f:
        group = f["Function"][name]
        keys = sorted(group, key=lambda k: float(k.replace("_", ".")))
        return [np.asarray(group[k]) for k in keys]


@pytest.mark.serial_only
def test_slip_increment_is_the_step_change_of_the_slip(tmp_path):
    """Read forming.xdmf's HDF5 back: at every step slip_increment = slip_n - slip_{n-1}
    (ū − ū_n, FormingModel.slip_increment), which is not zero."""
    out = tmp_path / "run"
    done = cli(
        "run", "bias-extension", "--nx", "10", "--ny", "5", "--steps", "6", "--quiet",
        "--out", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    h5 = out / Path(results.STEP_SERIES_FILES["forming"]).with_suffix(".h5")
    slip = _series(h5, "slip")
    increment = _series(h5, "slip_increment")
    summary = json.loads((out / results.SUMMARY_FILE).read_text())
    assert len(slip) == len(increment) == len(summary["steps"]) >= 6
    previous = np.zeros_like(slip[0])
    scale = max(np.abs(s).max() for s in slip)
    for n, (s, d) in enumerate(zip(slip, increment, strict=True), start=1):
        assert np.abs(d).max() > 1e-6 * scale, f"step {n}: slip_increment is zero"
        np.testing.assert_allclose(d, s - previous, rtol=0, atol=1e-12 * scale)
        previous = s
