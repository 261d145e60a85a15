"""Restart of a forming run: stopped by SIGTERM after a step, continued with --restart, its
final summary equals an uninterrupted run's."""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import pytest
from conftest import cli

from solver import restart, results

pytestmark = pytest.mark.serial_only

CASE = ("bias-extension", "--nx", "10", "--ny", "5", "--steps", "6", "--quiet")
IGNORED = {"wall_time_s", "time_s", "created", "restarted_from", "setup_s", "solve_s", "output_s"}
IGNORED |= {"peak_memory_mb"}
# (and linear_solver.iterations: the linear solves of this process, which a restart begins anew)


def assert_close(a, b, where: str = "summary") -> None:
    """Equal structure; numbers equal to 1e-8 (relative, absolute below 1e-12)."""
    if isinstance(a, dict):
        assert isinstance(b, dict), where
        ignored = IGNORED | ({"iterations"} if where.endswith(".linear_solver") else set())
        keys = {k for k in a if k not in ignored and not k.endswith("_s")}
        assert keys == {k for k in b if k not in ignored and not k.endswith("_s")}, where
        for k in sorted(keys):
            assert_close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_close(x, y, f"{where}[{i}]")
    elif isinstance(a, bool) or not isinstance(a, int | float):
        assert a == b, where
    else:
        assert math.isclose(a, b, rel_tol=1e-8, abs_tol=1e-12), f"{where}: {a} != {b}"


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("whole")
    done = cli("run", *CASE, "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert not (out / results.RESTART_DIR).exists()  # a finished run removes its checkpoint
    return json.loads((out / results.SUMMARY_FILE).read_text())


def stopped_after(step: int, out: Path):
    done = cli("run", *CASE, "--out", str(out), env={restart.STOP_ENV: str(step)})
    assert done.returncode == 143, done.stderr
    assert "interrupted by SIGTERM" in done.stderr
    assert f"continue with --restart {out}" in done.stderr
    assert not (out / results.SUMMARY_FILE).exists()
    return done


@pytest.fixture(scope="module")
def stopped(tmp_path_factory) -> Path:
    """A run folder left by a run stopped by SIGTERM after its second step."""
    out = tmp_path_factory.mktemp("stopped") / "run"
    stopped_after(2, out)
    folder = out / results.RESTART_DIR
    state = json.loads((folder / restart.STATE_FILE).read_text())
    assert state["counts"]["steps"] == 2 and state["fields"] == "fields-000002.bp"
    assert len((folder / restart.STEPS_FILE).read_text().splitlines()) == 2
    assert [p.name for p in folder.glob("fields-*")] == ["fields-000002.bp"]  # the older gone
    return out


def test_restart_after_sigterm_equals_the_uninterrupted_run(uninterrupted, stopped, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(stopped, out)
    done = cli("run", *CASE, "--out", str(out), "--restart", str(out))
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / results.SUMMARY_FILE).read_text())
    assert summary["restarted_from"] == {"dir": str(out), "step": 2}
    assert len(summary["steps"]) == len(uninterrupted["steps"]) >= 6
    assert_close(summary, uninterrupted)
    assert not (out / results.RESTART_DIR).exists()
    assert {results.CHECKPOINT_FILE, "forming.xdmf", "force_displacement.png"} <= set(
        os.listdir(out)
    )


def test_restart_into_another_folder_and_twice(uninterrupted, stopped, tmp_path):
    second = tmp_path / "b"
    env = {restart.STOP_ENV: "4"}
    done = cli("run", *CASE, "--out", str(second), "--restart", str(stopped), env=env)
    assert done.returncode == 143, done.stderr
    done = cli("run", *CASE, "--out", str(second), "--restart", str(second))
    assert done.returncode == 0, done.stderr
    summary = json.loads((second / results.SUMMARY_FILE).read_text())
    assert summary["restarted_from"]["step"] == 4
    assert_close(summary, uninterrupted)


def test_restart_refuses_another_case_or_no_checkpoint(stopped, tmp_path):
    other = ("bias-extension", "--nx", "10", "--ny", "5", "--steps", "7", "--quiet")
    done = cli("run", *other, "--out", str(tmp_path / "x"), "--restart", str(stopped))
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"warpweft: error: --restart {str(stopped)!r}: the checkpoint is of another case "
        "(forming.steps differs); restart with the same case and options"
    ]
    assert not (tmp_path / "x").exists()
    done = cli("run", *CASE, "--out", str(tmp_path / "y"), "--restart", str(tmp_path / "none"))
    assert done.returncode == 2 and "no checkpoint" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    done = cli("run", "paper", "--nx", "4", "--ny", "2", "--restart", str(stopped))
    assert done.returncode == 2 and "forming run" in done.stderr
