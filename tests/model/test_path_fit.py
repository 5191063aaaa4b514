"""The path fit's restarts: where they start, what bounds them, and that a seed repeats them."""

import numpy as np
import pytest

from exosim.model import path_fit
from exosim.model.muscle_paths import load_muscle_paths
from exosim.model.path_fit import (
    SITE_BOUND_M,
    _bounds,
    _locate,
    _perturbed,
    _vector_of,
    _write,
    fit_muscle,
    fitting_model,
)
from exosim.model.reference import GridEvaluator, load_held_out_reference
from tests.model.mobl_reference import needs_reference

MUSCLE = "SUBSC"  # a via site on each of two bodies and a wrap with a side site


@pytest.fixture(scope="module")
def reference():
    """The held-out poses (in the repository): enough to fit against in a test."""
    return load_held_out_reference()


def _model_and_parameters():
    path = load_muscle_paths()[MUSCLE]
    model = fitting_model([path])
    where = _locate(model, path)
    return path, model, where, _vector_of(model, where)


def test_a_restart_stays_inside_the_bounds_and_a_seed_repeats_it():
    _, _, where, x = _model_and_parameters()
    lo, hi = _bounds(where, x)
    first = _perturbed(where, x, np.random.default_rng(7), 0.01)
    again = _perturbed(where, x, np.random.default_rng(7), 0.01)
    other = _perturbed(where, x, np.random.default_rng(8), 0.01)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    assert np.all(first > lo) and np.all(first < hi)
    assert np.abs(first - x).max() > 1e-3  # it moved


def test_the_fit_is_bounded_about_its_anchor_not_where_it_starts(reference):
    """A fit started 14 mm from its anchor keeps every via site within the 15 mm bound
    of the anchor: the bounds do not travel with the start."""
    path, model, where, anchor = _model_and_parameters()
    start = anchor.copy()
    start[:3] += 0.014  # the first via site, inside its bound about the anchor
    _write(model, where, start)
    evaluator = GridEvaluator(model, reference.poses_deg, ())
    fit_muscle(model, evaluator, reference, path, MUSCLE, max_evaluations=30, anchor=anchor)
    x = _vector_of(model, where)
    lo, hi = _bounds(where, anchor)
    assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
    assert np.abs(x[:3] - anchor[:3]).max() <= SITE_BOUND_M + 1e-12


def test_restarts_repeat_with_their_seed(reference, monkeypatch):
    """Two fits with the same seed end at the same path."""
    for name, value in (
        ("SCREEN_EVALUATIONS", 3),
        ("RESTART_EVALUATIONS", 3),
        ("REFINE_EVALUATIONS", 3),
    ):
        monkeypatch.setattr(path_fit, name, value)
    monkeypatch.setattr(path_fit, "path_jumps", lambda *args: path_fit.PathJumps(0.0, 0.0, ()))
    path = load_muscle_paths()[MUSCLE]
    fits = [
        path_fit.fit_muscle_path(reference, MUSCLE, [path], restarts=3, seed=5) for _ in range(2)
    ]
    assert fits[0].path == fits[1].path
    assert fits[0].cost == fits[1].cost


@pytest.mark.parametrize(
    ("option", "message"),
    [
        (["--restarts", "-1"], "--restarts must be 0 or more, not -1."),
        (["--jobs", "0"], "--jobs must be at least 1, not 0."),
    ],
)
def test_fit_paths_refuses_a_count_below_its_minimum(option, message, capsys):
    from exosim.app.cli import main

    assert main(["model", "fit-paths", "--muscles", MUSCLE, *option]) == 1
    assert capsys.readouterr().err == f"exosim: error: {message}\n"


def test_the_robust_residuals_carry_scipys_soft_l1_loss():
    """Their squares are least_squares' soft-L1 ρ at the same scale (scipy's own loss
    function), and they keep each residual's sign: linear loss on them is the fit's
    former soft-L1 loss for the data, while the guards' penalties stay quadratic."""
    from scipy.optimize._lsq.least_squares import soft_l1

    f = np.array([-40.0, -3.0, -0.2, 0.0, 0.5, 3.0, 12.0])
    c = path_fit.ROBUST_SCALE
    rho = np.empty((3, f.size))
    soft_l1((f / c) ** 2, rho, cost_only=False)
    np.testing.assert_allclose(path_fit._soft_l1(f) ** 2, c**2 * rho[0], rtol=1e-12)
    assert np.all(np.sign(path_fit._soft_l1(f)) == np.sign(f))


@needs_reference
def test_the_fit_leaves_out_the_rows_next_to_mobl_arms_own_jumps():
    """DELT1's length jumps 13.4 mm between planes 54° and 55° at elevation 45°, rotation
    −60° (validation/opensim/path_jumps.csv): the fit matches neither grid pose beside it
    (planes 30° and 60°), keeps DELT2's rows there, and appends the extra poses."""
    from exosim.model.reference import load_elbow_reference, load_reference_paths

    grid, elbow = load_reference_paths(), load_elbow_reference()
    target = path_fit.fit_target(grid, elbow)
    assert len(target.poses_deg) == len(grid.poses_deg) + len(elbow.poses_deg)
    poses = grid.poses_deg.tolist()
    for plane in (30.0, 60.0):
        i = poses.index([plane, 45.0, -60.0, 0.0])
        assert grid.length_valid[i, grid.muscle("DELT1")]
        assert not target.length_valid[i, target.muscle("DELT1")]
        assert not target.valid[i, target.muscle("DELT1")].any()
        assert target.length_valid[i, target.muscle("DELT2")]
