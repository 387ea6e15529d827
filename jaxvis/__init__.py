"""jaxvis: plan and batch-evaluate eye-in-hand robot motions that keep a target in view.

Pure JAX functions for one instance (one configuration, one path, one camera); batch them
with ``jax.vmap``. See the README for a tour and the design notes for conventions.
"""

from . import cameras, devices, interp, robots, scenarios, se3, target
from .camera import Camera, image_margin, interaction_matrix, normalize, project
from .certify import certify_batch, certify_plan
from .direct import DirectResult, PathReport, evaluate_direct
from .ik import IKSolution, branch_labels, ik
from .interp import interpolate
from .planner import Plan, Status, plan, plan_batch
from .problem import PlanConfig, Scenario
from .refine import RefineConfig, refine_batch, refine_plan
from .robot import Robot, fk, jacobian
from .servo import ServoConfig, servo, servo_camera
from .target import box_vertices, boxes_vertices
from .visibility import visibility_margin

__version__ = "0.1.0"

__all__ = [
    "Camera",
    "DirectResult",
    "IKSolution",
    "PathReport",
    "Plan",
    "PlanConfig",
    "RefineConfig",
    "Scenario",
    "ServoConfig",
    "Status",
    "Robot",
    "box_vertices",
    "boxes_vertices",
    "branch_labels",
    "cameras",
    "certify_batch",
    "certify_plan",
    "devices",
    "evaluate_direct",
    "fk",
    "ik",
    "image_margin",
    "interaction_matrix",
    "interp",
    "interpolate",
    "jacobian",
    "normalize",
    "plan",
    "plan_batch",
    "project",
    "refine_batch",
    "refine_plan",
    "robots",
    "scenarios",
    "se3",
    "servo",
    "servo_camera",
    "target",
    "visibility_margin",
]
