"""Shared fixtures.  The suite runs serially and under ``mpirun -n 2`` (see ``warpweft test``):
tests marked ``serial_only`` spawn their own processes and are skipped inside an MPI run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from mpi4py import MPI

ROOT = Path(__file__).resolve().parent.parent
collect_ignore = ["launcher"]  # the launcher's own tests run on the host (tests/launcher/run.py)
COUNTS_ENV = "WARPWEFT_COUNTS_FILE"  # set by `warpweft test`: where rank 0 writes the counts
# The tests write into scratch folders on purpose, also when pytest runs in `./warpweft shell`
# (where results outside the host's mounts are refused, solver/results.py), and they are not
# a launcher whose lease a commit should check.
os.environ.pop("WARPWEFT_MOUNTS", None)
os.environ.pop("WARPWEFT_LEASE", None)


def pytest_configure(config: pytest.Config) -> None:
    if MPI.COMM_WORLD.rank > 0:  # one report per MPI run: rank 0's
        config.option.verbose = -2
        reporter = config.pluginmanager.get_plugin("terminalreporter")
        if reporter is not None:
            config.pluginmanager.unregister(reporter)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Write this run's counts for ``warpweft test``'s closing total (rank 0's report)."""
    target = os.environ.get(COUNTS_ENV)
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if not target or MPI.COMM_WORLD.rank > 0 or reporter is None:
        return
    kinds = ("passed", "failed", "error", "skipped")
    Path(target).write_text(json.dumps({k: len(reporter.stats.get(k, [])) for k in kinds}))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if MPI.COMM_WORLD.size > 1:
        skip = pytest.mark.skip(reason="spawns its own processes; run serially")
        for item in items:
            if "serial_only" in item.keywords:
                item.add_marker(skip)


@pytest.fixture
def comm() -> MPI.Comm:
    return MPI.COMM_WORLD


def cli(*args: str, timeout: float = 600, cwd: Path | None = None, env: dict | None = None):
    """Run ``python3 -m solver ARGS`` in a subprocess; returns the CompletedProcess."""
    full_env = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "solver", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd or ROOT,
        env=full_env,
    )


def mpirun(n: int, *args: str, timeout: float = 600, cwd: Path | None = None):
    """Run ``mpirun -n N python3 -m solver ARGS`` in a subprocess."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        ["mpirun", "-n", str(n), sys.executable, "-m", "solver", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd or ROOT,
        env=env,
    )
