"""The paper's experiment: the reconstructed setup, the 12 claims measured one by one, the
demo and its figures."""

from jaxvis.paper import claims, demo, setup
from jaxvis.paper.claims import check, claims_markdown, report, schemes_markdown
from jaxvis.paper.setup import FOV_SCALE, PAPER_CONFIG, load

__all__ = ["FOV_SCALE", "PAPER_CONFIG", "check", "claims", "claims_markdown", "demo", "load", "report",
           "schemes_markdown", "setup"]
