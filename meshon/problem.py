"""The composition problem in normalized coordinates, with its search structures built once.

Length unit (used by every length in ``conf/``): the **diagonal of the highlighted region's
bounding box** ("region units"). The base frame is centred on the region's vertex centroid; the
accessory's local frame is centred on its vertex centroid and divided by its own bounding-box
diagonal, so that the paper's initial scale s* = 2 diag(region) / diag(accessory) is exactly 2.
Reported metrics are instead relative to the base's bounding-box diagonal (see metrics.json).
"""

from dataclasses import dataclass, field, replace

import numpy as np

from meshon.geometry.bvh import TriangleBVH
from meshon.geometry.topology import face_normals, unique_edges, vertex_components
from meshon.io.example import Example
from meshon.rigid.pose import Pose


@dataclass(frozen=True)
class Frames:
    """Maps between file coordinates and the normalized base / local accessory frames."""

    region_center: np.ndarray  # (3,) base file units
    region_diagonal: float  # base file units per region unit
    accessory_center: np.ndarray  # (3,) accessory file units
    accessory_diagonal: float  # accessory file units per local unit

    def _to_local(self) -> np.ndarray:
        """4x4 from accessory file coordinates to its local frame."""
        m = np.eye(4)
        m[:3, :3] /= self.accessory_diagonal
        m[:3, 3] = -self.accessory_center / self.accessory_diagonal
        return m

    def _from_base(self) -> np.ndarray:
        """4x4 from the normalized base frame to base file coordinates."""
        m = np.eye(4)
        m[:3, :3] *= self.region_diagonal
        m[:3, 3] = self.region_center
        return m

    def base_to_file(self, points: np.ndarray) -> np.ndarray:
        """Base-frame points (N, 3) -> base file coordinates (N, 3)."""
        return points * self.region_diagonal + self.region_center

    def pose_to_matrix(self, pose: Pose) -> np.ndarray:
        """4x4 similarity from accessory file coordinates to base file coordinates."""
        return self._from_base() @ pose.matrix() @ self._to_local()

    def matrix_to_pose(self, matrix: np.ndarray) -> Pose:
        """Inverse of :meth:`pose_to_matrix`."""
        return Pose.from_matrix(np.linalg.inv(self._from_base()) @ matrix @ np.linalg.inv(self._to_local()))


@dataclass
class CompositionProblem:
    """Base, region and accessory in normalized coordinates, plus BVHs and topology."""

    frames: Frames
    base_vertices: np.ndarray  # (Vb, 3) base frame
    base_faces: np.ndarray  # (Fb, 3)
    region_faces: np.ndarray  # (R,) indices into base_faces
    region_vertex_ids: np.ndarray  # (Vr,) indices into base_vertices
    region_points: np.ndarray  # (Nr, 3) the region side of L_p: its vertices, plus surface samples on a coarse region
    accessory_vertices: np.ndarray  # (Va, 3) local frame
    accessory_faces: np.ndarray  # (Fa, 3)
    base_diagonal: float  # base bounding-box diagonal in region units
    region_normal: np.ndarray  # (3,) area-weighted mean outward normal of the region (not normalized)
    approach_axes: np.ndarray  # (K, 3) unit directions along which Step 2 offsets start poses
    base_bvh: TriangleBVH = field(repr=False)
    region_bvh: TriangleBVH = field(repr=False)
    accessory_bvh: TriangleBVH = field(repr=False)
    base_edges: np.ndarray = field(repr=False)  # (Eb, 2)
    accessory_edges: np.ndarray = field(repr=False)  # (Ea, 2)
    accessory_components: np.ndarray = field(repr=False)  # (Va,) component label per vertex

    @property
    def region_vertices(self) -> np.ndarray:
        return self.base_vertices[self.region_vertex_ids]


def _approach_axes(normals: np.ndarray, mean_normal: np.ndarray, band_ratio: float, min_mean_normal: float) -> np.ndarray:
    """Directions (K, 3) along which Step 2 offsets its start poses.

    The paper's: the mean region normal. A region that wraps a limb (a finger, a wrist) has its
    normals all across one axis (smallest / middle eigenvalue of their covariance below
    ``band_ratio``) and a mean normal that nearly cancels (norm below ``min_mean_normal``, as a
    fraction of the mean face-normal length); the way on is then along that axis, from either
    side. Each start pose draws one of the returned directions.
    """
    weights = np.linalg.norm(normals, axis=1)
    unit = normals / np.maximum(weights, 1e-30)[:, None]
    values, vectors = np.linalg.eigh((unit * weights[:, None]).T @ unit / max(weights.sum(), 1e-30))
    norm = float(np.linalg.norm(mean_normal))
    wraps = values[0] < band_ratio * values[1] and norm < min_mean_normal
    if wraps or norm < 1e-6:
        return np.stack([vectors[:, 0], -vectors[:, 0]])
    return (mean_normal / norm)[None]


def region_surface_points(
    vertices: np.ndarray, triangles: np.ndarray, n_points: int, seed: int
) -> np.ndarray:
    """``vertices`` (V, 3) plus area-uniform samples on ``triangles`` (R, 3, 3) up to ``n_points`` points in all.

    The paper's L_p sums over the region's vertices and over the accessory's: a side
    tessellated far more coarsely than the other then barely counts, whatever the geometry (a
    40-face low-poly face under a 250-vertex pair of glasses). Sampling the coarse region lets
    both sides weigh in. A region with at least ``n_points`` vertices is returned unchanged.
    """
    missing = n_points - len(vertices)
    if missing <= 0:
        return vertices
    rng = np.random.default_rng(seed)
    areas = np.linalg.norm(np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]), axis=1)
    if areas.sum() <= 0:
        return vertices
    face = rng.choice(len(triangles), size=missing, p=areas / areas.sum())  # (M,)
    r1, r2 = np.sqrt(rng.random(missing)), rng.random(missing)  # uniform on a triangle
    bary = np.column_stack([1 - r1, r1 * (1 - r2), r1 * r2])  # (M, 3)
    return np.vstack([vertices, np.einsum("mk,mkd->md", bary, triangles[face])])


def _region_point_count(n_region: int, n_accessory: int, per_accessory_vertex: float, max_samples: int | None) -> int:
    wanted = int(np.ceil(per_accessory_vertex * n_accessory - 1e-9))  # 1.1 x 100 is 110, not 111
    return wanted if max_samples is None else min(wanted, n_region + max_samples)


def build_problem(
    example: Example,
    band_ratio: float = 0.3,
    min_mean_normal: float = 0.3,
    threads: int = 0,
    points_per_accessory_vertex: float = 0.0,
    max_samples: int | None = None,
    sample_seed: int = 0,
) -> CompositionProblem:
    """Normalize an example and build its BVHs.

    ``band_ratio``, ``min_mean_normal``: see :func:`_approach_axes`. The region side of L_p has
    at least ``points_per_accessory_vertex`` points per accessory vertex (0: the region's
    vertices only, as in the paper), adding at most ``max_samples`` samples (None: no cap); see
    :func:`region_surface_points`.
    """
    base, acc = example.base, example.accessory
    region_tris = base.faces[example.region_faces]
    region_vertex_ids = np.unique(region_tris)
    region_points = base.vertices[region_vertex_ids]
    lo, hi = region_points.min(axis=0), region_points.max(axis=0)
    region_diag = float(np.linalg.norm(hi - lo))
    if region_diag <= 0:
        region_diag = base.bbox_diagonal * 1e-3  # a single degenerate face: fall back to a small scale
    acc_center = acc.vertices.mean(axis=0)
    frames = Frames(region_points.mean(axis=0), region_diag, acc_center, acc.bbox_diagonal)

    base_vertices = (base.vertices - frames.region_center) / region_diag
    acc_vertices = (acc.vertices - acc_center) / acc.bbox_diagonal

    normals = face_normals(base_vertices, region_tris)  # (R, 3), length = 2 * area
    mean_normal = normals.sum(axis=0) / max(np.linalg.norm(normals, axis=1).sum(), 1e-30)
    approach_axes = _approach_axes(normals, mean_normal, band_ratio, min_mean_normal)

    return CompositionProblem(
        frames=frames,
        base_vertices=base_vertices,
        base_faces=base.faces,
        region_faces=example.region_faces,
        region_vertex_ids=region_vertex_ids,
        region_points=region_surface_points(
            base_vertices[region_vertex_ids],
            base_vertices[region_tris],
            _region_point_count(len(region_vertex_ids), len(acc_vertices), points_per_accessory_vertex, max_samples),
            sample_seed,
        ),
        accessory_vertices=acc_vertices,
        accessory_faces=acc.faces,
        base_diagonal=base.bbox_diagonal / region_diag,
        region_normal=mean_normal,
        approach_axes=approach_axes,
        base_bvh=TriangleBVH(base_vertices, base.faces, threads),
        region_bvh=TriangleBVH(base_vertices, region_tris, threads),
        accessory_bvh=TriangleBVH(acc_vertices, acc.faces, threads),
        base_edges=unique_edges(base.faces),
        accessory_edges=unique_edges(acc.faces),
        accessory_components=vertex_components(len(acc_vertices), acc.faces),
    )


def deformed_problem(problem: CompositionProblem, vertices: np.ndarray, threads: int = 0) -> CompositionProblem:
    """The same problem with the accessory replaced by a deformed copy given in the *base* frame.

    Same faces, edges and components; pose it with :meth:`Pose.identity` (its local frame is the
    base frame), so every pose-based query (certificate, metrics) works unchanged on it.
    """
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    return replace(problem, accessory_vertices=vertices,
                   accessory_bvh=TriangleBVH(vertices, problem.accessory_faces, threads))
