"""The package as pip installs it: its distribution name, dependencies pip can see (pyvista only
in the extra [plot]), the plate geometry and the summary schema inside it, the installed
`warpweft` run from a folder outside the checkout, and one line naming the install routes when
DOLFINx is missing."""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest
from conftest import ROOT

import solver
from solver import meshing, provenance

pytestmark = pytest.mark.serial_only

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
SOURCES = ("pyproject.toml", "README.md", "solver", "demos", "benchmarks")


def test_meshes_plate_geo_is_the_package_s_geometry():
    checkout = ROOT / "meshes" / "plate.geo"
    assert checkout.resolve() == meshing.geometry_file().resolve()
    assert meshing.geometry_file().parent.name == "solver"
    assert "Physical Curve" in meshing.geometry_file().read_text()


def test_the_distribution_name_is_not_another_project_s():
    """"warpweft" and "solver" are unrelated distributions on the package index; the import
    package stays solver/ and the command warpweft."""
    name = PYPROJECT["project"]["name"]
    assert name == solver.DISTRIBUTION == "warpweft-fenicsx"
    assert PYPROJECT["project"]["scripts"] == {"warpweft": "solver:main"}
    assert PYPROJECT["project"]["version"] == solver.__version__


def test_every_subpackage_is_installed():
    """setuptools' package list is explicit: a new solver/NAME/__init__.py must be in it."""
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    for init in (ROOT / "solver").glob("*/__init__.py"):
        assert f"solver.{init.parent.name}" in listed, init.parent.name


def test_pyvista_is_an_extra():
    """`pip install .` next to Debian's DOLFINx never reaches for vtk: pyvista is [plot]."""
    from packaging.requirements import Requirement

    names = {Requirement(d).name for d in PYPROJECT["project"]["dependencies"]}
    assert not names & {"pyvista", "vtk"}
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert [Requirement(d).name for d in extras["plot"]] == ["pyvista"]


def test_pip_resolves_nothing_to_fetch(tmp_path):
    """What `pip install .` would do here, resolved offline: install this distribution alone
    (no vtk, nothing from the index)."""
    report = tmp_path / "report.json"
    cmd = [sys.executable, "-m", "pip", "install", "--dry-run", "--no-index", "--no-build-isolation"]
    cmd += ["--break-system-packages", "-q", "--report", str(report), str(ROOT)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    wanted = [item["metadata"]["name"] for item in json.loads(report.read_text())["install"]]
    assert wanted == ["warpweft-fenicsx"]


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
    assert [p.name for p in installed.glob("*.dist-info")] == [
        f"warpweft_fenicsx-{solver.__version__}.dist-info"
    ]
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


def hidden(folder: Path, *modules: str) -> dict[str, str]:
    """An environment in which ``modules`` do not import (a sitecustomize that refuses them),
    as on a host without DOLFINx (or without pyvista)."""
    folder.mkdir(exist_ok=True)
    (folder / "sitecustomize.py").write_text(
        textwrap.dedent(
            f"""
            import sys

            class Hide:
                def find_spec(self, name, path=None, target=None):
                    if name.split(".")[0] in {set(modules)!r}:
                        raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)

            sys.meta_path.insert(0, Hide())
            """
        )
    )
    return {"PYTHONPATH": str(folder)}


def test_missing_dolfinx_is_one_line_naming_the_routes(installed, tmp_path):
    env = hidden(tmp_path / "hide", "dolfinx")
    env["PYTHONPATH"] += os.pathsep + str(installed)
    done = subprocess.run(
        [sys.executable, str(installed / "bin" / "warpweft"), "run", "paper", "--nx", "2"],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
        env={**{k: v for k, v in os.environ.items() if k != "PYTHONPATH"}, **env},
    )
    assert done.returncode == 1, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    for route in ("container", "python3-dolfinx", "conda-forge", "pip install --no-deps"):
        assert route in lines[0], route
    # the API says the same, as its error
    code = "import solver\ntry:\n    solver.run\nexcept ModuleNotFoundError as e:\n    print(e)"
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
        env={**{k: v for k, v in os.environ.items() if k != "PYTHONPATH"}, **env},
    )
    assert done.returncode == 0 and "python3-dolfinx" in done.stdout, done.stderr


def test_a_run_needs_no_pyvista(installed, tmp_path):
    """The non-plot commands work without the extra [plot]: `import solver`, a run."""
    env = hidden(tmp_path / "hide", "pyvista", "vtk", "vtkmodules")
    env["PYTHONPATH"] += os.pathsep + str(installed)
    done = installed_warpweft(
        installed, "run", "paper", "--nx", "4", "--ny", "2", "--quiet", cwd=tmp_path, env=env
    )
    assert done.returncode == 0, done.stderr[-3000:]
    provenance.check(json.loads((tmp_path / "results" / "paper" / "summary.json").read_text()))
    # a command that does need it says so in one line (here --version, which reports pyvista's)
    done = installed_warpweft(installed, "--version", cwd=tmp_path, env=env)
    if done.returncode != 0:
        assert done.stderr.strip().splitlines() == [solver.missing_plot("pyvista")]


def test_the_missing_dolfinx_line_is_the_documented_one():
    page = (ROOT / "docs" / "troubleshooting.md").read_text()
    assert solver.missing_stack("dolfinx") in page.splitlines()
