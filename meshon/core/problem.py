"""The composition problem in normalized coordinates (built by :func:`meshon.geometry.normalize.build_problem`).

Every stage reads the same :class:`CompositionProblem`: base, highlighted region and accessory in
the normalized frames of :mod:`meshon.core.frames`, with the search structures built once. The
structures are typed by the :class:`TriangleQueries` protocol, so a stage never depends on which
BVH library answers its queries.
"""

from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from meshon.core.errors import require
from meshon.core.frames import Frames


@dataclass(frozen=True)
class RegionConfig:
    """How the problem reads the highlighted region (``conf/region``)."""

    band_ratio: float  # normals' covariance eigenvalues min/mid below this: the region wraps an axis ...
    min_mean_normal: float  # ... and with a mean normal below this (fraction of the mean face-normal length) Step 2 approaches along it
    points_per_accessory_vertex: float  # the region side of L_p gets at least this many points per accessory vertex (0: its vertices, the paper)
    max_samples: int | None  # ... adding at most this many area-uniform samples (None: no cap)
    sample_seed: int  # seed of those samples

    def __post_init__(self) -> None:
        require(0 < self.band_ratio <= 1, f"region.band_ratio must lie in (0, 1], got {self.band_ratio}")
        require(self.min_mean_normal >= 0, f"region.min_mean_normal must be >= 0, got {self.min_mean_normal}")
        require(self.points_per_accessory_vertex >= 0,
                f"region.points_per_accessory_vertex must be >= 0, got {self.points_per_accessory_vertex}")
        require(self.max_samples is None or self.max_samples >= 0,
                f"region.max_samples must be >= 0 or null, got {self.max_samples}")


BVH_DEVICES = ("auto", "cpu", "cuda")
BVH_BACKENDS = ("auto", "embree", "fcpw", "warp")


@dataclass(frozen=True)
class BVHConfig:
    """Which BVH answers the triangle queries (``conf/bvh``; :mod:`meshon.geometry.backend`)."""

    backend: Literal["auto", "embree", "fcpw", "warp"]  # auto: fcpw where it is installed, else embree |
    # embree: Open3D's RaycastingScene (CPU) | fcpw: FCPW's closest points, Embree's rays (CPU) | warp: wp.Mesh
    device: str  # warp's device: auto (cuda when there is a GPU, else cpu) | cpu | cuda | cuda:<n>
    threads: int  # Embree query threads (0: all cores); FCPW's closest points use every core, Warp's CPU kernels one

    def __post_init__(self) -> None:
        require(self.backend in BVH_BACKENDS,
                f"bvh.backend must be {', '.join(BVH_BACKENDS[:-1])} or {BVH_BACKENDS[-1]}, got {self.backend!r}")
        require(self.device in BVH_DEVICES or self.device.startswith("cuda:"),
                f"bvh.device must be auto, cpu, cuda or cuda:<n>, got {self.device!r}")
        require(self.threads >= 0, f"bvh.threads must be >= 0, got {self.threads}")


EMBREE = BVHConfig("embree", "auto", 0)


class TriangleQueries(Protocol):
    """Closest-point and segment queries on a fixed triangle mesh (see :class:`meshon.geometry.bvh.TriangleBVH`)."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3)

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest triangle (N,) and barycentric weights (N, 3) of the nearest point of each query (N, 3)."""
        ...

    def closest_points(self, points: np.ndarray) -> np.ndarray:
        """Nearest surface points (N, 3)."""
        ...

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Unsigned distance (N,) of each query to the mesh."""
        ...

    def segments_hit(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Whether each segment (N, 3) -> (N, 3) crosses a triangle (N,) bool."""
        ...

    def segments_first_face(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """First triangle each segment crosses, or -1 (N,)."""
        ...


@dataclass
class CompositionProblem:
    """Base, region and accessory in normalized coordinates, plus search structures and topology."""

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
    base_bvh: TriangleQueries = field(repr=False)
    region_bvh: TriangleQueries = field(repr=False)
    accessory_bvh: TriangleQueries = field(repr=False)  # local frame (or base frame for a deformed accessory)
    base_edges: np.ndarray = field(repr=False)  # (Eb, 2)
    accessory_edges: np.ndarray = field(repr=False)  # (Ea, 2)
    accessory_components: np.ndarray = field(repr=False)  # (Va,) component label per vertex
    accessory_material: Any = None  # the example's material: text, {E: .., nu: ..} or None (read by Step 4)
    accessory_text: str = ""  # example.yaml's accessory.text (the VLM agents' TARGET label)
    base_text: str = ""  # example.yaml's base.text (their BASE label)
    accessory_rest: np.ndarray | None = None  # (Va, 3) the input accessory when accessory_vertices is a deformed copy
    bvh: BVHConfig = EMBREE  # the backend of base_bvh, region_bvh, accessory_bvh and of every BVH built from them
    device: str = "cpu"  # torch device of every stage's tensors (the top-level ``device`` setting, resolved)

    @property
    def region_vertices(self) -> np.ndarray:
        return self.base_vertices[self.region_vertex_ids]

    @property
    def region_triangles(self) -> np.ndarray:
        """(R, 3, 3) corners of the highlighted faces, base frame."""
        return self.base_vertices[self.base_faces[self.region_faces]]
