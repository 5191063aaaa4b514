import csv
import itertools
import tomllib

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from exosim.errors import ModelError
from exosim.model.mobl_arms import curves_toml, muscles_toml, myoarm_name, write_muscle_data
from exosim.model.muscle_curves import (
    CURVES_PATH,
    ForceVelocity,
    SimmSpline,
    load_muscle_curves,
)
from exosim.model.muscles import DEFAULT_MUSCLES_PATH, fit_curve_shape, load_muscle_table
from exosim.model.muscles import mujoco_curves as mujoco_muscle_curves
from tests.model.mobl_reference import REFERENCE_DIR, needs_reference

CURVE_POINTS = tomllib.loads(CURVES_PATH.read_text())


@needs_reference
def test_the_table_holds_every_mobl_arms_muscle_as_muscles_csv_has_it():
    table = load_muscle_table()
    with (REFERENCE_DIR / "muscles.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(table.muscles) == 50
    for row in rows:
        params = table.muscles[myoarm_name(row["name"])]
        assert params.max_isometric_force_N == float(row["max_isometric_force_N"])
        assert params.optimal_fibre_length_m == float(row["optimal_fiber_length_m"])
        assert params.tendon_slack_length_m == float(row["tendon_slack_length_m"])
        assert params.pennation_rad == pytest.approx(np.deg2rad(float(row["pennation_angle_deg"])))


@needs_reference
def test_the_committed_files_are_what_the_generator_writes(tmp_path):
    write_muscle_data(
        REFERENCE_DIR, muscles_path=tmp_path / "m.toml", curves_path=tmp_path / "c.toml"
    )
    assert (tmp_path / "m.toml").read_text() == DEFAULT_MUSCLES_PATH.read_text()
    assert (tmp_path / "c.toml").read_text() == CURVES_PATH.read_text()


def test_finger_muscles_take_myoarm_digit_numbers():
    assert [myoarm_name(n) for n in ("FDSI", "FDPL", "EDCM", "EDM", "DELT1")] == [
        "FDS2",
        "FDP5",
        "EDC3",
        "EDM",
        "DELT1",
    ]


@pytest.mark.parametrize("key", ["active", "passive"])
def test_spline_is_the_fmm_spline_through_the_model_files_points(key):
    x, y = np.array(CURVE_POINTS[key]["x"]), np.array(CURVE_POINTS[key]["y"])
    spline = SimmSpline.from_points(x, y)
    np.testing.assert_allclose(spline(x), y, atol=1e-12)  # through every point
    repeated = x[1:][np.diff(x) == 0.0]  # passive: 1.15, where OpenSim's spline is C¹
    for t in np.unique(x)[1:-1]:  # value, slope (and curvature) continuous at the knots
        left = _piece(spline, np.searchsorted(x, t, side="left") - 1, t)
        right = _piece(spline, np.searchsorted(x, t, side="right") - 1, t)
        orders = 2 if t in repeated else 3
        np.testing.assert_allclose(left[:orders], right[:orders], rtol=1e-9, atol=1e-9)
    # Forsythe-Malcolm-Moler ends: the third derivative on each end interval is that
    # of the cubic through the four end points.
    for pts, interval in ((slice(0, 4), 0), (slice(-4, None), -2)):
        cubic = np.polyfit(x[pts] - x[pts][0], y[pts], 3)[0]
        assert spline.d[interval] == pytest.approx(cubic, rel=1e-9, abs=1e-8)
    # scipy's cubic spline with the same end conditions (end curvatures, and the slope
    # at a repeated knot) is the same function, piece by piece between repeated knots.
    cuts = [x[0], *repeated, x[-1]]
    for lo, hi in itertools.pairwise(cuts):
        inside = (x >= lo) & (x <= hi)
        knots, values = np.unique(x[inside]), y[inside][np.unique(x[inside], return_index=True)[1]]
        ends = [
            _piece(spline, np.searchsorted(x, lo, side="right") - 1, lo),
            _piece(spline, np.searchsorted(x, hi, side="left") - 1, hi),
        ]
        bc = tuple(
            (1, e[1]) if t in repeated else (2, e[2]) for t, e in zip((lo, hi), ends, strict=True)
        )
        theirs = CubicSpline(knots, values, bc_type=bc)
        t = np.linspace(max(lo, -1.0), min(hi, 3.0), 2001)
        np.testing.assert_allclose(spline(t), theirs(t), atol=1e-9)


def _piece(spline: SimmSpline, k: int, t: float) -> np.ndarray:
    """Value, slope and curvature of the spline's piece `k` at `t`."""
    dx = t - spline.x[k]
    return np.array(
        [
            spline.y[k] + dx * (spline.b[k] + dx * (spline.c[k] + dx * spline.d[k])),
            spline.b[k] + dx * (2.0 * spline.c[k] + 3.0 * dx * spline.d[k]),
            2.0 * spline.c[k] + 6.0 * dx * spline.d[k],
        ]
    )


def test_schutte_curves_at_their_landmarks():
    curves = load_muscle_curves()
    # Points of the .osim spline: 1.045 L0 -> 0.993333, 1.35 L0 passive -> 0.12.
    assert curves.active_force_length(1.045) == pytest.approx(0.993333, abs=1e-12)
    assert curves.passive_force_length(1.35) == pytest.approx(0.12, abs=1e-12)
    assert curves.active_force_length(1.0) == pytest.approx(1.0, abs=1e-3)  # peak at L0
    assert curves.active_force_length(0.3) == 0.0 == curves.active_force_length(1.7)
    assert curves.passive_force_length(0.9) == 0.0
    # The file's plateau of 2 F0, which the spline (as OpenSim's) overshoots slightly.
    plateau = curves.passive_force_length(np.linspace(1.75, 3.0, 501))
    assert plateau == pytest.approx(2.0, abs=2e-3)
    assert np.all(curves.active_force_length(np.linspace(-1, 3, 4001)) >= 0.0)


def test_schutte_force_velocity_against_its_inverse():
    fv = ForceVelocity(kv=0.15, slope_k=0.13, fmax=1.4)
    assert fv(0.0) == 1.0 and fv(-1.0) == 0.0 and fv(-2.0) == 0.0
    assert fv(1e6) == pytest.approx(1.4, rel=1e-4)
    # OpenSim's calcFiberVelocity (damping 0): the velocity at which a fully active
    # fibre at L0 carries force f, shortening and lengthening branches.
    k = 0.13 * 0.15 / 1.15
    for f in (0.1, 0.5, 0.9):
        v = 0.15 * (f - 1.0) / (f + 0.15)  # root of v² + b v + c = 0 as damping → 0
        assert fv(v) == pytest.approx(f, rel=1e-12)
    for f in (1.05, 1.2, 1.35):
        v = k * (f - 1.0) / (1.4 - f)
        assert fv(v) == pytest.approx(f, rel=1e-12)


def test_mujoco_curves_are_fitted_to_the_schutte_splines():
    table, curves = load_muscle_table(), load_muscle_curves()
    assert (table.lmin, table.lmax, table.fpmax) == pytest.approx(
        fit_curve_shape(curves.active, curves.passive), abs=1e-3
    )
    x = np.linspace(0.4, 1.6, 121)
    active, passive = mujoco_muscle_curves(x, lmin=table.lmin, lmax=table.lmax, fpmax=table.fpmax)
    # MuJoCo's quadratic pieces cannot follow the spline's shoulders closely.
    assert np.sqrt(np.mean((active - curves.active_force_length(x)) ** 2)) < 0.065
    assert np.sqrt(np.mean((passive - curves.passive_force_length(x)) ** 2)) < 0.065


def test_generator_text_reads_back():
    curves = {"active": ([0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 0.5, 0.0])}
    assert tomllib.loads(curves_toml(curves))["active"]["y"] == [0.0, 1.0, 0.5, 0.0]
    assert "[muscles]" in muscles_toml([], (0.2, 1.7, 0.4), (0.06, 0.06))


@pytest.mark.parametrize(
    ("x", "y"),
    [([0.0, 1.0, 1.0, 2.0, 3.0], [0, 1, 2, 3, 4]), ([0.0, 2.0, 1.0, 3.0], [0, 1, 2, 3])],
)
def test_a_spline_with_contradicting_knots_is_refused(x, y):
    with pytest.raises(ModelError, match="knots must increase"):
        SimmSpline.from_points(x, y)


def test_a_simm_spline_through_fewer_than_four_knots_is_their_polynomial():
    """OpenSim's SimmSpline: the line through two knots, the parabola through three."""
    from exosim.model.muscle_curves import simm_spline_values

    t = np.linspace(-1.0, 4.0, 11)
    np.testing.assert_allclose(simm_spline_values([0.0, 2.0], [1.0, 5.0], t), 1.0 + 2.0 * t)
    x = np.array([0.0, 1.507, 3.14])
    y = 0.186 - 0.01 * x - 0.004 * x**2  # a parabola, sampled at the knots
    np.testing.assert_allclose(simm_spline_values(x, y, t), 0.186 - 0.01 * t - 0.004 * t**2)
