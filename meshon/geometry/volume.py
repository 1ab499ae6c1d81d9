"""The volume a surface encloses, defined for open shells too.

An open shell (a hat, a mask) encloses no volume by itself, and the divergence-theorem sum of a
surface with holes depends on where the origin is. Each boundary loop is therefore capped by a
fan of triangles to the loop's centroid (oriented to continue the surface), and the volume is that
of the closed surface: for a hat, the space under its crown, closed across its opening; for a
closed surface, its volume. The same caps, following the deformed loops, measure the deformed
shape, so ``volume_change = V(deformed) / V(rest) - 1`` says how much a deformation crushed or
inflated the accessory, wherever the origin is. Computed on the welded mesh.
"""

import numpy as np


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """The boundary loops of a triangle mesh, each a vertex sequence in the direction its faces run."""
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])  # (3F, 2)
    keys = np.sort(directed, axis=1)
    _, first, counts = np.unique(keys, axis=0, return_index=True, return_counts=True)
    boundary = directed[first[counts == 1]]  # each boundary edge once, as its face runs
    following = {int(a): int(b) for a, b in boundary}
    loops, seen = [], set()
    for start in following:
        if start in seen:
            continue
        loop, vertex = [], start
        while vertex not in seen and vertex in following:  # a non-manifold boundary ends a loop early
            seen.add(vertex)
            loop.append(vertex)
            vertex = following[vertex]
        if len(loop) >= 3:
            loops.append(np.asarray(loop))
    return loops


def enclosed_volume(vertices: np.ndarray, faces: np.ndarray, loops: list[np.ndarray] | None = None) -> float:
    """Signed volume of the surface with every boundary loop capped (see the module docstring)."""
    loops = boundary_loops(faces) if loops is None else loops
    triangles = [vertices[faces]]  # (F, 3, 3)
    for loop in loops:
        center = vertices[loop].mean(axis=0)
        a, b = vertices[np.roll(loop, -1)], vertices[loop]  # the cap runs each boundary edge backwards
        triangles.append(np.stack([np.broadcast_to(center, a.shape), a, b], axis=1))
    t = np.concatenate(triangles)
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)


def volume_change(rest: np.ndarray, deformed: np.ndarray, faces: np.ndarray) -> float:
    """V(deformed) / V(rest) - 1 with the same capped loops; 0 for a shape that encloses nothing."""
    loops = boundary_loops(faces)
    v0 = enclosed_volume(rest, faces, loops)
    if abs(v0) <= 1e-12 * max(float(np.ptp(rest, axis=0).max()), 1e-300) ** 3:
        return 0.0
    return enclosed_volume(deformed, faces, loops) / v0 - 1.0
