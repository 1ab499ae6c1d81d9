"""Continuous collision detection of accessory updates against the base, through ipctk.

An optimizer update moves every accessory vertex along the straight line from its current to
its new position (the IPC convention). The update is accepted only if no accessory primitive
comes closer than ``min_distance`` to a base primitive anywhere along that motion (vertex-face
both ways and edge-edge; Tight-Inclusion CCD, conservative). This catches a step that jumps
through a thin surface and lands intersection-free on its other side, which a test of the end
pose alone cannot see.
"""

from dataclasses import dataclass

import ipctk
import numpy as np

from meshon.contact.threads import order_free
from meshon.core.problem import CompositionProblem
from meshon.geometry.accessory import AccessorySurface
from meshon.geometry.collision_mesh import LocalCollisionMesh

TIGHT_INCLUSION_MAX_ITERATIONS = 10_000_000  # ipctk's default; the tolerance is what bounds the work
ADDITIVE_MAX_ITERATIONS = 10_000_000  # ipctk's default


def motion_is_free(start: np.ndarray, end: np.ndarray, separation: float, required: float, movers: int) -> bool:
    """Whether the straight-line motion start -> end (V, 3) is free without CCD: no vertex moves farther
    than (separation - required) / movers. A point of a primitive moves at most as far as its farthest
    vertex, so a pair's distance changes by at most ``movers`` (1: against the static base, 2: two
    moving primitives) times that; ``separation`` must be a lower bound on every pair's distance."""
    step = float(np.sqrt((np.square(end - start)).sum(axis=1).max())) if len(start) else 0.0
    return movers * step < separation - required


def narrow_phase(tolerance: float, method: str = "tight_inclusion") -> "ipctk.NarrowPhaseCCD":
    """ipctk's narrow phase ``method``; both return conservative step bounds (never past a contact).

    ``tight_inclusion``: Tight-Inclusion CCD with this time tolerance, at most about ``tolerance`` of
    the step short of a contact. ipctk's default, 1e-6, can take seconds on faces that approach each
    other parallel, the common case here. ``additive``: Additive CCD (Li et al. 2023, ipctk's
    ``AdditiveCCD`` with its defaults: it stops at 0.9 of the time of impact); ``tolerance`` unused.
    On a soft shell's own pairs (tens of thousands of near-parallel neighbours) it is about 5x faster."""
    if method == "additive":
        return ipctk.AdditiveCCD(ADDITIVE_MAX_ITERATIONS)
    if method != "tight_inclusion":
        raise ValueError(f"CCD narrow phase must be 'tight_inclusion' or 'additive', got {method!r}")
    return ipctk.TightInclusionCCD(tolerance, TIGHT_INCLUSION_MAX_ITERATIONS)


class ContinuousCollision:
    """Step bound and step test for straight-line accessory motions (base static)."""

    def __init__(self, problem: CompositionProblem, reach: float, min_distance: float, tolerance: float,
                 local: LocalCollisionMesh | None = None) -> None:
        """``local``: a collision mesh of ``reach`` to share (a barrier's: one that its evaluations keep near the
        accessory covers most steps, and none is built twice); default: one of its own."""
        # a start closer than min_distance is expected (we then retry with half its separation);
        # ipctk would log a warning for every such try
        ipctk.set_logger_level(ipctk.LoggerLevel.error)
        if local is not None and (local.problem is not problem or local.reach != reach):
            raise ValueError(f"a shared collision mesh must be of the same problem and reach ({reach}), "
                             f"got reach {local.reach}")
        self.local = LocalCollisionMesh(problem, reach) if local is None else local
        self.min_distance = min_distance  # region units
        self.narrow_phase = narrow_phase(tolerance)
        self._separation: tuple[int, np.ndarray, float] | None = None  # (build, x, its separation)

    def _cover(self, start: np.ndarray, end: np.ndarray, faces: np.ndarray, surface: AccessorySurface) -> None:
        """Make sure the collision mesh holds every base face the motion start -> end can touch."""
        local = self.local
        if max(local.displacement(start), local.displacement(end)) <= local.built_reach:
            return
        step = float(np.linalg.norm(end - start, axis=1).max())
        local.build(start, faces, surface, reach=max(local.reach, 2.0 * step))

    def separation(self, world: np.ndarray) -> float:
        """Smallest accessory-base primitive distance at ``world``, if below ``min_distance`` (else min_distance)."""
        local = self.local
        cached = self._separation
        if cached is not None and cached[0] == local.builds and np.array_equal(cached[1], world):
            return cached[2]  # on this very mesh (a shared one is also rebuilt by its barrier)
        if local.mesh is None:
            return self.min_distance
        vertices = local.vertices(world)
        mesh = local.mesh

        def smallest() -> float:  # a minimum: the same in any thread order
            candidates = ipctk.Candidates()  # the (tight) broad phase of this pose, not the build's inflated one
            candidates.build(mesh, vertices, self.min_distance)
            collisions = ipctk.NormalCollisions()
            collisions.build(candidates, mesh, vertices, self.min_distance)
            if len(collisions) == 0:
                return self.min_distance
            return min(self.min_distance, float(np.sqrt(collisions.compute_minimum_distance(mesh, vertices))))

        value = order_free(smallest)
        self._separation = (local.builds, world.copy(), value)
        return value

    def _required_distance(self, start: np.ndarray) -> float:
        """``min_distance``, or half the start's separation when the start is already closer than that."""
        return min(self.min_distance, 0.5 * self.separation(start))

    def stepsize(self, start: np.ndarray, end: np.ndarray, faces: np.ndarray, surface: AccessorySurface,
                 start_separation: float | None = None) -> float:
        """Largest t in [0, 1] such that start + t (end - start) (Va, 3) stays collision-free.

        ``start_separation``: the start's smallest primitive distance when the caller knows it
        (e.g. from the barrier's contact set), which spares computing it.
        """
        self._cover(start, end, faces, surface)
        local = self.local
        if local.mesh is None:
            return 1.0
        v0, v1 = local.vertices(start), local.vertices(end)
        # on the sums' threads: a step bound cut short would be computed twice, and the local mesh's candidates are few
        if start_separation is None:
            t = float(ipctk.compute_collision_free_stepsize(local.mesh, v0, v1, min_distance=self.min_distance,
                                                         narrow_phase_ccd=self.narrow_phase))
            if t > 0.0:
                return t
            required = self._required_distance(start)  # a start closer than min_distance may still move away
        else:
            required = min(self.min_distance, 0.5 * start_separation)
        return float(ipctk.compute_collision_free_stepsize(local.mesh, v0, v1, min_distance=required,
                                                          narrow_phase_ccd=self.narrow_phase))

    def step_is_free(self, start: np.ndarray, end: np.ndarray, faces: np.ndarray, surface: AccessorySurface) -> bool:
        """Whether the straight-line motion start -> end (Va, 3) keeps the accessory off the base.

        ``surface`` is the accessory at ``start`` (it covers the collision mesh when rebuilt).
        """
        self._cover(start, end, faces, surface)
        local = self.local
        if local.mesh is None:
            return True
        v0, v1, mesh = local.vertices(start), local.vertices(end), local.mesh

        def free(required: float) -> bool:  # a boolean: the same in any thread order
            return order_free(lambda: bool(ipctk.is_step_collision_free(mesh, v0, v1, min_distance=required,
                                                                        narrow_phase_ccd=self.narrow_phase)))

        if free(self.min_distance):
            return True
        required = self._required_distance(start)  # a start closer than min_distance may still move away
        return required < self.min_distance and free(required)


@dataclass(frozen=True)
class BaseContactPath:
    """The accessory-base check of motions from one accepted state (a :class:`~meshon.contact.safe_step.PathCheck`).

    ``surface`` is the accessory at that state; ``start_separation`` its smallest distance to the
    base when the caller knows it (a lower bound on every pair's distance, such as the barrier's
    ``min_distance``): a motion too short to close it needs no CCD.
    """

    ccd: ContinuousCollision
    faces: np.ndarray
    surface: AccessorySurface
    start_separation: float | None = None

    def _too_short_to_close(self, start: np.ndarray, end: np.ndarray) -> bool:
        """Whether the known separation alone proves the motion start -> end (V, 3) free."""
        separation = self.start_separation
        return separation is not None and motion_is_free(start, end, separation,
                                                         min(self.ccd.min_distance, 0.5 * separation), movers=1)

    def stepsize(self, start: np.ndarray, end: np.ndarray) -> float:
        if self._too_short_to_close(start, end):
            return 1.0
        return self.ccd.stepsize(start, end, self.faces, self.surface, start_separation=self.start_separation)

    def step_is_free(self, start: np.ndarray, end: np.ndarray) -> bool:
        return self._too_short_to_close(start, end) or self.ccd.step_is_free(start, end, self.faces, self.surface)
