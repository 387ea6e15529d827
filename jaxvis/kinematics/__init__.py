"""Kinematics: rigid transforms, serial arms (FK, Jacobian), the catalogue, IK (closed forms, numeric, the numeric IK's start table).

``jaxvis.ik`` (the function) is the IK entry point; ``jaxvis.kinematics.ik`` is its module.
"""

from jaxvis.kinematics import ik, ik_seeds, robot, robots, se3, urdf
from jaxvis.kinematics.ik import (
                                  FreeQ7IKSolution,
                                  IKSolution,
                                  NumericIK,
                                  NumericIKSolution,
                                  branch_labels,
                                  check_closed_form,
                                  check_spherical_wrist,
                                  check_supported,
                                  free_q7_grid,
                                  ik_family,
                                  ik_free_q7,
                                  ik_solver,
                                  prefer_closed_form,
)
from jaxvis.kinematics.ik_seeds import SeedTable, build_seed_table
from jaxvis.kinematics.robot import Robot, fk, jacobian, within_limits

__all__ = ["FreeQ7IKSolution", "IKSolution", "NumericIK", "NumericIKSolution", "Robot", "SeedTable", "branch_labels", "build_seed_table", "check_closed_form", "check_spherical_wrist", "check_supported", "fk", "free_q7_grid", "ik",
           "ik_family", "ik_free_q7", "ik_seeds", "ik_solver", "jacobian", "prefer_closed_form", "robot", "robots", "se3", "urdf", "within_limits"]
