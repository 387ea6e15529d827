"""The workcell's margins beside the image's: occlusion of the target's sight lines and the arm's
clearance, at a configuration and along a path.

At a configuration ``q`` one pass over the joints gives the camera pose (for the pixel margins
of ``vision.visibility``) and the arm's segments (``scene.body``); then

* the **occlusion margin** (m) is the least, over the target's points, of the margin between the
  sight segment (the camera centre to the point, ``SIGHT_TRIM_M`` short of both, so that the
  surfaces they sit on do not count) and every obstacle, and with ``Scene.self_occlusion`` every
  link but the last (which carries the camera's mount) as its capsule;
* the **clearance margin** (m) is the least, over the arm's capsules and the camera body (a box,
  ``scene.body.camera_box``), of the margin to the obstacles and to the table top (and to the
  box around the target's points, with ``Scene.target_is_obstacle``), a capsule's less its
  radius, minus ``Scene.clearance_m``. The first link is not checked against the table: it
  stands on the arm's mount. With ``Scene.self_collision`` (the default) it also covers the
  arm against itself: every pair of capsules on links two or more apart, and the camera body
  against the capsules of the links below its own (the last), less both radii and the
  clearance. Adjacent links share a joint, so they are never a pair. A pair already closer
  than the clearance at the middle of the joint limits (``self_pairs_at``) is left out too:
  those are the links the capsule model fuses at a joint offset of zero or of less than two
  radii (a UR's wrist links, a mount inside the last links' capsules), which the real arm's
  housings keep apart. What remains is checked at every configuration.

Both are signed like the pixel margin (``>= 0``: clear) and differentiable (the exact distances
of ``scene.geometry``). A configuration is *feasible* when all three are ``>= 0``. Where one
number must decide (the planner's accept tests, the first violation along a path), the
*binding margin* is the least of the pixel margin (px) and the two scene margins at
``PX_PER_M`` (1 px per mm): its sign is the verdict, its value a rough "how far".

Without a scene (``View.scene is None``) every function here is ``vision.visibility``'s, with
the scene margins ``inf``: the same program as before the workcell existed.
"""

from __future__ import annotations

import enum
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxvis._types import Array
from jaxvis._xla import keeper, materialize, safe_sqrt
from jaxvis.kinematics import se3
from jaxvis.kinematics.robot import Robot
from jaxvis.scene import geometry
from jaxvis.scene.body import arm_segments, camera_axis, camera_box, link_radii
from jaxvis.scene.scene import (
    FAR_M,
    Scene,
    box_margins3,
    box_margins_each,
    segment_margins3,
    segment_margins_each,
)
from jaxvis.vision import visibility
from jaxvis.vision.camera import Camera, point_margin

#: Scale of the scene margins in the binding margin: 1 mm counts as 1 px.
PX_PER_M = 1000.0
#: A sight line stops this short of the camera and of the target point (m).
SIGHT_TRIM_M = 1e-3
#: Samples evaluated together when a scene is checked along a path (``lax.map``'s batch): the
#: distance kernels' intermediates (per capsule, sight line and obstacle) are held for every
#: sample evaluated at once; a planner block of 256 tasks x 32 paths x 256 samples at once asked
#: for 34 GB, and a batch of 32 ran slower than 8 (``benchmarks/bench_scene.py``).
SCENE_BATCH = 8


def map_samples(fn, xs, batch: int = SCENE_BATCH):
    """``fn`` over the leading axis of ``xs`` in sequential batches of ``batch`` (``vmap``
    inside a batch): the scene's per-sample work with bounded memory.

    A length that is not a multiple of ``batch`` is padded with its last element (whose
    results are dropped): ``lax.map`` would run the remainder as a ``vmap`` of its own, a second
    copy of ``fn`` (the scene's kernel, the planner's largest part) in the program to compile.
    """
    n = jax.tree_util.tree_leaves(xs)[0].shape[0]
    if n <= batch:  # one batch
        return jax.vmap(fn)(xs)
    pad = -n % batch
    if not pad:
        return jax.lax.map(fn, xs, batch_size=batch)
    xs = jax.tree_util.tree_map(lambda x: jnp.concatenate([x, jnp.broadcast_to(x[-1:], (pad,) + x.shape[1:])]), xs)
    return jax.tree_util.tree_map(lambda y: y[:n], jax.lax.map(fn, xs, batch_size=batch))


class Cause(enum.IntEnum):
    """Which constraint a path's first infeasible sample breaks (``NONE``: none). The numbers
    are ``analysis.workcell.FailureCause``'s (its 4, the joint limits, is no sample's)."""

    NONE = 0
    IMAGE = 1  # a target point leaves the image (minus the border)
    OCCLUSION = 2  # a sight line is blocked by an obstacle or the arm
    COLLISION = 3  # the arm or the camera comes closer than the clearance to an obstacle or the table
    SELF_COLLISION = 5  # two parts of the arm (or the camera and a link) come closer than the clearance


class View(NamedTuple):
    """The ``q``-independent part of a check. ``image``: ``vision.visibility.prepare_view``'s
    ``(T_cam_flange, points in the link-0 frame)``; with a scene also ``T_flange_cam``, the
    ``scene`` with its obstacles moved into the link-0 frame, the table as ``table_normal``
    (a link-0 triple) and ``table_offset`` (a link-0 point ``p`` is ``n . p + offset`` m above the
    table top) and the target's bounding box ``target_pose`` ``(4, 4)``, ``target_half`` ``(3,)``
    in the link-0 frame; ``self_pairs`` ``(P,)`` bool which of the self-collision pairs are
    checked (``self_pairs_at``; ``None`` without ``Scene.self_collision``). ``scene is None``:
    the image alone."""

    image: tuple
    T_flange_cam: se3.Rt | None = None
    scene: Scene | None = None
    table_normal: tuple | None = None
    table_offset: Array | None = None
    target_pose: Array | None = None
    target_half: Array | None = None
    self_pairs: Array | None = None


def prepare(robot: Robot, T_ee_cam: Array, T_base_obj: Array, points_obj: Array, scene: Scene | None = None) -> View:
    """The view of ``vision.visibility.prepare_view`` and, with a ``scene``, the workcell in the
    link-0 frame (``T_base`` may place the arm anywhere in the cell)."""
    image = visibility.prepare_view(robot, T_ee_cam, T_base_obj, points_obj)
    if scene is None:
        return View(image)
    T_base_0 = jnp.asarray(robot.T_base)
    T_0_base = se3.inverse(T_base_0)
    pts = jnp.asarray(points_obj)
    lo, hi = jnp.min(pts, axis=0), jnp.max(pts, axis=0)
    T_obj_box = jnp.eye(4, dtype=pts.dtype).at[:3, 3].set((lo + hi) / 2)
    view = View(
        image=image,
        T_flange_cam=se3.rt_from_matrix(jnp.asarray(T_ee_cam)),
        scene=scene.moved(T_0_base),
        table_normal=(T_base_0[2, 0], T_base_0[2, 1], T_base_0[2, 2]),
        table_offset=T_base_0[2, 3] - scene.table_z,
        target_pose=T_0_base @ jnp.asarray(T_base_obj) @ T_obj_box,
        target_half=jnp.maximum((hi - lo) / 2, 0.0),
    )
    if not scene.self_collision:
        return view
    lo, hi = jnp.asarray(robot.qlim)[:, 0], jnp.asarray(robot.qlim)[:, 1]
    middle = 0.5 * (lo + hi)  # an unbounded joint: the zero angle, or its limit's nearer end
    return view._replace(self_pairs=self_pairs_at(robot, view, jnp.where(jnp.isfinite(middle), middle, jnp.clip(0.0, lo, hi))))


def as_view(view) -> View:
    """A ``View`` as it is, or ``vision.visibility.prepare_view``'s pair as the image alone."""
    return view if isinstance(view, View) else View(tuple(view))


def scenario_view(robot: Robot, scenario, T_base_obj: Array | None = None) -> View:
    """``prepare`` for a ``planning.Scenario`` (its optional ``scene`` included)."""
    T_base_obj = scenario.T_base_obj(robot) if T_base_obj is None else T_base_obj
    return prepare(robot, scenario.T_ee_cam, T_base_obj, scenario.points_obj, getattr(scenario, "scene", None))


class Margins(NamedTuple):
    """The three margins at one configuration: ``image_px`` (least over the points, px),
    ``occlusion_m`` and ``clearance_m`` (m; ``inf`` without a scene), with ``vertex`` and
    ``occluded_vertex`` the points that attain the first two (``-1`` where not computed) and
    ``self_collision`` whether a self-collision pair attains the clearance (not an obstacle, the
    table or the target; ``False`` where not computed)."""

    image_px: Array
    occlusion_m: Array
    clearance_m: Array
    vertex: Array
    occluded_vertex: Array
    self_collision: Array


def _columns(points: list) -> tuple:

    """Scalar triples as one triple of ``(K,)`` arrays: each distance kernel then appears once in
    the program, over every segment at once (a per-pair Python loop made the planner's program
    too large to compile), and elementwise (no ``(K, 3)`` stack, no inner ``vmap``)."""
    return tuple(jnp.stack([p[i] for p in points]) for i in range(3))


def _col(u):
    return tuple(c[:, None] for c in u)


def _radii(robot: Robot, scene: Scene, bodies: list) -> Array:
    return link_radii(robot, scene.link_radius_m)[jnp.asarray(bodies) - 1]


def _first_min(x: Array) -> tuple[Array, Array]:
    return jnp.min(x), jnp.argmin(x).astype(jnp.int32)


class BodyMargins(NamedTuple):
    """The workcell's margins at one configuration, per element: ``occlusion_m`` ``(N,)`` each
    target point's sight line, ``clearance_m`` ``(C,)`` each body element's (to the obstacles,
    the table and, with ``Scene.self_collision``, the elements it may meet; the clearance
    already taken off), their axes ``a``, ``b`` ``(C, 3)`` (link-0 frame, m) and ``radius_m``
    ``(C,)``: the arm's capsules in ``scene.body.arm_segments``' order, then the camera body
    (its box's axis, from the optical centre back, and the half-diagonal across it, for
    drawing). What ``margins_at`` reduces, and what a figure colours."""

    occlusion_m: Array
    clearance_m: Array
    a: Array
    b: Array
    radius_m: Array


def _fk(robot: Robot, view: View, q: Array):
    # The frames along the chain are read by every sight line, link pair and obstacle: each
    # computed once, not once per element of the (N, K) and (K, B) loops below (rules 1 and 3).
    return arm_segments(robot, q, view.T_flange_cam, keeper(q[0]))


def self_index(robot: Robot, segs: list) -> tuple[list, list]:
    """Static: the self-collision candidates among ``segs`` (``scene.body.arm_segments``'): the
    capsule pairs ``(i, j)`` whose links are two or more apart, then the capsules the camera
    body (on the last link) may meet, those of the links below the last."""
    pairs = [(i, j) for j in range(len(segs)) for i in range(j) if segs[j].body - segs[i].body >= 2]
    return pairs, [k for k, s in enumerate(segs) if s.body < robot.n]


def _capsules(robot: Robot, scene: Scene, segs: list) -> tuple:
    """The body's capsules as columns: ``(ends a, ends b, radii)``, triples of ``(K,)`` and ``(K,)``."""
    return _columns([s.a for s in segs]), _columns([s.b for s in segs]), _radii(robot, scene, [s.body for s in segs])


def _self_margins(robot: Robot, scene: Scene, segs: list, capsules: tuple, box) -> Array:
    """Each self-collision candidate's margin (m, ``self_index``'s order, the clearance taken
    off) ``(P,)``; ``capsules``: ``_capsules``' columns of ``segs`` (only their radii are read:
    the ends are stacked from ``segs``); ``box``: the camera body's ``(R, t, h)``."""
    pairs, near = self_index(robot, segs)
    radius = capsules[2]
    # Each pair's ends stacked from the segments themselves: picked out of ``capsules``' columns
    # by index, they were a gather per sample, and the self-collision check ran at half the
    # rate of the rest of the kernel (``benchmarks/bench_scene.py``).
    ends = lambda index: (_columns([segs[i].a for i in index]), _columns([segs[i].b for i in index]))  # noqa: E731
    out = []
    if pairs:
        first, second = [i for i, _ in pairs], [j for _, j in pairs]
        (a0, b0), (a1, b1) = ends(first), ends(second)
        out.append(geometry.segment_distance3(a0, b0, a1, b1) - radius[np.asarray(first)] - radius[np.asarray(second)])
    if near:
        a, b = ends(near)
        out.append(geometry.segment_box_margin3(a, b, *box) - radius[np.asarray(near)])
    if not out:
        return jnp.zeros((0,), jnp.asarray(robot.qlim).dtype)
    return jnp.concatenate(out) - scene.clearance_m


def self_margins_at(robot: Robot, view: View, q: Array) -> Array:
    """Every self-collision candidate's margin ``(P,)`` (m, the clearance taken off) at ``q``
    ``(n,)``, checked or not (``View.self_pairs`` says which are); ``self_pair_bodies`` names them."""
    segs, T_0_cam = _fk(robot, view, jnp.asarray(q))
    capsules = _capsules(robot, view.scene, segs)
    return _self_margins(robot, view.scene, segs, capsules, camera_box(T_0_cam, view.scene.camera_size_m))


def self_pairs_at(robot: Robot, view: View, q_ref: Array) -> Array:
    """``(P,)`` bool: the self-collision candidates clear at ``q_ref`` ``(n,)`` (``View.self_pairs``;
    ``prepare`` takes the middle of the joint limits). A pair that fails there fails everywhere
    the capsule model fuses two links, and is left out (module notes)."""
    return self_margins_at(robot, view, q_ref) > 0


def self_pair_bodies(robot: Robot, view: View) -> list[tuple]:
    """The self-collision candidates by body, in ``self_margins_at``'s order: ``(k, l)`` for a
    capsule of link ``k`` against one of link ``l``, ``(k, "camera")`` for the camera body."""
    segs, _ = _fk(robot, view, jnp.zeros(robot.n, robot.dtype))
    pairs, near = self_index(robot, segs)
    return [(segs[i].body, segs[j].body) for i, j in pairs] + [(segs[k].body, "camera") for k in near]


def element_bodies(robot: Robot, view: View) -> list:
    """The body of each ``BodyMargins.clearance_m`` element: the link ``k`` (1..n) of each arm
    capsule, then ``"camera"`` for the camera body."""
    segs, _ = _fk(robot, view, jnp.zeros(robot.n, robot.dtype))
    return [s.body for s in segs] + ["camera"]


def body_name(body) -> str:
    """An ``element_bodies`` entry in words: ``"link k"`` or ``"the camera"``."""
    return "the camera" if body == "camera" else f"link {body}"


def _on_table(segs: list) -> list:
    """Which segments are checked against the table: all but the first link's, which stands on
    the mount."""
    return [s.body > 1 for s in segs]


def _segment_heights(view: View, a, b) -> Array:
    """How far the segments ``a -> b`` (triples) keep above the table top (m): their lower end's."""
    nrm = view.table_normal
    return jnp.minimum(geometry.dot3(a, nrm), geometry.dot3(b, nrm)) + view.table_offset


def _box_height(view: View, R, t, h) -> Array:
    """How far a box (``camera_box``'s ``(R, t, h)``) keeps above the table top (m): its lowest corner's."""
    nrm = view.table_normal
    axes = [(R[i], R[3 + i], R[6 + i]) for i in range(3)]
    return geometry.dot3(t, nrm) + view.table_offset - sum(h[i] * jnp.abs(geometry.dot3(axes[i], nrm)) for i in range(3))


def _target_box(view: View) -> tuple:
    """The target's bounding box as ``geometry.segment_box_margin3``'s ``(R, t, h)`` (link-0 frame)."""
    P = view.target_pose
    return (tuple(P[i, j] for i in range(3) for j in range(3)), (P[0, 3], P[1, 3], P[2, 3]),
            (view.target_half[0], view.target_half[1], view.target_half[2]))


def element_partners(robot: Robot, view: View, q: Array, element: int) -> list[tuple[str, float]]:
    """Host: the margins (m, the clearance taken off) of body element ``element``
    (``element_bodies``' index) at ``q`` ``(n,)`` against each thing it is checked against, named
    and least first: ``"box k"``, ``"sphere k"``, ``"capsule k"`` (``Scene.create``'s order),
    ``"the table"``, ``"the target"`` (``Scene.target_is_obstacle``) and, with
    ``Scene.self_collision``, the parts of the arm of its checked pairs (``"link l"``,
    ``"the camera"``). What ``BodyMargins.clearance_m[element]`` is the least of."""
    scene = view.scene
    segs, T_0_cam = _fk(robot, view, jnp.asarray(q))
    out = []
    if element < len(segs):
        ca, cb, radius = _capsules(robot, scene, segs)
        a, b, r = tuple(c[element] for c in ca), tuple(c[element] for c in cb), radius[element]
        each = segment_margins_each(scene, a, b)
        if _on_table(segs)[element]:
            out.append(("the table", _segment_heights(view, a, b) - r))
        if scene.target_is_obstacle:
            out.append(("the target", geometry.segment_box_margin3(a, b, *_target_box(view)) - r))
    else:
        R, t, h = camera_box(T_0_cam, scene.camera_size_m)
        each, r = box_margins_each(scene, R, t, h), 0.0
        out.append(("the table", _box_height(view, R, t, h)))
        if scene.target_is_obstacle:
            target = tuple(tuple(jnp.reshape(x, (1,)) for x in u) for u in _target_box(view))
            out.append(("the target", geometry.box_box_margin3(R, t, h, *target)[0]))
    for kind, m in each.items():
        out += [(f"{kind} {k}", m[k] - r) for k in range(m.shape[-1])]
    out = [(name, float(m - scene.clearance_m)) for name, m in out]
    if view.self_pairs is not None:
        names = [body_name(b) for b in element_bodies(robot, view)]
        pairs, near = self_index(robot, segs)
        ends = [(i, j) for i, j in pairs] + [(k, len(segs)) for k in near]
        own = np.asarray(self_margins_at(robot, view, q))
        for p, (i, j) in enumerate(ends):
            if bool(view.self_pairs[p]) and element in (i, j):
                out.append((names[j if element == i else i], float(own[p])))
    return sorted(out, key=lambda x: x[1])


def _workcell(robot: Robot, view: View, segs: list, T_0_cam: se3.Rt) -> tuple:
    """``(occlusion (N,), clearance (C,), capsule ends (triples of (C,)), radii (C,), self-collision
    margins (P,) or None)``."""
    scene = view.scene
    X, Y, Z = view.image[1]
    # Sight lines, triples of (N,): the camera centre to each point, trimmed at both ends.
    c = T_0_cam.p
    d = (X - c[0], Y - c[1], Z - c[2])
    inv = 1.0 / jnp.maximum(safe_sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), 4 * SIGHT_TRIM_M)
    u = tuple(SIGHT_TRIM_M * inv * di for di in d)
    sa = tuple(c[i] + u[i] for i in range(3))
    sb = (X - u[0], Y - u[1], Z - u[2])
    occ = segment_margins3(scene, sa, sb)
    if scene.self_occlusion:
        blockers = [s for s in segs if s.body < robot.n]
        ba, bb, br = _capsules(robot, scene, blockers)
        by_link = geometry.segment_distance3(_col(sa), _col(sb), ba, bb) - br
        occ = jnp.minimum(occ, jnp.min(by_link, axis=1))

    # The body's capsules (K): the links and the mount.
    ca, cb, radius = _capsules(robot, scene, segs)
    dist = segment_margins3(scene, ca, cb)
    on_table = jnp.asarray(_on_table(segs))
    dist = jnp.where(on_table, jnp.minimum(dist, _segment_heights(view, ca, cb)), dist) - radius
    # The camera body, a box: its lowest corner above the table, its margins to the obstacles.
    R, t, h = camera_box(T_0_cam, scene.camera_size_m)
    low = _box_height(view, R, t, h)
    target = None
    if scene.target_is_obstacle:
        Rt_, tt, ht = _target_box(view)
        dist = jnp.minimum(dist, geometry.segment_box_margin3(ca, cb, Rt_, tt, ht) - radius)
        target = tuple(tuple(x[None] for x in u) for u in (Rt_, tt, ht))
    cam = jnp.minimum(box_margins3(scene, R, t, h, target), low)
    own = None
    if view.self_pairs is not None:
        own = jnp.where(view.self_pairs, _self_margins(robot, scene, segs, (ca, cb, radius), (R, t, h)), FAR_M)
    cam_a, cam_b = camera_axis(T_0_cam, scene.camera_size_m[2])
    ends = tuple(tuple(jnp.concatenate([u[i], jnp.reshape(v[i], (1,))]) for i in range(3))
                 for u, v in ((ca, cam_a), (cb, cam_b)))
    # The camera's "radius" is its box's half-diagonal across the axis: what a figure draws.
    cam_r = 0.5 * safe_sqrt(scene.camera_size_m[0] ** 2 + scene.camera_size_m[1] ** 2)
    clearance = jnp.concatenate([dist, cam[None]]) - scene.clearance_m
    return occ, clearance, ends[0], ends[1], jnp.concatenate([radius, cam_r[None]]), own


def _per_element(robot: Robot, segs: list, clearance: Array, own: Array) -> Array:
    """``clearance`` ``(C,)`` with each self-collision margin folded into both of its elements."""
    pairs, near = self_index(robot, segs)
    K = len(segs)
    touching = [[] for _ in range(K + 1)]
    for p, (i, j) in enumerate(pairs):
        touching[i].append(p)
        touching[j].append(p)
    for m, k in enumerate(near):
        touching[k].append(len(pairs) + m)
        touching[K].append(len(pairs) + m)
    width = max(1, max(map(len, touching)))
    pad = len(pairs) + len(near)  # the index of a FAR_M entry appended to ``own``
    index = jnp.asarray([t + [pad] * (width - len(t)) for t in touching])
    return jnp.minimum(clearance, jnp.min(jnp.concatenate([own, jnp.full((1,), FAR_M, own.dtype)])[index], axis=1))


def body_margins(robot: Robot, view: View, q: Array) -> BodyMargins:
    """``BodyMargins`` at ``q`` ``(n,)``; ``view`` with a scene (``prepare``'s)."""
    if view.scene is None:
        raise ValueError("body_margins: the view has no scene (scene.margins.prepare with scene=)")
    segs, T_0_cam = _fk(robot, view, jnp.asarray(q))
    occ, clr, ca, cb, radius, own = _workcell(robot, view, segs, T_0_cam)
    if own is not None:
        clr = _per_element(robot, segs, clr, own)
    return BodyMargins(occ, clr, jnp.stack(ca, axis=-1), jnp.stack(cb, axis=-1), radius)


def margins_at(robot: Robot, cam: Camera, view: View, q: Array, border_px, *, indices: bool = False) -> Margins:
    """The image, occlusion and clearance margins at ``q`` ``(n,)`` (one FK pass)."""
    q = jnp.asarray(q)
    if view.scene is None:
        if indices:
            m, k = visibility.worst_point(robot, cam, view.image, q, border_px)
        else:
            m, k = visibility.min_margin_at(robot, cam, view.image, q, border_px), jnp.int32(-1)
        inf = jnp.full((), jnp.inf, m.dtype)
        return Margins(m, inf, inf, k, jnp.int32(-1), jnp.zeros((), bool))
    segs, T_0_cam = _fk(robot, view, q)
    T_cam_0 = se3.rt_inverse(T_0_cam)
    X, Y, Z = view.image[1]
    pixel = [point_margin(cam, *se3.rt_apply(T_cam_0, X[k], Y[k], Z[k]), border_px) for k in range(X.shape[0])]
    if indices:
        image, vertex = visibility.first_least(pixel)
    else:
        image, vertex = functools.reduce(jnp.minimum, pixel), jnp.int32(-1)
    occ, clr, _, _, _, own = _workcell(robot, view, segs, T_0_cam)
    own_min = None if own is None or own.shape[0] == 0 else jnp.min(own)
    clearance = jnp.min(clr) if own_min is None else jnp.minimum(jnp.min(clr), own_min)
    by_self = jnp.zeros((), bool)
    if indices:
        occlusion, occluded = _first_min(occ)
        if own_min is not None:  # a tie reads as the obstacle's
            by_self = own_min < jnp.min(clr)
    else:
        occlusion, occluded = jnp.min(occ), jnp.int32(-1)
    return Margins(image, occlusion, clearance, vertex, occluded, by_self)


def binding(m: Margins) -> Array:
    """The binding margin (module notes): ``min(image_px, PX_PER_M * occlusion_m, PX_PER_M * clearance_m)``."""
    return jnp.minimum(m.image_px, PX_PER_M * jnp.minimum(m.occlusion_m, m.clearance_m))


def cause(m: Margins) -> Array:
    """The ``Cause`` of an infeasible configuration (``NONE`` where feasible); the image first,
    then occlusion, then collision (a self-collision where a pair of the arm's own parts gives
    the clearance, ``margins_at(..., indices=True)``) where several fail."""
    hit = jnp.where(m.self_collision, Cause.SELF_COLLISION, Cause.COLLISION)
    return jnp.where(m.image_px < 0, Cause.IMAGE, jnp.where(
        m.occlusion_m < 0, Cause.OCCLUSION, jnp.where(m.clearance_m < 0, hit, Cause.NONE))).astype(jnp.int32)


def min_margin_at(robot: Robot, cam: Camera, view: View, q: Array, border_px) -> Array:
    """The binding margin ``()`` at ``q``: ``>= 0`` where ``q`` is feasible (module notes);
    without a scene, ``vision.visibility.min_margin_at`` (px)."""
    if view.scene is None:
        return visibility.min_margin_at(robot, cam, view.image, q, border_px)
    return binding(margins_at(robot, cam, view, q, border_px))


class PathMargins(NamedTuple):
    """A sampled path's margins: ``min_margin`` the least pixel margin (px) and
    ``min_occlusion_m``, ``min_clearance_m`` the least scene margins (m; ``inf`` without a
    scene) over the valid samples; ``first_violation`` the first valid sample where any is
    ``< 0`` (``-1``: none), its ``cause`` (a ``Cause``) and ``vertex`` (the point that leaves the
    image or is hidden, ``-1`` for a collision or none)."""

    min_margin: Array
    first_violation: Array
    vertex: Array
    min_occlusion_m: Array
    min_clearance_m: Array
    cause: Array

    @property
    def feasible(self) -> Array:
        return (self.min_margin >= 0) & (self.min_occlusion_m >= 0) & (self.min_clearance_m >= 0)


def path_margins(robot: Robot, cam: Camera, view: View, q_at, S: int, border_px, valid: Array | None = None) -> PathMargins:
    """``vision.visibility.path_margins`` with the scene's margins: one pass over the ``S``
    samples that keeps, per sample, the margins and which point and constraint attain them
    (``margins_at(..., indices=True)``), so the first violation, its cause and point are read
    from those arrays. (Re-evaluating the first failing block for them, as the image alone does,
    put a second copy of the scene's kernel, the program's largest part, in every path check.)"""
    if view.scene is None:
        pm = visibility.path_margins(robot, cam, view.image, q_at, S, border_px, valid)
        inf = jnp.full((), jnp.inf, pm.min_margin.dtype)
        c = jnp.where(pm.first_violation >= 0, Cause.IMAGE, Cause.NONE).astype(jnp.int32)
        return PathMargins(pm.min_margin, pm.first_violation, pm.vertex, inf, inf, c)
    if valid is None:
        valid = jnp.ones((S,), bool)
    idx = jnp.arange(S, dtype=jnp.int32)
    ms = map_samples(lambda i: margins_at(robot, cam, view, q_at(i), border_px, indices=True), idx)
    # Each array is read by its own reduction: computed once, in a loop of its own (rule 10).
    img = jnp.where(valid, materialize(ms.image_px), jnp.inf)
    occ = jnp.where(valid, materialize(ms.occlusion_m), jnp.inf)
    clr = jnp.where(valid, materialize(ms.clearance_m), jnp.inf)
    bad = jnp.minimum(img, PX_PER_M * jnp.minimum(occ, clr)) < 0
    k = jnp.argmax(bad).astype(jnp.int32)
    found = bad[k]
    at = Margins(img[k], occ[k], clr[k], ms.vertex[k], ms.occluded_vertex[k], ms.self_collision[k])
    why = cause(at)
    vertex = jnp.where(why == Cause.IMAGE, at.vertex, jnp.where(why == Cause.OCCLUSION, at.occluded_vertex, -1))
    return PathMargins(
        min_margin=jnp.min(img),
        first_violation=jnp.where(found, k, -1),
        vertex=jnp.where(found, vertex, -1).astype(jnp.int32),
        min_occlusion_m=jnp.min(occ),
        min_clearance_m=jnp.min(clr),
        cause=jnp.where(found, why, Cause.NONE).astype(jnp.int32),
    )
