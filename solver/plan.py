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
- ``failed``: the file a run that did not converge (exit 3) leaves instead;
- ``arg``: when a path had to be resolved (a symlink, ``..``), the whole command line again,
  one argument a line, with each path resolved once here: the container runs that.

PETSc options name files too (viewers, ``-log_view :FILE``, ``-options_file``): a file they
write must lie in the output folder, a file they read is mounted read-only, and options that
start programs are refused (:func:`petsc_files`).  The program applies the same checks itself
(solver/cli.py), so that a run on a DOLFINx host obeys them as well.

Bad input that the launcher can see (an empty ``--out``, an output folder that is a file, a
path the container cannot be given) is refused with one line and exit 2, before any container
starts; everything else is checked by the program itself.
"""

from __future__ import annotations

import errno
import os
import stat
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
    argv: list[str] | None = None  # the command line with resolved paths, if it changed

    def lines(self) -> list[str]:
        out = []
        for kind in ("rw", "ro", "expect", "failed"):
            seen = set()
            for path in getattr(self, kind):
                if path not in seen:
                    seen.add(path)
                    out.append(f"{kind}\t{path}")
        out += [f"arg\t{a}" for a in self.argv or []]
        return out


def default_out(command: str, case_name: str, output_dir: str = "") -> str:
    """The output folder of ``command`` when ``--out`` is not given (relative to the cwd)."""
    base = output_dir or f"results/{case_name}"
    if command == "converge":
        return f"{base}/convergence"
    return base


PATH_MAX, NAME_MAX = 4096, 255


def _check_links(path: Path, text: str, what: str) -> None:
    """Refuse a path through a dangling symbolic link or a loop of them."""
    import errno

    try:
        os.stat(path)
        return
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise PlanError(f"{what} {text!r} is a loop of symbolic links") from None
        if err.errno == errno.ENAMETOOLONG:
            raise PlanError(f"{what} {text!r} is too long a path") from None
        if err.errno not in (errno.ENOENT, errno.ENOTDIR):
            return  # the program says what is wrong
    prefix = Path(path.anchor)
    for part in path.parts[1:]:
        prefix = prefix / part
        if os.path.islink(prefix) and not os.path.exists(prefix):
            raise PlanError(
                f"{what} {text!r} goes through a dangling symbolic link ({prefix} -> "
                f"{os.readlink(prefix)}, which does not exist)"
            )
        if not os.path.exists(prefix):
            return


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
    expanded = os.path.expanduser(text)
    if len(os.fsencode(expanded)) >= PATH_MAX:
        raise PlanError(
            f"{what} is too long ({len(os.fsencode(expanded))} bytes; the limit is {PATH_MAX - 1})"
        )
    for part in Path(expanded).parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise PlanError(
                f"{what} has a name of {len(os.fsencode(part))} bytes ({part[:24]}...); "
                f"the limit is {NAME_MAX}"
            )
    path = Path(os.path.abspath(expanded))
    _check_links(path, text, what)
    resolved = Path(os.path.realpath(path))
    if len(os.fsencode(str(resolved))) >= PATH_MAX:
        raise PlanError(f"{what} {text!r} resolves to a path over {PATH_MAX - 1} bytes")
    for p in {path, resolved}:
        if p == Path("/") or any(p == Path(d) or Path(d) in p.parents for d in SYSTEM_DIRS):
            raise PlanError(f"{what} {text!r} is in a system folder ({p}); choose another place")
    return resolved


def _output_folder(
    text: str, argv: list[str], rewrite: dict[str, str], *, command: str, owned: bool = True
) -> Path:
    """The output folder ``text``, resolved and checked (not a file; with ``owned``, empty or a
    warpweft result's); its resolved path goes into ``rewrite`` when the program needs it."""
    out, moved = _resolved(text, "output folder", raw=_typed(argv, "--out"))
    if out.exists() and not out.is_dir():
        raise PlanError(f"output folder {text!r} cannot be written: it is a file, not a folder")
    if moved:
        rewrite["--out"] = str(out)
    if owned:
        _ours_or_empty(out, command)
    return out


def file_problem(path: str | Path) -> str | None:
    """Why ``path`` is not a regular file to read, as a phrase ("not found", "a folder", "a
    loop of symbolic links", "a dangling symbolic link to 'x'", "a named pipe, not a file",
    ...), or None.  Only stat is called: nothing is opened, so a named pipe cannot block."""
    try:
        mode = os.stat(path).st_mode
    except ValueError:  # a NUL character (TOML's "\u0000", the API)
        return "not a valid file name (it holds a NUL character)"
    except OSError as err:
        if err.errno == errno.ELOOP:
            return "a loop of symbolic links"
        if err.errno == errno.ENAMETOOLONG:
            return "a name too long for the file system"
        if err.errno in (errno.ENOENT, errno.ENOTDIR):
            if os.path.islink(path):
                return f"a dangling symbolic link to {os.readlink(path)!r}, which does not exist"
            return "not found"
        return f"not accessible ({err.strerror})"
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a named pipe, not a file"
    if stat.S_ISSOCK(mode):
        return "a socket, not a file"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device, not a file"
    return "not a regular file"


def _is_shipped(case: str) -> bool:
    """A bare word (no folder, no ``.toml``) that names a shipped case (config.shipped_name)."""
    return (
        "/" not in case
        and not case.endswith(".toml")
        and (resources.files("solver") / "cases" / f"{case}.toml").is_file()
    )


def _case_toml(case: str) -> tuple[dict, Path | None]:
    """The raw TOML of a case (shipped name or file) and its path if it is a user's file."""
    path = Path(case)
    if not _is_shipped(case) and (case.endswith(".toml") or os.path.lexists(case)):
        if path.is_dir():
            return {}, check_path(case, "configuration")  # the program says what is wrong
        if os.path.lexists(case):
            check_path(case, "configuration file")  # a dangling link, a loop: one line here
        if path.exists() and not path.is_file():
            raise PlanError(f"configuration file {case!r} is {file_problem(path)}")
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


# PETSc viewer types (``-x_view TYPE:PATH:FORMAT``) that write a file, those that talk to
# another program, and options whose value is itself a file name or that start a program
_FILE_VIEWERS = {"ascii", "binary", "hdf5", "vtk", "matlab", "adios", "exodusii", "cgns"}
_REMOTE_VIEWERS = {"socket", "saws", "glvis", "mathematica"}
_FILE_OPTIONS = {
    "log_trace",
    "info",
    "history",
    "malloc_dump",
    "malloc_view",
    "draw_save",
    "draw_save_movie",
    "viewer_binary_filename",
    "log_mpe",
    "log_perfstubs",
}
_READ_OPTIONS = {"options_file"}
_REFUSED_OPTIONS = {"on_error_attach_debugger", "start_in_debugger", "stop_for_debugger",
                    "debugger", "on_error_emacs", "options_file_yaml", "options_string_yaml",
                    "display", "viewer_socket_machine"}  # fmt: skip
_MAX_OPTION_FILES = 16


@dataclass
class PetscFiles:
    """The files that PETSc options write and read (as given, not yet resolved)."""

    writes: list[tuple[str, str]] = field(default_factory=list)  # (option, file)
    reads: list[tuple[str, str]] = field(default_factory=list)


def petsc_tokens(options: dict | None) -> list[str]:
    """A ``[solver.petsc]`` table (or an API dict) as command-line tokens."""
    tokens: list[str] = []
    for key, value in (options or {}).items():
        tokens.append(f"-{str(key).lstrip('-')}")
        if value not in ("", None, True):
            tokens.append(str(value).lower() if isinstance(value, bool) else str(value))
    return tokens


def _options_file_tokens(name: str) -> list[str]:
    check_path(name, "PETSc -options_file")  # a system file is not read, not even here
    path = Path(os.path.expanduser(name))
    if not path.is_file():
        what = "a folder" if path.is_dir() else "not found" if not path.exists() else "not a file"
        raise PlanError(f"PETSc -options_file {name!r} is {what}")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise PlanError(f"PETSc -options_file {name!r} cannot be read: {err}") from None
    tokens = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if not line.startswith("-"):
            raise PlanError(
                f"PETSc -options_file {name!r} is not a PETSc options file (a line does not "
                "start with -option)"
            )
        tokens.extend(line.split(None, 1))
    return tokens


def petsc_files(tokens: list[str], *, _depth: int = 0) -> PetscFiles:
    """The files that the PETSc options ``tokens`` write or read.

    A viewer value has the form ``[type]:path[:format]``; a value without a colon is not a
    file (``-ksp_type cg``), except a file viewer type alone (``-vec_view binary`` writes
    ``binaryoutput`` in the working folder), which is refused.  An ``-options_file`` is read
    here, and its options are checked in turn.

    Raises:
        PlanError: an option that starts a program, talks to another one, or writes a file
            that cannot be named.
    """
    found = PetscFiles()
    i = 0
    while i < len(tokens):
        token = tokens[i]
        value = None
        if i + 1 < len(tokens) and not is_petsc_option(tokens[i + 1]):
            value = tokens[i + 1]
            i += 1
        i += 1
        if not is_petsc_option(token):
            continue
        name = token.lstrip("-")
        shown = f"-{name}" + (f" {value}" if value is not None else "")
        if name in _REFUSED_OPTIONS:
            raise PlanError(f"PETSc option {shown!r} is not allowed in a warpweft run")
        if name in _READ_OPTIONS:
            if value is None:
                raise PlanError(f"PETSc option -{name} needs a file name")
            if _depth >= _MAX_OPTION_FILES:
                raise PlanError(f"PETSc -options_file {value!r}: options files nest too deep")
            found.reads.append((f"-{name}", value))
            inner = petsc_files(_options_file_tokens(value), _depth=_depth + 1)
            found.writes += inner.writes
            found.reads += inner.reads
            continue
        if value is None:
            continue
        if name in _FILE_OPTIONS:
            if value.split(":")[0]:  # (-info :vec is the screen, for some classes)
                found.writes.append((shown, value.split(":")[0]))
            continue
        kind, colon, rest = value.partition(":")
        if not colon:
            if value in _FILE_VIEWERS:
                raise PlanError(
                    f"PETSc option {shown!r} writes a file of PETSc's default name in the "
                    f"working folder; name it in the output folder ({value}:OUT/FILE)"
                )
            if value in _REMOTE_VIEWERS:
                raise PlanError(f"PETSc option {shown!r} (a {value} viewer) is not allowed")
            continue
        if kind in _REMOTE_VIEWERS:
            raise PlanError(f"PETSc option {shown!r} (a {kind} viewer) is not allowed")
        if kind in ("", *_FILE_VIEWERS):
            path = rest.split(":")[0]
            if path:
                found.writes.append((shown, path))
            elif kind in _FILE_VIEWERS - {"ascii"}:
                raise PlanError(
                    f"PETSc option {shown!r} writes a file of PETSc's default name in the "
                    f"working folder; name it in the output folder ({kind}:OUT/FILE)"
                )
    return found


def is_petsc_option(token: str) -> bool:
    """Whether a command-line token is a PETSc option's name (``-x``, not a number like -1)."""
    if not token.startswith("-") or len(token) < 2:
        return False
    try:
        float(token)
    except ValueError:
        return True
    return False


def confine_petsc(tokens: list[str], out: Path | None) -> list[Path]:
    """Check that every file the PETSc options write lies in the output folder ``out``;
    return the files they read (resolved), for the launcher to mount read-only.

    Raises:
        PlanError: a file outside ``out`` (or any file, when the run has no output folder).
    """
    files = petsc_files(tokens)
    real_out = Path(os.path.realpath(out)) if out is not None else None
    for option, name in files.writes:
        target = Path(os.path.realpath(os.path.abspath(os.path.expanduser(name))))
        if real_out is None:
            raise PlanError(
                f"PETSc option {option!r} writes {name!r}, but this run has no output folder; "
                "viewers may write to the screen only"
            )
        if not (target == real_out or real_out in target.parents):
            raise PlanError(
                f"PETSc option {option!r} writes {str(target)!r}, outside the output folder "
                f"{str(real_out)!r}: a run writes nowhere else; name a file inside it"
            )
        if os.path.lexists(target) and not _petsc_owned(real_out, target):
            raise PlanError(
                f"PETSc option {option!r} would overwrite {str(target)!r}, which warpweft did "
                "not write; move it away or name another file"
            )
    return [check_path(name, "PETSc options file") for _, name in files.reads]


def petsc_outputs(tokens: list[str], out: Path) -> list[str]:
    """The names, directly in the output folder ``out``, of the files the PETSc options write
    (the commit records them as warpweft's: PETSc writes them itself, some at its exit)."""
    real_out = Path(os.path.realpath(out))
    names = []
    for _, name in petsc_files(tokens).writes:
        target = Path(os.path.realpath(os.path.abspath(os.path.expanduser(name))))
        if target.parent == real_out:
            names.append(target.name)
    return names


def _petsc_owned(out: Path, target: Path) -> bool:
    from . import ownership

    if target.parent != out:
        return False
    try:
        return ownership.owned(out, target.name, ownership.read_manifest(out))
    except ownership.OwnershipError:
        return False


def _resolved(text: str, what: str, *, raw: str | None = None) -> tuple[Path, bool]:
    """``text`` checked and resolved, and whether the program must be given the resolved
    path instead: a symlink or ``..`` on the way, which the container would not see, or a
    ``~`` in ``raw`` (the value as typed; the container's home is not the caller's)."""
    path = check_path(text, what)
    literal = Path(os.path.abspath(os.path.expanduser(text)))
    return path, literal != path or "~" in (raw or text)


def _typed(argv: list[str], flag: str) -> str | None:
    """The value of ``flag`` as typed in ``argv`` (before the parser expands ``~``)."""
    value = None
    for i, token in enumerate(argv):
        if token == flag and i + 1 < len(argv):
            value = argv[i + 1]
        elif token.startswith(flag + "="):
            value = token[len(flag) + 1 :]
    return value


def run_petsc_tokens(extra: list[str], table: dict, environ: dict[str, str]) -> list[str]:
    """All the PETSc options of a run, as tokens: the rc files PETSc reads by itself, the
    command line's, ``PETSC_OPTIONS`` and the case's ``[solver.petsc]`` table."""
    return [*_petscrc(environ), *extra, *_petsc_env(environ), *petsc_tokens(table)]


def _petscrc(environ: dict[str, str]) -> list[str]:
    """PETSc reads ``~/.petscrc``, ``./.petscrc`` and ``./petscrc`` by itself: those that
    exist are options files like any other, checked the same way."""
    home = environ.get("HOME", "")
    found = []
    for rc in (Path(home) / ".petscrc" if home else None, Path(".petscrc"), Path("petscrc")):
        if rc is not None and rc.is_file():
            found += ["-options_file", str(rc.resolve())]
    return found


def _petsc_env(environ: dict[str, str]) -> list[str]:
    if environ.get("PETSC_OPTIONS_YAML", "").strip():
        raise PlanError("PETSC_OPTIONS_YAML is not supported by warpweft: use PETSC_OPTIONS")
    return environ.get("PETSC_OPTIONS", "").split()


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
    rewrite: dict[str, str] = {}  # flag -> the resolved path the program must be given
    if command in ("run", "converge"):
        raw, toml_path = _case_toml(args.case)
        shipped = toml_path is None and _is_shipped(args.case)
        if shipped and os.path.lexists(args.case) and environ.get(NOTE_ENV):
            kind = "folder" if os.path.isdir(args.case) else "file"
            sys.stderr.write(shadow_note(args.case, kind))
        if toml_path is not None:
            p.ro.append(toml_path)
        mesh = args.mesh if args.mesh is not None else _str(raw, "plate", "mesh_file")
        if mesh and (Path(os.path.expanduser(mesh)).exists() or os.path.islink(mesh)):
            path, moved = _resolved(mesh, "mesh file", raw=_typed(argv, "--mesh"))
            if path.is_dir():
                raise PlanError(f"plate.mesh_file = {mesh!r} is a folder, not a .msh file")
            p.ro.append(path)
            if moved:
                rewrite["--mesh"] = str(path)
        restart = getattr(args, "restart", None)
        if restart:
            path, moved = _resolved(restart, "restart folder", raw=_typed(argv, "--restart"))
            if path == CONTAINER_TMP:
                raise PlanError(
                    f"restart folder {restart!r} is {CONTAINER_TMP} itself, which the container "
                    "keeps for its own files: give the results folder below it"
                )
            if path.exists():  # a missing one: the program says that no checkpoint is there
                p.ro.append(path)
                if moved:
                    rewrite["--restart"] = str(path)
        name = _str(raw, "case", "name") or ("custom" if toml_path else args.case)
        if args.out is not None and not args.out.strip():
            raise PlanError("--out is empty: give a folder name")
        out_text = args.out
        if out_text is None:
            out_text = default_out(command, name, _str(raw, "output", "dir"))
        out = _output_folder(out_text, argv, rewrite, command=command)
        p.rw.append(out)
        p.ro += confine_petsc(run_petsc_tokens(extra, _table(raw, "solver", "petsc"), environ), out)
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
            # (a demo writes result folders of its own below its folder)
            out = _output_folder(out_arg, argv, rewrite, command=command, owned=command != "demo")
            p.rw.append(out)
            if command == "figures":
                p.expect.append(out / FIGURES_FILE)
        else:  # the checkout is read-only to a run, but for the default output folder
            p.rw += [CHECKOUT / d for d in CHECKOUT_OUTPUTS.get(command, [])[:1]]
        # and what the command writes into the checkout wherever its output goes (Sphinx's
        # generated sources)
        p.rw += [CHECKOUT / d for d in CHECKOUT_OUTPUTS.get(command, [])[1:]]
    if rewrite:
        p.argv = _rewritten(argv, rewrite)
    return p


# What a command writes into the checkout when no --out is given (the checkout itself is
# mounted read-only): bench's records, and the documentation build with Sphinx's generated
# sources.
CHECKOUT = Path(__file__).resolve().parent.parent
CHECKOUT_OUTPUTS = {
    "bench": ["benchmarks"],
    "docs": ["docs/_build/html", "docs/_generated", "docs/demos"],
}


def _ours_or_empty(out: Path, command: str) -> None:
    """A folder that is not empty and holds no warpweft result is refused here already, on the
    host, before any container starts (the program checks the names it writes)."""
    from . import ownership

    try:
        ownership.check_folder(out, command=command)
    except ownership.OwnershipError as err:
        raise PlanError(str(err)) from None


NOTE_ENV = "WARPWEFT_PLAN_NOTES"  # set by the launcher: the plan says the notes on the host


def shadow_note(case: str, kind: str) -> str:
    """The note for a local file or folder named like a shipped case (which runs)."""
    return (
        f"warpweft: note: {case!r} is the shipped case; the local {kind} of that name is not "
        f"read (give ./{case} to run it)\n"
    )


def _table(raw: object, *keys: str) -> dict:
    for key in keys:
        raw = raw.get(key, {}) if isinstance(raw, dict) else {}
    return raw if isinstance(raw, dict) else {}


def _rewritten(argv: list[str], rewrite: dict[str, str]) -> list[str]:
    """``argv`` with the values of the flags in ``rewrite`` replaced (or the flag added)."""
    out: list[str] = []
    seen = set()
    i = 0
    while i < len(argv):
        token = argv[i]
        flag, eq, _ = token.partition("=")
        if flag in rewrite and eq:
            out.append(f"{flag}={rewrite[flag]}")
            seen.add(flag)
        elif token in rewrite and i + 1 < len(argv):
            out += [token, rewrite[token]]
            seen.add(token)
            i += 1
        else:
            out.append(token)
        i += 1
    for flag, value in rewrite.items():
        if flag not in seen:
            out += [flag, value]  # from the case file: given to the program explicitly
    return out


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
