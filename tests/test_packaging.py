"""The package as pip installs it: dependencies pip can see, the plate geometry and the summary
schema inside it, and the installed `warpweft` run from a folder outside the checkout."""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from conftest import ROOT

from solver import meshing, provenance

pytestmark = pytest.mark.serial_only

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
SOURCES = ("pyproject.toml", "README.md", "solver", "demos", "benchmarks")


def test_meshes_plate_geo_is_the_package_s_geometry():
    checkout = ROOT / "meshes" / "plate.geo"
    assert checkout.resolve() == meshing.geometry_file().resolve()
    assert meshing.geometry_file().parent.name == "solver"
    assert "Physical Curve" in meshing.geometry_file().read_text()


def test_every_dependency_is_registered_here():
    """What pip would resolve is already installed (so `pip install .` adds nothing here)."""
    from packaging.requirements import Requirement

    deps = PYPROJECT["project"]["dependencies"]
    names = {Requirement(d).name for d in deps}
    assert {"fenics-dolfinx", "petsc4py", "mpi4py", "numpy"} <= names
    for dep in deps:
        req = Requirement(dep)
        version = importlib.metadata.version(req.name)
        assert req.specifier.contains(version, prereleases=True), (dep, version)


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """pip install --no-deps --no-build-isolation --target, from a copy of the sources."""
    base = tmp_path_factory.mktemp("pkg")
    src = base / "src"
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            src.mkdir(exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    target = base / "site"
    cmd = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "-q"]
    cmd += ["--no-index", "--target", str(target), str(src)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=base)
    assert done.returncode == 0, done.stderr[-3000:]
    return target


def installed_warpweft(target: Path, *args: str, cwd: Path, env: dict | None = None):
    environment = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    environment["PYTHONPATH"] = str(target)  # the installed package, not the checkout
    return subprocess.run(
        [sys.executable, str(target / "bin" / "warpweft"), *args],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=cwd,
        env={**environment, **(env or {})},
    )


def test_the_package_data_is_installed(installed):
    package = installed / "solver"
    for name in ("plate.geo", "summary.schema.json", "cases/paper.toml", "cases/paper-slip.toml"):
        assert (package / name).is_file(), name
    assert (package / "demos" / "paper_plate.py").is_file()
    assert (package / "benchmarks" / "run.py").is_file()
    assert not (installed / "meshes").exists() and not (installed / "share").exists()


def test_installed_run_from_outside_the_checkout(installed, tmp_path):
    work = tmp_path / "elsewhere"
    work.mkdir()
    done = installed_warpweft(installed, "run", "paper", "--nx", "4", "--ny", "2", cwd=work)
    assert done.returncode == 0, done.stderr
    out = work / "results" / "paper"
    summary = json.loads((out / "summary.json").read_text())
    provenance.check(summary)
    assert summary["dofs"] == 4 * 5 * 3
    assert {"fields.xdmf", "checkpoint.bp"} <= set(os.listdir(out))


def test_installed_commands_that_need_a_checkout_say_so(installed, tmp_path):
    done = installed_warpweft(installed, "test", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "warpweft: error: `warpweft test` needs a git checkout (the tests are not installed)"
    ]
    done = installed_warpweft(installed, "demo", "nonexistent", cwd=tmp_path)
    # the installed demos, all of them: none needs the checkout's tests any more
    assert done.returncode == 2 and "paper_plate" in done.stderr and "verification" in done.stderr


def test_installed_demo_runs_outside_the_checkout(installed, tmp_path):
    done = installed_warpweft(
        installed, "demo", "eps_study", "--out", "eps", cwd=tmp_path, env={"CI": "1"}
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "eps" / "eps_study.png").is_file()
