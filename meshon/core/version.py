"""Package version and a content hash of the library source, used in stage cache keys."""

import functools
import hashlib
from pathlib import Path

__version__ = "0.1.0"


@functools.cache
def code_version() -> str:
    """Hash of every ``meshon/**/*.py`` file, so an edit to any helper invalidates cached stages."""
    digest = hashlib.sha256(__version__.encode())
    root = Path(__file__).resolve().parent.parent  # meshon/
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]
