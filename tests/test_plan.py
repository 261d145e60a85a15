"""What a command reads and writes (solver/plan.py): the confinement of a run to its output
folder, whatever a case file, an option or the environment says, and paths resolved once."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from solver import plan

pytestmark = pytest.mark.serial_only  # the host-side planning: no MPI in it


@pytest.fixture
def here(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _plan(*argv: str, env: dict[str, str] | None = None) -> plan.Plan:
    return plan.plan(list(argv), environ=env or {})


README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.parametrize(
    "options",
    [
        ["-ksp_view", f"ascii:{README}"],
        ["-log_view", f":{README}"],
        ["-snes_view", f"binary:{README}"],
        ["-ksp_view", f"hdf5:{README}:ascii_info"],
        ["-log_trace", str(README)],
        ["-info", f"{README}:vec"],
        ["-draw_save", str(README)],
    ],
    ids=["ascii", "log_view", "binary", "hdf5-format", "log_trace", "info", "draw_save"],
)
def test_a_viewer_outside_the_output_folder_is_refused(here: Path, options: list[str]) -> None:
    with pytest.raises(plan.PlanError, match="outside the output folder"):
        _plan("run", "paper", "--out", "res", *options)


def test_a_viewer_inside_the_output_folder_is_fine(here: Path) -> None:
    p = _plan("run", "paper", "--out", "res", "-ksp_view", "ascii:res/ksp.txt", "-log_view",
              ":res/log.txt:ascii_info_detail")  # fmt: skip
    assert p.rw == [here / "res"]


def test_the_environment_and_the_case_file_are_checked_too(here: Path) -> None:
    with pytest.raises(plan.PlanError, match="outside the output folder"):
        _plan("run", "paper", "--out", "res", env={"PETSC_OPTIONS": f"-ksp_view ascii:{README}"})
    case = here / "hostile.toml"
    text = (Path(plan.__file__).parent / "cases" / "paper.toml").read_text()
    case.write_text(text + f'\n[solver.petsc]\nksp_view = "ascii:{README}"\n')
    if "[solver.petsc]" in text:  # the shipped case has the table already: add to it
        case.write_text(
            text.replace("[solver.petsc]", f'[solver.petsc]\nksp_view = "ascii:{README}"')
        )
    with pytest.raises(plan.PlanError, match="outside the output folder"):
        _plan("run", str(case), "--out", "res")
    with pytest.raises(plan.PlanError, match="PETSC_OPTIONS_YAML"):
        _plan("run", "paper", "--out", "res", env={"PETSC_OPTIONS_YAML": "x.yaml"})


def test_an_options_file_is_read_and_its_options_checked(here: Path) -> None:
    inner = here / "inner.opts"
    inner.write_text(f"# a comment\n-ksp_type cg\n-ksp_view ascii:{README}\n")
    outer = here / "outer.opts"
    outer.write_text(f"-options_file {inner}\n")
    with pytest.raises(plan.PlanError, match="outside the output folder"):
        _plan("run", "paper", "--out", "res", "-options_file", str(outer))
    inner.write_text("-ksp_type cg\n")
    p = _plan("run", "paper", "--out", "res", "-options_file", str(outer))
    assert outer in p.ro and inner in p.ro  # mounted read-only, like a mesh
    (here / "shadow").write_text("root:*:19000:0:99999:7:::\n")
    with pytest.raises(plan.PlanError, match="not a PETSc options file"):
        _plan("run", "paper", "--out", "res", "-options_file", "shadow")
    with pytest.raises(plan.PlanError, match="system folder|not a PETSc options file|not found"):
        _plan("run", "paper", "--out", "res", "-options_file", "/etc/shadow")


@pytest.mark.parametrize(
    "options, why",
    [
        (["-vec_view", "binary"], "default name"),
        (["-ksp_view", "socket"], "not allowed"),
        (["-on_error_attach_debugger"], "not allowed"),
        (["-start_in_debugger", "gdb"], "not allowed"),
        (["-options_file_yaml", "x.yaml"], "not allowed"),
    ],
    ids=["binary-default-name", "socket", "debugger", "start-in-debugger", "yaml"],
)
def test_options_that_write_blindly_or_start_programs(here: Path, options, why: str) -> None:
    with pytest.raises(plan.PlanError, match=why):
        _plan("run", "paper", "--out", "res", *options)


def test_values_that_are_not_files_pass(here: Path) -> None:
    p = _plan("run", "paper", "--out", "res", "-ksp_type", "cg", "-pc_type", "gamg",
              "-snes_rtol", "1e-10", "-snes_monitor", "-mat_mumps_icntl_14", "-50")  # fmt: skip
    assert p.rw == [here / "res"] and p.argv is None


def test_over_long_names_are_one_line(here: Path) -> None:
    with pytest.raises(plan.PlanError, match="a name of 300 bytes"):
        _plan("run", "paper", "--out", "x" * 300)
    with pytest.raises(plan.PlanError, match="too long"):
        _plan("run", "paper", "--out", "/".join(["abcdefgh"] * 500))


def test_dangling_links_and_loops_are_refused(here: Path) -> None:
    os.symlink(here / "nowhere", here / "dangling")
    with pytest.raises(plan.PlanError, match="dangling symbolic link"):
        _plan("run", "paper", "--out", "dangling")
    with pytest.raises(plan.PlanError, match="dangling symbolic link"):
        _plan("run", "paper", "--out", "dangling/sub")
    os.symlink(here / "loop_b", here / "loop_a")
    os.symlink(here / "loop_a", here / "loop_b")
    with pytest.raises(plan.PlanError, match="loop of symbolic links"):
        _plan("run", "paper", "--out", "loop_a")


def test_a_symlinked_output_folder_is_resolved_once(here: Path) -> None:
    (here / "real").mkdir()
    os.symlink(here / "real", here / "link")
    p = _plan("run", "paper", "--out", "link", "--nx", "4")
    assert p.rw == [here / "real"]
    assert p.argv == ["run", "paper", "--out", str(here / "real"), "--nx", "4"]
    p = _plan("run", "paper", "--out=link/sub/../x")
    assert p.rw == [here / "real" / "x"] and p.argv == ["run", "paper", f"--out={here}/real/x"]


def test_tilde_after_equals_is_expanded(here: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HOME", str(here))
    p = _plan("run", "paper", "--out=~/res")
    # resolved here: the container's home is not the caller's
    assert p.rw == [here / "res"] and p.argv == ["run", "paper", f"--out={here}/res"]


def test_a_bare_shipped_name_is_the_shipped_case(here: Path) -> None:
    (here / "paper").write_text("not a case\n")
    p = _plan("run", "paper")
    assert p.ro == [] and p.rw == [here / "results" / "paper"]
    (here / "paper.toml").write_text('[case]\nname = "mine"\n')
    p = _plan("run", "./paper.toml")
    assert p.ro == [here / "paper.toml"] and p.rw == [here / "results" / "mine"]


def test_a_missing_restart_folder_is_not_mounted(here: Path) -> None:
    """The engine cannot mount what is not there (podman's raw statfs error): the program says
    that no checkpoint is there, in its one line."""
    p = _plan("run", "bias-extension", "--restart", "/nonexistent")
    assert Path("/nonexistent") not in p.ro


def test_a_config_that_is_a_pipe_or_a_loop_is_one_line(here: Path) -> None:
    os.mkfifo(here / "ff")
    with pytest.raises(plan.PlanError, match="'ff' is a named pipe, not a file"):
        _plan("run", "ff")
    os.symlink(here / "lb.toml", here / "la.toml")
    os.symlink(here / "la.toml", here / "lb.toml")
    with pytest.raises(plan.PlanError, match="loop of symbolic links"):
        _plan("run", "la.toml")


def test_petscrc_files_are_checked_as_options_files(here: Path) -> None:
    """PETSc reads ./.petscrc by itself: a viewer in it is confined like any other."""
    (here / ".petscrc").write_text(f"-ksp_view ascii:{README}\n")
    with pytest.raises(plan.PlanError, match="outside the output folder"):
        _plan("run", "paper", "--out", "res")
    (here / ".petscrc").write_text("-info :vec\n-ksp_view ascii:res/ksp.txt\n")
    assert _plan("run", "paper", "--out", "res").rw == [here / "res"]


def test_a_viewer_file_of_the_users_is_not_overwritten(here: Path) -> None:
    """PETSc writes its viewers' files itself: one that is there and is not warpweft's
    (recorded by the commit of the run whose PETSc wrote it) is refused, ours is written again."""
    from solver import ownership

    (here / "res").mkdir()
    ownership.write_manifest(here / "res", {})  # an earlier result's folder
    (here / "res" / "log.txt").write_text("the user's\n")
    with pytest.raises(plan.PlanError, match="would overwrite .*log.txt.*which warpweft did not"):
        _plan("run", "paper", "--out", "res", env={"PETSC_OPTIONS": "-log_view :res/log.txt"})
    ownership.write_manifest(here / "res", {"log.txt": ownership.PETSC_ENTRY})
    p = _plan("run", "paper", "--out", "res", env={"PETSC_OPTIONS": "-log_view :res/log.txt"})
    assert p.rw == [here / "res"]
    assert plan.petsc_outputs(["-log_view", ":res/log.txt", "-ksp_view", "ascii:res/a/b"],
                              here / "res") == ["log.txt"]  # fmt: skip
