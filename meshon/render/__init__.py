"""Headless CPU rendering of meshes (grey shading by ray casting through Embree, :mod:`meshon.render.raycast`); PNGs are written by :mod:`meshon.io.images`."""
