"""What a command reads and writes on the file system, from its parsed arguments and TOML.

The launcher (``./warpweft``) runs the program in a container and must make visible to it
exactly the paths that the run may read or write, and nothing else. This module derives them
with the program's own argument parser and the case's TOML (``output.dir``,
``plate.mesh_file``), using the standard library only, so that it runs on a host without
DOLFINx::

    python3 -P -m solver.plan PLAN_FILE run paper --out ~/res

writes into PLAN_FILE one ``KIND<TAB>PATH`` line per path, absolute and resolved against the
working folder (or the single line ``done`` when the command has finished on the host, as
``--help`` does):

- ``rw``: a folder the run writes (created first by the launcher if it is missing);
- ``ro``: a file or folder the run only reads;
- ``expect``: the file whose arrival on the host proves that the run's results arrived;
- ``failed``: the file a run that did not converge (exit 3) leaves instead.

Bad input that the launcher can see (an empty ``--out``, an output folder that is a file, a
path the container cannot be given) is refused with one line and exit 2, before any container
starts; everything else is checked by the program itself.
"""

from __future__ import annotations

import os
import sys
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

SUMMARY_FILE = "summary.json"
FAILED_SUMMARY_FILE = "summary.FAILED.json"
CONVERGENCE_FILE = "convergence.json"
FIGURES_FILE = "figures.json"

# Host folders that are never given to the container: mounting them would shadow the image's
# own system (or expose the host's), and no result belongs there.
SYSTEM_DIRS = (
    "/bin", "/boot", "/dev", "/etc", "/lib", "/lib32", "/lib64", "/libx32", "/proc", "/run",
    "/sbin", "/sys", "/usr", "/var/lib", "/var/run", "/var/cache", "/var/log",
)  # fmt: skip


# the container's own scratch folder (a tmpfs, where Open MPI keeps its session files): a
# read-only mount there would hide it
CONTAINER_TMP = Path("/tmp")


class PlanError(Exception):
    """A path the launcher cannot give the container: the message is one line."""


@dataclass
class Plan:
    rw: list[Path] = field(default_factory=list)
    ro: list[Path] = field(default_factory=list)
    expect: list[Path] = field(default_factory=list)
    failed: list[Path] = field(default_factory=list)

    def lines(self) -> list[str]:
        out = []
        for kind in ("rw", "ro", "expect", "failed"):
            seen = set()
            for path in getattr(self, kind):
                if path not in seen:
                    seen.add(path)
                    out.append(f"{kind}\t{path}")
        return out


def default_out(command: str, case_name: str, output_dir: str = "") -> str:
    """The output folder of ``command`` when ``--out`` is not given (relative to the cwd)."""
    base = output_dir or f"results/{case_name}"
    if command == "converge":
        return f"{base}/convergence"
    return base


def check_path(text: str, what: str) -> Path:
    """``text`` as an absolute path, or PlanError if the container cannot be given it."""
    if text == "" or not text.strip():
        raise PlanError(f"{what} is empty: give a folder name")
    if any(ord(c) < 32 or c == "\x7f" for c in text):
        raise PlanError(f"{what} {text!r} holds a control character (a newline or tab)")
    if "," in text:
        raise PlanError(
            f"{what} {text!r} holds a comma, which a container bind mount cannot express; "
            "choose another name"
        )
    path = Path(os.path.abspath(os.path.expanduser(text)))
    resolved = Path(os.path.realpath(path))
    for p in {path, resolved}:
        if p == Path("/") or any(p == Path(d) or Path(d) in p.parents for d in SYSTEM_DIRS):
            raise PlanError(f"{what} {text!r} is a system folder ({p}); choose another place")
    return resolved


def _output_folder(text: str, what: str = "output folder") -> Path:
    path = check_path(text, what)
    if path.exists() and not path.is_dir():
        raise PlanError(f"{what} {text!r} is a file, not a folder")
    return path


def _case_toml(case: str) -> tuple[dict, Path | None]:
    """The raw TOML of a case (shipped name or file) and its path if it is a user's file."""
    path = Path(case)
    if case.endswith(".toml") or path.exists():
        if path.is_dir():
            return {}, check_path(case, "configuration")  # the program says what is wrong
        if not path.is_file():
            return {}, None  # the program reports it missing
        resolved = check_path(case, "configuration file")
        try:
            return tomllib.loads(path.read_text()), resolved
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
            return {}, resolved  # the program reports the error
    shipped = resources.files("solver") / "cases" / f"{case}.toml"
    try:
        return tomllib.loads(shipped.read_text()), None
    except (OSError, tomllib.TOMLDecodeError):
        return {}, None  # an unknown case: the program lists the known ones


def _str(table: object, *keys: str) -> str:
    for key in keys:
        if not isinstance(table, dict):
            return ""
        table = table.get(key, "")
    return table if isinstance(table, str) else ""


def petsc_output_files(tokens: list[str]) -> list[str]:
    """The files that PETSc viewer options write: ``-log_view :file``, ``-x_view ascii:file:fmt``.

    A viewer value has the form ``[type]:path[:format]``; a value without a colon is not a
    file (``-ksp_type cg``)."""
    files = []
    for token in tokens:
        if token.startswith("-") or ":" not in token:
            continue
        kind, _, rest = token.partition(":")
        if kind not in ("", "ascii", "binary", "hdf5", "vtk", "draw", "socket", "matlab"):
            continue
        name = rest.split(":")[0]
        if name and kind not in ("draw", "socket"):
            files.append(name)
    return files


def plan(argv: list[str], *, environ: dict[str, str] | None = None) -> Plan:
    """The paths of ``warpweft ARGV`` (see the module docstring)."""
    from . import cli  # the program's own parser: the same flags, the same errors

    environ = dict(os.environ if environ is None else environ)
    if argv[:1] == ["shell"]:
        return Plan()  # the launcher mounts the checkout (and the working folder) itself
    args, extra = cli.parser().parse_known_args(argv)
    if args.command in ("run", "converge"):
        cli.petsc_options(extra)  # a misspelt --flag: its one line, exit 2
    elif extra and args.command != "test":
        raise PlanError(f"unrecognised arguments: {' '.join(extra)}")
    p = Plan()
    command = args.command
    petsc_tokens = [*extra, *environ.get("PETSC_OPTIONS", "").split()]
    for name in petsc_output_files(petsc_tokens if command in ("run", "converge") else []):
        p.rw.append(check_path(name, "PETSc output file").parent)
    if command in ("run", "converge"):
        raw, toml_path = _case_toml(args.case)
        if toml_path is not None:
            p.ro.append(toml_path)
        mesh = args.mesh if args.mesh is not None else _str(raw, "plate", "mesh_file")
        if mesh and Path(mesh).exists():
            path = check_path(mesh, "mesh file")
            if path.is_dir():
                raise PlanError(f"mesh file {mesh!r} is a folder, not a .msh file")
            p.ro.append(path)
        restart = getattr(args, "restart", None)
        if restart:
            path = check_path(restart, "restart folder")
            if path == CONTAINER_TMP:
                raise PlanError(
                    f"restart folder {restart!r} is {CONTAINER_TMP} itself, which the container "
                    "keeps for its own files: give the results folder below it"
                )
            p.ro.append(path)
        name = _str(raw, "case", "name") or ("custom" if toml_path else args.case)
        if args.out is not None:
            out = _output_folder(args.out)
        else:
            out = _output_folder(default_out(command, name, _str(raw, "output", "dir")))
        p.rw.append(out)
        if command == "run":
            p.expect.append(out / SUMMARY_FILE)
            p.failed.append(out / FAILED_SUMMARY_FILE)
        else:
            p.expect.append(out / CONVERGENCE_FILE)
    elif command in ("figures", "demo", "bench", "docs"):
        out_arg = getattr(args, "out", None)
        if out_arg is None and command == "demo":
            out_arg = f"results/demos/{args.name}"  # the demos' own default, in the cwd
        if out_arg is not None:
            out = _output_folder(out_arg)
            p.rw.append(out)
            if command == "figures":
                p.expect.append(out / FIGURES_FILE)
    return p


def main(argv: list[str] | None = None) -> int:
    """``python3 -m solver.plan PLAN_FILE ARGS...``: exit 0 with the plan written, or exit 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    target, argv = Path(argv[0]), argv[1:]
    try:
        lines = plan(argv).lines()
    except PlanError as err:
        sys.stderr.write(f"warpweft: error: {err}\n")
        return 2
    except SystemExit as exit_:  # argparse printed its one-line error, or the help
        if exit_.code not in (0, None):
            return 2
        lines = ["done"]
    target.write_text("".join(f"{line}\n" for line in lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
