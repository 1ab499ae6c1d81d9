"""The paper's contact potential L_IPC = sum_i b_h(d(x_i, M_b)) on accessory vertices (Sec. 3.3).

Options beyond the paper: barrier points along the accessory's edges (a coarse mesh's edge can
reach the base between its vertices) and the symmetric term over base vertices near the
accessory (a sharp base feature can reach an accessory face between its vertices).
"""

import numpy as np
import torch

from meshon.core.device import on_device, to_numpy
from meshon.core.problem import CompositionProblem
from meshon.geometry.accessory import AccessorySurface
from meshon.losses.barrier import barrier

EPS_SQ = 1e-30  # keeps sqrt differentiable at distance 0


def edge_samples(vertices: np.ndarray, edges: np.ndarray, spacing: float, max_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Points strictly inside the edges (E, 2) about ``spacing`` apart (at most ``max_samples``).

    Returns the edge (S, 2) and the parameter t (S,) of each point: p = (1 - t) x_e0 + t x_e1,
    so the points follow the vertices x (V, 3) wherever they move.
    """
    lengths = np.linalg.norm(vertices[edges[:, 1]] - vertices[edges[:, 0]], axis=1)
    counts = np.floor(lengths / max(spacing, 1e-12)).astype(np.int64)  # interior samples per edge
    total = int(counts.sum())
    if total > max_samples:
        counts = np.floor(counts * (max_samples / total)).astype(np.int64)
    edge_ids = np.repeat(np.arange(len(edges)), counts)
    if len(edge_ids) == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0)
    starts = np.cumsum(counts) - counts
    k = np.arange(len(edge_ids)) - np.repeat(starts, counts) + 1
    t = k / (np.repeat(counts, counts) + 1)
    return edges[edge_ids], t


class VertexFaceBarrier:
    """b_h on the distances of accessory vertices (and optional edge points / near base vertices) to the other mesh."""

    bounds_every_pair = False  # its distances are of vertices (and edge points): edge-edge pairs can be closer

    def __init__(self, problem: CompositionProblem, h: float, edge_points: tuple[np.ndarray, np.ndarray] | None,
                 base_side: bool) -> None:
        self.problem, self.h, self.base_side = problem, h, base_side
        edges, t = edge_points if edge_points is not None else (np.zeros((0, 2), np.int64), np.zeros(0))
        device = problem.device
        self.edges, self.t = torch.as_tensor(edges, device=device), torch.as_tensor(t, device=device)[:, None]  # (S, 2), (S, 1)
        self.faces = torch.as_tensor(problem.accessory_faces, device=device)

    def _to_base(self, points: torch.Tensor) -> torch.Tensor:
        """Distances (N,) of accessory points (N, 3) to the base."""
        nearest = on_device(self.problem.base_bvh.closest_points(to_numpy(points)), points)
        return torch.sqrt(((points - nearest) ** 2).sum(-1) + EPS_SQ)

    def _base_to_accessory(self, x: torch.Tensor, surface: AccessorySurface) -> torch.Tensor:
        """Distances (M,) to the accessory of the base vertices within h of its bounding box."""
        xd = to_numpy(x)
        lo, hi = xd.min(axis=0) - self.h, xd.max(axis=0) + self.h
        base = self.problem.base_vertices
        near = base[np.all((base >= lo) & (base <= hi), axis=1)]
        if len(near) == 0:
            return torch.zeros(0, dtype=x.dtype, device=x.device)
        face, bary = surface.closest(near)
        on_surface = (on_device(bary, x)[:, :, None] * x[self.faces[on_device(face, self.faces)]]).sum(1)
        return torch.sqrt(((on_device(near, x) - on_surface) ** 2).sum(-1) + EPS_SQ)

    def __call__(self, x: torch.Tensor, surface: AccessorySurface) -> torch.Tensor:
        """L_IPC of accessory vertices x (V, 3), differentiable in x."""
        value = barrier(self._to_base(x), self.h).sum()
        if len(self.t):
            points = (1 - self.t) * x[self.edges[:, 0]] + self.t * x[self.edges[:, 1]]
            value = value + barrier(self._to_base(points), self.h).sum()
        if self.base_side:
            value = value + barrier(self._base_to_accessory(x, surface), self.h).sum()
        return value

    def min_distance(self, x: np.ndarray, surface: AccessorySurface) -> float:
        """Smallest accessory-vertex distance to the base."""
        return float(self.problem.base_bvh.distance(x).min())
