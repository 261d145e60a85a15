"""What in a folder warpweft wrote: the manifest of a result folder (standard library only).

A run deletes or replaces only what a warpweft run recorded writing.  Every commit into an
output folder (a run, ``Result.save``, ``converge``, ``figures``, ``bench``, ``docs``) records
each top-level name it put there in ``DIR/.warpweft-manifest.json``, with its size and SHA-256
(for a folder, ADIOS2's ``.bp`` or ``restart/``, those of every file inside).  A name is
*ours* when the manifest lists it and what is on disk still has that fingerprint: a file that
the user replaced or edited, or a folder they added a file to, is theirs from then on.

- A folder that is not empty and holds no manifest holds no warpweft result: it is refused.
- A name that a new result would write, which is there and is not ours, is refused.
- The temporary ``.partial-*`` folders and the ``.lock`` file carry a marker that proves they
  are warpweft's; nothing without it is removed.
- Checkpoints and restart state are checked against their fingerprint before they are read
  (:func:`verify`), so that a truncated file is one line, not a reader that blocks.

The module is standard-library only: the launcher's planning (``solver/plan.py``) uses it on
the host, before any container starts.
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
import os
import stat
from pathlib import Path
from typing import Any

__all__ = [
    "MANIFEST_FILE",
    "MARKER_FILE",
    "LOCK_TEXT",
    "OwnershipError",
    "fingerprint",
    "read_manifest",
    "manifest_command",
    "write_manifest",
    "owned",
    "live",
    "PETSC_ENTRY",
    "foreign_entries",
    "check_folder",
    "verify",
    "is_marked",
    "is_lock",
    "mark",
    "record",
    "claim_live",
]

MANIFEST_FILE = ".warpweft-manifest.json"
MARKER_FILE = ".warpweft-partial"  # inside a .partial-* folder: warpweft made it
LOCK_TEXT = "warpweft output-folder lock\n"  # the content of a .lock that warpweft made
_TOOL = "warpweft"
_VERSION = 1
_CHUNK = 1 << 20


class OwnershipError(Exception):
    """A folder or file that warpweft did not write, or a damaged one: the message is one line."""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def fingerprint(path: Path) -> dict[str, Any]:
    """The size and SHA-256 of a file, or of every regular file below a folder.

    Args:
        path: a regular file or a folder (symbolic links are not followed).

    Returns:
        ``{"kind": "file", "size": N, "sha256": H}``, or for a folder
        ``{"kind": "dir", "files": {REL: [N, H]}}``; any other kind of entry (a symlink, a
        FIFO) is ``{"kind": "other"}``.
    """
    st = os.lstat(path)
    if stat.S_ISREG(st.st_mode):
        return {"kind": "file", "size": st.st_size, "sha256": _sha256(path)}
    if stat.S_ISDIR(st.st_mode):
        files: dict[str, list] = {}
        for root, dirs, names in os.walk(path):
            dirs.sort()
            for name in sorted(names + [d for d in dirs if os.path.islink(Path(root, d))]):
                p = Path(root, name)
                rel = str(p.relative_to(path))
                sub = os.lstat(p)
                if not stat.S_ISREG(sub.st_mode):
                    files[rel] = ["other", ""]
                else:
                    files[rel] = [sub.st_size, _sha256(p)]
        return {"kind": "dir", "files": files}
    return {"kind": "other"}


def read_manifest(folder: Path) -> dict[str, dict] | None:
    """The entries of ``folder``'s manifest, or None if it has none.

    Raises:
        OwnershipError: the manifest is there but is not warpweft's, or is damaged.
    """
    path = Path(folder) / MANIFEST_FILE
    try:
        if not path.is_file() or path.is_symlink():
            if path.exists() or path.is_symlink():
                raise OwnershipError(f"{path} is not a file that warpweft wrote")
            return None
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise OwnershipError(f"the manifest {path} is damaged ({err.__class__.__name__})") from None
    if (
        not isinstance(data, dict)
        or data.get("tool") != _TOOL
        or not isinstance(data.get("entries"), dict)
        or not all(isinstance(v, dict) for v in data["entries"].values())
    ):
        raise OwnershipError(f"the manifest {path} is damaged (not a warpweft manifest)")
    return data["entries"]


def manifest_command(folder: Path) -> str | None:
    """The command whose result the folder holds (``run``, ``figures``, ...), if recorded."""
    try:
        data = json.loads((Path(folder) / MANIFEST_FILE).read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    command = data.get("command") if isinstance(data, dict) else None
    return command if isinstance(command, str) else None


def write_manifest(folder: Path, entries: dict[str, dict], *, command: str | None = None) -> None:
    """Write the manifest atomically (a temporary file renamed into place).  ``command``: the
    command whose result the folder holds (kept from the manifest there when not given)."""
    path = Path(folder) / MANIFEST_FILE
    tmp = path.with_name(f"{MANIFEST_FILE}.{os.getpid()}.tmp")
    command = command or manifest_command(folder)
    data = {"tool": _TOOL, "version": _VERSION, "entries": dict(sorted(entries.items()))}
    if command:
        data["command"] = command
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)


PETSC_ENTRY = {"kind": "petsc"}  # a file a PETSc option writes (PETSc writes it at its exit)


def live(patterns: tuple[str, ...]) -> dict[str, Any]:
    """The manifest entry of a folder that its writer keeps changing in place (a forming
    run's ``restart/``, appended at every step): ours while every name in it is one that
    writer makes (``patterns``, shell-style); its content is checked by its own record."""
    return {"kind": "live", "patterns": list(patterns)}


def owned(folder: Path, name: str, entries: dict[str, dict] | None) -> bool:
    """Whether ``folder/name`` is warpweft's: listed in the manifest, and unchanged since."""
    if not entries or name not in entries:
        return False
    path = Path(folder) / name
    if not (path.exists() or path.is_symlink()):
        return False
    entry = entries[name]
    try:
        if entry.get("kind") == "petsc":  # a viewer's or log's file, which PETSc writes itself
            return not path.is_symlink() and path.is_file()
        if entry.get("kind") == "live":
            if path.is_symlink() or not path.is_dir():
                return False
            patterns = entry.get("patterns") or []
            return all(any(fnmatch.fnmatchcase(n, p) for p in patterns) for n in os.listdir(path))
        return fingerprint(path) == entry
    except OSError:
        return False


def _own_marker(folder: Path, name: str) -> bool:
    """``.lock`` and ``.partial-*``: warpweft's own markers, as their content proves."""
    path = Path(folder) / name
    if name == ".lock":
        return is_lock(path)
    if name.startswith(".partial-"):
        return is_marked(path)
    return name == MANIFEST_FILE or (name.startswith(f"{MANIFEST_FILE}.") and name.endswith(".tmp"))


def foreign_entries(folder: Path, entries: dict[str, dict] | None) -> list[str]:
    """The names in ``folder`` that warpweft did not write (sorted)."""
    names = []
    for name in sorted(os.listdir(folder)):
        if _own_marker(folder, name) or owned(folder, name, entries):
            continue
        names.append(name)
    return names


def _listing(names: list[str], limit: int = 4) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")


def check_folder(
    folder: Path, *, writes: tuple[str, ...] = (), command: str | None = None
) -> dict[str, dict] | None:
    """Refuse an output folder that a new result may not go into; return its manifest entries.

    Args:
        folder: the output folder (it need not exist).
        writes: names the new result may write; one that is there and is not ours is refused.
        command: the command of the new result; a folder holding another command's result
            (``warpweft figures``' gallery, say) is refused, so that one never replaces the
            other's files.

    Raises:
        OwnershipError: the folder is not empty and holds no warpweft result, holds another
            command's, or a name the result writes belongs to someone else.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return None
    entries = read_manifest(folder)
    other = manifest_command(folder) if entries is not None else None
    if command and other and other != command:
        raise OwnershipError(
            f"output folder {str(folder)!r} holds the result of `warpweft {other}`; a "
            f"`warpweft {command}` result goes into a folder of its own"
        )
    if entries is not None and not writes:
        return entries  # a warpweft result's folder; nothing to fingerprint for that
    foreign = foreign_entries(folder, entries)
    if entries is None and foreign:
        raise OwnershipError(
            f"output folder {str(folder)!r} is not empty and holds no warpweft result "
            f"({_listing(foreign)}); choose a new or empty folder, or one that warpweft wrote"
        )
    clash = [n for n in writes if n in foreign]
    if clash:
        raise OwnershipError(
            f"output folder {str(folder)!r} holds {_listing(clash)}, which warpweft did not "
            "write (or which was changed since); move it away or choose another folder"
        )
    return entries


def verify(folder: Path, name: str, *, what: str) -> None:
    """Check ``folder/name`` against the manifest before it is read.

    Raises:
        OwnershipError: there is no manifest entry for it, or it differs from what was written
            (truncated, edited): reading it could block or give wrong data.
    """
    folder = Path(folder)
    try:
        entries = read_manifest(folder)
    except OwnershipError as err:
        raise OwnershipError(f"{what} in {str(folder)!r} cannot be trusted: {err}") from None
    if not entries or name not in entries:
        raise OwnershipError(
            f"{what} {str(folder / name)!r} is not recorded in {MANIFEST_FILE}: not a result "
            "that this version of warpweft wrote"
        )
    if not owned(folder, name, entries):
        raise OwnershipError(
            f"{what} {str(folder / name)!r} is damaged: it differs from what warpweft wrote "
            "(truncated or changed since)"
        )


def claim_live(folder: Path, name: str, patterns: tuple[str, ...]) -> None:
    """Record ``folder/name`` as a folder warpweft is about to write in place (:func:`live`),
    before it exists, so that a run killed while writing it leaves nothing unaccounted for."""
    folder = Path(folder)
    entries = read_manifest(folder) or {}
    entries[name] = live(patterns)
    write_manifest(folder, entries)


def record(folder: Path, names: list[str], *, command: str | None = None) -> None:
    """Add what warpweft just wrote in place (``bench``'s records) to ``folder``'s manifest."""
    folder = Path(folder)
    entries = read_manifest(folder) or {}
    for name in names:
        if (folder / name).exists():
            entries[name] = fingerprint(folder / name)
    write_manifest(folder, entries, command=command)


def mark(partial: Path) -> None:
    """Mark a temporary folder as warpweft's (:func:`is_marked`)."""
    (Path(partial) / MARKER_FILE).write_text(json.dumps({"tool": _TOOL, "pid": os.getpid()}))


def is_marked(partial: Path) -> bool:
    """Whether a ``.partial-*`` folder carries warpweft's marker."""
    path = Path(partial)
    try:
        if path.is_symlink() or not path.is_dir():
            return False
        data = json.loads((path / MARKER_FILE).read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(data, dict) and data.get("tool") == _TOOL


def is_lock(path: Path) -> bool:
    """Whether ``path`` is a lock file that warpweft made (a regular file with its text)."""
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size != len(LOCK_TEXT):
            return False
        return Path(path).read_text() == LOCK_TEXT
    except (OSError, UnicodeDecodeError):
        return False
