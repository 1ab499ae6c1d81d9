"""Does a bound accessory follow the character? Its distance to the base and intersections over the file's animations.

Read from the written ``scene.glb`` itself: for each animation, ``frames`` times spread evenly
over its duration (first and last keyframe included), the base and each accessory are posed as
any glTF viewer poses them (:mod:`meshon.rig.animation`, skinning and morph weights), then
  * ``intersecting_frames``: frames where an accessory crosses the base (ipctk's exact test,
    the base's own crossings ignored: a character's animation may self-intersect);
  * ``gap_change_max`` / ``gap_change_median``: over the accessory vertices within ``near`` of
    the base at rest, how much their distance to the base surface changes, relative to the
    base's rest bounding-box diagonal (0: the accessory moves exactly as the surface under it).
"""

import numpy as np

from evaluation.independent_check import ipc_intersects
from meshon.geometry.bvh import TriangleBVH
from meshon.io.gltf import Document
from meshon.io.gltf_scene import Instance, faces_of, instances, posed_vertices, world_matrices
from meshon.rig.animation import duration, sample
from meshon.rig.assemble import Layout


def _split(doc: Document, layout: Layout) -> tuple[list[Instance], list[list[Instance]]]:
    found = instances(doc)
    base = [i for i in found if i.node < layout.base_nodes]
    groups = [[i for i in found if i.node in set(nodes)] for nodes in layout.accessory_nodes]
    return base, groups


def _relative(found: list[Instance]) -> list[Instance]:
    """The instances renumbered from vertex 0 (a group's own concatenation)."""
    out, v, f = [], 0, 0
    for i in found:
        out.append(Instance(i.node, i.mesh, i.primitive, v, i.vertex_count, f, i.face_count))
        v, f = v + i.vertex_count, f + i.face_count
    return out


def rig_motion(doc: Document, layout: Layout, names: list[str], frames: int, near: float) -> dict:
    """Per base animation and accessory: intersecting frames and the change of the gap (see the module doc)."""
    base, groups = _split(doc, layout)
    base, groups = _relative(base), [_relative(g) for g in groups]
    base_faces, acc_faces = faces_of(doc, base), [faces_of(doc, g) for g in groups]
    rest = world_matrices(doc)
    base_rest = posed_vertices(doc, base, rest)
    diagonal = float(np.linalg.norm(np.ptp(base_rest, axis=0)))
    bvh = TriangleBVH(base_rest, base_faces)
    rest_gap = [bvh.distance(posed_vertices(doc, g, rest)) for g in groups]
    watched = [np.flatnonzero(g <= near * diagonal) for g in rest_gap]
    report: dict = {"frames_per_animation": frames, "near": near, "animations": {}}
    for a, animation in enumerate(doc.json.get("animations", [])[:layout.base_animations]):
        name = animation.get("name") or f"animation_{a}"
        end = duration(doc, a)
        rows = {n: {"intersecting_frames": 0, "gap_change_max": 0.0, "gap_change_median": 0.0} for n in names}
        for t in np.linspace(0.0, end, frames):
            pose = sample(doc, a, float(t))
            world = world_matrices(doc, pose.local)
            posed_base = posed_vertices(doc, base, world, pose.weights)
            posed_bvh = TriangleBVH(posed_base, base_faces)
            for k, group in enumerate(groups):
                points = posed_vertices(doc, group, world, pose.weights)
                row = rows[names[k]]
                row["intersecting_frames"] += int(ipc_intersects(posed_base, base_faces, points, acc_faces[k]))
                if len(watched[k]):
                    change = np.abs(posed_bvh.distance(points[watched[k]]) - rest_gap[k][watched[k]]) / diagonal
                    row["gap_change_max"] = max(row["gap_change_max"], float(change.max()))
                    row["gap_change_median"] = max(row["gap_change_median"], float(np.median(change)))
        report["animations"][name] = {"seconds": end, **{"accessories": rows}}
    totals = [r for entry in report["animations"].values() for r in entry["accessories"].values()]
    report["intersecting_frames"] = sum(r["intersecting_frames"] for r in totals)
    report["frames"] = frames * len(report["animations"])
    report["gap_change_max"] = max((r["gap_change_max"] for r in totals), default=0.0)
    return report
