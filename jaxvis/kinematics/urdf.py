"""Reading a URDF: the serial chain between two links, as plain numbers for ``Robot.from_urdf``.

URDF is XML (the ROS robot description format): ``<link name>`` elements and ``<joint name
type>`` elements with ``<parent link>``, ``<child link>``, ``<origin xyz rpy>`` (the child
joint frame in the parent link's frame; ``rpy`` fixed-axis roll, pitch, yaw, so ``R = Rz(y)
Ry(p) Rx(r)``), ``<axis xyz>`` (default ``1 0 0``) and ``<limit lower upper velocity>``. The
standard library's parser reads it. A link's ``<collision>`` primitives (``cylinder``,
``capsule`` and ``sphere`` radii; a ``box``'s half diagonal across its two shorter sides) give
the radius of the capsule that stands for its body (``Chain.link_radius_m``; a mesh says
nothing here, and the shapes' placement is not read: jaxvis's capsules run joint to joint).
Everything else in the file (visuals, inertias, transmissions, gazebo tags) is ignored.
Errors name the element and what is wrong with it.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from typing import NamedTuple

import numpy as np

_MOVING = ("revolute", "continuous")
#: Limits given to a continuous joint: two turns, as a UR arm's wrists allow.
CONTINUOUS_LIMIT = 2 * np.pi


class Chain(NamedTuple):
    """A serial chain read from a URDF (float64 numpy, m and rad)."""

    name: str
    joint_names: tuple
    T_joint: np.ndarray  # (n, 4, 4) joint i's origin in joint i-1's frame (fixed joints folded in)
    axis: np.ndarray  # (n, 3) unit axes, each in its joint's frame
    qlim: np.ndarray  # (n, 2)
    qd_max: np.ndarray  # (n,), inf where the file gives none
    T_tip: np.ndarray  # (4, 4) tip link in the last joint's frame (the fixed joints after it)
    # (n,) m: per moving joint, the capsule radius of the links it moves (its child and what
    # fixed joints attach to it, up to the next moving joint; ``collision_radius``), NaN for a
    # body without primitive shapes; ``None`` where no body has any.
    link_radius_m: np.ndarray | None = None


def _numbers(joint: str, el, attr: str, default: str, count: int, what: str = "joint") -> np.ndarray:
    text = default if el is None else el.get(attr, default)
    try:
        vals = np.array([float(x) for x in text.split()])
    except ValueError:
        raise ValueError(f"{what} {joint!r}: <{el.tag} {attr}={text!r}> must be {count} numbers") from None
    if vals.shape != (count,) or not np.isfinite(vals).all():
        raise ValueError(f"{what} {joint!r}: <{el.tag} {attr}={text!r}> must be {count} finite numbers")
    return vals


def collision_radius(link) -> float | None:
    """The radius (m) of a capsule around the ``<link>`` element's primitive collision shapes
    (the largest over them), or ``None`` where it has none (no ``<collision>``, or meshes)."""
    name, radius = link.get("name"), None
    for k, col in enumerate(link.findall("collision")):
        geo = col.find("geometry")
        shapes = [] if geo is None else list(geo)
        if len(shapes) != 1:
            raise ValueError(f"link {name!r}: <collision> {k} needs one shape in its <geometry>, got {len(shapes)}")
        shape = shapes[0]
        if shape.tag in ("cylinder", "capsule", "sphere"):
            if shape.get("radius") is None:
                raise ValueError(f"link {name!r}: <{shape.tag}> in <collision> {k} has no radius")
            r = _numbers(name, shape, "radius", "", 1, "link")[0]
        elif shape.tag == "box":
            if shape.get("size") is None:
                raise ValueError(f"link {name!r}: <box> in <collision> {k} has no size")
            a, b, _ = np.sort(_numbers(name, shape, "size", "", 3, "link"))
            r = float(np.hypot(a, b)) / 2
        elif shape.tag == "mesh":
            continue
        else:
            raise ValueError(f"link {name!r}: <{shape.tag}> in <collision> {k} is no URDF shape "
                             "(box, cylinder, sphere, capsule or mesh)")
        if not r > 0:
            raise ValueError(f"link {name!r}: <{shape.tag}> in <collision> {k}: the radius must be positive, got {r:g}")
        radius = r if radius is None else max(radius, r)
    return radius


def origin_transform(xyz, rpy) -> np.ndarray:
    """``(4, 4)`` of a URDF ``<origin>``: translation ``xyz``, rotation ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    T = np.eye(4)
    T[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                 [-sp, cp * sr, cp * cr]]
    T[:3, 3] = xyz
    return T


def _parse(source) -> ET.Element:
    text = source
    if isinstance(source, os.PathLike) or (isinstance(source, str) and not source.lstrip().startswith("<")):
        try:
            with open(source, encoding="utf-8") as f:
                text = f.read()
        except OSError as e:
            raise ValueError(f"urdf: cannot read {str(source)!r}: {e.strerror}") from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise ValueError(f"urdf: not valid XML ({e})") from None
    if root.tag != "robot":
        raise ValueError(f"urdf: the root element must be <robot>, got <{root.tag}>")
    return root


def read_chain(source, base_link: str | None = None, tip_link: str | None = None) -> Chain:
    """The chain from ``base_link`` to ``tip_link`` of the URDF ``source`` (a path or XML text)."""
    root = _parse(source)
    links, link_el = [], {}
    for el in root.findall("link"):
        name = el.get("name")
        if not name:
            raise ValueError("urdf: a <link> has no name")
        links.append(name)
        link_el[name] = el
    if not links:
        raise ValueError("urdf: no <link> elements")
    joints, parent_of = {}, {}  # joint name -> element; child link -> joint name
    for el in root.findall("joint"):
        jn = el.get("name")
        if not jn:
            raise ValueError("urdf: a <joint> has no name")
        for tag in ("parent", "child"):
            sub = el.find(tag)
            if sub is None or not sub.get("link"):
                raise ValueError(f"joint {jn!r}: missing <{tag} link=...>")
            if sub.get("link") not in links:
                raise ValueError(f"joint {jn!r}: <{tag} link={sub.get('link')!r}> names no <link> of the file")
        child = el.find("child").get("link")
        if child in parent_of:
            raise ValueError(f"joint {jn!r}: link {child!r} is already the child of joint {parent_of[child]!r} "
                             "(a URDF is a tree)")
        joints[jn], parent_of[child] = el, jn
    roots = [ln for ln in links if ln not in parent_of]
    if base_link is None:
        if len(roots) != 1:
            raise ValueError(f"urdf: {len(roots)} root links ({', '.join(roots) or 'a loop'}): give base_link")
        base_link = roots[0]
    elif base_link not in links:
        raise ValueError(f"base_link: no <link name={base_link!r}> in the file")
    if tip_link is None:
        tip_link = base_link
        while True:
            kids = [jn for jn, el in joints.items() if el.find("parent").get("link") == tip_link]
            if not kids:
                break
            if len(kids) > 1:
                raise ValueError(f"urdf: link {tip_link!r} branches into joints {', '.join(kids)}: give tip_link")
            tip_link = joints[kids[0]].find("child").get("link")
    elif tip_link not in links:
        raise ValueError(f"tip_link: no <link name={tip_link!r}> in the file")
    path, link = [], tip_link  # joints from the base to the tip
    while link != base_link:
        if link not in parent_of:
            raise ValueError(f"tip_link: {tip_link!r} does not descend from base_link {base_link!r}")
        path.append(parent_of[link])
        link = joints[parent_of[link]].find("parent").get("link")
    path.reverse()

    names, T_joint, axes, qlim, qd, radii = [], [], [], [], [], []
    pending = np.eye(4)  # fixed joints since the last moving one
    for jn in path:
        el = joints[jn]
        kind = el.get("type")
        r = collision_radius(link_el[el.find("child").get("link")])
        if kind == "fixed" and names and r is not None:  # a link fixed to the last moving body
            radii[-1] = r if np.isnan(radii[-1]) else max(radii[-1], r)
        if el.find("mimic") is not None:
            raise ValueError(f"joint {jn!r}: <mimic> joints are not supported (each joint must move on its own)")
        org = el.find("origin")
        T = pending @ origin_transform(_numbers(jn, org, "xyz", "0 0 0", 3), _numbers(jn, org, "rpy", "0 0 0", 3))
        if kind == "fixed":
            pending = T
            continue
        if kind not in _MOVING:
            raise ValueError(f"joint {jn!r}: type {kind!r} is not supported (jaxvis arms are revolute: revolute, "
                             "continuous or fixed joints)")
        ax = _numbers(jn, el.find("axis"), "xyz", "1 0 0", 3)
        if np.linalg.norm(ax) < 1e-9:
            raise ValueError(f"joint {jn!r}: <axis xyz> is zero")
        lim = el.find("limit")
        if kind == "revolute":
            if lim is None or lim.get("lower") is None or lim.get("upper") is None:
                raise ValueError(f"joint {jn!r}: a revolute joint needs <limit lower=... upper=...>")
            lo, hi = (_numbers(jn, lim, k, "0", 1)[0] for k in ("lower", "upper"))
            if lo >= hi:
                raise ValueError(f"joint {jn!r}: <limit lower={lo:g} upper={hi:g}> out of order")
        else:
            lo, hi = -CONTINUOUS_LIMIT, CONTINUOUS_LIMIT
        vel = np.inf if lim is None or lim.get("velocity") is None else _numbers(jn, lim, "velocity", "0", 1)[0]
        if not vel > 0:
            raise ValueError(f"joint {jn!r}: <limit velocity={vel:g}> must be positive")
        names.append(jn)
        T_joint.append(T)
        axes.append(ax / np.linalg.norm(ax))
        qlim.append((lo, hi))
        qd.append(vel)
        radii.append(np.nan if r is None else r)
        pending = np.eye(4)
    if not names:
        raise ValueError(f"urdf: no revolute or continuous joint between {base_link!r} and {tip_link!r}")
    radii = np.array(radii)
    return Chain(root.get("name", "robot"), tuple(names), np.array(T_joint), np.array(axes), np.array(qlim),
                 np.array(qd), pending, None if np.isnan(radii).all() else radii)
