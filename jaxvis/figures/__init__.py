"""Seeing plans: image trajectories, the arm and its camera in 3D, animations of the executed
motion, and a study's gallery. Drawing only: every figure reads plans as ``plan`` and
``plan_batch`` return them, evaluated once by ``analysis.execution``."""

from jaxvis.figures import animation, image, plan, trajectory, world
from jaxvis.figures.animation import animate_plan, write_animation
from jaxvis.figures.plan import plan_figure, write_plan_figure
from jaxvis.figures.trajectory import Trajectory

__all__ = ["Trajectory", "animate_plan", "animation", "image", "plan", "plan_figure", "trajectory", "world", "write_animation", "write_plan_figure"]
