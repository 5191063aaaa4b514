"""The figure process draws a comparison's figures as this process would, byte for byte."""

import dataclasses

import numpy as np
import pytest

from exosim.review.comparison_figures import plot_comparison
from exosim.review.figure_curves import figure_curves
from exosim.review.figure_process import FigureProcess


def test_the_figure_process_draws_the_figures_this_process_draws(trial, tmp_path):
    comparison = trial[0]
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir(), there.mkdir()
    names = plot_comparison(comparison, here)
    with FigureProcess() as figures:
        assert figures.draw(figure_curves(comparison), there) == names
        process = figures._process
    assert not process.is_alive()
    for name in names:
        assert (there / name).read_bytes() == (here / name).read_bytes()


def test_a_figure_that_cannot_be_drawn_is_told_in_this_process(trial, tmp_path):
    curves = figure_curves(trial[0])
    broken = dataclasses.replace(curves, deltoid=np.zeros((2, 1, 3)))  # times do not match
    with FigureProcess() as figures:
        with pytest.raises(RuntimeError, match="the figures could not be drawn: ValueError"):
            figures.draw(broken, tmp_path)
        assert figures.draw(curves, tmp_path)  # the process serves the next figures
