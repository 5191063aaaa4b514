"""The co-rotational beam against closed-form and independently computed elastica."""

import math

import numpy as np
import pytest

from exosim.errors import ModelError
from exosim.exo.beam import CoRotationalBeam, Support
from tests.exo.elastica import elastica_tip

# (P·L²/EI, force angle [rad], m·L/EI): the tip turns 82° and 96°.
LARGE_CASES = [(10.0, math.pi / 2, 0.0), (3.0, 2.3, 0.5)]


@pytest.mark.parametrize(("load", "angle", "moment"), LARGE_CASES)
def test_large_deflection_converges_to_the_elastica(load, angle, moment):
    length, EI = 0.4, 20.0
    P, m = load * EI / length**2, moment * EI / length
    x, y, phi = elastica_tip(length, EI, P, angle, m)
    assert math.degrees(phi) > 60.0
    errors = []
    for n in (10, 20, 40, 80):
        tip = CoRotationalBeam(length, EI, n).solve((P * math.cos(angle), P * math.sin(angle)), m)
        errors.append(math.hypot(tip.tip_m[0] - x, tip.tip_m[1] - y) / length)
        assert abs(tip.tip_angle_rad - phi) < 0.6 / n**2  # second order in 1/n
    assert errors[0] < 1e-2  # n = 10, the paper's count: within 1 % of the length
    assert errors[-1] < 1e-4  # n = 80: within 0.01 %
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(ratios > 3.5)  # halving the element length quarters the error


def test_pure_tip_moment_bends_into_a_circular_arc():
    length, EI, m, n = 0.5, 12.0, 40.0, 40  # tip turns m·L/EI = 95.5°
    kappa = m / EI
    solution = CoRotationalBeam(length, EI, n).solve((0.0, 0.0), m)
    exact = np.array([math.sin(kappa * length), 1 - math.cos(kappa * length)]) / kappa
    assert solution.tip_angle_rad == pytest.approx(kappa * length, abs=1e-10)
    # Each element's cubic chord misses the arc's by l·δ³/24 across it (δ = κ·l, the
    # next term of 1 − cos δ), so the tip misses the circle by at most L·δ³/24.
    bound = length * (kappa * length / n) ** 3 / 24
    assert np.linalg.norm(solution.tip_m - exact) < 1.05 * bound
    radii = np.linalg.norm(solution.nodes_m - [0.0, 1 / kappa], axis=1)
    assert np.ptp(radii) < 1.05 * bound  # every node on the circle


def test_small_load_matches_linear_cantilever_exactly():
    length, EI, P = 0.4, 20.0, 1e-3
    solution = CoRotationalBeam(length, EI, 10).solve((0.0, P))
    s = np.linspace(0, length, 11)
    w = P * s**2 * (3 * length - s) / (6 * EI)  # Euler–Bernoulli, tip load
    assert np.allclose(solution.nodes_m[:, 1], w, rtol=1e-6, atol=0)


def test_overhanging_beam_matches_two_support_formula():
    # Span a on two simple supports, overhang b, tip load P: tip deflection
    # P·b²·(a + b)/(3·EI) (small deflection); the span stays straight.
    n, element, EI, P = 10, 0.03, 15.0, 1e-3
    a, b = element, (n - 1) * element
    beam = CoRotationalBeam(n * element, EI, n, support=Support.OVERHANGING)
    solution = beam.solve((0.0, -P))
    assert solution.nodes_m[1] == pytest.approx([a, 0.0], abs=1e-15)
    assert solution.tip_m[1] == pytest.approx(-P * b**2 * (a + b) / (3 * EI), rel=1e-6)


def test_rigid_ends_and_initial_angles_under_a_moment():
    # A curved beam with rigid ends under a tip moment: every element gains m·l/EI.
    length, EI, m, n = 0.4, 20.0, 5.0, 10
    kinks = np.full(n - 1, -0.02)
    beam = CoRotationalBeam(length, EI, n, kinks, clamped_base_m=0.028, clamped_top_m=0.029)
    solution = beam.solve((0.0, 0.0), m)
    flexible = length - 0.028 - 0.029
    assert solution.tip_angle_rad == pytest.approx(kinks.sum() + m * flexible / EI, abs=1e-10)
    assert solution.outline_m[0] == pytest.approx([0.0, 0.0])
    assert solution.outline_m[1] == pytest.approx([0.028, 0.0])
    top = solution.tip_m - solution.nodes_m[-1]
    expected = 0.029 * np.array(
        [math.cos(solution.tip_angle_rad), math.sin(solution.tip_angle_rad)]
    )
    assert top == pytest.approx(expected, abs=1e-12)


def test_public_shapes():
    solution = CoRotationalBeam(1.0, 1.0, 7).solve((0.3, 0.2), 0.1)
    assert solution.nodes_m.shape == (8, 2)
    assert solution.node_angles_rad.shape == (8,)
    assert solution.nodes_m[0] == pytest.approx([0.0, 0.0])
    assert solution.status.converged


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"EI_Nm2": 0.0}, "bending stiffness EI_Nm2 must be positive, got 0.0."),
        ({"EI_Nm2": -3.0}, "bending stiffness EI_Nm2 must be positive, got -3.0."),
        ({"n_elements": 0}, "n_elements must be a positive integer, got 0."),
        ({"initial_angles_rad": [0.1]}, "initial_angles_rad needs one angle between each"),
    ],
)
def test_bad_beam_is_a_model_error(kwargs, message):
    args = {"length_m": 1.0, "EI_Nm2": 1.0, "n_elements": 4} | kwargs
    with pytest.raises(ModelError, match=message.replace("(", r"\(").replace(".", r"\.")):
        CoRotationalBeam(**args)
