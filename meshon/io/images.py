"""Writing rendered images."""

from pathlib import Path

import numpy as np

from meshon.io.atomic import atomic_write


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an (H, W, 3) uint8 image as PNG, atomically."""
    from PIL import Image

    return atomic_write(Path(path), lambda p: Image.fromarray(image).save(p, format="PNG"))
