"""Review output: figures, rerun recordings, Foxglove MCAP scenes and OpenSim's result files."""

from exosim.model.device_frames import DeviceFrames
from exosim.review.figures import plot_beam_shapes, plot_support_profiles
from exosim.review.opensim_results import write_opensim_results
from exosim.review.recording import write_review
from exosim.review.viewer import view

__all__ = [
    "DeviceFrames",
    "plot_beam_shapes",
    "plot_support_profiles",
    "view",
    "write_opensim_results",
    "write_review",
]
