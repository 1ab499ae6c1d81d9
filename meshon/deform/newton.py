"""Step 4's projected Newton direction (the solver of IPC, Li et al. 2020, Sec. 4).

L-BFGS in J is badly conditioned where a stiff shell meets a weak pull: the leather band took its
1500 iterations of tiny steps and had not converged. IPC minimizes such barrier-augmented elastic
energies by projected Newton: each element's and each contact's Hessian is projected onto the
positive semi-definite cone, their sum is factorized, and the step is line-searched under CCD.

Every term of Step 4's loss depends on the Jacobians J only through the vertices X = P(J), which is
affine, so a Newton step in J's gradient-compatible subspace (dJ = grad dX) is a Newton step in X
under the Poisson solve's gauge (each component's vertex centroid stays where it was). We solve

    [H  C^T] [dX]   [-g]
    [C   0 ] [ m] = [ 0 ]

with g the loss's gradient in X (V, 3), C the rows of each component's centroid and H, vertex-major
(3V, 3V), the sum of

- the neo-Hookean membrane: every triangle's exact Hessian of A psi(F) in F (6 x 6, closed form), its
  negative eigenvalues clamped to 0, mapped to its corners (9 x 9) by the constant dF / dx;
- the bending energy: Gauss-Newton, 2 k w grad(dtheta) grad(dtheta)^T per hinge (exact at rest);
- L_p: Gauss-Newton of its squared distances below l -- accessory side 2 w u u^T with u the unit
  direction from the nearest region point (exact on a face's interior), region side
  2 w (b b^T) (x) I_3 with the tracked pair's barycentric weights b (exact for the pairs held);
- the IPC barriers (base, self): ipctk's Hessians, PSD-projected (clamp);

plus ``damping`` times the mean diagonal of the elastic part (Levenberg-Marquardt), which keeps
the system definite along motions nothing resists (a rigid turn of a part the pull does not reach).
"""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import torch

from meshon.core.device import to_numpy
from meshon.deform.bending import BendingRest, angle_change, bending_rigidity, hinge_terms
from meshon.deform.neo_hookean import RestShape

PSD_CHECK_SHIFT = 1e-10  # a block passes as PSD if it is definite once this fraction of its diagonal is added


def stencil_dofs(stencils: np.ndarray) -> np.ndarray:
    """Vertex-major degrees of freedom (E, 3k) of element stencils (E, k): 3 i + coordinate."""
    return (3 * stencils[:, :, None] + np.arange(3)).reshape(len(stencils), 3 * stencils.shape[1])  # also for E = 0


def assemble(blocks: np.ndarray, stencils: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """The global matrix (3V, 3V) of per-element blocks (E, 3k, 3k) on vertex stencils (E, k)."""
    dofs = stencil_dofs(stencils)  # (E, 3k)
    rows = np.broadcast_to(dofs[:, :, None], blocks.shape).ravel()
    cols = np.broadcast_to(dofs[:, None, :], blocks.shape).ravel()
    n = 3 * n_vertices
    return sp.coo_matrix((blocks.ravel(), (rows, cols)), shape=(n, n)).tocsr()


def gauss_newton(rows: np.ndarray, stencils: np.ndarray, weights: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """A^T diag(weights) A (3V, 3V) for residual Jacobian rows (R, 3k) on vertex stencils (R, k)."""
    dofs = stencil_dofs(stencils)
    n = 3 * n_vertices
    a = sp.csr_matrix((rows.ravel(), (np.repeat(np.arange(len(rows)), rows.shape[1]), dofs.ravel())),
                      shape=(len(rows), n))
    return (a.T @ sp.diags(weights) @ a).tocsr()


def project_psd(blocks: torch.Tensor) -> torch.Tensor:
    """Symmetric blocks (E, n, n) with their negative eigenvalues clamped to 0.

    Only blocks that a Cholesky factorization (shifted by PSD_CHECK_SHIFT of their largest diagonal)
    refuses are decomposed: near rest almost every element is already definite."""
    blocks = 0.5 * (blocks + blocks.transpose(1, 2))
    shift = PSD_CHECK_SHIFT * blocks.diagonal(dim1=1, dim2=2).abs().amax(dim=1).clamp_min(1e-300)  # (E,)
    eye = torch.eye(blocks.shape[1], dtype=blocks.dtype, device=blocks.device)
    indefinite = torch.linalg.cholesky_ex(blocks + shift[:, None, None] * eye).info != 0  # (E,)
    if bool(indefinite.any()):
        values, vectors = torch.linalg.eigh(blocks[indefinite])
        blocks = blocks.clone()
        blocks[indefinite] = (vectors * values.clamp_min(0.0)[:, None, :]) @ vectors.transpose(1, 2)
    return blocks


def density_hessians(f: torch.Tensor, mu: float, lam: float) -> torch.Tensor:
    """d^2 psi / dF^2 (E, 6, 6) at deformation gradients F (E, 3, 2), entries in (c, a) order.

    With C = F^T F, G = F C^-1 and ln J = ln(det C) / 2, the first Piola stress is
    P = mu F + (lam ln J - mu) G, and its derivative along dF is
    dP = mu dF + lam <G, dF> G + (lam ln J - mu) (dF C^-1 - G (dF^T F + F^T dF) C^-1),
    applied here to the six unit dF = e_c e_a^T at once."""
    c = f.transpose(1, 2) @ f  # (E, 2, 2)
    c_inv = torch.linalg.inv(c)
    g = f @ c_inv  # (E, 3, 2)
    log_j = 0.5 * torch.logdet(c)  # (E,)
    basis = torch.eye(6, dtype=f.dtype, device=f.device).reshape(6, 3, 2)  # (6, 3, 2): e_c e_a^T
    d_c = basis.transpose(1, 2)[None] @ f[:, None] + f.transpose(1, 2)[:, None] @ basis[None]  # (E, 6, 2, 2)
    coefficient = (lam * log_j - mu)[:, None, None, None]
    columns = (mu * basis[None] + lam * g.reshape(-1, 6)[:, :, None, None] * g[:, None]
               + coefficient * (basis[None] @ c_inv[:, None] - g[:, None] @ d_c @ c_inv[:, None]))  # (E, 6, 3, 2)
    return columns.reshape(len(f), 6, 6)


def neo_hookean_hessian(x: torch.Tensor, rest: RestShape, mu: float, lam: float) -> sp.csr_matrix:
    """PSD-projected Hessian (3V, 3V) of sum_i A_i psi(F_i) at vertices x (V, 3).

    F = D_s D_m^-1 is linear in the corners: dF[c, a] / dx_k[c] = D[k, a] with D = [-1 -1; 1 0; 0 1] D_m^-1."""
    with torch.no_grad():
        f = rest.deformation_gradients(x)  # (F, 3, 2)
    h_f = project_psd(density_hessians(f, mu, lam)).reshape(len(f), 3, 2, 3, 2)  # PSD in F: PSD in the corners
    corner_rows = torch.tensor([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]], dtype=x.dtype, device=x.device)
    d = corner_rows @ rest.dm_inv  # (F, 3 corners, 2)
    blocks = torch.einsum("eka,ecadb,elb->ekcld", d, h_f, d).reshape(len(f), 9, 9) * rest.areas[:, None, None]
    return assemble(to_numpy(blocks), to_numpy(rest.faces), len(x))


def bending_hessian(x: torch.Tensor, rest: BendingRest, young: float, poisson: float, thickness: float) -> sp.csr_matrix:
    """Gauss-Newton Hessian (3V, 3V) of the bending energy k sum_e w_e dtheta_e^2 at vertices x (V, 3)."""
    n = 3 * len(x)
    if len(rest.hinge) == 0 or thickness == 0:
        return sp.csr_matrix((n, n))
    hinge = rest.hinge
    corners = x[hinge].detach().clone().requires_grad_(True)  # (H, 4, 3)
    change = angle_change(*hinge_terms(corners), rest.sin0, rest.cos0)  # (H,)
    (rows,) = torch.autograd.grad(change.sum(), corners)  # (H, 4, 3): each hinge's own gradient
    weights = 2.0 * bending_rigidity(young, poisson, thickness) * to_numpy(rest.weight)
    return gauss_newton(to_numpy(rows).reshape(len(hinge), 12), to_numpy(hinge), weights, len(x))


def point_to_region_hessian(x: np.ndarray, nearest: np.ndarray, ids: np.ndarray, weights: np.ndarray,
                            threshold: float) -> sp.csr_matrix:
    """Gauss-Newton Hessian (3V, 3V) of sum_i w_i min(|x_i - c_i|^2, l^2), c_i the nearest region points (N, 3) of x[ids]."""
    diff = x[ids] - nearest  # (N, 3)
    dist = np.linalg.norm(diff, axis=1)
    active = (dist**2 < threshold**2) & (dist > 0)
    u = diff[active] / dist[active, None]  # (A, 3) unit directions
    blocks = 2.0 * weights[ids[active], None, None] * u[:, :, None] * u[:, None, :]  # (A, 3, 3)
    return assemble(blocks, ids[active, None], len(x))


def region_to_accessory_hessian(residual_sq: np.ndarray, faces: np.ndarray, bary: np.ndarray, weights: np.ndarray,
                                threshold: float, n_vertices: int) -> sp.csr_matrix:
    """Hessian (3V, 3V) of sum_j w_j min(|p_j - sum_k b_jk x_{f_jk}|^2, l^2) for held pairs: 2 w (b b^T) (x) I_3.

    ``residual_sq`` (N,) the current squared distances, ``faces`` (N, 3) the vertex ids of each
    pair's accessory face, ``bary`` (N, 3) its barycentric weights."""
    active = residual_sq < threshold**2
    b, f = bary[active], faces[active]  # (A, 3)
    eye = np.eye(3)
    rows = (b[:, None, :, None] * eye[None, :, None, :]).reshape(-1, 9)  # (3A, 9): residual coordinate d, corner k, d
    return gauss_newton(rows, np.repeat(f, 3, axis=0), np.repeat(2.0 * weights[active], 3), n_vertices)


def centroid_rows(labels: np.ndarray) -> sp.csr_matrix:
    """C (3K, 3V): row 3k + d averages coordinate d over component k's vertices (labels (V,))."""
    counts = np.bincount(labels)
    v = np.arange(len(labels))
    rows = (3 * labels[:, None] + np.arange(3)).ravel()
    cols = (3 * v[:, None] + np.arange(3)).ravel()
    values = np.repeat(1.0 / counts[labels], 3)
    return sp.csr_matrix((values, (rows, cols)), shape=(3 * len(counts), 3 * len(labels)))


def newton_direction(hessian_matrix: sp.spmatrix, gradient: np.ndarray, labels: np.ndarray, damping: float,
                     scale: float) -> np.ndarray:
    """dX (V, 3): the Newton step of H dX = -g with every component's centroid kept (C dX = 0).

    ``damping`` times ``scale`` is added to H's diagonal. The constrained system is solved by its
    Schur complement: H (symmetric positive definite) is factorized once, in SuperLU's symmetric
    mode (minimum-degree ordering of H + H^T, diagonal pivots), then dX = y - Z m with H y = -g,
    H Z = C^T and (C Z) m = C y."""
    n = hessian_matrix.shape[0]
    h = (hessian_matrix + damping * scale * sp.identity(n, format="csr")).tocsc()
    factor = spla.splu(h, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    c = centroid_rows(labels)  # (3K, 3V)
    y = factor.solve(-gradient.reshape(-1))  # (3V,)
    z = factor.solve(np.ascontiguousarray(c.T.toarray()))  # (3V, 3K)
    multipliers = np.linalg.solve(c @ z, c @ y)  # (3K,)
    return (y - z @ multipliers).reshape(-1, 3)
