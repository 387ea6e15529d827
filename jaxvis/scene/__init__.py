"""The workcell: obstacles and the arm's body as primitives, and the distances between them and
sight segments. ``geometry`` holds the pure, single-instance distance kernels (segments, capsules,
spheres, oriented boxes; metres, world frame), each differentiable and batched with ``jax.vmap``;
``scene`` holds ``Scene`` (obstacles and the table, a pytree of traced numbers) and the least
margins over its obstacles. This module only re-exports them.
"""

from jaxvis.scene import geometry, scene
from jaxvis.scene.geometry import (
    box_box_margin,
    box_signed_distance,
    capsule_box_margin,
    capsule_capsule_margin,
    capsule_sphere_margin,
    point_segment_distance,
    segment_box_margin,
    segment_capsule_margin,
    segment_segment_distance,
    segment_sphere_margin,
)
from jaxvis.scene.scene import Scene, capsule_margin, segment_margin

__all__ = [
    "Scene",
    "capsule_margin",
    "box_box_margin",
    "box_signed_distance",
    "capsule_box_margin",
    "capsule_capsule_margin",
    "capsule_sphere_margin",
    "geometry",
    "point_segment_distance",
    "segment_box_margin",
    "scene",
    "segment_capsule_margin",
    "segment_margin",
    "segment_segment_distance",
    "segment_sphere_margin",
]
