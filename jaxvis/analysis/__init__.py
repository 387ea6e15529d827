"""Analysis of one plan (pure, single instance): refined waypoints, certificates between
samples, sensitivity to model error, the plan re-checked in its workcell."""

from jaxvis.analysis import certify, refine, sensitivity, workcell
from jaxvis.analysis.certify import Certificate, certify_plan, certify_segment, lever_bounds
from jaxvis.analysis.refine import DROP_MODES, RefineConfig, Refined, refine_plan
from jaxvis.analysis.sensitivity import GROUPS, Sigmas, executed_joints, executed_margin
from jaxvis.analysis.workcell import FailureCause, PlanCheck, check_plan

__all__ = ["DROP_MODES", "GROUPS", "Certificate", "FailureCause", "PlanCheck", "RefineConfig", "Refined", "Sigmas",
           "certify", "certify_plan", "certify_segment", "check_plan", "executed_joints", "executed_margin",
           "lever_bounds", "refine", "refine_plan", "sensitivity", "workcell"]
