"""The command line: ``warpweft run``, ``warpweft test`` and friends.

Exit codes: 0 success, 2 bad input, 3 the solver did not converge, 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

EXIT_OK, EXIT_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 0, 2, 3, 130
ROOT = Path(__file__).resolve().parent.parent


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage in one line with exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"warpweft: error: {message}\n")
        raise SystemExit(EXIT_INPUT)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return value


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def parser() -> argparse.ArgumentParser:
    top = _Parser(
        prog="warpweft",
        description="Woven textile composites with warp/weft frictional contact (Koko's model).",
        allow_abbrev=False,
    )
    top.add_argument("--version", action="store_true", help="print the versions and exit")
    sub = top.add_subparsers(dest="command", parser_class=_Parser)

    run = sub.add_parser(
        "run",
        help="solve a case",
        allow_abbrev=False,
        description="Solve a shipped case (paper, paper-slip) or a TOML file. "
        "Arguments that start with '-' and are not listed here go to PETSc (e.g. -snes_monitor).",
    )
    run.add_argument("case", help="a case name or FILE.toml")
    run.add_argument("--theta", type=_float, help="fibre angle of both layers, degrees")
    run.add_argument("--eta", type=_float, help="initial contact pressure eta, MPa")
    run.add_argument("--mu", type=_float, help="friction coefficient")
    run.add_argument("--eps", type=_float, help="regularisation epsilon, mm")
    run.add_argument("--nx", type=int, help="elements along x")
    run.add_argument("--ny", type=int, help="elements along y")
    run.add_argument("--cell", choices=["quadrilateral", "triangle"], help="element shape")
    run.add_argument("--mesh", help="a gmsh .msh with the physical groups clamped and loaded")
    run.add_argument("--out", help="output folder (default results/CASE)")
    run.add_argument("--np", type=_positive_int, default=1, help="MPI ranks (runs mpirun)")
    run.add_argument("--quiet", action="store_true", help="no progress lines")

    test = sub.add_parser("test", help="run the test suite, serially and on 2 ranks")
    test.add_argument("pytest_args", nargs=argparse.REMAINDER, help="passed to pytest")
    return top


# --- helpers ------------------------------------------------------------------------------------


def petsc_options(tokens: list[str]) -> dict[str, str]:
    """['-snes_monitor', '-ksp_type', 'gmres'] -> {'snes_monitor': '', 'ksp_type': 'gmres'}."""
    options: dict[str, str] = {}
    i = 0
    while i < len(tokens):
        token = tokens[i]
        if not token.startswith("-") or token.startswith("--") or len(token) < 2:
            raise SystemExit(_fail(f"unrecognised argument {token!r}", EXIT_INPUT))
        value = ""
        if i + 1 < len(tokens) and not _is_option(tokens[i + 1]):
            value = tokens[i + 1]
            i += 1
        options[token[1:]] = value
        i += 1
    return options


def _is_option(token: str) -> bool:
    if not token.startswith("-"):
        return False
    try:
        float(token)
    except ValueError:
        return True
    return False


def _fail(message: str, code: int) -> int:
    sys.stderr.write(f"warpweft: error: {message}\n")
    sys.stderr.flush()
    return code


def _mpirun(n: int, args: list[str]) -> int:
    """Re-run this command under ``mpirun -n n``."""
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        return _fail("--np needs mpirun, which is not on PATH", EXIT_INPUT)
    cmd = [mpirun, "-n", str(n), sys.executable, "-m", "solver", *args]
    try:
        return subprocess.call(cmd)
    except KeyboardInterrupt:
        return _fail("interrupted", EXIT_INTERRUPTED)


def _strip_np(argv: list[str]) -> list[str]:
    out, skip = [], False
    for i, a in enumerate(argv):
        if skip:
            skip = False
            continue
        if a == "--np":
            skip = True
            continue
        if a.startswith("--np="):
            continue
        out.append(a)
        del i
    return out


def versions() -> dict[str, str]:
    import dolfinx
    import gmsh
    import pyvista
    from petsc4py import PETSc

    from . import __version__

    return {
        "warpweft": __version__,
        "dolfinx": dolfinx.__version__,
        "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
        "gmsh": gmsh.__version__,
        "pyvista": pyvista.__version__,
    }


# --- commands -----------------------------------------------------------------------------------


def cmd_run(args: argparse.Namespace, extra: list[str]) -> int:
    from mpi4py import MPI

    from . import config, outputs, simulation
    from .solvers import ConvergenceError

    comm = MPI.COMM_WORLD
    opts = petsc_options(extra)
    overrides: dict[str, Any] = {}
    for flag, key in (
        ("theta", "material.theta"),
        ("eta", "contact.eta"),
        ("mu", "contact.mu"),
        ("eps", "contact.eps"),
        ("nx", "plate.nx"),
        ("ny", "plate.ny"),
        ("cell", "plate.cell"),
        ("mesh", "plate.mesh_file"),
    ):
        if getattr(args, flag) is not None:
            overrides[key] = getattr(args, flag)
    try:
        cfg = config.load(args.case).with_overrides(overrides)
        out_dir = Path(args.out or cfg["output"]["dir"] or f"results/{cfg.name}")
        out = outputs.OutputDir(out_dir, comm)
    except config.InputError as err:
        return _fail(str(err), EXIT_INPUT) if comm.rank == 0 else EXIT_INPUT
    try:
        sim = simulation.run(cfg, comm=comm, petsc_options=opts, quiet=args.quiet)
    except ConvergenceError as err:
        out.write_json(outputs.SUMMARY_FILE, simulation.failure_summary(cfg, err, comm=comm))
        out.commit()
        if comm.rank == 0:
            _fail(f"{err}; no solution written ({out_dir / outputs.SUMMARY_FILE})", EXIT_DIVERGED)
        return EXIT_DIVERGED
    except config.InputError as err:
        out.discard()
        return _fail(str(err), EXIT_INPUT) if comm.rank == 0 else EXIT_INPUT
    except BaseException:
        out.discard()
        raise
    out.write_fields(outputs.fields(sim.model), sim.model.mesh)
    out.write_json(outputs.SUMMARY_FILE, sim.summary)
    out.commit()
    if comm.rank == 0 and not args.quiet:
        s = sim.summary
        print(
            f"converged in {s['outer_iterations']} outer steps; kappa = {s['kappa'][0]:.6f}; "
            f"Rx = {s['reaction_right']['x']:.6g} N; max slip = {s['max_slip']:.3e} mm; "
            f"slip area = {100 * s['slip_area_fraction']:.2f} %\n"
            f"results in {out_dir}/ ({outputs.SUMMARY_FILE}, {outputs.FIELDS_FILE})",
            flush=True,
        )
    return EXIT_OK


def cmd_test(args: argparse.Namespace) -> int:
    """pytest serially, then the MPI-aware tests under ``mpirun -n 2``."""
    tests = ROOT / "tests"
    if not tests.is_dir():
        return _fail(f"no tests folder at {tests}", EXIT_INPUT)
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    base = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", str(tests)]
    print("warpweft test: serial run", flush=True)
    serial = subprocess.call([*base, *args.pytest_args], env=env, cwd=ROOT)
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        return _fail("mpirun not found: the 2-rank run cannot start", EXIT_INPUT)
    print("warpweft test: 2-rank run (mpirun -n 2)", flush=True)
    cmd = ["timeout", "3600", mpirun, "-n", "2", *base, "-m", "not serial_only", "-x"]
    parallel = subprocess.call([*cmd, *args.pytest_args], env=env, cwd=ROOT)
    for name, code in (("serial", serial), ("2-rank", parallel)):
        print(f"warpweft test: {name} run {'passed' if code == 0 else f'FAILED ({code})'}")
    return 0 if serial == 0 and parallel == 0 else 1


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args, extra = parser().parse_known_args(argv)
    try:
        if args.version:
            for name, version in versions().items():
                print(f"{name} {version}")
            return EXIT_OK
        if args.command == "run":
            if args.np > 1 and "OMPI_COMM_WORLD_SIZE" not in os.environ:
                return _mpirun(args.np, _strip_np(argv))
            return cmd_run(args, extra)
        if extra:
            return _fail(f"unrecognised arguments: {' '.join(extra)}", EXIT_INPUT)
        if args.command == "test":
            return cmd_test(args)
        parser().print_help()
        return EXIT_INPUT
    except KeyboardInterrupt:
        return _fail("interrupted", EXIT_INTERRUPTED)
