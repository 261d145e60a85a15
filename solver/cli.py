"""The command line: ``warpweft run``, ``warpweft test`` and friends.

Exit codes: 0 success, 2 bad input, 3 the solver did not converge, 130 interrupted by
SIGINT (Ctrl-C), 143 by SIGTERM, 129 by SIGHUP (128 + the signal number, the shell's
convention).  Under MPI an
unexpected exception on one rank prints its traceback and aborts every rank (exit 1).

Test hook: the environment variable ``WARPWEFT_FAULT_RANK=R`` makes rank R raise a RuntimeError
as the solve starts (solver/simulation.py), to test that a fault on one rank aborts them all.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path
from typing import Any

EXIT_OK, EXIT_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 0, 2, 3, 130
EXIT_TERMINATED = 128 + signal.SIGTERM  # 143
LAUNCHED_ENV = "WARPWEFT_LAUNCHED"  # set by --np for the ranks it starts under mpirun


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP arrived: unwind (removing partial output), exit 128 + signum."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _on_signal(signum: int, frame: Any) -> None:
    raise Interrupted(signum)


HANDLED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def _handle_signals(handler: Any) -> None:
    """Install ``handler`` for SIGINT, SIGTERM and SIGHUP, except where they are ignored
    (nohup, &): each ends the run in one line with 128 + its number (130, 143, 129)."""
    for sig in HANDLED_SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, handler)


ROOT = Path(__file__).resolve().parent.parent


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage in one line with exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"warpweft: error: {message}\n")
        raise SystemExit(EXIT_INPUT)


def _int_at_least(minimum: int):
    """An argparse type: an integer >= minimum."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text!r} must be >= {minimum}")
        return value

    return parse


_positive_int = _int_at_least(1)
_nonnegative_int = _int_at_least(0)


def _levels(text: str) -> int | str:
    """An argparse type: ``auto`` or an integer >= 0 (solver.grid_sequence)."""
    return "auto" if text == "auto" else _nonnegative_int(text)


def _path(text: str) -> str:
    """An argparse type for a path: ``~`` expanded (the shell does not after ``--out=``)."""
    return os.path.expanduser(text)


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

    from . import known_cases

    run = sub.add_parser(
        "run",
        help="solve a case",
        allow_abbrev=False,
        description=f"Solve a shipped case ({', '.join(known_cases())}) or a TOML file. "
        "Arguments that start with '-' and are not listed here go to PETSc (e.g. -snes_monitor).",
    )
    run.add_argument("case", help="a case name or FILE.toml")
    run.add_argument("--theta", type=_float, help="fibre angle of both layers, degrees")
    run.add_argument("--eta", type=_float, help="initial contact pressure eta, MPa")
    run.add_argument("--mu", type=_float, help="friction coefficient")
    run.add_argument("--eps", type=_float, help="regularisation epsilon, mm")
    run.add_argument("--nx", type=_positive_int, help="elements along x")
    run.add_argument("--ny", type=_positive_int, help="elements along y")
    run.add_argument("--cell", choices=["quadrilateral", "triangle"], help="element shape")
    run.add_argument(
        "--mesh", type=_path, help="a gmsh .msh with the physical groups clamped and loaded"
    )
    run.add_argument("--out", type=_path, help="output folder (default results/CASE)")
    run.add_argument("--np", type=_positive_int, default=1, help="MPI ranks (runs mpirun)")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    run.add_argument(
        "--steps",
        type=_positive_int,
        help="quasi-static load steps at finite strains (forming.steps; see solver/forming.py)",
    )
    run.add_argument(
        "--restart",
        metavar="DIR",
        type=_path,
        help="continue the forming run whose output folder DIR holds a checkpoint (restart/) "
        "from its last completed step",
    )
    run.add_argument(
        "--no-figures",
        action="store_true",
        help="no summary picture (summary.png: the layers' slip and pressure; static runs)",
    )
    run.add_argument(
        "--keep-failed",
        action="store_true",
        help="if the solve fails, keep its last iterate as fields.FAILED.xdmf (for debugging)",
    )
    run.add_argument(
        "--friction",
        choices=["regularised", "exact"],
        help="regularised (eq. 21, the paper) or exact Coulomb friction (eq. 18, Alart-Curnier)",
    )
    run.add_argument(
        "--pressure",
        choices=["outer", "coupled"],
        help="the pressure loop of §5.2 (outer), or p(u) inside Newton (coupled)",
    )
    run.add_argument(
        "--series",
        action="store_true",
        help="also write every outer iteration to outer_iterations.xdmf (output.series)",
    )
    run.add_argument(
        "--inner",
        choices=["auto", "primal-dual", "newton", "substitution"],
        help="the solver of the reduced problem (solver.inner; default auto: primal-dual Newton "
        "where it applies); substitution is the paper's eq. (25)",
    )
    run.add_argument(
        "--linear",
        choices=["direct", "iterative", "auto"],
        help="the linear solver inside Newton (solver.linear; default auto: direct below "
        "100000 unknowns and where nested iteration's coarsest mesh sticks everywhere, CG + "
        "GAMG above and on sliding nested meshes from 20000 unknowns; direct: MUMPS Cholesky; "
        "iterative: CG + GAMG on the blocked layout)",
    )
    run.add_argument(
        "--pc-variables",
        choices=["u", "wd"],
        help="what the iterative path preconditions in (solver.pc_variables; default u, the "
        "displacements; wd: w = (u1 + u2)/2 and d = u1 - u2 at each node, faster where "
        "everything sticks, slower where the plate slides)",
    )
    run.add_argument(
        "--grid-sequence",
        type=_levels,
        metavar="N|auto",
        help="nested iteration: solve on N coarser meshes first, each starting the next "
        "(solver.grid_sequence; default auto: from 20000 unknowns on a static run's generated "
        "mesh, none where its coarsest mesh sticks everywhere; 0: none)",
    )

    figures = sub.add_parser(
        "figures",
        help="the paper's figures as PNGs (and the eta and eps studies)",
        allow_abbrev=False,
        description="Solve paper and paper-slip for theta = 0, 30, 45 and write mesh.png, "
        "deformed_*, pressure_surface_*, pressure_contour_*, slip_*, shear_angle_*, "
        "eta_study.png, eps_study.png and figures.json into DIR.",
    )
    figures.add_argument("--out", type=_path, required=True, help="output folder DIR")
    figures.add_argument("--nx", type=_positive_int, help="elements along x (default 34)")
    figures.add_argument("--ny", type=_positive_int, help="elements along y (default 19)")
    figures.add_argument("--np", type=_positive_int, default=1, help="MPI ranks (runs mpirun)")
    figures.add_argument("--quiet", action="store_true", help="no progress lines")

    demo = sub.add_parser(
        "demo",
        help=f"run a literate demo of demos/ ({', '.join(demos())})",
        allow_abbrev=False,
    )
    demo.add_argument("name", help=f"the demo: {', '.join(demos())}")
    demo.add_argument("--np", type=_positive_int, default=1, help="MPI ranks (runs mpirun)")
    demo.add_argument("--out", type=_path, help="output folder (default results/demos/NAME)")

    bench = sub.add_parser(
        "bench",
        help="the performance benchmark (benchmarks/run.py): results.json and scaling.png",
        allow_abbrev=False,
    )
    bench.add_argument("--quick", action="store_true", help="the small meshes only (< 2 min)")
    bench.add_argument("--out", type=_path, help="output folder (default benchmarks/)")
    bench.add_argument("--budget", type=_float, help="seconds after which no run starts")
    bench.add_argument("--repeat", type=_positive_int, help="run each N times and keep the fastest")
    bench.add_argument("--meshes", help="only these meshes, e.g. 34x19,136x76")
    bench.add_argument("--runs", help="only these runs, e.g. floor,slip,slip-gs")
    bench.add_argument("--ranks", help="the rank counts, e.g. 1 (default 1,2)")
    bench.add_argument("--parallel-meshes", help="run on more than 1 rank only these meshes")
    bench.add_argument(
        "--substitution",
        metavar="MESHES",
        help="also eq. (25) with slip and slip-gs, serially, on these meshes, e.g. 34x19,68x38",
    )
    bench.add_argument(
        "--linear", choices=["direct", "iterative", "both"], help="the linear solvers to run"
    )

    docs = sub.add_parser(
        "docs",
        help="build the documentation site (HTML) from docs/, demos/ and the docstrings",
        allow_abbrev=False,
        description="Build the Sphinx site of docs/ with warnings as errors (needs a checkout "
        "and the image's Sphinx, MyST, myst-nb, jupytext and furo). The demos are rendered, "
        "not executed.",
    )
    docs.add_argument("--out", type=_path, help="output folder (default docs/_build/html)")

    test = sub.add_parser("test", help="run the test suite, serially and on 2 ranks")
    test.add_argument("pytest_args", nargs=argparse.REMAINDER, help="passed to pytest")
    _add_converge(sub, run)
    _add_adapt_options(run)

    sub.add_parser(  # handled by the launcher (./warpweft); listed here for --help
        "shell",
        help="run CMD (default: an interactive shell) in the image, with the checkout mounted",
        description="./warpweft shell [CMD ...]: CMD in the project's image (the launcher only).",
    )
    top.formatter_class = _Formatter
    top.epilog = "examples:\n" + "\n".join(f"  {e[0]}" for e in EXAMPLES.values())
    for name, command in sub.choices.items():
        command.formatter_class = _Formatter
        if name in EXAMPLES:
            command.epilog = "examples:\n" + "\n".join(f"  {e}" for e in EXAMPLES[name])
    return top


EXAMPLES = {
    "run": [
        "warpweft run paper",
        "warpweft run paper-slip --theta 30 --nx 68 --ny 38 --np 2 --out ~/slip30",
        "warpweft run my_plate.toml --friction exact -snes_monitor",
        "warpweft run paper-slip --adapt --adapt-max-dofs 80000",
    ],
    "figures": ["warpweft figures --out docs/gallery"],
    "demo": ["warpweft demo paper_plate", "warpweft demo eta_study --np 2"],
    "bench": ["warpweft bench --quick"],
    "docs": ["warpweft docs", "warpweft docs --out /tmp/warpweft-site"],
    "converge": [
        "warpweft converge paper-slip --theta 30 --levels 4",
        "warpweft converge bias-extension --nx 12 --ny 6 --steps 8 --steps-levels 4",
    ],
    "test": ["warpweft test", "warpweft test -k kappa -x"],
    "shell": ["warpweft shell", "warpweft shell python3 -c 'import dolfinx'"],
}


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Help that shows each option's default where it has one of its own; options without one
    take the case's value (the TOML file's, or the shipped case's)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "%(default)" in text or not action.option_strings or action.default is None:
            return text
        if action.default in (False, argparse.SUPPRESS):
            return text
        return f"{text} (default: %(default)s)"


def _nearest_flag(token: str, command: str) -> str:
    """'; did you mean --theta?' for a misspelt ``--thetta``, or ''."""
    import difflib

    sub = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    flags = [f for a in sub.choices[command]._actions for f in a.option_strings]
    near = difflib.get_close_matches(token.split("=")[0], flags, n=1)
    return f"; did you mean {near[0]}?" if near else ""


# the options of run that converge does not take (it writes its own folder); --mesh and
# --steps are taken and refused with one line (a mesh file cannot be halved; forming is not static)
_NOT_FOR_CONVERGE = {"help", "case", "out", "np", "series", "keep_failed", "no_figures"}


def _add_converge(sub: Any, run: argparse.ArgumentParser) -> None:
    """``warpweft converge CASE [run options] [--levels N] [--np N] [--out DIR]``."""
    converge = sub.add_parser(
        "converge",
        help="solve a case on meshes halving h: observed orders, Richardson extrapolation",
        allow_abbrev=False,
        description="Solve CASE on N meshes, nx*2^k x ny*2^k for k = 0..N-1, and write "
        "DIR/convergence.json (the levels, observed orders, Richardson extrapolation where "
        "the meshes are asymptotic) and DIR/convergence.png. Options of run apply to every "
        "level; arguments that start with '-' and are not listed go to PETSc.",
    )
    converge.add_argument("case", help="a case name or FILE.toml")
    for action in run._actions:  # the case options of run, shared rather than repeated
        if action.dest not in _NOT_FOR_CONVERGE and action.dest not in ADAPT_DESTS:
            converge._add_action(action)
    converge.add_argument("--levels", type=_positive_int, help="number of meshes (default 4, >= 3)")
    converge.add_argument(
        "--steps-levels",
        type=_positive_int,
        help="instead of meshes: N load-step sizes, forming.steps*2^k for k = 0..N-1, on the "
        "case's mesh (a forming case; >= 3)",
    )
    converge.add_argument(
        "--out", type=_path, help="output folder (default results/CASE/convergence)"
    )
    converge.add_argument("--np", type=_positive_int, default=1, help="MPI ranks (runs mpirun)")


ADAPT_DESTS = {"adapt", "adapt_tol", "adapt_max_dofs", "adapt_indicator", "adapt_goal"}


def _add_adapt_options(run: argparse.ArgumentParser) -> None:
    """``run --adapt [--adapt-tol TOL] [--adapt-max-dofs N]`` (solver/adaptivity.py)."""
    run.add_argument(
        "--adapt",
        action="store_true",
        help="adaptive refinement at the stick/slip front (on triangles; a quadrilateral "
        "case switches to triangles)",
    )
    run.add_argument(
        "--adapt-tol",
        type=_float,
        help="stop when the estimated relative error of every goal (--adapt-goal) is at most "
        "TOL (default 0.05)",
    )
    run.add_argument(
        "--adapt-goal",
        metavar="GOALS",
        help="the goal quantities whose estimated relative errors --adapt-tol bounds: "
        "comma-separated dissipation (DWR-corrected), reaction (Rx), active_area (default all "
        "three)",
    )
    run.add_argument(
        "--adapt-max-dofs",
        type=_positive_int,
        help="stop before a mesh with more unknowns than N (default 200000)",
    )
    run.add_argument(
        "--adapt-indicator",
        choices=["zz", "dwr", "dwr-front"],
        help="what the marking refines for: dwr-front (the default), the error of the "
        "friction dissipation (a dual-weighted residual) plus the cells at the stick/slip "
        "front (the error of the slip area); dwr, the dissipation's only; or zz, the energy "
        "error (Zienkiewicz-Zhu plus the friction part)",
    )


# --- helpers ------------------------------------------------------------------------------------


def petsc_options(tokens: list[str]) -> dict[str, str]:
    """['-snes_monitor', '-ksp_type', 'gmres'] -> {'snes_monitor': '', 'ksp_type': 'gmres'}."""
    from . import plan

    options: dict[str, str] = {}
    i = 0
    while i < len(tokens):
        token = tokens[i]
        if not token.startswith("-") or token.startswith("--") or len(token) < 2:
            hint = _nearest_flag(token, "run") if token.startswith("--") else ""
            raise SystemExit(_fail(f"unrecognised argument {token!r}{hint}", EXIT_INPUT))
        value = ""
        if i + 1 < len(tokens) and not plan.is_petsc_option(tokens[i + 1]):
            value = tokens[i + 1]
            i += 1
        options[token[1:]] = value
        i += 1
    return options


def _fail(message: str, code: int) -> int:
    sys.stderr.write(f"warpweft: error: {message}\n")
    sys.stderr.flush()
    return code


def _mpirun(n: int, args: list[str], *, case: str = "", out: str | None = None) -> int:
    """Re-run this command under ``mpirun -n n``; on an interrupt, remove the temporary folder
    that the killed ranks may have left in the output folder."""
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        return _fail("--np needs mpirun, which is not on PATH", EXIT_INPUT)
    cmd = [mpirun, "-n", str(n), *_oversubscribe(n), sys.executable, "-P", "-m", "solver", *args]
    env = {**os.environ, LAUNCHED_ENV: "1"}  # the ranks leave the interrupt line to us
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, bufsize=1, env=env)
    caught: list[int] = []

    def forward(signum: int, frame: Any) -> None:  # mpirun passes SIGTERM on to the ranks
        caught.append(signum)
        proc.send_signal(signum)

    _handle_signals(forward)
    relay = threading.Thread(target=_relay_stderr, args=(proc.stderr,), daemon=True)
    relay.start()
    code = proc.wait()
    relay.join(timeout=5)
    if caught:
        if case:
            _remove_partials(case, out)
        return _interrupted(caught[0])
    return code


def cores() -> int:
    """The cores this process may run on (a container's or a taskset's share)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _oversubscribe(n: int) -> list[str]:
    """mpirun's flag to run more ranks than cores, with a one-line warning, when n needs it."""
    if n <= cores():
        return []
    sys.stderr.write(
        f"warpweft: warning: --np {n} is more than the {cores()} core(s) here; "
        "the ranks will share cores (oversubscribed), which is slower than --np "
        f"{cores()}\n"
    )
    return ["--oversubscribe"]


def _remove_partials(case: str, out: str | None) -> None:
    try:
        from . import config, plan, results

        folder = out
        if not folder:
            cfg = config.load(case)
            folder = plan.default_out("run", cfg.name, cfg["output"]["dir"])
        results.remove_stale_partials(Path(folder))
    except Exception:  # best effort: the next run in the folder removes them too
        pass


def _relay_stderr(stream: Any) -> None:
    """Pass the ranks' stderr on, without mpirun's banner on a rank's non-zero exit code
    (our one-line message has said what went wrong; aborts and kills are still reported)."""
    block: list[str] = []
    after_ctrl_c = False
    for line in stream:
        if after_ctrl_c and not line.strip():
            continue  # the blank line after mpirun's Ctrl-C notice
        after_ctrl_c = "hit ctrl-c again to forcibly terminate" in line
        if after_ctrl_c or "PMIX_ERR_UNREACH" in line:
            continue
        if line.startswith("-----"):
            if not block:
                block.append(line)
                continue
            block.append(line)
            if not any("exited with non-zero status" in b for b in block):
                sys.stderr.writelines(block)
            block = []
        elif block:
            block.append(line)
        else:
            sys.stderr.write(line)
        sys.stderr.flush()
    sys.stderr.writelines(block)
    sys.stderr.flush()


def _interrupted(signum: int) -> int:
    name = signal.Signals(signum).name
    return _fail(f"interrupted by {name}; no partial results written", 128 + signum)


def _abort_all_ranks() -> None:
    """Under MPI, print this rank's traceback once and abort every rank instead of hanging."""
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is None or mpi.COMM_WORLD.size == 1:
        return
    world = mpi.COMM_WORLD
    traceback.print_exc()
    sys.stderr.write(
        f"warpweft: error: unexpected exception on rank {world.rank} of {world.size}; "
        "aborting all ranks\n"
    )
    sys.stderr.flush()
    world.Abort(1)


def _petsc_outputs(extra: list[str], cfg: Any, out: Any) -> tuple[str, ...]:
    """The files in the output folder that the run's PETSc options write (for its manifest)."""
    from . import plan

    tokens = plan.run_petsc_tokens(extra, cfg["solver"]["petsc"], dict(os.environ))
    return tuple(plan.petsc_outputs(tokens, out.path))


def _can_plot() -> bool:
    """Whether the pictures' packages import here (pyvista and matplotlib: the [plot] extra)."""
    import importlib.util

    try:
        return all(importlib.util.find_spec(m) is not None for m in ("pyvista", "matplotlib"))
    except (ImportError, ValueError):  # a finder that refuses it
        return False


def _committed() -> None:
    """The result is in place: from here to the exit a signal changes nothing (the commit is
    atomic against signals: exit 0 with the new result, or non-zero with the old one)."""
    for sig in HANDLED_SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, signal.SIG_IGN)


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
    """The versions of summary.json's ``versions`` (solver/provenance.py), and pyvista's (an
    extra, ``[plot]``: only the pictures need it)."""
    from . import provenance

    try:
        import pyvista
    except ImportError:
        return {
            **provenance.versions(),
            "pyvista": "not installed (pip install 'warpweft-fenicsx[plot]')",
        }
    return {**provenance.versions(), "pyvista": pyvista.__version__}


# the command-line flags that override a case's keys (run and converge)
CASE_FLAGS = (
    ("theta", "material.theta"),
    ("eta", "contact.eta"),
    ("mu", "contact.mu"),
    ("eps", "contact.eps"),
    ("nx", "plate.nx"),
    ("ny", "plate.ny"),
    ("cell", "plate.cell"),
    ("mesh", "plate.mesh_file"),
    ("friction", "contact.friction"),
    ("pressure", "contact.pressure"),
    ("steps", "forming.steps"),
    ("inner", "solver.inner"),
    ("grid_sequence", "solver.grid_sequence"),
    ("linear", "solver.linear"),
    ("pc_variables", "solver.pc_variables"),
)


def case_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """{"section.key": value} for the case flags given on the command line."""
    return {
        key: getattr(args, flag)
        for flag, key in CASE_FLAGS
        if getattr(args, flag, None) is not None
    }


IMAGE_RECORD = Path("/usr/share/warpweft")  # written by the Dockerfile's env stage


def image_record() -> list[str]:
    """What the image was built from: its base and the lock list of its Debian packages."""
    lines = []
    base = IMAGE_RECORD / "base.txt"
    lock = IMAGE_RECORD / "packages.lock"
    if base.is_file():
        lines.append(f"base {base.read_text().strip()}")
    if lock.is_file():
        import hashlib

        data = lock.read_bytes()
        digest = hashlib.sha256(data).hexdigest()[:16]
        count = len(data.splitlines())
        lines.append(f"packages {lock} ({count} Debian packages, sha256 {digest})")
    return lines


# --- commands -----------------------------------------------------------------------------------


def cmd_run(args: argparse.Namespace, extra: list[str]) -> int:
    from mpi4py import MPI
    from petsc4py import PETSc

    from . import config, figures, meshing, plan, postprocess, results, simulation
    from .nonlinear import ConvergenceError

    comm = MPI.COMM_WORLD
    opts = petsc_options(extra)
    overrides = case_overrides(args)
    try:
        if args.out is not None and not args.out.strip():
            raise config.InputError("--out is empty: give a folder name")
        cfg = config.load(args.case).with_overrides(overrides)
        if args.adapt:
            from . import adaptivity

            cfg = adaptivity.prepare(cfg, tol=args.adapt_tol, max_dofs=args.adapt_max_dofs)
            adaptivity.parse_goals(args.adapt_goal)  # a bad goal: one line, before any output
        out_dir = Path(args.out or plan.default_out("run", cfg.name, cfg["output"]["dir"]))
        if not cfg["plate"]["mesh_file"]:  # refuse a mesh too big for memory before any output
            meshing.check_size(
                cfg["plate"]["nx"], cfg["plate"]["ny"], linear=cfg["solver"]["linear"]
            )
        out = results.OutputDir(out_dir, comm, writes=figures.RUN_FIGURES)
    except config.InputError as err:
        return _fail(str(err), EXIT_INPUT) if comm.rank == 0 else EXIT_INPUT
    shadowed = config.shipped_name(args.case) and os.path.lexists(args.case)
    if comm.rank == 0 and shadowed and not os.environ.get(results.MOUNTS_ENV):
        kind = "folder" if os.path.isdir(args.case) else "file"  # (the launcher said it)
        sys.stderr.write(plan.shadow_note(args.case, kind))
    series = out.series() if args.series or cfg["output"]["series"] else None
    try:
        try:
            if args.adapt:
                sim = adaptivity.run(
                    cfg,
                    comm=comm,
                    petsc_options=opts,
                    quiet=args.quiet,
                    tol=args.adapt_tol,
                    max_dofs=args.adapt_max_dofs,
                    out=out,
                    goals=args.adapt_goal,
                    **({"indicator": args.adapt_indicator} if args.adapt_indicator else {}),
                )
            else:
                sim = simulation.run(
                    cfg,
                    comm=comm,
                    petsc_options=opts,
                    quiet=args.quiet,
                    on_step=series,
                    out=out,
                    restart=args.restart,
                )
        finally:
            if series is not None:
                series.close()
    except ConvergenceError as err:
        last = err.history[-1] if err.history and isinstance(err.history[-1], dict) else {}
        if {"outer", "reason", "residual"} <= set(last) and last["reason"] not in str(err):
            err.args = (  # the pressure loop failed: say how the last Newton solve ended
                f"{err} (outer step {last['outer']}: Newton {last['reason']}, "
                f"|F| = {last['residual']:.3e})",
            )
        try:
            kept = ""
            model = getattr(err, "model", None)
            if args.keep_failed and model is not None:
                failed = results.failed_name(results.FIELDS_FILE)
                own = getattr(model, "output_fields", None)  # a model in space has its own
                out.write_fields(
                    own() if own else postprocess.fields(model), model.mesh, name=failed
                )
                kept = f"; its last iterate, not a solution, is in {out_dir / failed}"
            record = simulation.failure_summary(cfg, err, comm=comm)
            out.write_json(results.FAILED_SUMMARY_FILE, record)
            out.commit(
                failed=True, keep_failed=args.keep_failed, petsc=_petsc_outputs(extra, cfg, out)
            )
        except BaseException:
            out.abandon()
            raise
        if comm.rank == 0:
            where = f"{out_dir / results.FAILED_SUMMARY_FILE} says why{kept}"
            _fail(f"{err}; no solution written, earlier results kept ({where})", EXIT_DIVERGED)
        return EXIT_DIVERGED
    except config.InputError as err:
        out.discard()
        return _fail(str(err), EXIT_INPUT) if comm.rank == 0 else EXIT_INPUT
    except PETSc.Error as err:
        out.abandon()  # no collectives: the other ranks may be anywhere
        given = {**cfg["solver"]["petsc"], **opts}
        if not given or _interrupt_cause(err) is not None:
            raise
        # PETSc refused an option the user gave (a bad value, an unknown type): bad input
        db = PETSc.Options()
        for key in db.getAll():  # no "options left" list from PETSc's finalize
            db.delValue(key)
        names = " ".join(f"-{k} {v}".strip() for k, v in given.items())
        message = f"PETSc rejected the options ({names}): {_petsc_reason(err)}"
        return _fail(message, EXIT_INPUT) if comm.rank == 0 else EXIT_INPUT
    except BaseException:
        out.abandon()  # no collectives: the other ranks may be anywhere
        raise
    try:
        t_output = time.perf_counter()
        fields = getattr(sim.model, "output_fields", None)  # a model in space has its own
        if fields:
            out.write_fields(fields(), sim.model.mesh)
        else:
            out.write_solution(postprocess.fields(sim.model), sim.model.mesh)
        sim.summary["output_s"] = time.perf_counter() - t_output  # the fields; summary.json aside
        out.write_json(results.SUMMARY_FILE, sim.summary)
        if not args.no_figures and simulation.kind(cfg) == "static" and _can_plot():
            # one picture of the layers' slip and pressure beside the summary; a picture that
            # cannot be drawn never costs the result
            try:
                figures.render_run_summary(
                    sim.model, out.tmp / figures.RUN_SUMMARY_FIGURE, case=cfg.name
                )
            except Exception as err:
                if comm.rank == 0:
                    sys.stderr.write(f"warpweft: warning: no {figures.RUN_SUMMARY_FIGURE}: {err}\n")
        out.commit(petsc=_petsc_outputs(extra, cfg, out))
    except config.InputError as err:  # the folder changed under the run (see OutputDir)
        return _fail(str(err), EXIT_INPUT) if comm.rank == 0 else EXIT_INPUT
    except Exception as err:
        out.abandon()
        if results.no_space(err, out_dir):
            if comm.rank == 0:
                _fail(
                    f"no space left on device in {out_dir}: nothing written, earlier results kept",
                    1,
                )
            # the writer that failed (ADIOS2's) aborts the process when it is destroyed later
            sys.stdout.flush()
            os._exit(1)
        raise
    except BaseException:
        out.abandon()
        raise
    _committed()
    if comm.rank == 0 and not args.quiet and "draping" in sim.summary:
        d = sim.summary["draping"]
        print(
            f"formed in {len(d['punch_stroke_mm'])} steps; punch force "
            f"{d['punch_force_N'][-1]:.5g} N at {d['punch_stroke_mm'][-1]:g} mm; slip area = "
            f"{100 * d['slip_area_fraction']:.2f} %\n"
            f"results in {out_dir}/ ({results.SUMMARY_FILE}, {results.FIELDS_FILE})",
            flush=True,
        )
    elif comm.rank == 0 and not args.quiet:
        s = sim.summary
        print(
            f"converged in {s['outer_iterations']} outer steps; kappa = {s['kappa'][0]:.6f}; "
            f"Rx = {s['reaction_right']['x']:.6g} N; max slip = {s['max_slip']:.3e} mm; "
            f"slip area = {100 * s['slip_area_fraction']:.2f} % "
            f"(at the {'vertices' if s['slip_area_points'] == 'vertices' else 'Gauss points'} "
            "of the friction integral)\n"
            f"results in {out_dir}/ ({results.SUMMARY_FILE}, {results.FIELDS_FILE})",
            flush=True,
        )
    return EXIT_OK


def cmd_converge(args: argparse.Namespace, extra: list[str]) -> int:
    """The case on meshes halving h (solver/convergence.py); files as in run, atomically."""
    from mpi4py import MPI

    from . import config, convergence, figures, plan, results, simulation
    from .nonlinear import ConvergenceError

    comm = MPI.COMM_WORLD
    opts = petsc_options(extra)
    try:
        cfg = config.load(args.case).with_overrides(case_overrides(args))
        if args.steps_levels is not None and args.levels is not None:
            raise config.InputError(
                "--levels (meshes) and --steps-levels (load steps) are separate studies: give one"
            )
        if args.steps_levels is None:
            args.levels = 4 if args.levels is None else args.levels
            convergence.check(cfg, levels=args.levels)
        else:
            convergence.check_steps(cfg, steps_levels=args.steps_levels)
        out_dir = Path(args.out or plan.default_out("converge", cfg.name, cfg["output"]["dir"]))
        out = results.OutputDir(out_dir, comm, command="converge")
    except config.InputError as err:
        return _fail(str(err), EXIT_INPUT) if comm.rank == 0 else EXIT_INPUT

    log = simulation.logger(comm, quiet=args.quiet)
    plate = f"{cfg['plate']['nx']} x {cfg['plate']['ny']}"
    if args.steps_levels is None:
        log(
            f"warpweft converge: case {cfg.name}, {args.levels} meshes from {plate}, "
            f"{comm.size} rank(s)"
        )
    else:
        log(
            f"warpweft converge: case {cfg.name}, {args.steps_levels} load-step sizes from "
            f"{cfg['forming']['steps']} steps on {plate}, {comm.size} rank(s)"
        )
    try:
        if args.steps_levels is None:
            record = convergence.study(
                cfg, levels=args.levels, comm=comm, petsc_options=opts, log=log
            )
        else:
            record = convergence.step_study(
                cfg, steps_levels=args.steps_levels, comm=comm, petsc_options=opts, log=log
            )
        figures.on_rank0(comm, convergence.plot, record, out.tmp / convergence.CONVERGENCE_PICTURE)
        out.write_json(convergence.CONVERGENCE_FILE, record)
        out.commit(petsc=_petsc_outputs(extra, cfg, out))
        _committed()
    except ConvergenceError as err:
        out.discard()
        return _fail(f"{err}; nothing written", EXIT_DIVERGED) if comm.rank == 0 else 3
    except config.InputError as err:
        out.discard()
        return _fail(str(err), EXIT_INPUT) if comm.rank == 0 else EXIT_INPUT
    except BaseException:
        out.abandon()
        raise
    log("\n".join(convergence.report(record)))
    log(
        f"results in {out_dir}/ ({convergence.CONVERGENCE_FILE}, {convergence.CONVERGENCE_PICTURE})"
    )
    return EXIT_OK


def _pytest(cmd: list[str], env: dict[str, str]) -> tuple[int, dict[str, int]]:
    """Run pytest; return its exit code and its counts (written by tests/conftest.py)."""
    with tempfile.TemporaryDirectory() as tmp:
        counts_file = Path(tmp) / "counts.json"
        code = subprocess.call(cmd, env={**env, "WARPWEFT_COUNTS_FILE": str(counts_file)}, cwd=ROOT)
        try:
            counts = json.loads(counts_file.read_text())
        except (OSError, ValueError):
            counts = {}  # pytest crashed before its end
    return code, counts


def cmd_test(args: argparse.Namespace) -> int:
    """pytest serially, then the MPI-aware tests under ``mpirun -n 2``; the last line is the
    total of both and of the launcher's own tests (run on the host by ./warpweft first, their
    counts in $WARPWEFT_LAUNCHER_COUNTS): ``warpweft: N passed, N failed, N skipped``."""
    if {"-h", "--help"} & set(args.pytest_args):  # --help runs nothing
        print(
            "usage: warpweft test [PYTEST ARGS ...]\n\n"
            "The test suite: the launcher's own tests on the host, then pytest serially and\n"
            "under mpirun -n 2 (tests marked serial_only once). Arguments go to pytest (-k,\n"
            "-x, a test file); a selection that matches no test is an error."
        )
        return EXIT_OK
    tests = ROOT / "tests"
    if checkout() is None or not tests.is_dir():
        return _fail(
            "`warpweft test` needs a git checkout (the tests are not installed)", EXIT_INPUT
        )
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        return _fail("mpirun not found: the 2-rank run cannot start", EXIT_INPUT)
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    base = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "--color=no", str(tests)]
    print("warpweft test: serial run", flush=True)
    serial, serial_counts = _pytest([*base, *args.pytest_args], env)
    if serial == NO_TESTS and not launcher_selected():
        return _fail(
            f"no test matches the selection ({' '.join(args.pytest_args)}); nothing was run",
            1,
        )
    print("warpweft test: 2-rank run (mpirun -n 2)", flush=True)
    cmd = ["timeout", "3600", mpirun, "-n", "2", *base, "-m", "not serial_only", "-x"]
    parallel, parallel_counts = _pytest([*cmd, *args.pytest_args], env)
    serial, parallel = (0 if c == NO_TESTS else c for c in (serial, parallel))  # -k selections
    launcher = os.environ.get("WARPWEFT_LAUNCHER_COUNTS", "").split()
    launcher_counts = dict(zip(("passed", "failed", "skipped"), map(int, launcher), strict=False))
    runs = (("launcher", 0, launcher_counts), ("serial", serial, serial_counts),
            ("2-rank", parallel, parallel_counts))  # fmt: skip
    for name, code, counts in runs:
        verdict = "passed" if code == 0 and not counts.get("failed") else f"FAILED ({code})"
        print(f"warpweft test: {name} run {verdict}: {_counts_text(counts)}")
    total = {
        k: sum(counts.get(k, 0) for _, _, counts in runs)
        for k in ("passed", "failed", "error", "skipped")
    }
    failed = total["failed"] + total["error"]
    if failed == 0 and (serial or parallel or launcher_counts.get("failed")):
        failed = 1  # a run that crashed or timed out before pytest could count
    print(f"warpweft: {total['passed']} passed, {failed} failed, {total['skipped']} skipped")
    return 0 if failed == 0 else 1


NO_TESTS = 5  # pytest's exit code when the selection holds no test


def launcher_selected() -> bool:
    """Whether the launcher's own tests (run on the host first) selected any test."""
    counts = os.environ.get("WARPWEFT_LAUNCHER_COUNTS", "").split()
    return sum(int(c) for c in counts[:2] if c.isdigit()) > 0


def _counts_text(counts: dict[str, int]) -> str:
    return ", ".join(f"{counts.get(k, 0)} {k}" for k in ("passed", "failed", "skipped"))


def cmd_figures(args: argparse.Namespace) -> int:
    from mpi4py import MPI

    from . import config, studies
    from .nonlinear import ConvergenceError

    comm = MPI.COMM_WORLD
    try:
        import pyvista  # noqa: F401
    except ImportError:
        message = "figures needs pyvista (the extra [plot]: pip install 'warpweft-fenicsx[plot]')"
        return _fail(message, EXIT_INPUT) if comm.rank == 0 else EXIT_INPUT
    overrides = {f"plate.{k}": getattr(args, k) for k in ("nx", "ny") if getattr(args, k)}
    try:
        record = studies.gallery(args.out, comm=comm, overrides=overrides, quiet=args.quiet)
    except config.InputError as err:
        return _fail(str(err), EXIT_INPUT) if comm.rank == 0 else EXIT_INPUT
    except ConvergenceError as err:
        return _fail(f"{err}; no figures written", EXIT_DIVERGED) if comm.rank == 0 else 3
    if comm.rank == 0 and not args.quiet:
        print(f"{len(record['pictures'])} pictures in {args.out}/ ({studies.FIGURES_FILE})")
    return EXIT_OK


def checkout() -> Path | None:
    """The git checkout this package runs from, or None for an installed package."""
    return ROOT if (ROOT / "pyproject.toml").is_file() and (ROOT / "demos").is_dir() else None


def shipped(folder: str) -> Path:
    """demos/ or benchmarks/: the checkout's, or the installed package's copy."""
    return ROOT / folder if checkout() else Path(__file__).resolve().parent / folder


def demos() -> list[str]:
    """The demo names: demos/NAME.py."""
    return sorted(p.stem for p in shipped("demos").glob("*.py") if not p.stem.startswith("_"))


def cmd_demo(args: argparse.Namespace) -> int:
    """python3 demos/NAME.py [--out DIR], under mpirun -n N when --np N > 1."""
    if args.name not in demos():
        return _fail(f"unknown demo {args.name!r}; demos: {', '.join(demos())}", EXIT_INPUT)
    cmd = [sys.executable, str(shipped("demos") / f"{args.name}.py")]
    if args.out:
        cmd += ["--out", args.out]
    if args.np > 1:
        mpirun = shutil.which("mpirun")
        if mpirun is None:
            return _fail("--np needs mpirun, which is not on PATH", EXIT_INPUT)
        cmd = [mpirun, "-n", str(args.np), *_oversubscribe(args.np), *cmd]
    env = dict(os.environ)
    if checkout():
        env["PYTHONPATH"] = f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"
    return subprocess.call(cmd, env=env)


def cmd_bench(args: argparse.Namespace) -> int:
    """benchmarks/run.py (of the checkout, or installed with the package)."""
    script = shipped("benchmarks") / "run.py"
    if not script.is_file():
        return _fail(f"no benchmark script at {script}", EXIT_INPUT)
    from . import ownership

    cmd = [sys.executable, str(script), *(["--quick"] if args.quick else [])]
    if args.out:
        out = Path(args.out).resolve()
    elif checkout() is None:  # not into the installed package: results/bench of the caller
        out = Path("results/bench").resolve()
    else:
        out = None  # benchmarks/ (benchmarks/runs/ with --quick), as benchmarks/run.py says
    if out is not None:
        cmd += ["--out", str(out)]
    quick_default = args.quick and out is None
    folder = out or (script.parent / "runs" if args.quick else script.parent)
    names = ["quick.json", "quick.png"] if quick_default else ["results.json", "scaling.png"]
    try:  # bench writes its records in place: only over records that warpweft wrote
        ownership.check_folder(folder, writes=tuple(names), command="bench")
    except ownership.OwnershipError as err:
        return _fail(str(err), EXIT_INPUT)
    if args.budget is not None:
        cmd += ["--budget", str(args.budget)]
    for flag in ("meshes", "runs", "ranks", "parallel_meshes", "substitution", "linear", "repeat"):
        if getattr(args, flag) is not None:
            cmd += [f"--{flag.replace('_', '-')}", getattr(args, flag)]
    code = subprocess.call(cmd, cwd=checkout() or Path.cwd())
    if code != EXIT_INPUT and folder.is_dir():  # bad input: nothing written, nothing recorded
        try:
            ownership.record(folder, names, command="bench")
        except (OSError, ownership.OwnershipError) as err:
            return _fail(f"the benchmark's records in {folder} were not recorded: {err}", 1)
    return code


def cmd_docs(args: argparse.Namespace) -> int:
    """sphinx-build -W of docs/ into --out (default docs/_build/html)."""
    source = ROOT / "docs"
    if not (source / "conf.py").is_file():
        return _fail(f"no documentation sources at {source} (docs needs a checkout)", EXIT_INPUT)
    try:
        import sphinx  # noqa: F401
    except ImportError:
        return _fail("docs needs Sphinx (python3-sphinx), which does not import here", EXIT_INPUT)
    from mpi4py import MPI

    from . import config, results

    out_dir = Path(args.out).resolve() if args.out else source / "_build" / "html"
    try:  # the site appears whole, over an earlier build that warpweft wrote, or not at all
        out = results.OutputDir(out_dir, MPI.COMM_SELF, command="docs")
    except config.InputError as err:
        return _fail(str(err), EXIT_INPUT)
    try:
        # autosummary's stubs are regenerated each time: a stale one names a module that is gone
        shutil.rmtree(source / "_generated", ignore_errors=True)
        env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
        cmd = [sys.executable, "-m", "sphinx", "-E", "-W", "--keep-going", "-q", "-b", "html"]
        code = subprocess.call([*cmd, str(source), str(out.tmp)], cwd=ROOT, env=env)
        if code != 0:
            out.abandon()
            return _fail(f"the documentation build failed (exit {code}; warnings are errors)", 1)
        out.commit()
    except BaseException:
        out.abandon()
        raise
    print(f"documentation in {out_dir}/index.html", flush=True)
    return EXIT_OK


READY_ENV = "WARPWEFT_READY"  # set by the launcher: the file that says the handlers are in place


def _ready() -> None:
    """Tell the launcher that a signal now ends the run in one line (it holds signals back
    until then: one during Python's start-up is a fatal error)."""
    path = os.environ.get(READY_ENV)
    if path and _rank() == 0:
        try:
            Path(path).touch()
        except OSError:
            pass


def _rank() -> int:
    """This process's MPI rank, read before MPI starts (Open MPI's environment)."""
    return int(os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMI_RANK", "0")) or 0)


def confine(argv: list[str]) -> str | None:
    """What the launcher's plan (solver/plan.py) refuses in ``argv``, checked by the program
    itself too, so that a run on a DOLFINx host writes nowhere but its output folder (PETSc
    viewers and options files included) and its paths are checked the same way; or None."""
    from . import plan

    try:
        plan.plan(argv)
    except plan.PlanError as err:
        return str(err)
    except SystemExit:  # a stray argument: its line is said already
        return ""
    return None


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args, extra = parser().parse_known_args(argv)
    saved = {sig: signal.getsignal(sig) for sig in HANDLED_SIGNALS}
    try:
        return _main(argv, args, extra)
    finally:
        for sig, handler in saved.items():
            if handler is not None:
                signal.signal(sig, handler)


def _main(argv: list[str], args: argparse.Namespace, extra: list[str]) -> int:
    _handle_signals(_on_signal)
    if args.command in ("run", "converge", "figures", "demo", "bench", "docs"):
        refused = confine(argv)
        if refused is not None:
            return _fail(refused, EXIT_INPUT) if refused and _rank() == 0 else EXIT_INPUT
    if args.command in ("run", "converge", "figures") and not args.version:
        # PETSc's initialisation installs its own handlers (SIGHUP among them: its banner and
        # an MPI abort); ours go back on top, so that every signal ends the run in one line
        from petsc4py import PETSc  # noqa: F401

        _handle_signals(_on_signal)
    _ready()
    try:
        if args.version:
            for name, version in versions().items():
                print(f"{name} {version}")
            for line in image_record():
                print(line)
            return EXIT_OK
        if args.command == "run":
            if args.np > 1 and "OMPI_COMM_WORLD_SIZE" not in os.environ:
                return _mpirun(args.np, _strip_np(argv), case=args.case, out=args.out)
            return cmd_run(args, extra)
        if args.command == "converge":
            if args.np > 1 and "OMPI_COMM_WORLD_SIZE" not in os.environ:
                return _mpirun(args.np, _strip_np(argv), case=args.case, out=args.out)
            return cmd_converge(args, extra)
        if args.command == "test":  # everything after "test" is pytest's, as written
            args.pytest_args, extra = argv[argv.index("test") + 1 :], []
        if extra:
            hint = _nearest_flag(extra[0], args.command) if args.command else ""
            return _fail(f"unrecognised arguments: {' '.join(extra)}{hint}", EXIT_INPUT)
        if args.command == "test":
            return cmd_test(args)
        if args.command == "figures":
            if args.np > 1 and "OMPI_COMM_WORLD_SIZE" not in os.environ:
                return _mpirun(args.np, _strip_np(argv))
            return cmd_figures(args)
        if args.command == "demo":
            return cmd_demo(args)
        if args.command == "bench":
            return cmd_bench(args)
        if args.command == "docs":
            return cmd_docs(args)
        parser().print_help()
        return EXIT_INPUT
    except KeyboardInterrupt as err:
        return _on_interrupt(err)
    except Exception as err:
        cause = _interrupt_cause(err)
        if cause is not None:  # a signal inside a PETSc callback comes back as PETSc.Error
            return _on_interrupt(cause)
        _abort_all_ranks()
        raise


def _petsc_reason(err: Exception) -> str:
    """The message lines of a PETSc error, without its call stack ("[0] SNESSolve() at ...")."""
    lines = [re.sub(r"^\[\d+\]\s*", "", line) for line in str(err).splitlines()]
    reasons = [line for line in lines if line and not re.search(r"\w\(\) at |error code", line)]
    return "; ".join(reasons[-2:]) or str(err).splitlines()[0]


def _interrupt_cause(err: BaseException) -> KeyboardInterrupt | None:
    seen = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, KeyboardInterrupt):
            return err
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return None


def _on_interrupt(err: KeyboardInterrupt) -> int:
    signum = getattr(err, "signum", signal.SIGINT)
    mpi = sys.modules.get("mpi4py.MPI")
    if (mpi is not None and mpi.COMM_WORLD.rank > 0) or os.environ.get(LAUNCHED_ENV):
        return 128 + signum  # rank 0, or the --np launcher, says it
    return _interrupted(signum)
