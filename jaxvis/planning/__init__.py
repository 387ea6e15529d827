"""Planning: the problem statement, direct moves, virtual IBVS, sparse waypoints, branch-aware
waypoints and the visibility roadmap, the planner."""

from jaxvis.planning import direct, ibvs, planner, problem, roadmap, status, waypoints
from jaxvis.planning.direct import DirectResult, PathReport, evaluate_direct, evaluate_path, select
from jaxvis.planning.ibvs import CameraServoResult, ServoConfig, ServoResult, servo, servo_camera
from jaxvis.planning.planner import Plan, WaypointStage, ends_visible, plan
from jaxvis.planning.problem import (
    PlanConfig,
    RoadmapConfig,
    Scenario,
    scenario_from_configurations,
    validate,
)
from jaxvis.planning.roadmap import Completion
from jaxvis.planning.status import Method, Status
from jaxvis.planning.waypoints import WaypointResult, split_recursively

__all__ = [
    "CameraServoResult", "Completion", "DirectResult", "Method", "RoadmapConfig", "PathReport", "Plan", "PlanConfig", "Scenario", "ServoConfig",
    "ServoResult", "Status", "WaypointResult", "WaypointStage", "direct", "ends_visible", "evaluate_direct",
    "evaluate_path", "ibvs", "plan", "planner", "problem", "roadmap", "scenario_from_configurations", "select", "servo",
    "servo_camera", "split_recursively", "status", "validate", "waypoints",
]
