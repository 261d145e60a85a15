"""The command line's table of bad inputs: each one gives exit code 2 and a single line on stderr
that names the key or file and what is allowed, no traceback, and writes nothing: a folder
holding an earlier run's results is left byte for byte as it was.

Every row runs ``python3 -m solver run ...`` in a subprocess; bad input is refused before the
mesh is built (or, for mesh files and PETSc options, before any result is written).
"""

from __future__ import annotations

import json
import re
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from conftest import ROOT, cli

from solver import config

pytestmark = pytest.mark.serial_only

BASE = (ROOT / "solver" / "cases" / "paper-slip.toml").read_text()
SMALL = ("--nx", "4", "--ny", "2", "--quiet")


# --- helpers ------------------------------------------------------------------------------------


def edited(section: str, key: str, value: str, *, duplicate: bool = False) -> tuple[str, int]:
    """paper-slip.toml with ``key = value`` in ``[section]`` (replacing the line, or added after
    it with ``duplicate``, or after the header if absent); returns (text, its 1-based line)."""
    lines = BASE.splitlines()
    header = re.compile(rf"\[{re.escape(section)}\]\s*(#.*)?$")
    start = next((i for i, line in enumerate(lines) if header.match(line)), None)
    if start is None:
        lines += ["", f"[{section}]"]
        start = len(lines) - 1
    at = start + 1
    for i in range(start + 1, len(lines)):
        if lines[i].startswith("["):
            break
        if re.match(rf"{re.escape(key)}\s*=", lines[i]):
            at = i + 1 if duplicate else i
            if not duplicate:
                del lines[i]
            break
    lines.insert(at, f"{key} = {value}")
    return "\n".join(lines) + "\n", at + 1


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones too), by relative path, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@contextmanager
def gmsh_model(name: str):
    """gmsh, quiet, with a new model ``name``; finalised however the block ends."""
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add(name)
        yield gmsh
    finally:
        gmsh.finalize()


def gmsh_mesh(path: Path, *, dim: int, groups: tuple[str, ...]) -> Path:
    """A small .msh: the unit plate (dim 2) or a box (dim 3), with the named boundary groups."""
    with gmsh_model("bad") as gmsh:
        if dim == 2:
            gmsh.model.occ.addRectangle(0, 0, 0, 10, 5)
        else:
            gmsh.model.occ.addBox(0, 0, 0, 10, 5, 1)
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(dim, [1], name="plate")
        curves = [t for _, t in gmsh.model.getEntities(dim - 1)]
        for i, name in enumerate(groups):
            gmsh.model.addPhysicalGroup(dim - 1, [curves[i]], name=name)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 2.5)
        gmsh.model.mesh.generate(dim)
        gmsh.write(str(path))
    return path


def halves_mesh(path: Path, *, mixed: bool) -> Path:
    """The unit plate as two rectangles, left and right: triangles on the left and
    quadrilaterals on the right (``mixed``), or triangles only with the right half outside the
    physical surface and Γ₁ ("loaded") on its far edge."""
    with gmsh_model("halves") as gmsh:
        left = gmsh.model.occ.addRectangle(0, 0, 0, 5, 5)
        right = gmsh.model.occ.addRectangle(5, 0, 0, 5, 5)
        gmsh.model.occ.fragment([(2, left)], [(2, right)])
        gmsh.model.occ.synchronize()
        gmsh.model.addPhysicalGroup(2, [left, right] if mixed else [left], name="plate")
        for name, x in (("clamped", 0.0), ("loaded", 10.0)):
            curves = [
                t
                for _, t in gmsh.model.getEntities(1)
                if abs(gmsh.model.occ.getCenterOfMass(1, t)[0] - x) < 1e-12
            ]
            gmsh.model.addPhysicalGroup(1, curves, name=name)
        if mixed:
            gmsh.model.mesh.setRecombine(2, right)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 2.5)
        gmsh.model.mesh.generate(2)
        gmsh.write(str(path))
    return path


def second_order_mesh(path: Path) -> Path:
    """The unit plate of :func:`gmsh_mesh` with second-order (6-node) triangles."""
    gmsh_mesh(path, dim=2, groups=("clamped", "loaded"))
    with gmsh_model("order2") as gmsh:
        gmsh.open(str(path))
        gmsh.model.mesh.setOrder(2)
        gmsh.write(str(path))
    return path


def _junk(path: Path) -> Path:
    path.write_text("$MeshFormat\nnot a mesh\n")
    return path


@dataclass
class Bad:
    """A bad input: CLI args after ``run`` ({case} is the TOML file written from ``toml``,
    {mesh} the mesh made by ``mesh``), and the phrases the one-line message must contain."""

    args: tuple[str, ...]
    expect: tuple[str, ...]
    toml: str | None = None
    mesh: object = None  # callable(tmp_path) -> Path
    np: int = 1
    extra: dict = field(default_factory=dict)


def _toml(section: str, key: str, value: str, *expect: str, duplicate: bool = False) -> Bad:
    text, _ = edited(section, key, value, duplicate=duplicate)
    return Bad(("{case}", *SMALL), expect, toml=text)


def _supports(clamped: str, loaded: str) -> str:
    """paper-slip.toml with the two Dirichlet conditions' values replaced."""
    head, _, rest = BASE.partition("[[loading.dirichlet]]")
    tail = rest[rest.index("[solver]") :]
    items = "".join(
        f'[[loading.dirichlet]]\nboundary = "{b}"\nlayers = [1, 2]\nvalue = {v}\n\n'
        for b, v in (("clamped", clamped), ("loaded", loaded))
    )
    return head + items + tail


def _folder(path: Path) -> Path:
    path.mkdir()
    return path


_dup_text, _dup_line = edited("contact", "eta", "2.0", duplicate=True)
_syntax_text, _syntax_line = edited("contact", "mu", "= 0.3")

BAD: dict[str, Bad] = {
    # configuration values
    "E1-not-a-number": _toml("material.layer1", "E1", '"lots"', "material.layer1.E1", "number"),
    "eta-not-a-number-cli": Bad(("paper-slip", "--eta", "abc", *SMALL), ("--eta", "not a number")),
    "mu-nan": _toml("contact", "mu", "nan", "contact.mu", "finite"),
    "G12-inf": _toml("material.layer2", "G12", "inf", "material.layer2.G12", "finite"),
    "eps-inf-cli": Bad(("paper-slip", "--eps", "inf", *SMALL), ("contact.eps", "finite")),
    "theta-nan-cli": Bad(("paper-slip", "--theta", "nan", *SMALL), ("material.theta", "finite")),
    "E2-zero": _toml("material.layer1", "E2", "0.0", "material.layer1.E2", "> 0"),
    "G12-negative": _toml("material.layer2", "G12", "-1870.0", "material.layer2.G12", "> 0"),
    "E1-negative": _toml("material.layer2", "E1", "-5200.0", "material.layer2.E1", "> 0"),
    "stiffness-not-spd": _toml(
        "material.layer1", "nu12", "2.0", "material.layer1", "not positive definite", "nu12^2"
    ),
    "mu-negative-cli": Bad(("paper-slip", "--mu", "-0.1", *SMALL), ("contact.mu", ">= 0")),
    "eta-zero-cli": Bad(("paper-slip", "--eta", "0", *SMALL), ("contact.eta", "> 0")),
    "eta-negative": _toml("contact", "eta", "-1.87", "contact.eta", "> 0"),
    "eps-zero-cli": Bad(("paper-slip", "--eps", "0", *SMALL), ("contact.eps", "> 0")),
    "eps-negative": _toml("contact", "eps", "-1e-5", "contact.eps", "> 0"),
    "eps-above-plate": Bad(("paper-slip", "--eps", "1000", *SMALL), ("contact.eps", "plate size")),
    "theta-abc-cli": Bad(("paper-slip", "--theta", "abc", *SMALL), ("--theta", "not a number")),
    "theta-abc-toml": _toml("material", "theta", '"abc"', "material.theta", "number"),
    "cell-unknown": _toml("plate", "cell", '"hexagon"', "plate.cell", "quadrilateral"),
    "nx-boolean": _toml("plate", "nx", "true", "plate.nx = true", "number"),
    # values the arithmetic or the physics cannot take
    "eps-underflow": _toml("contact", "eps", "1e-300", "contact.eps = 1e-300", "round-off"),
    "eps-tiny-cli": Bad(("paper-slip", "--eps", "1e-12", *SMALL), ("contact.eps", "at least")),
    "mu-huge-cli": Bad(
        ("paper-slip", "--mu", "1e12", *SMALL), ("contact.mu * contact.eta / contact.eps", "stick")
    ),
    "eta-overflow": _toml(
        "contact", "eta", "1e308", "contact.mu * contact.eta / contact.eps = inf"
    ),
    "kappa-above-one": _toml("material.layer1", "kappa", "1.2", "layer1.kappa = 1.2", "(0, 1]"),
    "amplitude-above-wavelength": _toml(
        "material.layer2", "amplitude", "12.0", "layer2.amplitude = 12.0", "wavelength"
    ),
    "fibre-poisson-out-of-range": _toml(
        "material.layer1", "fibre_poisson", "0.7", "layer1.fibre_poisson", "(-1, 0.5]"
    ),
    "kappa-from-weave-above-one": _toml(
        "material.layer1", "G12", "13800.0", "material.layer1", "kappa = ", "> 1"
    ),
    "no-support-along-y": Bad(
        ("{case}", *SMALL),
        ("loading.dirichlet", "move rigidly", "translation along y of both layers"),
        toml=_supports('[0.0, "free"]', '[5.0, "free"]'),
    ),
    "no-support-at-all": Bad(
        ("{case}", *SMALL),
        ("translation along x", "translation along y", "rotation"),
        toml=_supports('["free", "free"]', '["free", "free"]'),
    ),
    "linear-unknown-cli": Bad(
        ("paper-slip", "--linear", "gmres", *SMALL),
        ("--linear", "'gmres'", "direct, iterative, auto"),
    ),
    "linear-iterative-exact-cli": Bad(
        ("paper-slip", "--linear", "iterative", "--friction", "exact", *SMALL),
        ("solver.linear = 'iterative'", "regularised"),
    ),
    "pc-variables-unknown-cli": Bad(
        ("paper-slip", "--pc-variables", "uw", *SMALL),
        ("--pc-variables", "'uw'", "u, wd"),
    ),
    "pc-variables-wd-direct-cli": Bad(
        ("paper-slip", "--pc-variables", "wd", "--linear", "direct", *SMALL),
        ("solver.pc_variables = 'wd'", "iterative path"),
    ),
    # configuration structure
    "unknown-key": _toml("contact", "etaa", "1.0", "unknown key 'contact.etaa'", "'contact.eta'"),
    "unknown-section": _toml("plates", "nx", "3", "unknown key 'plates'", "'plate'"),
    "duplicate-key": Bad(("{case}", *SMALL), ("syntax error", f"line {_dup_line}"), toml=_dup_text),
    "syntax-error": Bad(
        ("{case}", *SMALL), ("syntax error", f"line {_syntax_line}"), toml=_syntax_text
    ),
    "unknown-case": Bad(("papr", *SMALL), ("unknown case 'papr'", *config.known_cases())),
    "missing-case-file": Bad(("/nonexistent/case.toml", *SMALL), ("case.toml", "not found")),
    "case-is-a-folder": Bad(
        ("{mesh}", *SMALL), ("dir.toml", "is a folder"), mesh=lambda tmp: _folder(tmp / "dir.toml")
    ),
    "empty-out": Bad(("paper-slip", *SMALL, "--out", ""), ("--out is empty",)),
    "stray-argument": Bad(("paper-slip", "stray", *SMALL), ("stray",)),
    # meshes
    "nx-zero-cli": Bad(("paper-slip", "--nx", "0", "--ny", "2"), ("--nx", ">= 1")),
    "ny-negative-cli": Bad(("paper-slip", "--nx", "4", "--ny", "-3"), ("--ny", ">= 1")),
    "nx-zero-toml": _toml("plate", "nx", "0", "plate.nx", ">= 1"),
    "ny-negative-toml": _toml("plate", "ny", "-2", "plate.ny", ">= 1"),
    "nx-not-integer": _toml("plate", "nx", "2.5", "plate.nx", "integer"),
    "mesh-too-big": Bad(
        ("paper-slip", "--nx", "100000", "--ny", "100000"), ("plate.nx", "GiB", "more than")
    ),
    "mesh-missing": Bad(
        ("paper-slip", "--mesh", "/nonexistent/plate.msh"), ("plate.mesh_file", "not found")
    ),
    "mesh-is-a-folder": Bad(
        ("paper-slip", "--mesh", "{mesh}"),
        ("plate.mesh_file", "a folder, not a .msh file"),
        mesh=lambda tmp: _folder(tmp / "meshes"),
    ),
    "mesh-unreadable": Bad(
        ("paper-slip", "--mesh", "{mesh}"),
        ("junk.msh", "cannot be read"),
        mesh=lambda tmp: _junk(tmp / "junk.msh"),
    ),
    "mesh-without-groups": Bad(
        ("paper-slip", "--mesh", "{mesh}", "--quiet"),
        ("nogroups.msh", "loaded", "physical group"),
        mesh=lambda tmp: gmsh_mesh(tmp / "nogroups.msh", dim=2, groups=("clamped",)),
    ),
    "mesh-3d": Bad(
        ("paper-slip", "--mesh", "{mesh}", "--quiet"),
        ("box.msh", "3D", "2D"),
        mesh=lambda tmp: gmsh_mesh(tmp / "box.msh", dim=3, groups=("clamped", "loaded")),
    ),
    "mesh-mixed-cells": Bad(
        ("paper-slip", "--mesh", "{mesh}", "--quiet"),
        ("mixed.msh", "mixes Triangle 3 and Quadrilateral 4", "one cell type"),
        mesh=lambda tmp: halves_mesh(tmp / "mixed.msh", mixed=True),
    ),
    "mesh-group-off-the-plate": Bad(
        ("paper-slip", "--mesh", "{mesh}", "--quiet"),
        ("half.msh", "'loaded'", "off the cells"),
        mesh=lambda tmp: halves_mesh(tmp / "half.msh", mixed=False),
    ),
    "mesh-second-order": Bad(
        ("paper-slip", "--mesh", "{mesh}", "--quiet"),
        ("order2.msh", "order 2", "Triangle 6", "Mesh.ElementOrder = 1"),
        mesh=lambda tmp: second_order_mesh(tmp / "order2.msh"),
    ),
    # output and invocation
    "unknown-petsc-option": Bad(
        ("paper-slip", *SMALL, "-snes_rtoll", "1e-8"), ("-snes_rtoll", "never used", "PETSc")
    ),
    "petsc-bad-value": Bad(
        ("paper-slip", *SMALL, "-snes_max_it", "abc"), ("-snes_max_it abc", "no integer value")
    ),
    "petsc-unknown-type": Bad(
        ("paper-slip", *SMALL, "-snes_type", "foo"), ("-snes_type foo", "SNES type foo")
    ),
    "petsc-unknown-solver-package": Bad(
        ("paper-slip", *SMALL, "-pc_factor_mat_solver_type", "foo"), ("solver type foo",)
    ),
}

# Under mpirun (--np 2): bad input found on rank 0 (the mesh), on every rank (the
# configuration) and by PETSc after the first solve: still one line, exit 2, nothing written.
BAD_NP2 = (
    "eta-negative",
    "mesh-without-groups",
    "mesh-mixed-cells",
    "unknown-petsc-option",
    "petsc-unknown-type",
    "no-support-along-y",
)


@pytest.fixture(scope="module")
def earlier(tmp_path_factory) -> tuple[Path, dict[str, bytes]]:
    """A folder with a good run's results, and their bytes."""
    out = tmp_path_factory.mktemp("earlier") / "results"
    good = cli("run", "paper-slip", *SMALL, "--out", str(out))
    assert good.returncode == 0, good.stderr
    files = snapshot(out)
    assert {"summary.json", "fields.xdmf", "fields.h5"} <= set(files)
    return out, files


def _run(bad: Bad, tmp_path: Path, out: Path, np: int = 1):
    args = list(bad.args)
    if bad.toml is not None:
        case = tmp_path / "case.toml"
        case.write_text(bad.toml)
        args = [str(case) if a == "{case}" else a for a in args]
    if bad.mesh is not None:
        mesh = bad.mesh(tmp_path)
        args = [str(mesh) if a == "{mesh}" else a for a in args]
    if np > 1:
        args += ["--np", str(np)]
    if "--out" not in args:
        args += ["--out", str(out)]
    return cli("run", *args, timeout=300)


def _check_one_line(proc, expect: tuple[str, ...]) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("warpweft: error: "), lines[0]
    for phrase in expect:
        assert phrase in lines[0], (phrase, lines[0])


@pytest.mark.parametrize("name", list(BAD))
def test_bad_input(name: str, tmp_path: Path, earlier) -> None:
    out, before = earlier
    proc = _run(BAD[name], tmp_path, out)
    _check_one_line(proc, BAD[name].expect)
    assert snapshot(out) == before  # nothing written, nothing removed, no .partial-* left


@pytest.mark.parametrize("name", BAD_NP2)
def test_bad_input_two_ranks(name: str, tmp_path: Path, earlier) -> None:
    out, before = earlier
    proc = _run(BAD[name], tmp_path, out, np=2)
    _check_one_line(proc, BAD[name].expect)
    assert snapshot(out) == before


@pytest.mark.parametrize("name", ["eta-negative", "mesh-without-groups"])
def test_bad_input_creates_no_folder(name: str, tmp_path: Path) -> None:
    """Refused before meshing, or by the mesh reader: the named output folder never appears."""
    out = tmp_path / "new" / "results"
    proc = _run(BAD[name], tmp_path, out)
    _check_one_line(proc, BAD[name].expect)
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("sub", ["sub", "sub/deeper"])
def test_output_folder_cannot_be_written(sub: str, tmp_path: Path) -> None:
    """A folder under a regular file cannot be made, even by root."""
    blocker = tmp_path / "file.txt"
    blocker.write_text("a file, not a folder\n")
    proc = cli("run", "paper-slip", *SMALL, "--out", str(blocker / sub))
    _check_one_line(proc, ("output folder", "file.txt", "cannot be written"))
    assert blocker.read_text() == "a file, not a folder\n"
    proc = cli("run", "paper-slip", *SMALL, "--out", str(blocker))
    _check_one_line(proc, ("output folder", "file.txt", "cannot be written"))


def test_check_size_is_sane() -> None:
    """The estimate passes the paper's mesh and a 1000 x 1000 one on this machine's memory,
    and refuses what exceeds it, at the measured bytes per cell."""
    from solver import meshing as mesh

    limit = mesh.memory_limit()
    assert limit is not None and limit > 2**30
    mesh.check_size(34, 19)
    n = int((limit / mesh.BYTES_PER_CELL) ** 0.5)
    mesh.check_size(n - 1, n - 1)
    with pytest.raises(config.InputError, match="plate.nx x plate.ny"):
        mesh.check_size(n + 1, n + 1)
    with pytest.raises(config.InputError, match="astronomical"):
        mesh.check_size(10**40, 10**40)
    # CG + GAMG needs no factors: a mesh too big for MUMPS passes with the iterative solver
    # (and with auto, which chooses it at this size), and its own limit is refused
    mesh.check_size(n + 1, n + 1, linear="iterative")
    mesh.check_size(n + 1, n + 1, linear="auto")
    m = int((limit / mesh.BYTES_PER_CELL_ITERATIVE) ** 0.5)
    with pytest.raises(config.InputError, match="iterative linear solver"):
        mesh.check_size(m + 1, m + 1, linear="iterative")


def test_a_later_run_leaves_no_file_of_an_earlier_one(tmp_path: Path) -> None:
    """A forming run's series and pictures, then a static run into the same folder: only the
    static run's files remain (an old picture beside new results would be read as theirs)."""
    from solver import figures, results

    out = tmp_path / "res"
    done = cli("run", "bias-extension", "--nx", "8", "--ny", "4", "--steps", "2", "--out", str(out))
    assert done.returncode == 0, done.stderr
    stepped = {p.name for p in out.iterdir()}
    assert results.STEP_SERIES_FILES["forming"] in stepped and figures.FORCE_FIGURE in stepped
    done = cli("run", "paper", "--nx", "8", "--ny", "4", "--quiet", "--out", str(out))
    assert done.returncode == 0, done.stderr
    left = {p.name for p in out.iterdir()}
    pictures = {name for name in left if name.endswith(".png")}
    assert pictures == {figures.RUN_SUMMARY_FIGURE}, left  # the static run's own, alone
    assert results.STEP_SERIES_FILES["forming"] not in left and results.SUMMARY_FILE in left


def test_linear_flag_reaches_the_solver(tmp_path: Path) -> None:
    """--linear iterative solves on the blocked layout with CG + GAMG, and the summary says so;
    the answer is the direct solver's to Newton's tolerance."""
    import json

    answers = {}
    for kind in ("direct", "iterative"):
        out = tmp_path / kind
        args = ("paper-slip", "--nx", "8", "--ny", "4", "--quiet", "--linear", kind)
        done = cli("run", *args, "--out", str(out))
        assert done.returncode == 0, done.stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["linear_solver"]["kind"] == kind
        answers[kind] = summary["reaction_right"]["x"]
    assert summary["linear_solver"]["layout"] == "blocked"
    assert summary["linear_solver"]["pc"] == "gamg"
    assert answers["iterative"] == pytest.approx(answers["direct"], rel=1e-7)


@pytest.mark.serial_only
def test_run_writes_a_summary_picture_unless_told_not_to(tmp_path: Path) -> None:
    """A static run writes summary.png (the layers' slip and pressure) beside summary.json;
    --no-figures writes none; the summary is the same either way."""
    from solver import figures

    with_fig, without, exact = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    runs = ((with_fig, ()), (without, ("--no-figures",)), (exact, ("--friction", "exact")))
    for out, extra in runs:
        done = cli("run", "paper-slip", "--nx", "8", "--ny", "4", "--quiet", "--out", str(out),
                   *extra)  # fmt: skip
        assert done.returncode == 0, done.stderr
    png = with_fig / figures.RUN_SUMMARY_FIGURE
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert not (without / figures.RUN_SUMMARY_FIGURE).exists()
    assert (exact / figures.RUN_SUMMARY_FIGURE).is_file()  # a nodal pressure (the vertex rule)
    a, b = (json.loads((o / "summary.json").read_text()) for o in (with_fig, without))
    assert a["reaction_right"] == b["reaction_right"] and a["max_slip"] == b["max_slip"]
