"""Review output: figures (and, later, rerun recordings)."""

from exosim.review.figures import plot_beam_shapes, plot_support_profiles

__all__ = ["plot_beam_shapes", "plot_support_profiles"]
