"""warpweft: woven textile composites with warp/weft frictional contact, in FEniCSx.

Koko's two-layer model: orthotropic plane-stress weft and warp layers on one plate, coupled by
Coulomb friction under the explicit contact pressure p(u) of eq. (13).

The modules, one concept each, in the order of the stack:
:mod:`solver.materials` (κ, the rotated stiffness), :mod:`solver.meshing` (the plate),
:mod:`solver.kinematics` (small and finite strain, the membrane: strain, pressure, shear
angle), :mod:`solver.friction` (the regularised, incremental and exact friction laws, their
quadrature), :mod:`solver.coupling` (the outer pressure loop, or p in the residual),
:mod:`solver.loading` (the typed loading specs, fixed or load-factor boundary values),
:mod:`solver.model` (the model composed of them), :mod:`solver.nonlinear` (SNES Newton,
primal–dual Newton, substitution, the pressure loop), :mod:`solver.linear` (the direct and
the iterative linear solvers), :mod:`solver.simulation` (a case end to end: the one driver of
static and stepped runs), :mod:`solver.transfer` (a solution carried to another mesh),
:mod:`solver.sequencing` (nested iteration from coarser meshes),
:mod:`solver.studies` (η and ε sweeps, the gallery), :mod:`solver.convergence` (mesh
refinement studies, Richardson extrapolation), :mod:`solver.adaptivity` (the error indicator,
Dörfler marking, adaptive refinement), :mod:`solver.forming` (finite strains, load
steps), :mod:`solver.draping` (the blank formed in space over a punch),
:mod:`solver.draping_newton` (a draping step by pseudo-transient continuation),
:mod:`solver.fishnet`
(the pin-jointed net, the kinematic check), :mod:`solver.postprocess` (the figures of merit of
summary.json, the fields), :mod:`solver.results` (the result folder, written atomically),
:mod:`solver.ownership` (what warpweft wrote in a folder: its manifest),
:mod:`solver.figures` (the pictures), :mod:`solver.reference` (closed forms for verification),
:mod:`solver.config` (the TOML cases), :mod:`solver.compat` (the gmsh → DOLFINx conversion),
:mod:`solver.partition` (the cells' distribution over the ranks),
:mod:`solver.cli` (the command line), :mod:`solver.plan` (the paths a command reads and writes,
for the launcher), :mod:`solver.checkpoint` (fields written and read back with adios4dolfinx),
:mod:`solver.restart` (continuing a stepped run), :mod:`solver.provenance` (versions and schema
of summary.json) and :mod:`solver.api` (below).

The Python API (:mod:`solver.api`): ``solver.run(case, **overrides) -> Result``,
``solver.load(folder) -> Result``; bad input raises ``solver.InputError``.  Importing
``solver`` is light: DOLFINx is imported when the API is first used.
"""

import sys
from importlib import resources

__version__ = "0.1.0"
__all__ = ["InputError", "Result", "load", "run"]
DISTRIBUTION = "warpweft-fenicsx"  # the name on the package index (`warpweft` is taken there)

_LAZY = {"run": "api", "load": "api", "Result": "api", "InputError": "config"}

# the stack that pip cannot install by itself: DOLFINx and what comes with it
STACK = ("dolfinx", "basix", "ufl", "ffcx", "petsc4py", "mpi4py")


def missing_stack(name: str) -> str:
    """The one line that says where DOLFINx comes from, when ``name`` does not import."""
    return (
        f"warpweft: error: {name} does not import here; warpweft needs DOLFINx >= 0.9: run it in "
        "the container (./warpweft from a checkout), or install python3-dolfinx (Debian 13; "
        "Ubuntu 24.04 from the FEniCS PPA) or conda-forge's fenics-dolfinx, then "
        "`pip install --no-deps .`"
    )


PLOT = ("pyvista", "vtk", "vtkmodules")  # the extra [plot]


def missing_plot(name: str) -> str:
    """The one line for a command that draws with pyvista where it does not import."""
    return (
        f"warpweft: error: {name} does not import here; this command draws with pyvista, the "
        "extra [plot]: install python3-pyvista and xvfb (Debian, Ubuntu) or pyvista (conda-forge)"
    )


def _stack_module(err: ModuleNotFoundError) -> str | None:
    root = (err.name or "").split(".")[0]
    return root if root in STACK else None


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        try:
            module = importlib.import_module(f".{_LAZY[name]}", __name__)
        except ModuleNotFoundError as err:
            if (missing := _stack_module(err)) is None:
                raise
            raise ModuleNotFoundError(missing_stack(missing), name=missing) from None
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def main(argv: list[str] | None = None) -> int:
    """The ``warpweft`` console script: :func:`solver.cli.main`, and one line naming the install
    routes when DOLFINx (or the rest of its stack) does not import, or pyvista (the extra
    [plot]) where a command needs it."""
    from .cli import main as cli_main

    try:
        return cli_main(argv)
    except ModuleNotFoundError as err:
        root = (err.name or "").split(".")[0]
        if root in PLOT:
            sys.stderr.write(missing_plot(root) + "\n")
            return 1
        if (missing := _stack_module(err)) is None:
            raise
        sys.stderr.write(missing_stack(missing) + "\n")
        return 1


def known_cases() -> list[str]:
    """The names of the cases shipped in solver/cases.  Standard library only: the launcher
    parses commands (and prints ``--help``) on a host without DOLFINx."""
    folder = resources.files("solver") / "cases"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))
