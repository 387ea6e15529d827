"""Catalogue of arms, with the source of every number.

The CRS A465 and the Puma 560 are 6R with a spherical wrist, the Universal Robots e-Series arms
have three parallel axes instead, and the Franka Panda has 7 joints (modified DH): ``jaxvis.ik``
solves each in closed form (the Panda's with joint 7 swept over a grid, ``ik_free_q7``), and
``jaxvis.ik_solver`` names the solver an arm gets.

Body radii (``Robot.link_radius_m``, m, body ``k`` the link joint ``k`` moves): the workcell
checks each link as a capsule of that radius around its DH legs (``jaxvis.scene.body``). No maker
publishes such numbers, so every radius here is an *estimate*, rounded up to err on the safe
side: from the collision models commonly fitted to the arm where there are some (the spheres of
5.5 to 6 cm on the Panda's links, the UR5e's 15.2 cm base cylinder and 6 cm shoulder spheres),
from the arm's outline otherwise. A tighter number for your arm is a ``link_radius_m=``
override away (here or in ``jaxvis.Scene``).
"""

from __future__ import annotations

import numpy as np

from jaxvis.kinematics.robot import Robot

_DEG = np.pi / 180.0


def crs_a465(name: str = "CRS-A465", **overrides) -> Robot:
    """The CRS Robotics A465, the arm of the paper's experiment.

    Standard DH (theta offset, d, a, alpha):
    (0, 0.3302, 0, +90), (+90, 0, 0.3048, 0), (+90, 0, 0, +90), (0, 0.3302, 0, -90),
    (0, 0, 0, +90), (0, 0.0762, 0, 0) -- lengths in m, angles in degrees. At ``q = 0`` the
    arm points straight up with the flange at z = 1.0414 m.
    Joint limits +-175, +-90, +-110, +-180, +-105, +-180 deg; maximum speeds 180, 180, 180,
    171, 173, 171 deg/s; maximum accelerations 720, 720, 720, 1430, 1430, 1430 deg/s^2.

    Source: public reconstructions of the arm (the ReaK library's CRS A465 model and the
    robot kinematics catalogue) agree on all of these numbers. No manufacturer manual was
    available to us, so treat them as a well-corroborated reconstruction, not as a datasheet.
    Body radii: 4.5 cm on every link, an estimate (its forearm is about 9 cm across).
    ``overrides`` replace any ``Robot.from_dh`` argument (e.g. ``T_tool``).
    """
    args = dict(
        d=[0.3302, 0.0, 0.0, 0.3302, 0.0, 0.0762],
        a=[0.0, 0.3048, 0.0, 0.0, 0.0, 0.0],
        alpha=np.array([90, 0, 90, -90, 90, 0]) * _DEG,
        offset=np.array([0, 90, 90, 0, 0, 0]) * _DEG,
        qlim=np.array([[-175, 175], [-90, 90], [-110, 110], [-180, 180], [-105, 105], [-180, 180]])
        * _DEG,
        qd_max=np.array([180, 180, 180, 171, 173, 171]) * _DEG,
        qdd_max=np.array([720, 720, 720, 1430, 1430, 1430]) * _DEG,
        name=name,
        link_radius_m=np.full(6, 0.045),
    )
    args.update(overrides)
    return Robot.from_dh(**args)


def puma560(name: str = "Puma 560", **overrides) -> Robot:
    """The Unimation Puma 560, standard DH exactly as the Robotics Toolbox for Python has it.

    d = 0.67183, 0, 0.15005, 0.4318, 0, 0; a = 0, 0.4318, 0.0203, 0, 0, 0 (m);
    alpha = 90, 0, -90, 90, -90, 0; offsets 0 (deg). Limits -160..160, -45..225, -225..45,
    -110..170, -100..100, -266..266 deg (the toolbox's ``models.DH.Puma560``), so users can
    cross-check our FK and IK against it.

    The toolbox gives no speed or acceleration limits; the ones here are *assumed* round
    numbers (180 deg/s and 720 deg/s^2 on every joint), only so that timing works. Body radii
    (estimates, from the arm's outline): 9 cm for the trunk and the shoulder, 7 cm for the
    upper arm, 5 cm for the forearm, 4.5 and 4 cm for the wrist.
    """
    args = dict(
        d=[0.67183, 0.0, 0.15005, 0.4318, 0.0, 0.0],
        a=[0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0],
        alpha=np.array([90, 0, -90, 90, -90, 0]) * _DEG,
        offset=np.zeros(6),
        qlim=np.array(
            [[-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100], [-266, 266]]
        )
        * _DEG,
        qd_max=np.full(6, 180.0) * _DEG,
        qdd_max=np.full(6, 720.0) * _DEG,
        name=name,
        link_radius_m=[0.09, 0.07, 0.05, 0.045, 0.04, 0.04],
    )
    args.update(overrides)
    return Robot.from_dh(**args)


# --------------------------------------------------------------------------- Universal Robots e-Series

# Standard DH of the e-Series, from Universal Robots' support article "Parameters for
# calculations of kinematics and dynamics" (valid for e-Series software 5.1.0): per arm
# (d1, a2, a3, d4, d5, d6) in m, with a1 = a4 = a5 = a6 = d2 = d3 = 0, alpha = (90, 0, 0, 90,
# -90, 0) deg and zero offsets. At q = 0 the arm lies stretched along -x.
_UR_DH = {
    "UR3e": (0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921),
    "UR5e": (0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996),
    "UR10e": (0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655),
    "UR16e": (0.1807, -0.4784, -0.36, 0.17415, 0.11985, 0.11655),
}
# Joint speeds (deg/s, base to wrist 3) from each arm's e-Series technical specifications
# (user manual, "Technical specifications"); every joint's working range is +-360 deg there.
_UR_SPEED_DEG = {
    "UR3e": (180, 180, 180, 360, 360, 360),
    "UR5e": (180, 180, 180, 180, 180, 180),
    "UR10e": (120, 120, 180, 180, 180, 180),
    "UR16e": (120, 120, 180, 180, 180, 180),
}
# Body radii (m, base to wrist 3; estimates, module notes): the base and shoulder housing, the
# upper arm, the forearm, and the three wrist joints. The UR5e's follow its 15.2 cm base and the
# 12 cm shoulder spheres of common collision models, rounded up; the others scale with the
# arm's joint sizes.
_UR_RADIUS_M = {
    "UR3e": (0.065, 0.055, 0.05, 0.045, 0.045, 0.045),
    "UR5e": (0.08, 0.065, 0.06, 0.05, 0.05, 0.05),
    "UR10e": (0.095, 0.08, 0.065, 0.06, 0.06, 0.06),
    "UR16e": (0.095, 0.08, 0.065, 0.06, 0.06, 0.06),
}
#: Universal Robots publish no joint acceleration limits; this *assumed* round number (deg/s^2,
#: every joint) only lets timing work, like the Puma's.
UR_ASSUMED_ACCEL_DEG = 720.0


def _ur(model: str, name: str | None, overrides: dict) -> Robot:
    d1, a2, a3, d4, d5, d6 = _UR_DH[model]
    args = dict(
        d=[d1, 0.0, 0.0, d4, d5, d6],
        a=[0.0, a2, a3, 0.0, 0.0, 0.0],
        alpha=np.array([90, 0, 0, 90, -90, 0]) * _DEG,
        qlim=np.tile([-360.0, 360.0], (6, 1)) * _DEG,
        qd_max=np.array(_UR_SPEED_DEG[model], float) * _DEG,
        qdd_max=np.full(6, UR_ASSUMED_ACCEL_DEG) * _DEG,
        name=name or model,
        link_radius_m=_UR_RADIUS_M[model],
    )
    args.update(overrides)
    return Robot.from_dh(**args)


def ur3e(name: str | None = None, **overrides) -> Robot:
    """Universal Robots UR3e (standard DH, limits and speeds: the module's UR notes and sources).

    d1 = 0.15185, a2 = -0.24355, a3 = -0.2132, d4 = 0.13105, d5 = 0.08535, d6 = 0.0921 m;
    +-360 deg on every joint; 180 deg/s (base, shoulder, elbow) and 360 deg/s (wrists).
    """
    return _ur("UR3e", name, overrides)


def ur5e(name: str | None = None, **overrides) -> Robot:
    """Universal Robots UR5e: d1 = 0.1625, a2 = -0.425, a3 = -0.3922, d4 = 0.1333, d5 = 0.0997,
    d6 = 0.0996 m; +-360 deg and 180 deg/s on every joint (sources: the module's UR notes)."""
    return _ur("UR5e", name, overrides)


def ur10e(name: str | None = None, **overrides) -> Robot:
    """Universal Robots UR10e: d1 = 0.1807, a2 = -0.6127, a3 = -0.57155, d4 = 0.17415,
    d5 = 0.11985, d6 = 0.11655 m; +-360 deg; 120 deg/s (base, shoulder), 180 deg/s (the rest)."""
    return _ur("UR10e", name, overrides)


def ur16e(name: str | None = None, **overrides) -> Robot:
    """Universal Robots UR16e: d1 = 0.1807, a2 = -0.4784, a3 = -0.36, d4 = 0.17415, d5 = 0.11985,
    d6 = 0.11655 m; +-360 deg; 120 deg/s (base, shoulder), 180 deg/s (the rest)."""
    return _ur("UR16e", name, overrides)


# --------------------------------------------------------------------------- Franka Emika Panda


def panda(name: str = "Panda", **overrides) -> Robot:
    """Franka Emika Panda, 7 joints, modified DH (Craig) exactly as the maker publishes it.

    Rows (a_{i-1} m, d_i m, alpha_{i-1} deg): (0, 0.333, 0), (0, 0, -90), (0, 0.316, 90),
    (0.0825, 0, 90), (-0.0825, 0.384, -90), (0, 0, 90), (0.088, 0, 90), zero offsets; the
    maker's flange row (a = 0, d = 0.107, alpha = 0) is ``T_tool`` = ``Tz(0.107)``. Limits (rad): +-2.8973, +-1.7628, +-2.8973, [-3.0718, -0.0698],
    +-2.8973, [-0.0175, 3.7525], +-2.8973; speeds 2.175 (joints 1-4) and 2.61 rad/s (5-7);
    accelerations 15, 7.5, 10, 12.5, 15, 20, 20 rad/s^2.

    Source: Franka Emika, "Robot and interface specifications" (the FCI documentation's
    kinematics and limits tables). At ``q = 0`` the flange is at (0.088, 0, 0.926) m.
    Body radii (estimates, module notes): 6.5 cm for links 1 to 4, 6 cm for 5 to 7.
    """
    args = dict(
        d=[0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0],
        a=[0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088],
        alpha=np.array([0, -90, 90, 90, -90, 90, 90]) * _DEG,
        qlim=np.array([[-2.8973, 2.8973], [-1.7628, 1.7628], [-2.8973, 2.8973], [-3.0718, -0.0698],
                       [-2.8973, 2.8973], [-0.0175, 3.7525], [-2.8973, 2.8973]]),
        qd_max=np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
        qdd_max=np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]),
        T_tool=np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.107], [0, 0, 0, 1.0]]),
        name=name,
        convention="modified",
        link_radius_m=[0.065, 0.065, 0.065, 0.065, 0.06, 0.06, 0.06],
    )
    args.update(overrides)
    return Robot.from_dh(**args)
