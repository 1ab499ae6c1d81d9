"""The configuration of the grey renderer (``render`` in ``conf/evaluation``)."""

from dataclasses import dataclass


@dataclass(frozen=True)
class RenderConfig:
    width: int  # pixels
    height: int  # pixels
    views: int  # cameras evenly spaced in azimuth
    azimuth_offset: float  # degrees, azimuth of the first view (0 = looking at the front)
    elevation: float  # degrees above the horizon
    fov: float  # vertical field of view, degrees
    margin: float  # bounding sphere radius / half the view height (>1 leaves a border)
    up: tuple[float, float, float]  # up direction of the scene (file coordinates)
    front: tuple[float, float, float]  # direction the scene faces (the first camera looks back along it)
    albedo: tuple[float, ...]  # grey level per mesh, 0..1 (the last value repeats for further meshes)
    ambient: float  # share of light that does not depend on the normal, 0..1
    background: float  # grey level of empty pixels, 0..1
    threads: int  # Embree threads (0 = all)
