"""Review output: figures and rerun recordings."""

from exosim.review.figures import plot_beam_shapes, plot_support_profiles
from exosim.review.recording import DeviceFrames, write_review
from exosim.review.viewer import view

__all__ = ["DeviceFrames", "plot_beam_shapes", "plot_support_profiles", "view", "write_review"]
