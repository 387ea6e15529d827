"""Any arm: modified DH, general chains and URDF files, the new catalogue arms, IK families.

Every FK and Jacobian is compared with the float64 numpy chain of ``helpers.np_dh_frames``
(explicit 4x4 products) and with finite differences; URDF files built from the DH tables
(``tests/data``) must give the DH arm's FK.
"""

from __future__ import annotations

import pathlib
import xml.etree.ElementTree as ET

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import dh_to_urdf, np_fk, np_random_transform, np_vee, random_q

import jaxvis as jv
from jaxvis.kinematics.robot import fk_frames, joint_axes, link_lengths
from jaxvis.planning.ibvs.robot import camera_jacobian
from jaxvis.vision.visibility import min_margin_at, prepare_view

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
CATALOGUE = {
    "crs_a465": jv.robots.crs_a465, "puma560": jv.robots.puma560, "ur3e": jv.robots.ur3e, "ur5e": jv.robots.ur5e,
    "ur10e": jv.robots.ur10e, "ur16e": jv.robots.ur16e, "panda": jv.robots.panda,
}


def _random_chain(rng, n=6) -> jv.Robot:
    """A chain with generic origins (no entry folds) and generic axes, a base and a tool."""
    T = np.stack([np_random_transform(rng, 0.3) for _ in range(n)])
    axis = rng.normal(size=(n, 3))
    return jv.Robot.from_chain(T, axis, offset=rng.uniform(-1, 1, n), T_base=np_random_transform(rng),
                               T_tool=np_random_transform(rng, 0.1), name="random chain")


def _fd_jacobian(robot, q, h=1e-6):
    """Geometric Jacobian of the numpy FK by central differences: ``[dp/dq; vee(dR/dq R^T)]``."""
    T0 = np_fk(robot, q)
    cols = []
    for i in range(robot.n):
        dq = np.zeros(robot.n)
        dq[i] = h
        Tp, Tm = np_fk(robot, q + dq), np_fk(robot, q - dq)
        dT = (Tp - Tm) / (2 * h)
        W = dT[:3, :3] @ T0[:3, :3].T
        cols.append(np.concatenate([dT[:3, 3], np_vee(0.5 * (W - W.T))]))
    return np.stack(cols, axis=1)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CATALOGUE))
def test_catalogue_fk_and_jacobian_against_numpy(name, rng):
    robot = CATALOGUE[name]()
    fk, jac = jax.jit(jv.fk), jax.jit(jv.jacobian)
    for _ in range(5):
        q = random_q(rng, robot)
        np.testing.assert_allclose(np.asarray(fk(robot, q)), np_fk(robot, q), atol=1e-12)
        np.testing.assert_allclose(np.asarray(jac(robot, q)), _fd_jacobian(robot, q), atol=1e-7)


def test_known_poses_at_zero():
    # UR5e stretched along -x (UR's DH: flange at (a2 + a3, -(d4 + d6), d1 - d5)); Panda flange
    # above the base, pointing down, at (0.088, 0, 0.926) (the maker's zero configuration).
    T = np.asarray(jv.fk(jv.robots.ur5e(), np.zeros(6)))
    np.testing.assert_allclose(T[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-12)
    T = np.asarray(jv.fk(jv.robots.panda(), np.zeros(7)))
    np.testing.assert_allclose(T[:3, 3], [0.088, 0.0, 0.926], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_generic_chain_fk_jacobian_frames_and_axes(rng):
    robot = _random_chain(rng)
    assert robot.convention == "chain" and robot.n == 6 and robot.d is None
    for _ in range(5):
        q = rng.uniform(-3, 3, 6)
        np.testing.assert_allclose(np.asarray(jv.fk(robot, q)), np_fk(robot, q), atol=1e-12)
        np.testing.assert_allclose(np.asarray(jv.jacobian(robot, q)), _fd_jacobian(robot, q), atol=1e-7)
        # joint_axes: each axis passes through the joint frame's origin along R_frame @ axis
        from helpers import np_dh_frames

        F = np_dh_frames(robot, q)
        z, o, T_last = joint_axes(robot, q)
        for i in range(6):
            Fi = F[i] @ np.vstack([np.hstack([np.reshape(robot.R_joint[i], (3, 3)),
                                              np.asarray(robot.p_joint[i])[:, None]]), [0, 0, 0, 1]])
            np.testing.assert_allclose(np.asarray(z[i]), Fi[:3, :3] @ np.asarray(robot.axis[i]), atol=1e-12)
            np.testing.assert_allclose(np.asarray(o[i]), Fi[:3, 3], atol=1e-12)
        np.testing.assert_allclose(np.asarray(fk_frames(robot, q)), F, atol=1e-12)
        np.testing.assert_allclose(np.asarray(jv.se3.rt_to_matrix(T_last)), F[-1], atol=1e-12)


def test_link_lengths_bound_the_distance_between_joint_axes(rng):
    # link_lengths[i] is the fixed distance from joint i's axis point to joint i+1's (to the flange)
    for robot in (jv.robots.ur5e(), jv.robots.panda(), _random_chain(rng), jv.robots.puma560()):
        L = np.asarray(link_lengths(robot))
        for _ in range(3):
            q = random_q(rng, robot) if robot.convention != "chain" else rng.uniform(-3, 3, robot.n)
            _, o, T_last = joint_axes(robot, q)
            o = np.vstack([np.asarray(o), np.asarray(jv.se3.rt_to_matrix(T_last))[:3, 3]])
            np.testing.assert_allclose(np.linalg.norm(np.diff(o, axis=0), axis=1), L, atol=1e-12)


def test_modified_dh_matches_its_standard_form(rng):
    # The Puma's standard table rewritten in Craig's form (alpha and a shift down one row, the
    # last row's alpha and a move into T_tool) is the same arm.
    std = jv.robots.puma560()
    d, a, al = np.asarray(std.d), np.asarray(std.a), np.asarray(std.alpha)
    tool = np.asarray(jv.fk(jv.Robot.from_dh([0.0], [a[-1]], [al[-1]]), [0.0]))
    mdh = jv.Robot.from_dh(d, np.r_[0.0, a[:-1]], np.r_[0.0, al[:-1]], qlim=std.qlim, convention="modified",
                           T_tool=tool)
    for _ in range(5):
        q = random_q(rng, std)
        np.testing.assert_allclose(np.asarray(jv.fk(mdh, q)), np.asarray(jv.fk(std, q)), atol=1e-12)
        np.testing.assert_allclose(np.asarray(jv.jacobian(mdh, q)), np.asarray(jv.jacobian(std, q)), atol=1e-12)
    with pytest.raises(ValueError, match="convention: must be 'standard' or 'modified'"):
        jv.Robot.from_dh(d, a, al, convention="craig")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5e", "ur10e", "panda", "crs_a465"])
def test_urdf_files_give_the_dh_arms_fk(name, rng):
    dh = CATALOGUE[name]()
    chain = jv.Robot.from_urdf(DATA / f"{name}.urdf")
    assert chain.convention == "chain" and chain.n == dh.n
    np.testing.assert_allclose(np.asarray(chain.qlim), np.asarray(dh.qlim))
    np.testing.assert_allclose(np.asarray(chain.qd_max), np.asarray(dh.qd_max))
    assert np.isinf(np.asarray(chain.qdd_max)).all()  # URDF has no accelerations
    # the same text from a string; the files are what helpers.dh_to_urdf writes today
    assert (DATA / f"{name}.urdf").read_text() == dh_to_urdf(dh)
    fk, jac = jax.jit(jv.fk), jax.jit(jv.jacobian)
    for _ in range(5):
        q = random_q(rng, dh)
        np.testing.assert_allclose(np.asarray(fk(chain, q)), np.asarray(fk(dh, q)), atol=1e-12)
        np.testing.assert_allclose(np.asarray(jac(chain, q)), np.asarray(jac(dh, q)), atol=1e-12)


@pytest.mark.parametrize("name", sorted(CATALOGUE))
def test_as_chain_is_the_same_arm(name, rng):
    dh = CATALOGUE[name](T_base=np_random_transform(rng), T_tool=np_random_transform(rng, 0.1),
                         offset=rng.uniform(-1, 1, CATALOGUE[name]().n))
    chain = dh.as_chain()
    assert chain.convention == "chain" and chain.as_chain() is chain
    for _ in range(3):
        q = random_q(rng, dh)
        np.testing.assert_allclose(np.asarray(jv.fk(chain, q)), np_fk(dh, q), atol=1e-12)
        np.testing.assert_allclose(np.asarray(jv.jacobian(chain, q)), np.asarray(jv.jacobian(dh, q)), atol=1e-12)


def test_urdf_chain_between_named_links_folds_fixed_joints(rng):
    text = (DATA / "ur5e.urdf").read_text()
    full = jv.Robot.from_urdf(text)
    # stopping at link4 leaves three joints; the fixed joint and the later links are ignored
    part = jv.Robot.from_urdf(text, tip_link="link3")
    assert part.n == 3
    q = random_q(rng, full)
    np.testing.assert_allclose(np.asarray(fk_frames(part, q[:3]))[-1], np.asarray(fk_frames(full, q))[3], atol=1e-12)
    # a chain that starts at link2: joints 3..6, with the flange's fixed joint in T_tool
    tail = jv.Robot.from_urdf(text, base_link="link2")
    F = np.asarray(fk_frames(full, q))
    np.testing.assert_allclose(F[2] @ np.asarray(jv.fk(tail, q[2:])), np.asarray(jv.fk(full, q)), atol=1e-12)
    # fixed joints in the middle of the chain fold into the next joint's origin
    mid = text.replace('<child link="link3"/>', '<child link="link2b"/>', 1)
    mid = mid.replace('<link name="link3"/>', '<link name="link3"/>\n  <link name="link2b"/>\n  <joint name="fix" type="fixed">'
                      '<origin xyz="0.01 0.02 0.03" rpy="0.1 0.2 0.3"/><parent link="link2b"/><child link="link3"/></joint>')
    bent = jv.Robot.from_urdf(mid)
    T_fix = jv.kinematics.urdf.origin_transform([0.01, 0.02, 0.03], [0.1, 0.2, 0.3])
    F_full, F_bent = np.asarray(fk_frames(full, q)), np.asarray(fk_frames(bent, q))
    # the fixed joint sits between joint 3's child and joint 4: frame 4 moves by it, 3 does not
    np.testing.assert_allclose(F_bent[3], F_full[3], atol=1e-12)
    np.testing.assert_allclose(F_bent[4], F_full[3] @ T_fix @ np.linalg.inv(F_full[3]) @ F_full[4], atol=1e-12)
    assert not np.allclose(F_bent[4], F_full[4])


MALFORMED = [
    ("<robot", "not valid XML"),
    ('<robt name="x"/>', "root element must be <robot>"),
    ('<robot name="x"/>', "no <link> elements"),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="c"/>'
     '<limit lower="-1" upper="1"/></joint></robot>', "joint 'j': <child link='c'> names no <link>"),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="prismatic"><parent link="a"/><child link="b"/>'
     '<limit lower="-1" upper="1"/></joint></robot>', "joint 'j': type 'prismatic' is not supported"),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<mimic joint="k"/><limit lower="-1" upper="1"/></joint></robot>', "joint 'j': <mimic> joints are not supported"),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '</joint></robot>', "joint 'j': a revolute joint needs <limit"),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<origin xyz="0 0"/><limit lower="-1" upper="1"/></joint></robot>', "joint 'j': <origin xyz='0 0'> must be 3"),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<axis xyz="0 0 0"/><limit lower="-1" upper="1"/></joint></robot>', "joint 'j': <axis xyz> is zero"),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<limit lower="1" upper="-1"/></joint></robot>', "out of order"),
    ('<robot><link name="a"/><link name="b"/><link name="c"/>'
     '<joint name="j" type="continuous"><parent link="a"/><child link="b"/></joint>'
     '<joint name="k" type="continuous"><parent link="a"/><child link="c"/></joint></robot>',
     "link 'a' branches into joints j, k: give tip_link"),
    ('<robot><link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="a"/><child link="b"/>'
     '</joint></robot>', "no revolute or continuous joint"),
    ('<robot><link name="a"/><link name="b"/></robot>', "2 root links"),
]


def _collision(*shapes) -> str:
    return "".join(f"<collision><origin xyz='0 0 0.1'/><geometry>{g}</geometry></collision>" for g in shapes)


def _shaped_urdf(shapes: dict) -> str:
    """The UR5e's file with ``<collision>`` shapes on the named links (a tool link fixed to the
    flange among them)."""
    text = (DATA / "ur5e.urdf").read_text()
    for link, geo in shapes.items():
        text = text.replace(f'<link name="{link}"/>', f'<link name="{link}">{_collision(*geo)}</link>')
    return text


def test_urdf_collision_shapes_give_the_link_radii():
    """Body k (the links joint k moves, with those fixed to them) gets the largest radius of its
    links' primitive shapes; a body of meshes alone the default; no shapes at all: ``None``."""
    root = ET.fromstring((DATA / "ur5e.urdf").read_text())
    links = [el.get("name") for el in root.iter("link")]
    child = {el.get("name"): el.find("child").get("link") for el in root.iter("joint")}
    chain = jv.kinematics.urdf.read_chain((DATA / "ur5e.urdf").read_text())
    bodies = [child[j] for j in chain.joint_names]  # each moving joint's child link
    tip = links[-1]
    assert tip not in bodies  # the flange, fixed to body 6
    text = _shaped_urdf({
        bodies[0]: ['<cylinder radius="0.075" length="0.2"/>'],
        bodies[1]: ['<cylinder radius="0.06" length="0.4"/>', '<sphere radius="0.08"/>'],  # the largest: 0.08
        bodies[2]: ['<box size="0.5 0.06 0.08"/>'],  # the half diagonal across 0.06 x 0.08: 0.05
        bodies[3]: ['<mesh filename="package://x/wrist1.stl"/>'],  # a mesh alone: the default
        bodies[4]: ['<capsule radius="0.045" length="0.1"/>'],
        bodies[5]: ['<sphere radius="0.04"/>'],
        tip: ['<box size="0.1 0.1 0.1"/>'],  # a tool on body 6: sqrt(2) 0.05
        links[0]: ['<cylinder radius="0.2" length="0.1"/>'],  # the base moves with no joint: not a body
    })
    r = jv.Robot.from_urdf(text)
    want = [0.075, 0.08, 0.05, jv.kinematics.robot.LINK_RADIUS_M, 0.045, np.hypot(0.1, 0.1) / 2]
    np.testing.assert_allclose(np.asarray(r.link_radius_m), want, rtol=0, atol=1e-15)
    # The arm's body reads them: the scene's capsules are these radii.
    np.testing.assert_allclose(np.asarray(jv.scene.body.link_radii(r)), want, atol=1e-15)
    # The user's radii win; a file without primitive shapes gives none (the default on every link).
    np.testing.assert_allclose(np.asarray(jv.Robot.from_urdf(text, link_radius_m=0.05).link_radius_m), 0.05)
    assert jv.Robot.from_urdf(_shaped_urdf({bodies[2]: ['<mesh filename="a.stl"/>']})).link_radius_m is None
    # A closed-form arm made from the file keeps them.
    np.testing.assert_allclose(np.asarray(jv.prefer_closed_form(r).link_radius_m), want, atol=1e-15)


@pytest.mark.parametrize("geo, message", [
    ('<cylinder length="0.2"/>', "link 'L': <cylinder> in <collision> 0 has no radius"),
    ('<sphere radius="-0.1"/>', "link 'L': <sphere> in <collision> 0: the radius must be positive"),
    ('<sphere radius="wide"/>', "link 'L': <sphere radius='wide'> must be 1 numbers"),
    ('<box size="0.1 0.2"/>', "link 'L': <box size='0.1 0.2'> must be 3 finite numbers"),
    ('<cone radius="0.1"/>', "link 'L': <cone> in <collision> 0 is no URDF shape"),
    ('', "link 'L': <collision> 0 needs one shape in its <geometry>, got 0"),
])
def test_malformed_collision_shapes_name_the_link(geo, message):
    text = ('<robot name="x"><link name="a"/><link name="L">' + _collision(geo) + '</link>'
            '<joint name="j" type="continuous"><parent link="a"/><child link="L"/></joint></robot>')
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        jv.Robot.from_urdf(text)


@pytest.mark.parametrize("text, message", MALFORMED)
def test_malformed_urdf_names_the_element(text, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        jv.Robot.from_urdf(text)


def test_urdf_links_and_files(tmp_path):
    text = (DATA / "panda.urdf").read_text()
    with pytest.raises(ValueError, match="tip_link: no <link name='hand'>"):
        jv.Robot.from_urdf(text, tip_link="hand")
    with pytest.raises(ValueError, match="does not descend from base_link 'link5'"):
        jv.Robot.from_urdf(text, base_link="link5", tip_link="link2")
    with pytest.raises(ValueError, match="urdf: cannot read"):
        jv.Robot.from_urdf(str(tmp_path / "missing.urdf"))
    # continuous joints: two turns each way
    cont = text.replace('type="revolute"', 'type="continuous"')
    r = jv.Robot.from_urdf(cont)
    np.testing.assert_allclose(np.asarray(r.qlim), np.tile([-2 * np.pi, 2 * np.pi], (7, 1)))


def test_chain_robots_through_visibility_and_the_servo_jacobian(rng):
    dh, chain = jv.robots.ur5e(), jv.Robot.from_urdf(DATA / "ur5e.urdf")
    cam = jv.cameras.xc_hr70(focal_mm=3.0)
    T_ee_cam = np_random_transform(rng, 0.05)
    for _ in range(3):
        q = random_q(rng, dh)
        np.testing.assert_allclose(np.asarray(camera_jacobian(chain, T_ee_cam, q)),
                                   np.asarray(camera_jacobian(dh, T_ee_cam, q)), atol=1e-12)
        # a target placed 0.4 m in front of the camera: the same margin through both models
        T_base_cam = np_fk(dh, q) @ T_ee_cam
        T_obj = T_base_cam @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.4], [0, 0, 0, 1.0]])
        pts = np.asarray(jv.box_vertices(np.zeros(3), 0.05))
        m = [float(min_margin_at(r, cam, prepare_view(r, jnp.asarray(T_ee_cam), jnp.asarray(T_obj), jnp.asarray(pts)),
                                 jnp.asarray(q), 0.0)) for r in (dh, chain)]
        assert m[0] > 0 and m[0] == pytest.approx(m[1], abs=1e-9)
    # the 7-joint Panda (modified DH) and its URDF: the same servo Jacobian, (6, 7)
    p_dh, p_chain = jv.robots.panda(), jv.Robot.from_urdf(DATA / "panda.urdf")
    q = random_q(rng, p_dh)
    J = np.asarray(camera_jacobian(p_dh, T_ee_cam, q))
    assert J.shape == (6, 7)
    np.testing.assert_allclose(np.asarray(camera_jacobian(p_chain, T_ee_cam, q)), J, atol=1e-12)


def test_ik_family_from_the_geometry_and_clear_refusals():
    assert jv.ik_family(jv.robots.crs_a465()) == "spherical_wrist"
    assert jv.ik_family(jv.robots.puma560()) == "spherical_wrist"
    assert jv.ik_family(jv.Robot.from_urdf(DATA / "crs_a465.urdf")) == "spherical_wrist"
    for make in (jv.robots.ur3e, jv.robots.ur5e, jv.robots.ur10e, jv.robots.ur16e):
        assert jv.ik_family(make()) == "three_parallel"
    assert jv.ik_family(jv.Robot.from_urdf(DATA / "ur5e.urdf")) == "three_parallel"
    assert jv.ik_family(jv.robots.panda()) == "redundant"
    # an offset wrist (a5 != 0): the axes no longer meet, so no closed form claims it
    bent = jv.robots.crs_a465(a=[0.0, 0.3048, 0.0, 0.0, 0.05, 0.0])
    assert jv.ik_family(bent) == "general"
    T = np.asarray(jv.fk(jv.robots.ur5e(), np.full(6, 0.3)))
    jv.ik(jv.robots.ur5e(), T)  # three parallel axes in UR's DH: solved in closed form
    # chains (their URDFs as read, before prefer_closed_form): the numeric solver, visibly
    for robot in (jv.Robot.from_urdf(DATA / "ur5e.urdf"), jv.Robot.from_urdf(DATA / "crs_a465.urdf"),
                  jv.Robot.from_urdf(DATA / "panda.urdf")):
        assert jv.ik_solver(robot) == "numeric"
    assert jv.ik_solver(jv.robots.ur5e()) == "three_parallel"
    assert jv.ik_solver(jv.robots.panda()) == "free_q7"  # its maker's modified DH table
    # alpha says spherical wrist but a5 != 0: refused by name, with the way out
    with pytest.raises(ValueError, match=r"robot\.a\[4\]: must be 0 for a spherical wrist.*numeric_ik"):
        jv.ik(bent, T)


class _FakeSE3:
    """What jaxvis reads of a spatialmath ``SE3``: a ``.A`` matrix and no ``.shape``."""

    def __init__(self, T):
        self.A = np.asarray(T)


def test_pose_objects_are_read_at_the_host_edge(rng):
    T = np_random_transform(rng)
    r = jv.robots.crs_a465(T_base=_FakeSE3(T), T_tool=_FakeSE3(np.eye(4)))
    np.testing.assert_allclose(np.asarray(r.T_base), T)
    np.testing.assert_array_equal(jv.se3.pose_array([1.0]), [1.0])
    sm = pytest.importorskip("spatialmath")
    r = jv.robots.crs_a465(T_base=sm.SE3.Rx(0.3) * sm.SE3(0.1, 0.2, 0.3))
    np.testing.assert_allclose(np.asarray(r.T_base), (sm.SE3.Rx(0.3) * sm.SE3(0.1, 0.2, 0.3)).A)


def test_from_toolbox(rng):
    rtb = pytest.importorskip("roboticstoolbox")
    for model, ours in ((rtb.models.DH.Puma560(), jv.robots.puma560()), (rtb.models.DH.Panda(), None)):
        r = jv.Robot.from_toolbox(model)
        for _ in range(3):
            q = random_q(rng, r)
            np.testing.assert_allclose(np.asarray(jv.fk(r, q)), model.fkine(q).A, atol=1e-10)
            if ours is not None:
                np.testing.assert_allclose(np.asarray(jv.fk(r, q)), np.asarray(jv.fk(ours, q)), atol=1e-10)


@pytest.mark.slow
def test_chain_robot_is_a_pytree_that_jits_once(rng):
    robot = _random_chain(rng)
    leaves, tree = jax.tree_util.tree_flatten(robot)
    assert len(leaves) == 7  # offset, qlim, qd_max, qdd_max, T_base, T_tool, p_joint (d, a are None)
    moved = jax.tree_util.tree_unflatten(tree, [x + 0.0 for x in leaves])
    f = jax.jit(lambda r, q: jv.fk(r, q))
    q = rng.uniform(-1, 1, 6)
    np.testing.assert_array_equal(np.asarray(f(robot, q)), np.asarray(f(moved, q)))
    assert f._cache_size() == 1  # p_joint is traced: other lengths reuse the executable
    f(jax.tree_util.tree_unflatten(tree, [x * 1.01 for x in leaves]), q)
    assert f._cache_size() == 1


@pytest.mark.parametrize("source", ["ur5e", "ur10e", "crs_a465", "panda", "random", "random7"])
def test_as_dh_is_the_same_arm(source, rng):
    """Any chain as a standard DH table: the same FK (to rounding) at random configurations,
    including generic chains whose axes neither meet nor are parallel."""
    if source.startswith("random"):
        robot = _random_chain(rng, 7 if source == "random7" else 6)
    else:
        robot = jv.Robot.from_urdf(DATA / f"{source}.urdf")
    dh = robot.as_dh()
    assert dh.convention == "standard" and dh.n == robot.n
    for q in [random_q(rng, robot) for _ in range(20)]:
        np.testing.assert_allclose(np_fk(dh, q), np_fk(robot, q), atol=1e-12)


def test_urdf_arms_get_their_closed_form(rng):
    """A URDF of a UR arm or a spherical wrist is solved in closed form once converted
    (``prefer_closed_form``, which also picks the common normals' signs a closed form needs);
    the Panda's becomes modified DH (``test_ik_free_q7`` solves it); an arm with no closed form
    stays as it is."""
    for name, solver in (("ur5e", "three_parallel"), ("ur10e", "three_parallel"), ("crs_a465", "spherical_wrist")):
        chain = jv.Robot.from_urdf(DATA / f"{name}.urdf")
        assert jv.ik_solver(chain) == "numeric"
        dh = jv.prefer_closed_form(chain)
        assert jv.ik_solver(dh) == solver
        for q in [random_q(rng, chain) for _ in range(5)]:
            T = np_fk(chain, q)
            sol = jv.ik(dh, T)
            Q = np.asarray(sol.q)
            d = np.abs(np.angle(np.exp(1j * (Q - q)))).max(-1)
            assert d.min() < 1e-9  # the drawn configuration is among the branches
            for b in np.nonzero(np.asarray(sol.reachable))[0]:
                assert np.abs(np_fk(chain, Q[b]) - T).max() < 1e-9
    panda = jv.Robot.from_urdf(DATA / "panda.urdf")
    assert jv.ik_solver(jv.prefer_closed_form(panda)) == "free_q7"
    two = jv.Robot.from_dh(d=[0.3, 0.0], a=[0.4, 0.3], alpha=[np.pi / 2, 0.0]).as_chain()
    assert jv.prefer_closed_form(two) is two
    ur = jv.robots.ur5e()
    assert jv.prefer_closed_form(ur) is ur
