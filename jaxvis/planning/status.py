"""What happened to a task: the status code every plan (and every study row) carries, and the
stage (``Method``) that produced its plan."""

from __future__ import annotations

import enum


class Status(enum.IntEnum):
    """Outcome of planning one scenario."""

    DIRECT = 0  # a direct move (one IK branch, one scheme) keeps the target in view
    WAYPOINTS = 1  # waypoints (from the servo path, its IK branches or the roadmap) make every segment visible
    NO_IK = 2  # no IK branch of the goal pose is reachable within the joint limits
    SERVO_FAILED = 3  # paper's method: virtual IBVS did not converge, lost the target or hit a NaN
    WAYPOINTS_EXHAUSTED = 4  # paper's method: max_depth reached with a segment still failing
    NOT_VISIBLE_AT_ENDS = 5  # the target is not fully in view at the start or the goal
    INVALID = 6  # non-finite input
    NO_PATH_FOUND = 7  # no stage found a visible plan (the paper's method, branch waypoints, the roadmap)
    OCCLUDED_AT_ENDS = 8  # with a scene: a sight line is blocked at the start, or at the goal on every IK branch
    COLLISION_AT_ENDS = 9  # with a scene: the arm collides at the start, or at the goal on every IK branch


#: The paper method's verdicts that the later stages try to overturn.
RESCUABLE = (Status.SERVO_FAILED, Status.WAYPOINTS_EXHAUSTED)


class Method(enum.IntEnum):
    """The stage that produced a plan (``NONE``: no plan)."""

    NONE = -1
    DIRECT = 0  # a direct move (paper section IV)
    WAYPOINTS = 1  # servo + eq. (13) waypoints (paper section V)
    BRANCH_WAYPOINTS = 2  # the servo path's camera poses, re-solved over IK branches
    ROADMAP = 3  # the visibility roadmap


def failing_waypoints(status, paper_status):
    """Plans whose paper waypoints are kept although a segment fails (numpy or jax arrays):
    ``WAYPOINTS_EXHAUSTED``, and ``NO_PATH_FOUND`` where the paper's method ended so."""
    return (status == Status.WAYPOINTS_EXHAUSTED) | (
        (status == Status.NO_PATH_FOUND) & (paper_status == Status.WAYPOINTS_EXHAUSTED))
