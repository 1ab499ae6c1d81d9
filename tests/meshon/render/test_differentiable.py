"""The differentiable grey renderer: coverage of a known mesh, agreement with the grey renderer, gradients."""

from dataclasses import replace

import numpy as np
import torch
import trimesh

from meshon.render.config import RenderConfig
from meshon.render.differentiable import Camera, Shading, render_grey
from meshon.render.raycast import bounding_sphere, camera_eyes, render_views

SHADING = Shading(albedo=0.7, context_albedo=0.4, ambient=0.25, background=1.0)
UP = np.array([0.0, 1.0, 0.0])


def test_a_sphere_covers_the_disc_its_angular_radius_predicts():
    sphere = trimesh.creation.icosphere(4, radius=1.0)
    distance, fov = 4.0, 40.0
    image = render_grey(torch.as_tensor(sphere.vertices), sphere.faces,
                        [Camera(np.array([0.0, 0.0, distance]), np.zeros(3), UP, fov)], 256, SHADING)
    covered = float((image < SHADING.background).double().mean())
    # the silhouette of a sphere seen from distance D is the disc of radius tan(asin(1 / D)) / tan(fov / 2)
    rho = np.tan(np.arcsin(1.0 / distance)) / np.tan(np.radians(fov / 2))
    assert abs(covered - np.pi * rho**2 / 4) < 0.005
    assert image.shape == (1, 256, 256) and float(image.min()) >= SHADING.albedo * SHADING.ambient - 1e-9


def test_the_silhouettes_match_the_grey_renderer_neither_flipped_nor_mirrored():
    cone = trimesh.creation.cone(radius=0.6, height=2.0, sections=48)  # pointing up +Z
    cone.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))  # tip up +Y
    arm = trimesh.creation.box(extents=[0.8, 0.2, 0.2]).apply_translation([0.9, -0.5, 0.3])
    cone = trimesh.util.concatenate([cone, arm])  # an arm on one side: a mirrored image would not match
    cfg = RenderConfig(width=128, height=128, views=4, azimuth_offset=30.0, elevation=20.0, fov=40.0, margin=1.1,
                       up=(0.0, 1.0, 0.0), front=(0.0, 0.0, 1.0), albedo=(0.7,), ambient=0.25, background=1.0,
                       threads=1)
    reference = render_views([(cone.vertices, cone.faces)], cfg)
    center, radius = bounding_sphere([(cone.vertices, cone.faces)])
    cameras = [Camera(eye, center, UP, cfg.fov) for eye in camera_eyes(center, radius, cfg)]
    ours = render_grey(torch.as_tensor(cone.vertices), cone.faces, cameras, 128, SHADING)
    def iou(a: np.ndarray, b: np.ndarray) -> float:
        return float((a & b).sum() / (a | b).sum())

    for theirs, mine in zip(reference, ours, strict=True):
        a, b = theirs[..., 0] < 255, mine.numpy() < SHADING.background
        assert iou(a, b) > 0.98
        assert iou(a, b[::-1]) < 0.9 and iou(a, b[:, ::-1]) < 0.9  # neither upside down nor mirrored


def test_the_gradient_in_the_vertices_matches_finite_differences(rng):
    mesh = trimesh.creation.icosphere(2, radius=1.0)
    vertices = mesh.vertices * [1.0, 0.8, 0.9] + 0.02 * rng.standard_normal(mesh.vertices.shape)
    cameras = [Camera(np.array([0.3, 0.5, 3.5]), np.zeros(3), UP, 45.0),
               Camera(np.array([-3.0, 1.0, -1.0]), np.zeros(3), UP, 45.0)]
    base = trimesh.creation.box(extents=[4.0, 0.2, 4.0]).apply_translation([0.0, -1.2, 0.0])  # constant context
    weights = torch.as_tensor(rng.random((2, 48, 48)))

    def loss(v: torch.Tensor) -> torch.Tensor:
        return (weights * render_grey(v, mesh.faces, cameras, 48, SHADING, (base.vertices, base.faces))).sum()

    x = torch.tensor(vertices, requires_grad=True)
    loss(x).backward()
    assert x.grad is not None and float(x.grad.abs().max()) > 0
    eps = 1e-6
    for index in rng.choice(vertices.size, 12, replace=False):
        i, c = divmod(int(index), 3)
        plus, minus = vertices.copy(), vertices.copy()
        plus[i, c] += eps
        minus[i, c] -= eps
        numeric = (float(loss(torch.as_tensor(plus))) - float(loss(torch.as_tensor(minus)))) / (2 * eps)
        assert abs(numeric - float(x.grad[i, c])) <= 1e-4 * max(1.0, abs(numeric)), (i, c)


def test_the_context_is_drawn_but_carries_no_gradient():
    sphere = trimesh.creation.icosphere(3, radius=0.5)
    floor = trimesh.creation.box(extents=[4.0, 0.1, 4.0]).apply_translation([0.0, -0.6, 0.0])
    camera = Camera(np.array([0.0, 1.5, 3.0]), np.zeros(3), UP, 50.0)
    x = torch.tensor(sphere.vertices, requires_grad=True)
    image = render_grey(x, sphere.faces, [camera], 64, replace(SHADING, context_albedo=0.3), (floor.vertices, floor.faces))
    alone = render_grey(x.detach(), sphere.faces, [camera], 64, SHADING)
    assert (image < alone - 0.1).any()  # the floor is there, darker than the empty background
    image.sum().backward()
    assert torch.isfinite(x.grad).all()
