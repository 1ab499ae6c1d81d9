"""The certificate of a composition and the names of every metric a stage record carries.

Computed by :class:`meshon.geometry.intersection.IntersectionTest` and :func:`meshon.metrics.pose_metrics`;
defined here, apart from that code, so that reading and writing records imports no geometry library.
"""

from dataclasses import dataclass, fields

LENGTH_UNIT = "base bounding-box diagonal"  # every length of the metrics is relative to it
OWN_CROSSING_RINGS = 2  # an input's own self-crossings, and this many rings of vertices around them, are not new ones


@dataclass(frozen=True)
class Certificate:
    """Penetration statistics of one pose; lengths relative to the base bounding-box diagonal."""

    intersection_free: bool
    intersecting_faces: int  # accessory faces that cross the base surface or have a vertex inside it
    crossing_edges: int  # accessory edges crossing base triangles + base edges crossing accessory triangles
    inside_vertices: int  # accessory vertices with winding number > 0.5 w.r.t. the base
    base_components_inside: int  # base components wholly inside a closed accessory component
    touching: bool  # some accessory and base primitives at distance 0
    max_penetration: float  # largest base-surface distance of an inside accessory vertex / base diagonal
    min_distance: float  # smallest accessory-base primitive distance / base diagonal (0 when crossing)
    base_self_intersecting: bool  # reported, never counted above
    accessory_self_intersecting: bool  # the accessory crosses itself at all (its input may already)
    accessory_self_intersections_new: int  # crossings of the accessory with itself that the fit created (welded mesh)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


CERTIFICATE: tuple[str, ...] = tuple(f.name for f in fields(Certificate))
TIGHTNESS: tuple[str, ...] = ("region_gap_median", "region_gap_p90", "region_within_1pct", "accessory_gap_p10")
POSE_METRICS: tuple[str, ...] = CERTIFICATE + TIGHTNESS  # what pose_metrics reports, in this order
