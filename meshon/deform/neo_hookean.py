"""Neo-Hookean membrane energy of a deformed triangle mesh against its rest shape (paper Step 4).

Each triangle's deformation gradient F = D_s D_m^-1 (3 x 2) maps its rest edges, written in a 2D
frame of the rest triangle, to its deformed edges. With C = F^T F, I_1 = tr C and J = sqrt(det C),
the compressible neo-Hookean density is

    psi = mu/2 (I_1 - 2) - mu ln J + lambda/2 (ln J)^2,

zero at rest and growing under stretch and compression. mu, lambda are the Lame parameters of
Young's modulus E and Poisson's ratio nu (3D formulas, as the paper). The energy is the
area-weighted sum, so it does not depend on the mesh resolution. E and the energy are in the
project's stiffness unit (see ``conf/step4/default.yaml``).
"""

import numpy as np
import torch

from meshon.core.device import CPU, Device, on_device


def lame_parameters(young: float, poisson: float) -> tuple[float, float]:
    """(mu, lambda) from Young's modulus E > 0 and Poisson's ratio -1 < nu < 0.5."""
    if not young > 0:
        raise ValueError(f"Young's modulus E must be positive, got {young}")
    if not -1.0 < poisson < 0.5:
        raise ValueError(f"Poisson's ratio nu must lie in (-1, 0.5), got {poisson}")
    mu = young / (2.0 * (1.0 + poisson))
    lam = young * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson))
    return mu, lam


class RestShape:
    """Per-face inverse rest edge matrices D_m^-1 (F, 2, 2) and rest areas (F,)."""

    def __init__(self, rest: np.ndarray, faces: np.ndarray, area_floor: float, device: Device = CPU) -> None:
        v0, v1, v2 = (rest[faces[:, k]] for k in range(3))
        e1, e2 = v1 - v0, v2 - v0  # (F, 3)
        len1 = np.maximum(np.linalg.norm(e1, axis=1), 1e-300)
        u = e1 / len1[:, None]  # first axis of the 2D frame
        n = np.cross(e1, e2)
        w = np.cross(n, e1)
        w = w / np.maximum(np.linalg.norm(w, axis=1), 1e-300)[:, None]  # second axis
        dm = np.stack([np.stack([len1, np.zeros_like(len1)], 1), np.stack([(e2 * u).sum(1), (e2 * w).sum(1)], 1)], 2)
        areas = 0.5 * np.abs(np.linalg.det(dm))  # (F,)
        floor = area_floor * max(float(areas.mean()), 1e-300)
        degenerate = areas < floor
        dm[degenerate] = np.eye(2) * np.sqrt(2 * floor)  # zero-area faces: a tiny regular rest triangle
        self.faces = torch.as_tensor(faces, device=device)
        self.dm_inv = torch.as_tensor(np.linalg.inv(dm), device=device)  # (F, 2, 2)
        self.areas = torch.as_tensor(np.maximum(areas, floor), device=device)  # (F,)
        self.degenerate = int(degenerate.sum())

    def deformation_gradients(self, x: torch.Tensor) -> torch.Tensor:
        """F (F, 3, 2) of deformed vertices x (V, 3)."""
        v0, v1, v2 = (x[self.faces[:, k]] for k in range(3))
        ds = torch.stack([v1 - v0, v2 - v0], dim=2)  # (F, 3, 2)
        return ds @ self.dm_inv


def density(f: torch.Tensor, mu: float, lam: float) -> torch.Tensor:
    """psi(F) (...,) of deformation gradients F (..., 3, 2)."""
    c = f.transpose(-1, -2) @ f  # (..., 2, 2)
    i1 = c[..., 0, 0] + c[..., 1, 1]
    det = (c[..., 0, 0] * c[..., 1, 1] - c[..., 0, 1] * c[..., 1, 0]).clamp_min(1e-30)
    log_j = 0.5 * torch.log(det)
    return 0.5 * mu * (i1 - 2.0) - mu * log_j + 0.5 * lam * log_j**2


def neo_hookean(x: torch.Tensor, rest: RestShape, mu: float, lam: float) -> torch.Tensor:
    """Sum_i A_i psi(F_i): the neo-Hookean energy of deformed vertices x (V, 3)."""
    return (rest.areas * density(rest.deformation_gradients(x), mu, lam)).sum()


def strain_statistics(x: np.ndarray, rest: RestShape) -> dict[str, float]:
    """max and mean |sigma - 1| of the singular values of F, and the relative change of total area."""
    with torch.no_grad():
        f = rest.deformation_gradients(on_device(x, rest.areas))
        sigma = torch.linalg.svdvals(f)  # (F, 2)
        strain = (sigma - 1.0).abs()
        area_ratio = sigma.prod(dim=1)
        total = float((rest.areas * area_ratio).sum() / rest.areas.sum())
    return {"strain_max": float(strain.max()), "strain_mean": float(strain.mean()), "area_change": total - 1.0}
