"""A case end to end (solver/simulation.py) when things go wrong: solver failure, interrupted
runs, a fault on one rank, reproducible summaries, ``--version``; the options every kind of run
honours or refuses.

The tests that start ``python3 -m solver`` (or mpirun) in subprocesses are ``serial_only``; the
others run serially and under ``mpirun -n 2``.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, cli
from mpi4py import MPI

from solver import ownership, postprocess, results

SERIAL = pytest.mark.serial_only  # the tests that start their own processes

SMALL = ("paper-slip", "--theta", "30", "--nx", "12", "--ny", "6", "--quiet")
FIELDS = {"fields.xdmf", "fields.h5", results.CHECKPOINT_FILE, *results.VTX_FILES.values()}
FAILED = {"fields.FAILED.xdmf", "fields.FAILED.h5"}
HEAD = {"schema_version", "versions", "created"}  # every summary starts with them


def snapshot(folder: Path) -> dict[str, bytes]:
    """The results under ``folder`` with their bytes; the manifest aside (a failed run adds
    its record to it)."""
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in folder.rglob("*")
        if p.is_file() and p.name != ownership.MANIFEST_FILE
    }


def good_run(out: Path, *extra: str) -> dict[str, bytes]:
    proc = cli("run", *SMALL, "--out", str(out), *extra)
    assert proc.returncode == 0, proc.stderr
    files = snapshot(out)
    assert {"summary.json", *FIELDS} <= {Path(k).parts[0] for k in files}  # .bp are folders
    return files


def leaves(node, path: str = ""):
    """(path, value) of every leaf of a JSON document."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from leaves(value, f"{path}.{key}")
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from leaves(value, f"{path}[{i}]")
    else:
        yield path, node


# --- solver failure ------------------------------------------------------------------------------


@SERIAL
@pytest.mark.parametrize("np", [1, 2])
def test_divergence_exits_3_and_keeps_earlier_results(np: int, tmp_path: Path) -> None:
    """-snes_max_it 1 on the sliding case: exit 3, the reason, |F| and the outer step named;
    the earlier converged results stay byte for byte, and the failure is recorded beside them
    in summary.FAILED.json (converged false, the history only), with no fields of its own."""
    out = tmp_path / "out"
    earlier = good_run(out)
    proc = cli("run", *SMALL, "--np", str(np), "--out", str(out), "-snes_max_it", "1")
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for phrase in ("outer step 1", "DIVERGED_MAX_IT", "|F| =", "no solution written"):
        assert phrase in lines[0], (phrase, lines[0])
    assert "earlier results kept" in lines[0] and results.FAILED_SUMMARY_FILE in lines[0]
    after = snapshot(out)
    assert set(after) == {*earlier, results.FAILED_SUMMARY_FILE}
    assert all(after[name] == data for name, data in earlier.items())
    summary = json.loads((out / results.FAILED_SUMMARY_FILE).read_text())
    assert summary["converged"] is False
    assert set(summary) <= {"converged", "error", "history", "ranks", "parameters"} | HEAD
    assert [h["reason"] for h in summary["history"]] == ["DIVERGED_MAX_IT"]
    assert summary["history"][0]["newton_iterations"] == 1
    assert summary["ranks"] == np


@SERIAL
def test_pressure_loop_failure_exits_3(tmp_path: Path) -> None:
    """The outer loop needs two steps here: max_outer = 1 is a failure, never a result."""
    case = tmp_path / "case.toml"
    text = (ROOT / "solver" / "cases" / "paper-slip.toml").read_text()
    case.write_text(text.replace("max_outer = 30", "max_outer = 1"))
    out = tmp_path / "out"
    proc = cli("run", str(case), *SMALL[1:], "--out", str(out))
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    for phrase in ("did not converge in 1 outer steps", "outer step 1: Newton CONVERGED", "|F| ="):
        assert phrase in proc.stderr, (phrase, proc.stderr)
    assert sorted(os.listdir(out)) == [ownership.MANIFEST_FILE, results.FAILED_SUMMARY_FILE]
    summary = json.loads((out / results.FAILED_SUMMARY_FILE).read_text())
    assert summary["converged"] is False and len(summary["history"]) == 1


@SERIAL
def test_keep_failed(tmp_path: Path) -> None:
    """--keep-failed writes the last iterate under a name that cannot be mistaken; the next
    good run replaces the failure's files with a solution."""
    out = tmp_path / "out"
    proc = cli("run", *SMALL, "--out", str(out), "--keep-failed", "-snes_max_it", "1")
    assert proc.returncode == 3, proc.stderr
    assert "fields.FAILED.xdmf" in proc.stderr
    assert set(os.listdir(out)) == {ownership.MANIFEST_FILE, results.FAILED_SUMMARY_FILE, *FAILED}
    xdmf = (out / "fields.FAILED.xdmf").read_text()
    assert "fields.FAILED.h5:" in xdmf and "fields.h5:" not in xdmf
    assert json.loads((out / results.FAILED_SUMMARY_FILE).read_text())["converged"] is False
    good_run(out)
    assert set(os.listdir(out)) == {ownership.MANIFEST_FILE, "summary.json", "summary.png", *FIELDS}


# --- interrupted runs ----------------------------------------------------------------------------

BIG = ("paper-slip", "--nx", "100", "--ny", "50")


def _interrupt(out: Path, sig: int, *, np: int = 1, delay: float = 0.5, group: bool = False):
    """Start a run big enough to last seconds, wait until it is solving, send ``sig`` (with
    ``group``, to the whole process group, as Ctrl-C in a terminal does)."""
    cmd = [sys.executable, "-m", "solver", "run", *BIG, "--np", str(np), "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=group,
    )  # fmt: skip
    first = proc.stdout.readline()  # "warpweft: case ..." once the mesh is built
    assert first.startswith("warpweft: case"), (first, proc.stderr.read() if not first else "")
    assert any(p.name.startswith(".partial-") for p in out.iterdir())  # mid-run
    time.sleep(delay)
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    return proc.returncode, first + stdout, stderr


@SERIAL
@pytest.mark.parametrize(
    ("sig", "np", "group"),
    [
        (signal.SIGINT, 1, False),
        (signal.SIGTERM, 1, False),
        (signal.SIGTERM, 2, False),
        (signal.SIGINT, 1, True),
        (signal.SIGINT, 2, True),
    ],
    ids=["SIGINT", "SIGTERM", "SIGTERM-np2", "ctrl-c", "ctrl-c-np2"],
)
def test_interrupt(sig: int, np: int, group: bool, tmp_path: Path) -> None:
    """One line, exit 128 + signal, earlier results untouched, no .partial-* left behind."""
    out = tmp_path / "out"
    before = good_run(out)
    code, stdout, stderr = _interrupt(out, sig, np=np, group=group)
    assert code == 128 + sig, (code, stderr)
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines() == [
        f"warpweft: error: interrupted by {signal.Signals(sig).name}; no partial results written"
    ]
    assert "converged in" not in stdout  # it was stopped mid-solve, not after
    assert snapshot(out) == before


@SERIAL
def test_kill_9_then_next_run_cleans_up(tmp_path: Path) -> None:
    """kill -9 cannot be caught: earlier results stay intact, the dead run's .partial-* and
    .lock (both free) are taken over by the next run in the folder, a live run's are not."""
    out = tmp_path / "out"
    before = good_run(out)
    code, _, _ = _interrupt(out, signal.SIGKILL, delay=0.2)
    assert code == -signal.SIGKILL
    left = {k for k in snapshot(out) if not k.startswith(".partial-")}
    assert left == {*before, results.LOCK_FILE}
    assert all(snapshot(out)[k] == v for k, v in before.items())
    stale = [p for p in out.iterdir() if p.name.startswith(".partial-")]
    assert len(stale) == 1
    live = results.OutputDir(out, MPI.COMM_SELF)  # holds its lock, as a running run does
    assert live.tmp.is_dir() and not stale[0].exists()
    assert results.remove_stale_partials(out) == []
    assert live.tmp.is_dir()
    live.abandon()
    assert sorted(os.listdir(out)) == sorted(
        {ownership.MANIFEST_FILE, *(Path(k).parts[0] for k in before)}
    )


@SERIAL
def test_commit_defers_signals(tmp_path: Path, capfd: pytest.CaptureFixture) -> None:
    """A SIGTERM during the renaming is held until every file is in place, and then the new
    result stands: the commit completed, so the run says so instead of failing after it
    (either exit 0 with the new result, or non-zero with the old one intact)."""
    received = []
    old = signal.signal(signal.SIGTERM, lambda s, f: received.append(s))
    try:
        out = results.OutputDir(tmp_path / "out", MPI.COMM_SELF)
        for name in ("fields.h5", "fields.xdmf"):
            (out.tmp / name).write_text(name)
        out.write_json("summary.json", {"converged": True})
        real_replace = os.replace
        sent = []

        def replace(src, dst):
            if not sent:
                sent.append(True)
                os.kill(os.getpid(), signal.SIGTERM)
            assert not received  # still held back
            real_replace(src, dst)

        os.replace = replace
        try:
            out.commit()
        finally:
            os.replace = real_replace
        assert sent and received == []
    finally:
        signal.signal(signal.SIGTERM, old)
    assert "SIGTERM arrived while the result was being committed" in capfd.readouterr().err
    assert sorted(os.listdir(tmp_path / "out")) == [
        ownership.MANIFEST_FILE,
        "fields.h5",
        "fields.xdmf",
        "summary.json",
    ]


# --- parallel safety ----------------------------------------------------------------------------


@SERIAL
def test_fault_on_one_rank_aborts_all(tmp_path: Path) -> None:
    """A RuntimeError on rank 1 alone (WARPWEFT_FAULT_RANK=1) ends both ranks within seconds;
    its traceback is printed once."""
    t0 = time.perf_counter()
    proc = cli(
        "run", *SMALL, "--np", "2", "--out", str(tmp_path / "out"),
        env={"WARPWEFT_FAULT_RANK": "1"}, timeout=90,
    )  # fmt: skip
    elapsed = time.perf_counter() - t0
    assert proc.returncode != 0
    assert "deliberate fault on rank 1" in proc.stderr
    assert proc.stderr.count("Traceback") == 1
    assert "aborting all ranks" in proc.stderr
    assert elapsed < 60, elapsed  # a hang would run into the timeout


@SERIAL
def test_fault_serial_is_a_traceback(tmp_path: Path) -> None:
    """An unexpected exception (a bug) is shown in full, exit 1, and leaves no partial output."""
    out = tmp_path / "out"
    proc = cli("run", *SMALL, "--out", str(out), env={"WARPWEFT_FAULT_RANK": "0"})
    assert proc.returncode == 1
    assert "Traceback" in proc.stderr and "deliberate fault on rank 0" in proc.stderr
    assert not out.exists()


# Leaves that differ between runs by nature: timings (every key ending in _s), memory, the
# creation time, the rank count, and |F| at convergence, which sits at the round-off floor of
# the assembly.
def _varies(path: str) -> bool:
    leaf = path.rsplit(".", 1)[-1]
    return leaf.endswith("_s") or leaf in ("ranks", "residual", "peak_memory_mb", "created")


@pytest.fixture(scope="module")
def summaries(tmp_path_factory) -> dict[str, dict]:
    root = tmp_path_factory.mktemp("repeat")
    out = {}
    for name, extra in (("serial", ()), ("again", ()), ("two-ranks", ("--np", "2"))):
        proc = cli("run", *SMALL, "--out", str(root / name), *extra)
        assert proc.returncode == 0, proc.stderr
        out[name] = json.loads((root / name / "summary.json").read_text())
    return out


@SERIAL
def test_two_runs_identical(summaries) -> None:
    """Two serial runs in a row: every leaf bit for bit equal, apart from the times."""
    a, b = (dict(leaves(summaries[k])) for k in ("serial", "again"))
    assert a.keys() == b.keys()
    varies = ("_s", ".created", ".peak_memory_mb")
    assert {k: v for k, v in a.items() if not k.endswith(varies)} == {
        k: v for k, v in b.items() if not k.endswith(varies)
    }


@SERIAL
def test_serial_equals_two_ranks(summaries) -> None:
    """Every numeric leaf equal to 1e-10 relative; leaves that are zero up to round-off in
    both runs (below 1e-12) compared absolutely, and so is |dp|/|p| of each outer step, which
    is relative to |p| already (at convergence it is a difference of nearly equal pressures);
    strings and booleans exactly."""
    a, b = (dict(leaves(summaries[k])) for k in ("serial", "two-ranks"))
    assert a.keys() == b.keys()
    assert b[".ranks"] == 2 and a[".ranks"] == 1
    compared = 0
    for key, x in a.items():
        y = b[key]
        if _varies(key):
            continue
        if isinstance(x, bool) or not isinstance(x, int | float):
            assert x == y, key
        elif max(abs(x), abs(y)) < 1e-12:
            assert abs(x - y) < 1e-12, (key, x, y)
        elif key.endswith(".pressure_change"):
            assert abs(x - y) < 1e-10, (key, x, y)
        else:
            assert math.isclose(x, y, rel_tol=1e-10, abs_tol=0.0), (key, x, y)
            compared += 1
    assert compared >= 10  # the figures of merit were all there


# --- one driver: every option honoured or refused ----------------------------------------------

FORMING = ("bias-extension", "--nx", "8", "--ny", "4", "--steps", "3", "--quiet")


def _times(xdmf: Path) -> list[float]:
    """The distinct time values of an XDMF time series, in order."""
    import re

    values = re.findall(r'<Time Value="([^"]+)"', xdmf.read_text())
    return sorted({float(v) for v in values})


@SERIAL
@pytest.mark.parametrize("np", [1, 2])
def test_series_of_a_forming_run(np: int, tmp_path: Path) -> None:
    """--series on a forming run writes outer_iterations.xdmf: one time value per outer step,
    numbered through all load steps (k = 1, 2, ...), each with the solution's fields; the
    series of the load steps (forming.xdmf) has one time per step, as without --series."""
    out = tmp_path / "out"
    proc = cli("run", *FORMING, "--series", "--np", str(np), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    outer = summary["outer_iterations"]
    assert outer >= len(summary["steps"]) == 3 and summary["step_cuts"] == 0
    assert _times(out / results.SERIES_FILE) == [float(k) for k in range(1, outer + 1)]
    text = (out / results.SERIES_FILE).read_text()
    for name in postprocess.FIELD_UNITS:
        assert f'Attribute Name="{name}"' in text, name
    steps = [s["load_factor"] for s in summary["steps"]]
    assert _times(out / results.STEP_SERIES_FILES["forming"]) == pytest.approx(steps)


@SERIAL
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("paper", "--restart", "."), "--restart continues a forming run"),
        (
            ("bias-extension", "--steps", "2", "--inner", "substitution"),
            "solver.inner = 'substitution' is not available for forming runs",
        ),
    ],
)
def test_refused_option_is_one_line_exit_2(args, message, tmp_path: Path) -> None:
    """An option this kind of run cannot honour: one line naming it, exit 2, nothing written."""
    out = tmp_path / "out"
    proc = cli("run", *args, "--nx", "8", "--ny", "4", "--out", str(out))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert not out.exists() or not os.listdir(out)


def test_unused_petsc_options(comm: MPI.Comm) -> None:
    """Options PETSc reads are used; a misspelt one, and one for a solver not in use, are not."""
    from petsc4py import PETSc

    from solver import simulation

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


def test_run_refuses_what_a_kind_cannot_honour() -> None:
    """simulation.run names the option and the reason (InputError) before building anything."""
    from solver import config, simulation
    from solver.config import InputError

    bias = config.load("bias-extension").with_overrides({"plate.nx": 8, "plate.ny": 4})
    drape = config.load("hemisphere")
    refused = [
        (bias, {"initial": lambda model: None}, "initial: a forming run starts"),
        (bias, {"model_options": {"boundary_values": None}}, "model_options 'boundary_values'"),
        (drape, {"body_forces": (None, None)}, "body_forces: DrapingModel"),
        (drape, {"restart": "anywhere"}, "--restart continues a forming run"),
    ]
    for cfg, options, message in refused:
        with pytest.raises(InputError, match=message.replace("(", r"\(")) as err:
            simulation.run(cfg, quiet=True, **options)
        assert "\n" not in str(err.value)


def test_on_step_counts_the_outer_steps_of_a_forming_run() -> None:
    """on_step(model, k) is called after every outer step of every load step, k = 1, 2, ...;
    the result is the one RunResult type, its history those outer steps."""
    from solver import config, forming, nonlinear, simulation

    cfg = config.load("bias-extension").with_overrides(
        {"plate.nx": 8, "plate.ny": 4, "forming.steps": 2}
    )
    calls = []
    sim = simulation.run(cfg, quiet=True, on_step=lambda model, k: calls.append((model, k)))
    assert isinstance(sim.result, nonlinear.RunResult)
    assert isinstance(sim.model, forming.FormingModel)
    assert [k for _, k in calls] == list(range(1, len(sim.result.history) + 1))
    assert all(model is sim.model for model, _ in calls)
    assert len(sim.result.steps) == 2 and sim.summary["steps"] == sim.result.steps
    assert sim.summary["newton_iterations"] == sum(sim.result.newton_iterations)
    assert sim.summary["outer_iterations"] == len(sim.result.history)  # no step was cut


# --- container ---------------------------------------------------------------------------------


@SERIAL
def test_version() -> None:
    """--version prints warpweft, DOLFINx, PETSc, petsc4py, gmsh, Python and pyvista, as the
    modules say."""
    import platform

    import dolfinx
    import gmsh
    import petsc4py
    import pyvista
    from petsc4py import PETSc

    import solver

    proc = cli("--version")
    assert proc.returncode == 0, proc.stderr
    printed = dict(line.split(" ", 1) for line in proc.stdout.strip().splitlines())
    for record in ("base", "packages"):  # the image's record, where there is one
        assert record in printed or not Path("/usr/share/warpweft").is_dir()
        printed.pop(record, None)
    assert printed == {
        "warpweft": solver.__version__,
        "dolfinx": dolfinx.__version__,
        "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
        "petsc4py": petsc4py.__version__,
        "gmsh": gmsh.__version__,
        "python": platform.python_version(),
        "pyvista": pyvista.__version__,
    }


def test_options_are_judged_only_after_a_linear_solve(comm: MPI.Comm) -> None:
    """A start that already converges never sets the linear solver up (nested iteration's
    coarse levels can start converged): its options are not judged then; after a solve that
    ran the linear solver, an option nobody read is refused."""
    from types import SimpleNamespace

    from petsc4py import PETSc

    from solver import simulation
    from solver.config import InputError

    prefix, options = "wwoptioncheck_", {"mat_mumps_icntl_14": "40"}
    db = PETSc.Options()
    db[prefix + "mat_mumps_icntl_14"] = "40"  # set, never read: nothing factorised
    try:
        newton = SimpleNamespace(prefix=prefix, linear_iterations=0)
        check = simulation._OptionCheck(newton, options, comm)
        check()  # no linear solve yet: not judged
        assert not check.checked
        newton.linear_iterations = 1
        with pytest.raises(InputError, match="never used"):
            check()
    finally:
        db.delValue(prefix + "mat_mumps_icntl_14")
