"""Review output: figures, rerun recordings, Foxglove MCAP scenes, OpenSim's result files
and the HTML reports."""

from exosim.model.device_frames import DeviceFrames
from exosim.review.batch_report_html import BatchRow, batch_report_html
from exosim.review.figures import plot_beam_shapes, plot_support_profiles
from exosim.review.html_page import Provenance
from exosim.review.opensim_results import write_opensim_results
from exosim.review.recording import write_review
from exosim.review.report_html import trial_report_html
from exosim.review.viewer import view

__all__ = [
    "BatchRow",
    "DeviceFrames",
    "Provenance",
    "batch_report_html",
    "plot_beam_shapes",
    "plot_support_profiles",
    "trial_report_html",
    "view",
    "write_opensim_results",
    "write_review",
]
