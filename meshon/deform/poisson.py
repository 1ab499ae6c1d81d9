"""Per-face Jacobians and the Poisson solve that turns them into vertex positions (NJF, paper Eq. Poisson).

Given target Jacobians J_i (F, 3, 3), the vertices are the area-weighted least-squares fit

    X* = argmin_X  sum_i A_i || J_i - (grad_i X)^T ||_F^2   <=>   (G^T M G) X = G^T M J,

with G = igl.grad (3F x V) and M the face areas repeated per coordinate (zero-area faces get
weight 0: their Jacobians are ignored). G^T M G is the
cotangent Laplacian: singular, with one constant per connected component. We fix the global
translation by **pinning one vertex per component** to the rest position (the vertex nearest to
the component's centroid) and then shifting each component so that its vertex centroid equals
that of the rest mesh: identity Jacobians give back the rest mesh, and the deformation cannot
drift. The reduced system is symmetric positive definite; it is factorized once per topology
(scipy SuperLU) and the same factor serves the backward pass (A^-T = A^-1).
"""

import igl
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import torch

from meshon.core.device import on_device, to_numpy
from meshon.geometry.topology import vertex_components


class PoissonSystem:
    """The factorized Poisson system of one triangle mesh (rest vertices (V, 3), faces (F, 3))."""

    def __init__(self, rest: np.ndarray, faces: np.ndarray, area_floor: float) -> None:
        """``area_floor``: faces below this fraction of the mean area are zero-area (``step4.area_floor``)."""
        rest = np.ascontiguousarray(rest, dtype=np.float64)
        faces = np.ascontiguousarray(faces, dtype=np.int64)
        self.rest, self.faces = rest, faces
        n, f = len(rest), len(faces)
        areas = 0.5 * igl.doublearea(rest, faces)  # (F,)
        proper = areas > area_floor * max(float(areas.mean()), 1e-300)  # zero-area faces carry no gradient
        self.proper = proper
        grad = sp.csr_matrix(igl.grad(rest, faces))  # (3F, V): rows x-block, y-block, z-block
        grad.data[~np.isfinite(grad.data)] = 0.0
        self.grad = sp.diags(np.tile(proper, 3).astype(np.float64)) @ grad  # zero rows for zero-area faces
        self.areas = np.where(proper, areas, 0.0)
        self.mass = sp.diags(np.tile(self.areas, 3))  # (3F, 3F)
        laplacian = (self.grad.T @ self.mass @ self.grad).tocsc()  # (V, V) cotangent Laplacian
        labels = vertex_components(n, faces[proper])  # a vertex on zero-area faces only is its own (pinned) part
        self.labels = labels
        self.pinned = _pins(rest, labels)  # (K,) one vertex per component
        free = np.setdiff1d(np.arange(n), self.pinned)
        self.free = free
        self._lu = spla.splu(laplacian[free][:, free].tocsc())
        self._coupling = laplacian[free][:, self.pinned].tocsr()  # (Vf, K)
        self.rhs_operator = (self.grad.T @ self.mass).tocsr()  # (V, 3F)
        self._members = [np.flatnonzero(labels == k) for k in range(labels.max() + 1)] if n else []
        self.rest_centroids = np.stack([rest[m].mean(axis=0) for m in self._members]) if n else np.zeros((0, 3))
        self.n_vertices, self.n_faces = n, f

    def jacobians(self, vertices: np.ndarray) -> np.ndarray:
        """Per-face Jacobians (F, 3, 3) of a mesh with these vertices: J_i[c, a] = d x_c / d a on face i."""
        g = (self.grad @ vertices).reshape(3, self.n_faces, 3)  # (3 axes a, F, 3 coords c)
        return np.ascontiguousarray(np.transpose(g, (1, 2, 0)))

    def _solve_free(self, b_free: np.ndarray) -> np.ndarray:
        return self._lu.solve(b_free)

    def solve(self, jacobians: np.ndarray) -> np.ndarray:
        """Vertices (V, 3) of the least-squares fit to ``jacobians`` (F, 3, 3), translation fixed as documented."""
        target = np.transpose(jacobians, (2, 0, 1)).reshape(3 * self.n_faces, 3)  # (3F, 3) grad layout
        b = self.rhs_operator @ target  # (V, 3)
        x = np.empty((self.n_vertices, 3))
        x[self.pinned] = self.rest[self.pinned]
        x[self.free] = self._solve_free(b[self.free] - self._coupling @ x[self.pinned])
        for k, members in enumerate(self._members):
            x[members] += self.rest_centroids[k] - x[members].mean(axis=0)
        return x

    def solve_adjoint(self, grad_vertices: np.ndarray) -> np.ndarray:
        """d loss / d J (F, 3, 3) given d loss / d X (V, 3): the transpose of :meth:`solve`'s linear part."""
        g = grad_vertices.copy()
        for members in self._members:  # transpose of the centroid shift (x -> x - mean(x) + c)
            g[members] -= g[members].mean(axis=0)
        y = np.zeros((self.n_vertices, 3))
        y[self.free] = self._solve_free(g[self.free])  # transpose of the free-vertex solve (symmetric)
        grad_target = self.rhs_operator.T @ y  # (3F, 3)
        return np.ascontiguousarray(np.transpose(grad_target.reshape(3, self.n_faces, 3), (1, 2, 0)))


def _pins(rest: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """One vertex per component: the one nearest to the component's vertex centroid."""
    pins = []
    for k in range(labels.max() + 1 if len(labels) else 0):
        members = np.flatnonzero(labels == k)
        center = rest[members].mean(axis=0)
        pins.append(members[np.argmin(np.linalg.norm(rest[members] - center, axis=1))])
    return np.asarray(pins, dtype=np.int64)


class PoissonSolve(torch.autograd.Function):
    """X = solve(J) as a torch op; the backward reuses the same factorization."""

    @staticmethod
    def forward(ctx, jacobians: torch.Tensor, system: PoissonSystem, known: np.ndarray | None) -> torch.Tensor:  # noqa: D102
        ctx.system = system
        x = known if known is not None else system.solve(to_numpy(jacobians).astype(np.float64))  # scipy: on the CPU
        return on_device(np.array(x, dtype=np.float64), jacobians)

    @staticmethod
    def backward(ctx, grad_output: torch.Tensor):  # noqa: D102
        g = ctx.system.solve_adjoint(to_numpy(grad_output).astype(np.float64))
        return on_device(g, grad_output), None, None


def poisson_solve(jacobians: torch.Tensor, system: PoissonSystem, known: np.ndarray | None = None) -> torch.Tensor:
    """Differentiable vertices (V, 3) from per-face Jacobians (F, 3, 3).

    ``known``: the solution when the caller already has it (e.g. from a line search along which
    the solve is affine), which spares the forward solve; the backward is unchanged.
    """
    return PoissonSolve.apply(jacobians, system, known)
