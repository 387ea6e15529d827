"""Batches: the one host edge that validates, pads, compiles once and spreads blocks over the
devices (plan, refine, certify, the workcell re-check, sensitivity), the CPU device split, and the command line's
persistent compilation cache."""

from jaxvis.batch import certify, check, compile_cache, devices, plan, pool, refine, sensitivity
from jaxvis.batch.certify import PlanCertificates, certify_batch
from jaxvis.batch.check import check_batch
from jaxvis.batch.devices import split_cpu
from jaxvis.batch.plan import plan_batch
from jaxvis.batch.refine import refine_batch
from jaxvis.batch.sensitivity import Report, analyze, report_markdown

__all__ = ["PlanCertificates", "Report", "analyze", "certify", "certify_batch", "check", "check_batch", "compile_cache", "devices", "plan", "plan_batch",
           "pool", "refine", "refine_batch", "report_markdown", "sensitivity", "split_cpu"]
