"""Atomic file and folder writes: a reader never sees a half-written artifact.

Files are written to a temporary name beside their target and renamed into place; a folder of
artifacts is filled under a temporary name and renamed into place as a whole, so a folder that
exists is complete (a process killed half way leaves only a hidden ``.<name>.tmp-*`` folder,
which no reader looks at). Everything is created with the permissions the umask allows
(``tempfile`` would make files 0600 and folders 0700), so a store shared by a group can be read
by the whole group.
"""

import contextlib
import functools
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

TEMPORARY = ".tmp-"  # infix of every temporary name written here


@functools.cache
def umask() -> int:
    """The process's umask (read once; setting it back at once, before any thread starts writing)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _share(path: Path, directory: bool = False) -> None:
    os.chmod(path, (0o777 if directory else 0o666) & ~umask())


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp_path)`` on a temporary file beside ``path`` and rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}{TEMPORARY}", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        _share(tmp_path)
        os.replace(tmp_path, path)
    finally:
        tmp_path.unlink(missing_ok=True)
    return path


def write_text(path: str | Path, text: str) -> Path:
    return atomic_write(path, lambda p: p.write_text(text))


def write_json(path: str | Path, data: Any) -> Path:
    return write_text(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


def copy_file(src: str | Path, dst: str | Path) -> Path:
    """Copy ``src`` to ``dst`` atomically (contents only; the permissions the umask allows)."""
    return atomic_write(dst, lambda p: shutil.copyfile(src, p))


@contextlib.contextmanager
def atomic_directory(path: str | Path) -> Iterator[Path]:
    """Yield an empty temporary folder beside ``path``; on success it becomes ``path`` in one rename.

    ``path`` must not exist yet (a folder published this way is complete and never rewritten).
    On an exception the temporary folder is removed and nothing appears at ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}{TEMPORARY}", dir=path.parent))
    try:
        yield tmp
        _share(tmp, directory=True)
        os.rename(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def remove_temporaries(path: str | Path) -> int:
    """Remove the temporary folders and files left beside ``path`` by writers that were killed; their count.

    Call it only while no other writer of ``path`` can be running (under the path's lock).
    """
    path = Path(path)
    if not path.parent.is_dir():
        return 0
    removed = 0
    for leftover in path.parent.glob(f".{path.name}{TEMPORARY}*"):
        if leftover.is_dir():
            shutil.rmtree(leftover, ignore_errors=True)
        else:
            leftover.unlink(missing_ok=True)
        removed += 1
    return removed
