"""What in a folder warpweft wrote (solver/ownership.py): the manifest and its checks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from solver import ownership

pytestmark = pytest.mark.serial_only  # files only: nothing for a second rank to add


def _result(folder: Path, names: dict[str, str]) -> None:
    """A folder holding ``names`` (name -> text), recorded as warpweft's."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in names.items():
        (folder / name).write_text(text)
    ownership.record(folder, list(names))


def test_fingerprint_of_a_file_and_of_a_folder(tmp_path: Path) -> None:
    (tmp_path / "a.txt").write_text("abc")
    fp = ownership.fingerprint(tmp_path / "a.txt")
    assert fp["kind"] == "file" and fp["size"] == 3
    assert fp["sha256"] == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    (tmp_path / "d" / "e").mkdir(parents=True)
    (tmp_path / "d" / "e" / "x").write_text("1")
    before = ownership.fingerprint(tmp_path / "d")
    assert list(before["files"]) == ["e/x"]
    (tmp_path / "d" / "notes.txt").write_text("mine")
    assert ownership.fingerprint(tmp_path / "d") != before


def test_an_empty_or_new_folder_is_fine(tmp_path: Path) -> None:
    assert ownership.check_folder(tmp_path / "new") is None
    (tmp_path / "empty").mkdir()
    assert ownership.check_folder(tmp_path / "empty") is None


def test_a_folder_without_manifest_is_refused_naming_what_is_in_it(tmp_path: Path) -> None:
    for name in ("mydata.csv", "adapted_mesh.png", "a", "b", "c"):
        (tmp_path / name).write_text("x")
    with pytest.raises(ownership.OwnershipError) as err:
        ownership.check_folder(tmp_path)
    text = str(err.value)
    assert str(tmp_path) in text and "a, adapted_mesh.png, b, c and 1 more" in text
    assert "\n" not in text


def test_ours_unchanged_is_replaceable_and_edited_is_not(tmp_path: Path) -> None:
    _result(tmp_path, {"summary.json": "{}", "fields.xdmf": "<x/>"})
    (tmp_path / "notes.txt").write_text("the user's")
    entries = ownership.check_folder(tmp_path, writes=("summary.json", "fields.xdmf"))
    assert sorted(entries) == ["fields.xdmf", "summary.json"]
    assert ownership.foreign_entries(tmp_path, entries) == ["notes.txt"]
    (tmp_path / "fields.xdmf").write_text("<edited/>")
    with pytest.raises(ownership.OwnershipError, match="holds fields.xdmf"):
        ownership.check_folder(tmp_path, writes=("fields.xdmf",))


def test_verify_finds_a_truncated_checkpoint(tmp_path: Path) -> None:
    bp = tmp_path / "checkpoint.bp"
    bp.mkdir()
    (bp / "data.0").write_bytes(b"\0" * 1000)
    ownership.record(tmp_path, ["checkpoint.bp"])
    ownership.verify(tmp_path, "checkpoint.bp", what="the checkpoint")
    with open(bp / "data.0", "r+b") as f:
        f.truncate(500)
    with pytest.raises(ownership.OwnershipError, match="is damaged"):
        ownership.verify(tmp_path, "checkpoint.bp", what="the checkpoint")
    with pytest.raises(ownership.OwnershipError, match="is not recorded"):
        ownership.verify(tmp_path, "restart", what="the restart state")


@pytest.mark.parametrize("text", ["[1, 2]", "{", '{"tool": "other", "entries": {}}'])
def test_a_damaged_manifest_is_one_line(tmp_path: Path, text: str) -> None:
    (tmp_path / ownership.MANIFEST_FILE).write_text(text)
    with pytest.raises(ownership.OwnershipError, match="is damaged"):
        ownership.read_manifest(tmp_path)


def test_markers_prove_what_is_ours(tmp_path: Path) -> None:
    partial = tmp_path / ".partial-abc"
    partial.mkdir()
    assert not ownership.is_marked(partial)
    ownership.mark(partial)
    assert ownership.is_marked(partial)
    assert json.loads((partial / ownership.MARKER_FILE).read_text())["tool"] == "warpweft"
    lock = tmp_path / ".lock"
    lock.write_text("someone else's\n")
    assert not ownership.is_lock(lock)
    lock.write_text(ownership.LOCK_TEXT)
    assert ownership.is_lock(lock)


def test_a_folder_of_another_commands_result_is_refused(tmp_path: Path) -> None:
    """`warpweft run --out docs/gallery` would replace the gallery's pictures, which are
    warpweft's too: a folder holds one command's result, and another command is refused."""
    _result(tmp_path, {"figures.json": "{}"})
    ownership.write_manifest(tmp_path, ownership.read_manifest(tmp_path), command="figures")
    assert ownership.check_folder(tmp_path, command="figures") is not None
    with pytest.raises(ownership.OwnershipError, match="holds the result of `warpweft figures`"):
        ownership.check_folder(tmp_path, command="run")
    ownership.record(tmp_path, ["figures.json"])  # the command stays when none is given
    assert ownership.manifest_command(tmp_path) == "figures"
