import math

import numpy as np
import pytest

from exosim.dynamics.hill import HillMuscles
from exosim.errors import ModelError
from exosim.model.muscle_curves import load_muscle_curves
from exosim.model.muscles import load_muscle_table

# DELT1 of MoBL-ARMS (muscles.csv) and an unpennated muscle (BRA).
F0, L0, LTS, ALPHA0 = 1218.9, 0.0976, 0.093, math.radians(22.0)


def _muscles(*, pennation_rad=(ALPHA0, 0.0)) -> HillMuscles:
    return HillMuscles(
        max_isometric_force_N=np.array([F0, 1177.37]),
        optimal_fibre_length_m=np.array([L0, 0.0858]),
        tendon_slack_length_m=np.array([LTS, 0.0535]),
        pennation_rad=np.array(pennation_rad),
        max_velocity_m_s=10.0 * np.array([L0, 0.0858]),
        curves=load_muscle_curves(),
    )


def test_isometric_force_of_a_pennated_muscle_by_hand():
    # Fibres at 1.045 L0, a knot of the active spline, where fl = 0.993333.
    fibre = 1.045 * L0  # 0.101992 m
    thickness = L0 * math.sin(ALPHA0)  # 0.036562 m, constant
    along = math.sqrt(fibre**2 - thickness**2)  # 0.095213 m
    cos_alpha = along / fibre  # 0.93354 (α = 21.0°: shorter fibres, steeper)
    length = LTS + along  # 0.188213 m
    expected = F0 * 0.993333 * cos_alpha  # 1130.3 N
    forces = _muscles().forces([length, 0.2], [0.0, 0.0])
    assert forces.active_N[0] == pytest.approx(expected, rel=1e-9)
    assert expected == pytest.approx(1130.3, abs=0.1)
    assert forces.passive_N[0] == 0.0  # the passive curve starts at 1.15 L0


def test_passive_force_of_a_pennated_muscle_by_hand():
    fibre = 1.35 * L0  # a knot of the passive spline: fp = 0.12
    along = math.sqrt(fibre**2 - (L0 * math.sin(ALPHA0)) ** 2)
    forces = _muscles().forces([LTS + along, 0.2], [0.0, 0.0])
    assert forces.passive_N[0] == pytest.approx(F0 * 0.12 * along / fibre, rel=1e-9)


def test_fibre_velocity_is_the_derivative_of_fibre_length():
    muscles = _muscles()
    length, velocity = np.array([0.19, 0.15]), np.array([0.3, -0.2])
    dt = 1e-6
    ahead = muscles.fibres(length + velocity * dt)[0]
    behind = muscles.fibres(length - velocity * dt)[0]
    cos = muscles.fibres(length)[1]
    np.testing.assert_allclose((ahead - behind) / (2 * dt), cos * velocity, rtol=1e-7)
    moving = muscles.forces(length, velocity).active_N
    still = muscles.forces(length, 0.0 * velocity).active_N
    fv = muscles.curves.force_velocity(cos * velocity / muscles.max_velocity_m_s)
    np.testing.assert_allclose(moving, still * fv, rtol=1e-12)
    assert moving[0] > still[0] and moving[1] < still[1]  # lengthening is stronger


def test_slack_and_too_fast_muscles_pull_nothing():
    muscles = _muscles()
    with np.errstate(all="raise"):
        slack = muscles.forces([LTS - 0.01, 0.0535 - 0.01], [0.0, 0.0])
        at_slack = muscles.forces([LTS, 0.0535], [0.0, 0.0])
        fast = muscles.forces([0.19, 0.14], -20.0 * np.array([L0, 0.0858]))
    for forces in (slack, at_slack):
        np.testing.assert_array_equal(forces.active_N, 0.0)
        np.testing.assert_array_equal(forces.passive_N, 0.0)
    np.testing.assert_array_equal(fast.active_N, 0.0)
    # No jump at the slack length: the fibres reach L0 sin α0 (0.37 L0 for DELT1),
    # the foot of the active curve, before the musculotendon goes slack.
    lengths = np.linspace(-0.02, 0.05, 7001)[:, None] + np.array([LTS, 0.0535])
    active = muscles.forces(lengths, np.zeros_like(lengths)).active_N
    assert np.abs(np.diff(active, axis=0)).max() < 1.0  # N per 10 µm


def test_vectorised_forces_equal_a_plain_loop():
    muscles = _muscles()
    rng = np.random.default_rng(7)
    lengths = rng.uniform(0.08, 0.25, size=(50, 2))
    velocities = rng.uniform(-1.5, 1.5, size=(50, 2))
    forces = muscles.forces(lengths, velocities)
    for i in range(50):
        for j in range(2):
            one = HillMuscles(
                *(
                    np.array([getattr(muscles, name)[j]])
                    for name in (
                        "max_isometric_force_N",
                        "optimal_fibre_length_m",
                        "tendon_slack_length_m",
                        "pennation_rad",
                        "max_velocity_m_s",
                    )
                ),
                curves=muscles.curves,
            ).forces([lengths[i, j]], [velocities[i, j]])
            assert forces.active_N[i, j] == one.active_N[0]
            assert forces.passive_N[i, j] == one.passive_N[0]


def test_parameters_from_the_model_are_the_table_scaled(human):
    table = load_muscle_table()
    muscles = HillMuscles.from_model(human.model, table)
    names = human.muscles
    assert len(names) == 100
    for a, name in enumerate(names):
        params = table.muscles[name.removesuffix("_l")]
        assert muscles.max_isometric_force_N[a] == pytest.approx(params.max_isometric_force_N)
        assert muscles.pennation_rad[a] == params.pennation_rad
        scale = muscles.optimal_fibre_length_m[a] / params.optimal_fibre_length_m
        slack_scale = muscles.tendon_slack_length_m[a] / params.tendon_slack_length_m
        assert slack_scale == pytest.approx(scale, rel=1e-9)  # one factor for both
        assert 0.9 < scale < 1.0  # a 1.75 m subject on the 1.80 m model
    np.testing.assert_allclose(muscles.max_velocity_m_s, 10.0 * muscles.optimal_fibre_length_m)


def test_a_bad_parameter_is_refused():
    with pytest.raises(ModelError, match="pennation_rad must lie in"):
        _muscles(pennation_rad=(math.radians(95.0), 0.0))
    with pytest.raises(
        ModelError, match="optimal_fibre_length_m has shape \\(2,\\); every parameter"
    ):
        HillMuscles(
            np.ones(3), np.ones(2), np.ones(2), np.zeros(2), np.ones(2), load_muscle_curves()
        )
