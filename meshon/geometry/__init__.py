"""Geometric queries: BVH closest points, segment tests, winding numbers, exact intersection."""
