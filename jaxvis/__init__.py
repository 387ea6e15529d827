"""jaxvis: plan and batch-evaluate eye-in-hand robot motions that keep a target in view.

Pure JAX functions for one instance (one configuration, one path, one camera); batch them
with ``jax.vmap``, or with the ``*_batch`` host edges. The subpackages are the pipeline, each
importing only the ones before it: ``kinematics`` -> ``vision`` -> ``motion`` -> ``planning``
-> ``scene`` -> ``analysis`` -> ``batch`` -> ``figures`` -> ``paper`` -> ``studies`` -> ``bench`` -> ``cli``. This module
only re-exports the public names from their homes.
"""

from importlib.metadata import PackageNotFoundError as _PackageNotFoundError
from importlib.metadata import version as _version

from jaxvis import analysis, batch, figures, kinematics, motion, paper, planning, scene, studies, vision
from jaxvis.analysis.certify import Certificate, certify_plan, certify_segment
from jaxvis.analysis.refine import RefineConfig, Refined, refine_plan
from jaxvis.analysis.sensitivity import Sigmas
from jaxvis.batch import devices
from jaxvis.batch.certify import PlanCertificates, certify_batch
from jaxvis.batch.check import check_batch
from jaxvis.batch.plan import plan_batch
from jaxvis.batch.refine import refine_batch
from jaxvis.kinematics import robots, se3
from jaxvis.kinematics.ik import (
    FreeQ7IKSolution,
    IKSolution,
    NumericIK,
    NumericIKSolution,
    branch_labels,
    free_q7_grid,
    ik,
    ik_family,
    ik_free_q7,
    ik_solver,
    prefer_closed_form,
)
from jaxvis.kinematics.robot import Robot, fk, jacobian
from jaxvis.motion.paths import interpolate
from jaxvis.motion.segment import Segment
from jaxvis.planning.direct import DirectResult, PathReport, evaluate_direct
from jaxvis.planning.ibvs import CameraServoResult, ServoConfig, ServoResult, servo, servo_camera
from jaxvis.planning.planner import Plan, plan
from jaxvis.planning.problem import (
    PlanConfig,
    RoadmapConfig,
    Scenario,
    scenario_from_configurations,
    validate,
)
from jaxvis.planning.status import Method, Status
from jaxvis.scene.scene import Scene
from jaxvis.studies import scenarios
from jaxvis.vision import cameras, target
from jaxvis.vision.camera import (
    DISTORTION_MODELS,
    Camera,
    image_margin,
    interaction_matrix,
    normalize,
    project,
    project_undistorted,
)
from jaxvis.vision.target import box_vertices, boxes_vertices
from jaxvis.vision.visibility import visibility_margin

try:
    __version__ = _version("jaxvis")
except _PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

__all__ = [
    "Camera",
    "DISTORTION_MODELS",
    "CameraServoResult",
    "Certificate",
    "DirectResult",
    "FreeQ7IKSolution",
    "IKSolution",
    "NumericIK",
    "NumericIKSolution",
    "PathReport",
    "Plan",
    "PlanCertificates",
    "Method",
    "PlanConfig",
    "RoadmapConfig",
    "RefineConfig",
    "Refined",
    "Robot",
    "Scenario",
    "Scene",
    "Segment",
    "ServoConfig",
    "ServoResult",
    "Sigmas",
    "Status",
    "analysis",
    "batch",
    "box_vertices",
    "boxes_vertices",
    "branch_labels",
    "cameras",
    "certify_batch",
    "check_batch",
    "certify_plan",
    "certify_segment",
    "devices",
    "evaluate_direct",
    "figures",
    "fk",
    "free_q7_grid",
    "ik",
    "ik_family",
    "ik_free_q7",
    "ik_solver",
    "image_margin",
    "interaction_matrix",
    "interpolate",
    "jacobian",
    "kinematics",
    "motion",
    "normalize",
    "paper",
    "plan",
    "plan_batch",
    "prefer_closed_form",
    "planning",
    "project",
    "project_undistorted",
    "refine_batch",
    "refine_plan",
    "robots",
    "scenario_from_configurations",
    "scenarios",
    "scene",
    "se3",
    "servo",
    "servo_camera",
    "studies",
    "target",
    "validate",
    "vision",
    "visibility_margin",
]
