"""Discrete-shell bending energy (Grinspun et al. 2003, "Discrete Shells") for Step 4.

The membrane neo-Hookean energy of :mod:`meshon.deform.neo_hookean` sees only in-plane stretch:
folding a triangle about an edge costs it nothing, so a proximity pull alone crumples a soft
shell (a felt hat's crown folds down onto the head and passes through itself). A thin shell of
thickness t also resists bending with rigidity D = E t^3 / (12 (1 - nu^2)); per unit thickness
(the membrane term carries no t either) its energy is

    E_bend = (E t^2 / (24 (1 - nu^2))) * sum_e (theta_e - theta_e^0)^2 * 3 |e^0|^2 / A_e^0,

with theta_e the dihedral angle at interior edge e (between the normals of its two faces),
|e^0| its rest length and A_e^0 the rest area of its two faces: the discrete integral of the
squared change of curvature, independent of the mesh resolution. Boundary and non-manifold
edges have no hinge. theta - theta^0 is taken on the circle (atan2), so an inconsistently
oriented pair (rest angle near pi) does not jump.
"""

import numpy as np
import torch

from meshon.core.device import CPU, Device


def hinges(faces: np.ndarray) -> np.ndarray:
    """(H, 4) vertex ids (i, j, k, l) of every edge (i, j) shared by exactly two faces (i, j, k) and (., ., l)."""
    f = np.asarray(faces, dtype=np.int64)
    directed = np.concatenate([f[:, [0, 1, 2]], f[:, [1, 2, 0]], f[:, [2, 0, 1]]])  # (3F, 3): edge a-b, opposite c
    lo, hi = np.minimum(directed[:, 0], directed[:, 1]), np.maximum(directed[:, 0], directed[:, 1])
    n = int(f.max()) + 1 if len(f) else 1
    keys = lo * n + hi
    order = np.argsort(keys, kind="stable")
    keys, directed = keys[order], directed[order]
    _, start, count = np.unique(keys, return_index=True, return_counts=True)
    pairs = start[count == 2]
    first, second = directed[pairs], directed[pairs + 1]
    return np.column_stack([first[:, 0], first[:, 1], first[:, 2], second[:, 2]])


def hinge_terms(corners: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(sin theta, cos theta) (...,) of the angle between the two face normals of hinges (..., 4, 3) = (i, j, k, l)."""
    xi, xj, xk, xl = corners.unbind(-2)
    e = xj - xi
    n1 = torch.linalg.cross(e, xk - xi, dim=-1)  # face (i, j, k)
    n2 = torch.linalg.cross(xl - xi, e, dim=-1)  # face (j, i, l), oriented like face 1 when consistent
    scale = (n1.norm(dim=-1) * n2.norm(dim=-1)).clamp_min(1e-30)
    sin = (torch.linalg.cross(n1, n2, dim=-1) * e).sum(-1) / (scale * e.norm(dim=-1).clamp_min(1e-30))
    return sin, (n1 * n2).sum(-1) / scale


def angle_change(sin: torch.Tensor, cos: torch.Tensor, sin0: torch.Tensor, cos0: torch.Tensor) -> torch.Tensor:
    """theta - theta^0 on the circle, from the sines and cosines of both."""
    return torch.atan2(sin * cos0 - cos * sin0, cos * cos0 + sin * sin0)


def _dihedral_terms(x: torch.Tensor, hinge: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(sin theta, cos theta) (H,) of the angle between the two face normals of each hinge."""
    return hinge_terms(x[hinge.reshape(-1)].reshape(-1, 4, 3))


class BendingRest:
    """Rest hinges of a mesh: their vertex ids, rest angles and weights 3 |e|^2 / A."""

    def __init__(self, rest: np.ndarray, faces: np.ndarray, area_floor: float, device: Device = CPU) -> None:
        x = torch.as_tensor(np.asarray(rest, dtype=np.float64), device=device)
        self.hinge = torch.as_tensor(hinges(faces), device=device)  # (H, 4)
        with torch.no_grad():
            self.sin0, self.cos0 = _dihedral_terms(x, self.hinge)
            xi, xj, xk, xl = (x[self.hinge[:, c]] for c in range(4))
            e = xj - xi
            area = 0.5 * (torch.linalg.cross(e, xk - xi).norm(dim=1) + torch.linalg.cross(xl - xi, e).norm(dim=1))
            floor = area_floor * max(float(area.mean()), 1e-300) if len(area) else 1.0
            # a hinge on a zero-area face has no defined angle: weight 0
            self.weight = torch.where(area > floor, 3.0 * (e**2).sum(1) / area.clamp_min(floor), torch.zeros_like(area))


def dihedral_change(x: torch.Tensor, rest: BendingRest) -> torch.Tensor:
    """theta_e - theta_e^0 (H,) in radians, on the circle, of deformed vertices x (V, 3)."""
    return angle_change(*_dihedral_terms(x, rest.hinge), rest.sin0, rest.cos0)


def bending_energy(x: torch.Tensor, rest: BendingRest, young: float, poisson: float, thickness: float) -> torch.Tensor:
    """E t^2 / (24 (1 - nu^2)) * sum_e w_e (theta_e - theta_e^0)^2 of deformed vertices x (V, 3)."""
    if len(rest.hinge) == 0 or thickness == 0:
        return x.sum() * 0.0
    return bending_rigidity(young, poisson, thickness) * (rest.weight * dihedral_change(x, rest) ** 2).sum()


def bending_rigidity(young: float, poisson: float, thickness: float) -> float:
    """E t^2 / (24 (1 - nu^2)): the factor of the bending energy (per unit thickness)."""
    return young * thickness**2 / (24.0 * (1.0 - poisson**2))
