"""Atomic writes: a folder appears complete or not at all, and what is written is readable as the umask allows."""

import os
import stat

import pytest

from meshon.io.atomic import atomic_directory, atomic_write, remove_temporaries, umask, write_json


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_files_and_folders_get_the_permissions_the_umask_allows(tmp_path):
    previous = os.umask(0o002)  # a group-shared store
    umask.cache_clear()
    try:
        written = write_json(tmp_path / "a" / "record.json", {"x": 1})
        with atomic_directory(tmp_path / "key") as folder:
            write_json(folder / "record.json", {"y": 2})
    finally:
        os.umask(previous)
        umask.cache_clear()
    assert _mode(written) == 0o664  # not tempfile's 0600
    assert _mode(tmp_path / "key") == 0o775 and _mode(tmp_path / "key" / "record.json") == 0o664


def test_a_folder_appears_only_when_complete(tmp_path):
    target = tmp_path / "stages" / "abc"
    with pytest.raises(RuntimeError, match="killed half way"):
        with atomic_directory(target) as folder:
            write_json(folder / "record.json", {})
            raise RuntimeError("killed half way")
    assert not target.exists() and list(target.parent.iterdir()) == []  # nothing left behind
    with atomic_directory(target) as folder:
        atomic_write(folder / "a.txt", lambda p: p.write_text("a"))
        assert not target.exists()  # not before it is complete
    assert (target / "a.txt").read_text() == "a"


def test_leftovers_of_a_killed_writer_are_removed(tmp_path):
    target = tmp_path / "abc"
    (tmp_path / ".abc.tmp-1234").mkdir()  # what a killed writer leaves
    (tmp_path / ".abc.tmp-1234" / "record.json").write_text("{}")
    (tmp_path / "abcd").mkdir()  # another key: untouched
    assert remove_temporaries(target) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["abcd"]
