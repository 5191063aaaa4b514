"""The closed chain with the shoulder element's axis inclined out of the frame's plane."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from exosim.errors import ModelError
from exosim.exo.params import load_parameters
from exosim.exo.skelex import DeviceSetting, SkelexChain, shoulder_axis_trunk
from tests.exo.test_skelex import strain_energy_J

ANGLES_RAD = np.radians(np.arange(20.0, 201.0, 1.0))


def inclined(inclination_deg: float, direction_deg: float, **changes):
    return load_parameters().with_values(
        shoulder_axis_inclination_rad=math.radians(inclination_deg),
        shoulder_axis_direction_rad=math.radians(direction_deg),
        **changes,
    )


def trunk_anchor(chain: SkelexChain) -> np.ndarray:
    xy = chain._R_trunk_base @ np.array(chain.params.cable_anchor_in_base_frame_m)
    return np.array([*xy, 0.0])


@pytest.mark.parametrize("bc_mm", [20, 50])
def test_zero_inclination_through_the_spatial_equations_is_the_planar_chain(bc_mm):
    # The planar chain is computed by its own (unchanged) operations; the spatial
    # residual, forced on at β = 0, must give the same equilibria to rounding.
    setting = DeviceSetting.from_mm(bc_mm, 160)
    planar = SkelexChain(load_parameters())
    assert not planar.inclined
    spatial = SkelexChain(load_parameters())
    spatial.inclined = True
    for a, b in zip(
        planar.sweep(setting, ANGLES_RAD), spatial.sweep(setting, ANGLES_RAD), strict=True
    ):
        assert b.support_force_N == pytest.approx(a.support_force_N, abs=1e-12)
        assert b.unknowns == pytest.approx(a.unknowns, abs=1e-12)
        assert b.tip_deflection_m == pytest.approx(a.tip_deflection_m, abs=1e-12)
        assert b.cable_point_m == pytest.approx(a.cable_point_m, abs=1e-12)
        assert b.cable_point_lateral_m == 0.0 and b.out_of_plane_force_N == 0.0
        assert np.max(np.abs(b.hinge_moment_Nm)) < 1e-12


def test_zero_inclination_in_the_parameters_keeps_the_planar_chain():
    params = inclined(0.0, 73.0)
    assert not SkelexChain(params).inclined
    state = SkelexChain(params).solve(DeviceSetting.from_mm(35, 180), math.radians(90.0))
    again = SkelexChain(load_parameters()).solve(DeviceSetting.from_mm(35, 180), math.radians(90))
    assert state.unknowns.tobytes() == again.unknowns.tobytes()


@pytest.mark.parametrize(("inclination_deg", "direction_deg"), [(20.0, 0.0), (15.0, 63.0)])
def test_unloaded_cable_span_matches_a_rotation_about_the_inclined_axis(
    inclination_deg, direction_deg
):
    # By hand: the cable point turns about n from the hanging pose; for ψ = 0 the
    # hanging arm is straight down and u_cable = (cos β sin φ, −cos φ, −sin β sin φ),
    # φ = θ + 140°. The general case by scipy's rotation vector.
    chain = SkelexChain(inclined(inclination_deg, direction_deg))
    setting = DeviceSetting.from_mm(50, 160)
    point = complex(chain._unloaded.load_point)
    centre = chain._R_trunk_base @ np.array([point.real, point.imag])
    centre = np.array([*centre, 0.0])
    anchor = trunk_anchor(chain)
    beta, psi = math.radians(inclination_deg), math.radians(direction_deg)
    n = np.array([math.sin(beta) * math.cos(psi), math.sin(beta) * math.sin(psi), math.cos(beta)])
    assert shoulder_axis_trunk(beta, psi) == pytest.approx(n, abs=1e-15)
    down = np.array([0.0, -1.0, 0.0])
    hanging = down - (down @ n) * n
    hanging /= np.linalg.norm(hanging)
    for theta in np.radians([20.0, 75.0, 130.0, 200.0]):
        phi = theta + math.radians(140.0)
        u = Rotation.from_rotvec(phi * n).apply(hanging)
        if direction_deg == 0.0:
            by_hand = [
                math.cos(beta) * math.sin(phi),
                -math.cos(phi),
                -math.sin(beta) * math.sin(phi),
            ]
            assert u == pytest.approx(by_hand, abs=1e-14)
        span = np.linalg.norm(anchor - centre - setting.bc_m * u)
        assert chain._unloaded_distance(setting, theta) == pytest.approx(span, abs=1e-14)


def test_rigid_frame_cable_tightens_where_its_span_reaches_its_length():
    # A rigid frame: the cable is taut exactly where the hand-computed span of the
    # inclined cable point exceeds L_c, and bends the frame only
    # as far as the span overshoots.
    chain = SkelexChain(inclined(20.0, 0.0))
    setting = DeviceSetting.from_mm(50, 160)
    theta = math.radians(120.0)
    span = chain._unloaded_distance(setting, theta)
    slope = (chain._unloaded_distance(setting, theta + 1e-6) - span) / 1e-6
    rigid = SkelexChain(inclined(20.0, 0.0, EI_Nm2=1e7, cable_length_m=span))
    step = math.copysign(math.radians(0.01), slope)  # the span grows this way
    assert rigid.solve(setting, theta - step).cable_slack
    taut = rigid.solve(setting, theta + step)
    overshoot = chain._unloaded_distance(setting, theta + step) - span
    assert not taut.cable_slack and taut.cable_force_N > 0
    assert 0 < taut.tip_deflection_m < 5 * overshoot


@pytest.mark.parametrize("n_elements", [10, 40])
@pytest.mark.parametrize("angle_deg", [50.0, 90.0, 140.0])
def test_inclined_support_torque_obeys_virtual_work(n_elements, angle_deg):
    # As in the planar chain, T = −dU/dθ − F_a·ŵ·dO_r/dθ, ŵ now in space and O_r
    # moving in the frame's plane: the out-of-plane force and the moment across the
    # axis do no work on the frame's in-plane motion.
    chain = SkelexChain(inclined(20.0, 40.0, n_elements=n_elements))
    setting, h = DeviceSetting.from_mm(50, 160), math.radians(0.05)
    theta = math.radians(angle_deg)
    before, state, after = (chain.solve(setting, theta + d) for d in (-h, 0.0, h))
    dU = (strain_energy_J(chain, after) - strain_energy_J(chain, before)) / (2 * h)
    dO = (after.shoulder_centre_m - before.shoulder_centre_m) / (2 * h)
    n = chain._axis_trunk
    arm = math.cos(theta) * chain._hanging_trunk + math.sin(theta) * chain._across_trunk
    w = np.cross(n, arm)
    predicted = -dU - state.support_force_N * (w[:2] @ dO)
    tolerance = 1.2 * (10 / n_elements) ** 2 * 1e-2  # the planar chain's, O(1/n²)
    assert predicted == pytest.approx(state.support_torque_Nm, rel=tolerance)


def test_free_body_of_the_inclined_shoulder_element():
    chain = SkelexChain(inclined(22.0, 30.0))
    setting = DeviceSetting.from_mm(35, 160)
    theta = math.radians(100.0)
    state = chain.solve(setting, theta)
    centre = np.array([*state.shoulder_centre_m, 0.0])
    point = np.array([*state.cable_point_m, state.cable_point_lateral_m])
    cable = trunk_anchor(chain) - point
    assert np.linalg.norm(cable) == pytest.approx(chain.params.cable_length_m, abs=1e-10)
    assert np.linalg.norm(point - centre) == pytest.approx(setting.bc_m, abs=1e-12)
    n = chain._axis_trunk
    arm = math.cos(theta) * chain._hanging_trunk + math.sin(theta) * chain._across_trunk
    # both arms of the V lie in the plane normal to the axis, 140° apart
    assert (point - centre) @ n == pytest.approx(0.0, abs=1e-15)
    cosine = (point - centre) @ arm / setting.bc_m
    assert math.degrees(math.acos(cosine)) == pytest.approx(140.0, abs=1e-9)
    # eq. 4 about the axis, and the moment left across it is what is reported
    c_hat = cable / np.linalg.norm(cable)
    w = np.cross(n, arm)
    moment = np.cross(point - centre, state.cable_force_N * c_hat) - np.cross(
        setting.ba_m * arm, state.support_force_N * w
    )
    assert moment @ n == pytest.approx(0.0, abs=1e-9)
    assert state.hinge_moment_Nm == pytest.approx(moment, abs=1e-9)
    assert state.support_torque_Nm == pytest.approx(state.support_force_N * setting.ba_m)
    # eq. 5: the in-plane part loads the frame, the rest is reported
    spring = state.cable_force_N * c_hat - state.support_force_N * w
    n_el = chain.beam.n_elements
    in_plane = chain._R_trunk_base @ state.unknowns[n_el : n_el + 2]
    assert spring[:2] == pytest.approx(in_plane, abs=1e-9)
    assert spring[2] == pytest.approx(state.out_of_plane_force_N, abs=1e-12)
    assert np.linalg.norm(spring) == pytest.approx(state.spring_force_N, rel=1e-12)
    assert np.linalg.norm(state.hinge_moment_Nm) > 0.5  # the inclination is felt


def test_leaning_inwards_and_outwards_mirror_each_other():
    # With the cable anchor and the shoulder centre in the frame's plane, ψ and
    # ψ + 180° are mirror images through that plane: the same support, the
    # out-of-plane force and cable point reversed.
    setting, theta = DeviceSetting.from_mm(50, 200), math.radians(85.0)
    a = SkelexChain(inclined(18.0, 20.0)).solve(setting, theta)
    b = SkelexChain(inclined(18.0, 200.0)).solve(setting, theta)
    assert b.support_force_N == pytest.approx(a.support_force_N, rel=1e-9)
    assert b.out_of_plane_force_N == pytest.approx(-a.out_of_plane_force_N, rel=1e-9)
    assert b.cable_point_lateral_m == pytest.approx(-a.cable_point_lateral_m, rel=1e-9)


def test_inclination_outside_its_range_is_refused():
    message = r"^Skelex parameter shoulder_axis_inclination_rad must be in \[0, π/2\), got -0\.1\.$"
    with pytest.raises(ModelError, match=message):
        load_parameters().with_values(shoulder_axis_inclination_rad=-0.1)
