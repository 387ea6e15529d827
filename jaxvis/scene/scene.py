"""A workcell: obstacles (boxes, spheres, capsules, posed in the base frame) and a table top,
and the margins between them and a segment or a capsule (a sight line, a link).

``Scene`` is a pytree: every number is a traced leaf (a sweep of positions or sizes reuses
one executable), the counts are the leaves' shapes. ``Scene.create`` validates at the host
edge and names the field it refuses. The margins are the least over every obstacle of
``scene.geometry``'s signed distances (m): negative where the segment enters an obstacle.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis._types import Array
from jaxvis.kinematics.se3 import check_transform
from jaxvis.scene import geometry
from jaxvis.scene.body import CAMERA_SIZE_M

#: Margin (m) reported where a scene has nothing to be near: larger than any cell.
FAR_M = 1e3


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["box_poses", "box_half_extents", "sphere_centres", "sphere_radii", "capsule_ends",
                 "capsule_radii", "table_z", "link_radius_m", "camera_size_m", "clearance_m"],
    meta_fields=["self_occlusion", "target_is_obstacle", "self_collision"],
)
@dataclasses.dataclass(frozen=True)
class Scene:
    """Obstacles in the base frame (m): ``box_poses`` ``(B, 4, 4)`` (``T_base_box``, the box
    centred on its frame) with ``box_half_extents`` ``(B, 3)``; ``sphere_centres`` ``(S, 3)``,
    ``sphere_radii`` ``(S,)``; ``capsule_ends`` ``(C, 2, 3)``, ``capsule_radii`` ``(C,)``; the
    table top at height ``table_z`` (``()``; ``-inf``: no table), everything below it solid.

    The arm's body (``scene.body``): ``link_radius_m`` ``()`` or ``(n,)`` the capsule radius of
    every link or of each (body k is the link joint k moves), ``None`` for the arm's own
    (``Robot.link_radius_m``, the catalogue's), ``camera_size_m`` ``(3,)`` the
    camera body, a box (width, height, length behind the optical centre); ``clearance_m``
    ``()`` the least distance the body must keep from the obstacles and the table. Static: ``self_occlusion`` (the arm's links, all but the last with the camera's
    mount, also block sight lines) and ``target_is_obstacle`` (the body must keep clear of the
    box around the target's points too) and ``self_collision`` (the arm's capsules two or more
    links apart, and the camera body and the links below its own, must keep clear of each other
    too: ``scene.margins``' notes say which pairs)."""

    box_poses: Array
    box_half_extents: Array
    sphere_centres: Array
    sphere_radii: Array
    capsule_ends: Array
    capsule_radii: Array
    table_z: Array
    link_radius_m: Array | None = None
    camera_size_m: Array = CAMERA_SIZE_M
    clearance_m: Array = 0.0
    self_occlusion: bool = True
    target_is_obstacle: bool = True
    self_collision: bool = True

    @staticmethod
    def create(boxes=(), spheres=(), capsules=(), table_z=None, dtype=None, *,
               link_radius_m=None, camera_size_m=CAMERA_SIZE_M, clearance_m=0.0,
               self_occlusion: bool = True, target_is_obstacle: bool = True, self_collision: bool = True) -> Scene:
        """``boxes``: ``(T_base_box (4, 4), size (3,) m)`` pairs (full edge lengths);
        ``spheres``: ``(centre (3,), radius)``; ``capsules``: ``(end0 (3,), end1 (3,), radius)``;
        ``table_z``: the table top's height (m), or ``None`` for none; the body's fields as in
        the class notes (``link_radius_m`` one value or one per joint). ``ValueError`` naming
        the entry for anything malformed."""
        dt = np.dtype(dtype or jnp.zeros(()).dtype)
        poses, halves = [], []
        for i, box in enumerate(boxes):
            if len(box) != 2:
                raise ValueError(f"scene.boxes[{i}]: need (T_base_box, size), got {len(box)} items")
            poses.append(check_transform(f"scene.boxes[{i}] pose", box[0]))
            size = np.broadcast_to(np.asarray(box[1], float), (3,))
            if not (np.all(np.isfinite(size)) and np.all(size > 0)):
                raise ValueError(f"scene.boxes[{i}] size: need 3 finite edge lengths > 0 m, got {box[1]!r}")
            halves.append(size / 2)
        centres, radii = [], []
        for i, sphere in enumerate(spheres):
            c, r = np.asarray(sphere[0], float), float(sphere[1])
            if c.shape != (3,) or not np.all(np.isfinite(c)):
                raise ValueError(f"scene.spheres[{i}] centre: need 3 finite numbers (m), got {sphere[0]!r}")
            if not (np.isfinite(r) and r > 0):
                raise ValueError(f"scene.spheres[{i}] radius: need a finite radius > 0 m, got {sphere[1]!r}")
            centres.append(c)
            radii.append(r)
        ends, c_radii = [], []
        for i, cap in enumerate(capsules):
            try:
                e = np.asarray([np.asarray(cap[0], float), np.asarray(cap[1], float)])
            except ValueError:
                e = np.zeros(0)
            r = float(cap[2])
            if e.shape != (2, 3) or not np.all(np.isfinite(e)):
                raise ValueError(f"scene.capsules[{i}] ends: need two points of 3 finite numbers (m), got {cap[:2]!r}")
            if not (np.isfinite(r) and r > 0):
                raise ValueError(f"scene.capsules[{i}] radius: need a finite radius > 0 m, got {cap[2]!r}")
            ends.append(e)
            c_radii.append(r)
        if table_z is not None and not np.isfinite(float(table_z)):
            raise ValueError(f"scene.table_z: need a finite height (m) or None, got {table_z!r}")

        radius = None if link_radius_m is None else np.asarray(link_radius_m, float)
        if radius is not None and (radius.ndim > 1 or not (np.all(np.isfinite(radius)) and np.all(radius >= 0))):
            raise ValueError(f"scene.link_radius_m: need one radius or one per joint, finite and >= 0 m, got {link_radius_m!r}")
        size = np.asarray(camera_size_m, float)
        if size.shape != (3,) or not (np.all(np.isfinite(size)) and np.all(size >= 0)):
            raise ValueError(f"scene.camera_size_m: need (width, height, length), finite and >= 0 m, got {camera_size_m!r}")
        if not (np.isfinite(float(clearance_m)) and float(clearance_m) >= 0):
            raise ValueError(f"scene.clearance_m: need a finite clearance >= 0 m, got {clearance_m!r}")
        for name, flag in (("self_occlusion", self_occlusion), ("target_is_obstacle", target_is_obstacle),
                           ("self_collision", self_collision)):
            if not isinstance(flag, bool):
                raise ValueError(f"scene.{name}: need a bool, got {flag!r}")

        def arr(x, shape):
            return jnp.asarray(np.asarray(x, dt).reshape(shape))

        return Scene(box_poses=arr(poses, (-1, 4, 4)), box_half_extents=arr(halves, (-1, 3)),
                     sphere_centres=arr(centres, (-1, 3)), sphere_radii=arr(radii, (-1,)),
                     capsule_ends=arr(ends, (-1, 2, 3)), capsule_radii=arr(c_radii, (-1,)),
                     table_z=jnp.asarray(-np.inf if table_z is None else float(table_z), dt),
                     link_radius_m=None if radius is None else jnp.asarray(radius, dt), camera_size_m=jnp.asarray(size, dt),
                     clearance_m=jnp.asarray(float(clearance_m), dt), self_occlusion=self_occlusion,
                     target_is_obstacle=target_is_obstacle, self_collision=self_collision)

    def moved(self, T_a_base: Array) -> Scene:
        """The obstacles expressed in frame ``a`` (``T_a_base`` maps base-frame points there; a
        pose error applied on the left, or the arm's link-0 frame). ``table_z`` stays the base's."""
        R, t = T_a_base[:3, :3], T_a_base[:3, 3]
        return dataclasses.replace(
            self,
            box_poses=jnp.einsum("ij,bjk->bik", T_a_base, self.box_poses),
            sphere_centres=self.sphere_centres @ R.T + t,
            capsule_ends=self.capsule_ends @ R.T + t,
        )

    @property
    def n_obstacles(self) -> int:
        return self.box_poses.shape[0] + self.sphere_centres.shape[0] + self.capsule_ends.shape[0]


def box_triples(scene: Scene) -> tuple[tuple, tuple, tuple]:
    """The boxes as ``geometry.segment_box_margin3``'s ``(R, t, h)``: 9 rotation entries row by
    row, the centre and the half-extents, each a ``(B,)`` array."""
    P, H = scene.box_poses, scene.box_half_extents
    return (tuple(P[..., i, j] for i in range(3) for j in range(3)), tuple(P[..., i, 3] for i in range(3)),
            tuple(H[..., i] for i in range(3)))


def segment_margins_each(scene: Scene, a, b) -> dict[str, Array]:
    """The signed margins (m) between the segments ``a -> b`` (triples of arrays of one shape,
    any) and each obstacle, by kind: ``{"box": (..., B), "sphere": (..., S), "capsule": (..., C)}``
    in ``Scene.create``'s order, a kind the scene has none of left out. The obstacles run along
    the last axis: one kernel per kind."""
    a, b = (tuple(jnp.asarray(c)[..., None] for c in u) for u in (a, b))
    out = {}
    if scene.box_poses.shape[0]:
        out["box"] = geometry.segment_box_margin3(a, b, *box_triples(scene))
    if scene.sphere_centres.shape[0]:
        c = tuple(scene.sphere_centres[:, i] for i in range(3))
        out["sphere"] = geometry.point_segment_distance3(c, a, b) - scene.sphere_radii
    if scene.capsule_ends.shape[0]:
        e0, e1 = (tuple(scene.capsule_ends[:, k, i] for i in range(3)) for k in (0, 1))
        out["capsule"] = geometry.segment_distance3(a, b, e0, e1) - scene.capsule_radii
    return out


def _least(shape_of, like, each: dict) -> Array:
    """The least over every obstacle of ``each`` (a ``*_margins_each``), ``FAR_M`` for none."""
    out = jnp.full(jnp.shape(shape_of), FAR_M, jnp.result_type(shape_of, like, 0.0))
    for m in each.values():
        out = jnp.minimum(out, jnp.min(m, axis=-1))
    return out


def segment_margins3(scene: Scene, a, b) -> Array:
    """Least signed margin (m) between the segments ``a -> b`` (triples of arrays of one shape,
    any) and the obstacles, of that shape (the table not included: a sight line may pass over
    it); ``FAR_M`` for none."""
    return _least(jnp.asarray(a[0]), jnp.asarray(b[0]), segment_margins_each(scene, a, b))


def box_margins_each(scene: Scene, R, t, h, more_boxes=None) -> dict[str, Array]:
    """``segment_margins_each`` for boxes (``geometry.box_frame3``'s rotation ``R``, centre ``t``
    and half-extents ``h``: triples of arrays of one shape); ``more_boxes``: boxes besides the
    scene's, as ``box_triples``' ``(R, t, h)`` of ``(M,)`` arrays, after the scene's along
    ``"box"`` (one copy of the box-box kernel in the program)."""
    R, t, h = (tuple(jnp.asarray(c)[..., None] for c in u) for u in (R, t, h))
    boxes = box_triples(scene)
    if more_boxes is not None:
        boxes = tuple(tuple(jnp.concatenate([a, jnp.asarray(b)]) for a, b in zip(u, v)) for u, v in zip(boxes, more_boxes))
    out = {}
    if boxes[1][0].shape[0]:
        out["box"] = geometry.box_box_margin3(R, t, h, *boxes)
    if scene.sphere_centres.shape[0]:
        c = tuple(scene.sphere_centres[:, i] for i in range(3))
        out["sphere"] = geometry.box_signed_distance3(c, R, t, h) - scene.sphere_radii
    if scene.capsule_ends.shape[0]:
        e0, e1 = (tuple(scene.capsule_ends[:, k, i] for i in range(3)) for k in (0, 1))
        out["capsule"] = geometry.segment_box_margin3(e0, e1, R, t, h) - scene.capsule_radii
    return out


def box_margins3(scene: Scene, R, t, h, more_boxes=None) -> Array:
    """Least signed margin (m) between a box (``geometry.box_frame3``'s rotation ``R``, centre
    ``t`` and half-extents ``h``: triples of arrays of one shape) and the obstacles, of that
    shape (the table not included); ``FAR_M`` for none. ``more_boxes`` as for ``box_margins_each``."""
    return _least(jnp.asarray(t[0]), jnp.asarray(h[0]), box_margins_each(scene, R, t, h, more_boxes))


def segment_margin(scene: Scene, a: Array, b: Array) -> Array:
    """Least signed margin ``()`` m between the segment ``a -> b`` ``(3,)`` and the obstacles
    (the table not included: a sight line may pass over it); ``FAR_M`` for none."""
    a, b = jnp.asarray(a), jnp.asarray(b)
    return segment_margins3(scene, (a[0], a[1], a[2]), (b[0], b[1], b[2]))


def capsule_margin(scene: Scene, a: Array, b: Array, radius) -> Array:
    """Least clearance ``()`` m of the capsule ``a -> b`` ``(3,)`` of ``radius`` to the
    obstacles and the table top (whose margin is the capsule's lowest point's height above it)."""
    table = jnp.minimum(a[2], b[2]) - radius - scene.table_z
    return jnp.minimum(segment_margin(scene, a, b) - radius, table)
