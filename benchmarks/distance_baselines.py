"""Reference point-to-mesh distances in plain torch, for ``benchmarks/distance_scaling.py``.

Two searches for the nearest triangle of each query point:

* :func:`brute_force_nearest` -- (a) Ericson's closest point on *every* triangle for *every* query,
  one batched (N, M) tensor computation;
* :class:`MedianSplitBVH` -- (b) the paper's tensorized BVH: a median-split hierarchy over the
  triangles down to leaves of at most ``leaf_size`` triangles, leaf boxes pruned per query by
  lower / upper distance bounds, then a dense (queries x leaf triangles) computation per leaf.

Both searches run without gradient, in float32. :class:`BaselineDistances` then forms the same
two-sided squared distances as :meth:`meshon.rigid.objective.RigidDistances.proximity_terms`:
the nearest point of the found triangle is recomputed in float64 and the squared distance to it
built in torch, differentiable in the pose (the exact gradient of the point-to-mesh distance,
Danskin's theorem), so all three methods share everything but the search.
"""

from dataclasses import dataclass

import numpy as np
import torch

from meshon.rigid.parameters import PoseParameters


def _ericson_vw(
    d1: torch.Tensor, d2: torch.Tensor, ab2: torch.Tensor, abac: torch.Tensor, ac2: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Ericson's closest point on a triangle (Real-Time Collision Detection, 5.1.5), vectorised.

    With ap = p - a: d1 = ab.ap, d2 = ac.ap, ab2 = |ab|^2, abac = ab.ac, ac2 = |ac|^2 (broadcastable,
    same shape (...)). Returns (v, w) of the closest point a + v ab + w ac. The Voronoi regions are
    tested as in the book; torch.where applies them from the last to the first, so the first
    matching test wins.
    """
    d3, d4, d5, d6 = d1 - ab2, d2 - abac, d1 - abac, d2 - ac2  # ab.(p-b), ac.(p-b), ab.(p-c), ac.(p-c)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    one = torch.ones((), dtype=d1.dtype)
    zero = torch.zeros((), dtype=d1.dtype)

    def ratio(num: torch.Tensor, den: torch.Tensor) -> torch.Tensor:
        return num / torch.where(den == 0, one, den)  # a zero denominator only occurs in unselected lanes

    denom = va + vb + vc  # interior (face region)
    v, w = ratio(vb, denom), ratio(vc, denom)
    e43, e56 = d4 - d3, d5 - d6  # edge BC
    t = ratio(e43, e43 + e56)
    bc = (va <= 0) & (e43 >= 0) & (e56 >= 0)
    v, w = torch.where(bc, 1 - t, v), torch.where(bc, t, w)
    ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)  # edge AC
    v, w = torch.where(ac, zero, v), torch.where(ac, ratio(d2, d2 - d6), w)
    c = (d6 >= 0) & (d5 <= d6)  # vertex C
    v, w = torch.where(c, zero, v), torch.where(c, one, w)
    ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)  # edge AB
    v, w = torch.where(ab, ratio(d1, d1 - d3), v), torch.where(ab, zero, w)
    b = (d3 >= 0) & (d4 <= d3)  # vertex B
    v, w = torch.where(b, one, v), torch.where(b, zero, w)
    a = (d1 <= 0) & (d2 <= 0)  # vertex A
    return torch.where(a, zero, v), torch.where(a, zero, w)


def closest_barycentric(points: torch.Tensor, tris: torch.Tensor) -> torch.Tensor:
    """Barycentric weights (N, 3) of the closest point on triangle tris[i] (N, 3, 3) to points[i] (N, 3)."""
    a, b, c = tris.unbind(1)
    ab, ac, ap = b - a, c - a, points - a
    v, w = _ericson_vw(
        (ab * ap).sum(-1), (ac * ap).sum(-1), (ab * ab).sum(-1), (ab * ac).sum(-1), (ac * ac).sum(-1)
    )
    return torch.stack([1 - v - w, v, w], dim=-1)


@dataclass
class TriangleBlock:
    """Per-triangle constants of the dense kernel, for M triangles in a frame centred on ``center``."""

    center: torch.Tensor  # (3,)
    a: torch.Tensor  # (M, 3) first vertices, centred
    ab: torch.Tensor  # (M, 3)
    ac: torch.Tensor  # (M, 3)
    aa: torch.Tensor  # (M,) |a|^2
    ab_a: torch.Tensor  # (M,) ab.a
    ac_a: torch.Tensor  # (M,) ac.a
    ab2: torch.Tensor  # (M,) |ab|^2
    abac: torch.Tensor  # (M,) ab.ac
    ac2: torch.Tensor  # (M,) |ac|^2

    @staticmethod
    def of(tris: torch.Tensor, center: torch.Tensor) -> "TriangleBlock":
        """From triangles (M, 3, 3) (float32 recommended) and a centre (3,) near them (less cancellation)."""
        a, b, c = (tris - center).unbind(1)
        ab, ac = b - a, c - a
        return TriangleBlock(
            center, a, ab, ac, (a * a).sum(-1), (ab * a).sum(-1), (ac * a).sum(-1),
            (ab * ab).sum(-1), (ab * ac).sum(-1), (ac * ac).sum(-1),
        )

    def tensors(self) -> tuple[torch.Tensor, ...]:
        return (self.center, self.a, self.ab, self.ac, self.aa, self.ab_a, self.ac_a, self.ab2, self.abac, self.ac2)

    def squared_distances(self, points: torch.Tensor) -> torch.Tensor:
        """(N, M) squared distances of points (N, 3) to every triangle."""
        return _squared_distances(points, *self.tensors())


def _squared_distances(
    points: torch.Tensor, center: torch.Tensor, a: torch.Tensor, ab: torch.Tensor, ac: torch.Tensor, aa: torch.Tensor,
    ab_a: torch.Tensor, ac_a: torch.Tensor, ab2: torch.Tensor, abac: torch.Tensor, ac2: torch.Tensor,
) -> torch.Tensor:
    """(N, M) squared distances of points (N, 3) to a :class:`TriangleBlock`; d1, d2 and |p - a|^2 by matmul."""
    p = points - center
    d1 = p @ ab.T - ab_a  # (N, M) ab.(p - a)
    d2 = p @ ac.T - ac_a  # (N, M) ac.(p - a)
    v, w = _ericson_vw(d1, d2, ab2, abac, ac2)
    pa = (p * p).sum(-1, keepdim=True) - 2 * (p @ a.T) + aa  # (N, M) |p - a|^2
    # |p - (a + v ab + w ac)|^2 expanded in the dot products
    sq = pa - 2 * (v * d1 + w * d2) + v * v * ab2 + 2 * v * w * abac + w * w * ac2
    return sq.clamp(min=0)


def _nearest_in_block(points: torch.Tensor, *block: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Smallest squared distance (N,) and its triangle (N,) of points (N, 3) in a block (its ``tensors()``)."""
    return _squared_distances(points, *block).min(dim=1)


_compiled_nearest = None


def compiled_nearest_in_block():
    """:func:`_nearest_in_block` through ``torch.compile`` (Inductor fuses the ~60 elementwise passes)."""
    global _compiled_nearest
    if _compiled_nearest is None:
        _compiled_nearest = torch.compile(_nearest_in_block, dynamic=True)
    return _compiled_nearest


def brute_force_nearest(points: torch.Tensor, tris: torch.Tensor) -> torch.Tensor:
    """(a) Nearest triangle (N,) int64 of each point (N, 3): all (N, M) pairs in one batched computation."""
    block = TriangleBlock.of(tris, 0.5 * (tris.amin((0, 1)) + tris.amax((0, 1))))
    return block.squared_distances(points).argmin(dim=1)


@dataclass
class SearchStats:
    """What a BVH search did: query-leaf pairs kept by the bounds and query-triangle pairs evaluated."""

    leaf_pairs: int = 0
    triangle_pairs: int = 0


class MedianSplitBVH:
    """(b) The paper's tensorized BVH: median splits along the longest box axis, leaves of <= leaf_size triangles."""

    def __init__(self, tris: np.ndarray, leaf_size: int = 1000, max_pairs: int = 1 << 18, compiled: bool = False) -> None:
        """Build over triangles (M, 3, 3); ``max_pairs`` bounds one dense block (queries x leaf triangles).

        ``compiled``: the leaf kernel through ``torch.compile`` (a variant; the paper's is eager torch).
        """
        self.leaf_size = leaf_size
        self.max_pairs = max_pairs
        self.kernel = compiled_nearest_in_block() if compiled else _nearest_in_block
        lo, hi = tris.min(axis=1), tris.max(axis=1)  # (M, 3) triangle boxes
        centers = 0.5 * (lo + hi)
        order = np.arange(len(tris))
        ranges: list[tuple[int, int]] = []
        stack = [(0, len(tris))]
        while stack:  # the nodes are contiguous ranges of ``order``
            start, stop = stack.pop()
            if stop - start <= leaf_size:
                ranges.append((start, stop))
                continue
            ids = order[start:stop]
            axis = int(np.argmax(hi[ids].max(axis=0) - lo[ids].min(axis=0)))  # longest axis of the node box
            order[start:stop] = ids[np.argsort(centers[ids, axis], kind="stable")]
            mid = (start + stop) // 2  # median split
            stack += [(mid, stop), (start, mid)]
        ranges.sort()
        self.order = torch.as_tensor(order)  # (M,) leaf-sorted position -> triangle index
        self.ranges = ranges  # (start, stop) of each of the L leaves in ``order``
        self.box_lo = torch.as_tensor(np.stack([lo[order[s:e]].min(axis=0) for s, e in ranges]), dtype=torch.float32)
        self.box_hi = torch.as_tensor(np.stack([hi[order[s:e]].max(axis=0) for s, e in ranges]), dtype=torch.float32)
        sorted_tris = torch.as_tensor(tris[order], dtype=torch.float32)
        self.blocks = [
            TriangleBlock.of(sorted_tris[s:e], 0.5 * (self.box_lo[k] + self.box_hi[k])) for k, (s, e) in enumerate(ranges)
        ]

    def nearest(self, points: torch.Tensor, cap: float | None = None) -> tuple[torch.Tensor, SearchStats]:
        """Nearest triangle (N,) int64 of each point (N, 3) float32, or -1 where none is within ``cap``."""
        n = len(points)
        p = points[:, None, :]  # (N, 1, 3)
        lo, hi = self.box_lo[None], self.box_hi[None]  # (1, L, 3)
        lower = (torch.clamp(lo - p, min=0) + torch.clamp(p - hi, min=0)).norm(dim=-1)  # (N, L) to the box
        upper = torch.maximum((p - lo).abs(), (p - hi).abs()).norm(dim=-1)  # (N, L) to the farthest corner
        bound = upper.amin(dim=1)  # (N,) every triangle of a leaf lies within its farthest corner
        if cap is not None:
            bound = bound.clamp(max=cap)  # beyond l the masked value is l^2 whatever the triangle
        keep = lower <= bound[:, None]  # (N, L) leaves that may hold the nearest triangle
        best_sq = torch.full((n,), float("inf"))
        best = torch.full((n,), -1, dtype=torch.int64)
        stats = SearchStats(leaf_pairs=int(keep.sum()))
        for k, (start, stop) in enumerate(self.ranges):
            queries = torch.nonzero(keep[:, k]).squeeze(1)  # (q,)
            chunk = max(1, self.max_pairs // (stop - start))
            for i in range(0, len(queries), chunk):
                ids = queries[i : i + chunk]
                if len(ids) == 1:
                    ids = ids.repeat(2)  # no size-1 specialisation (a recompilation) of the compiled kernel
                sq, arg = self.kernel(points[ids], *self.blocks[k].tensors())  # (c,)
                better = sq < best_sq[ids]
                best_sq[ids] = torch.where(better, sq, best_sq[ids])
                best[ids] = torch.where(better, arg + start, best[ids])
                stats.triangle_pairs += len(ids) * (stop - start)
        if cap is not None:
            best[best_sq > cap * cap] = -1
        found = best >= 0
        best[found] = self.order[best[found]]
        return best, stats


class BaselineDistances:
    """The two-sided squared distances of ``RigidDistances.proximity_terms``, with a torch search.

    ``method``: "brute" (a), "bvh" (b) or "bvh_compiled" (b with its leaf kernel compiled). The region triangles are in the base frame and the
    accessory triangles in the accessory's local frame (the region queries are moved there by
    the inverse pose), as in the library.
    """

    def __init__(
        self,
        method: str,
        region_points: np.ndarray,
        region_tris: np.ndarray,
        acc_local: np.ndarray,
        acc_tris: np.ndarray,
        threshold: float,
        leaf_size: int = 1000,
    ) -> None:
        self.method = method
        self.threshold = threshold
        self.region_points_t = torch.as_tensor(region_points)  # (Nr, 3) float64, base frame
        self.region_tris_t = torch.as_tensor(region_tris)  # (R, 3, 3) float64, base frame
        self.acc_local_t = torch.as_tensor(acc_local)  # (Na, 3) float64, local frame
        self.acc_tris_t = torch.as_tensor(acc_tris)  # (Fa, 3, 3) float64, local frame
        self.stats: dict[str, SearchStats] = {}
        if method in ("bvh", "bvh_compiled"):
            compiled = method == "bvh_compiled"
            self.region_bvh = MedianSplitBVH(region_tris, leaf_size, compiled=compiled)
            self.acc_bvh = MedianSplitBVH(acc_tris, leaf_size, compiled=compiled)
        elif method != "brute":
            raise ValueError(f"unknown method {method!r}")

    def _search(self, side: str, points: torch.Tensor, tris: torch.Tensor, cap: float | None) -> torch.Tensor:
        """Nearest triangle (N,) or -1 of float32 points (N, 3) on the region or accessory triangles."""
        if self.method == "brute":
            return brute_force_nearest(points, tris.float())
        bvh = self.region_bvh if side == "region" else self.acc_bvh
        found, self.stats[side] = bvh.nearest(points, cap)
        return found

    def _fill(self, n: int, found: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
        """Length-n squared distances: ``values`` where a triangle was found, l^2 elsewhere."""
        return torch.full((n,), self.threshold**2, dtype=values.dtype).index_put((torch.nonzero(found).squeeze(1),), values)

    def proximity_terms(self, params: PoseParameters) -> tuple[torch.Tensor, torch.Tensor]:
        """(Na,) squared distances of posed accessory vertices to the region and (Nr,) of region vertices to it."""
        x = params.transform(self.acc_local_t)  # (Na, 3) base frame, differentiable
        with torch.no_grad():
            pose = params.pose()
            face = self._search("region", x.float(), self.region_tris_t, self.threshold)  # (Na,)
            found = face >= 0
            tris = self.region_tris_t[face[found]]  # (k, 3, 3)
            nearest = (closest_barycentric(x[found], tris)[..., None] * tris).sum(1)  # (k, 3)
        acc_sq = self._fill(len(x), found, ((x[found] - nearest) ** 2).sum(-1))
        with torch.no_grad():
            local = torch.as_tensor(pose.inverse_apply(self.region_points_t.numpy()))  # (Nr, 3) local frame
            rface = self._search("accessory", local.float(), self.acc_tris_t, self.threshold / pose.scale)
            rfound = rface >= 0
            tris = self.acc_tris_t[rface[rfound]]
            nearest_local = (closest_barycentric(local[rfound], tris)[..., None] * tris).sum(1)  # (k, 3)
        diff = self.region_points_t[rfound] - params.transform(nearest_local)
        region_sq = self._fill(len(self.region_points_t), rfound, (diff**2).sum(-1))
        return acc_sq, region_sq
