"""Closed-chain statics of the Skelex 360, checked by energy and free-body balances."""

import math

import numpy as np
import pytest

from exosim.errors import SettingError, SolverError
from exosim.exo.beam import Support
from exosim.exo.params import load_parameters
from exosim.exo.skelex import DeviceSetting, SkelexChain


def strain_energy_J(chain: SkelexChain, state) -> float:
    """Σ∫M²/(2EI) over the frame's elements, from the solved loads (independent of the
    rotation relations the solver enforces)."""
    beam, n = chain.beam, chain.beam.n_elements
    L, EI = beam.element_lengths_m, beam.EI_Nm2
    nodes = state.beam.nodes_m[1:]  # end node of each element
    force = state.unknowns[n] + 1j * state.unknowns[n + 1]
    # loads in the base frame: rotate the trunk-frame geometry back
    to_base = complex(math.cos(-chain._base_angle), math.sin(-chain._base_angle))
    centre = complex(*state.shoulder_centre_m) * to_base
    nodes = (nodes[:, 0] + 1j * nodes[:, 1]) * to_base
    M_end = (np.conj(centre - nodes) * force).imag
    tangents = np.exp(1j * (state.beam.node_angles_rad[:-1] - chain._base_angle))
    P = (np.conj(tangents) * force).imag
    A = M_end + P * L  # moment at each element's start
    energy = (A**2 * L - A * P * L**2 + P**2 * L**3 / 3) / (2 * EI)
    if beam.support is Support.OVERHANGING:  # moment rises linearly from the pin
        energy[0] = M_end[0] ** 2 * L[0] / (6 * EI)
    return float(energy.sum())


@pytest.mark.parametrize("n_elements", [10, 40])
@pytest.mark.parametrize("angle_deg", [50.0, 90.0, 140.0])
def test_support_torque_obeys_virtual_work(n_elements, angle_deg):
    # Turning the arm by dθ, the device's strain energy pays for the work on the arm:
    # T = −dU/dθ − F_a·ŵ·dO_r/dθ (ŵ the support direction, O_r the shoulder centre,
    # which rides on the frame). The solver never uses energy, so this checks its
    # force and moment balances and the closure, to the model's O(1/n²) consistency.
    chain = SkelexChain(load_parameters().with_values(n_elements=n_elements))
    setting, h = DeviceSetting.from_mm(50, 160), math.radians(0.05)
    theta = math.radians(angle_deg)
    before, state, after = (chain.solve(setting, theta + d) for d in (-h, 0.0, h))
    dU = (strain_energy_J(chain, after) - strain_energy_J(chain, before)) / (2 * h)
    dO = (after.shoulder_centre_m - before.shoulder_centre_m) / (2 * h)
    w = np.array([math.cos(theta), math.sin(theta)])
    predicted = -dU - state.support_force_N * (w @ dO)
    tolerance = 1.2 * (10 / n_elements) ** 2 * 1e-2  # measured 1.0 % at n = 10
    assert predicted == pytest.approx(state.support_torque_Nm, rel=tolerance)


def test_free_body_of_the_shoulder_element():
    chain = SkelexChain(load_parameters())
    setting = DeviceSetting.from_mm(35, 160)
    theta = math.radians(100.0)
    state = chain.solve(setting, theta)
    p = chain.params
    # cable closes at its length, from the cable point to the anchor (trunk frame)
    anchor = chain._R_trunk_base @ np.array(p.cable_anchor_in_base_frame_m)
    cable = anchor - state.cable_point_m
    assert np.linalg.norm(cable) == pytest.approx(p.cable_length_m, abs=1e-10)
    assert np.linalg.norm(state.cable_point_m - state.shoulder_centre_m) == pytest.approx(
        setting.bc_m, abs=1e-12
    )
    # eq. 4: moment about O_r of the cable force equals F_a·B_a
    arm = state.cable_point_m - state.shoulder_centre_m
    c_hat = cable / np.linalg.norm(cable)
    cable_moment = state.cable_force_N * (arm[0] * c_hat[1] - arm[1] * c_hat[0])
    assert state.support_force_N * setting.ba_m == pytest.approx(cable_moment, rel=1e-9)
    # eq. 5: the frame carries cable pull plus the arm's reaction
    w = np.array([math.cos(theta), math.sin(theta)])
    spring = state.cable_force_N * c_hat - state.support_force_N * w
    assert np.linalg.norm(spring) == pytest.approx(state.spring_force_N, rel=1e-9)
    # the V: 140° between the arm link and the cable arm
    u_arm = np.array([math.sin(theta), -math.cos(theta)])
    cosine = arm @ u_arm / setting.bc_m
    assert math.degrees(math.acos(cosine)) == pytest.approx(140.0, abs=1e-9)


def test_frame_shape_matches_the_standalone_beam_under_the_same_load():
    chain = SkelexChain(load_parameters())
    state = chain.solve(DeviceSetting.from_mm(50, 200), math.radians(85.0))
    n = chain.beam.n_elements
    force = state.unknowns[n : n + 2]
    alone = chain.beam.solve(force, 0.0, load_offset_m=chain.params.shoulder_centre_in_top_frame_m)
    R = chain._R_trunk_base
    assert alone.nodes_m @ R.T == pytest.approx(state.beam.nodes_m, abs=1e-10)


def test_sweep_with_warm_starts_equals_cold_solves():
    chain = SkelexChain(load_parameters())
    setting = DeviceSetting.from_mm(40, 180)
    angles = np.radians([20.0, 21.0, 22.0, 22.0, 60.0, 130.0, 200.0])  # uneven, repeated
    swept = chain.sweep(setting, angles)
    for angle, state in zip(angles, swept, strict=True):
        cold = chain.solve(setting, float(angle))
        assert state.support_force_N == pytest.approx(cold.support_force_N, abs=1e-8)
        assert state.unknowns == pytest.approx(cold.unknowns, abs=1e-8)


def test_slack_cable_leaves_the_frame_unloaded():
    params = load_parameters().with_values(cable_length_m=0.60)
    state = SkelexChain(params).solve(DeviceSetting.from_mm(30, 160), math.radians(90.0))
    assert state.cable_slack
    assert state.support_force_N == 0.0 and state.cable_force_N == 0.0
    assert state.tip_deflection_m == 0.0


def test_support_grows_with_cable_arm():
    chain = SkelexChain(load_parameters())
    angles = np.radians(np.arange(20.0, 201.0, 5.0))
    peaks = [
        max(s.support_force_N for s in chain.sweep(DeviceSetting.from_mm(bc, 160), angles))
        for bc in (20, 30, 40, 50)
    ]
    assert np.all(np.diff(peaks) > 0)


@pytest.mark.parametrize(
    ("bc_mm", "ba_mm", "message"),
    [
        (10, 160, "B_c = 10 mm is outside the device's range 20–50 mm; choose a value inside it."),
        (
            35,
            250,
            "B_a = 250 mm is outside the device's range 160–200 mm; choose a value inside it.",
        ),
    ],
)
def test_setting_out_of_range(bc_mm, ba_mm, message):
    with pytest.raises(SettingError, match=f"^{message}$"):
        SkelexChain(load_parameters()).solve(DeviceSetting.from_mm(bc_mm, ba_mm), 1.0)


def test_angle_out_of_range():
    message = "shoulder angle 10° is outside the device's reachable range 20°–200°."
    with pytest.raises(SettingError, match=f"^{message}$"):
        SkelexChain(load_parameters()).solve(DeviceSetting.from_mm(35, 160), math.radians(10))


def test_non_positive_setting():
    with pytest.raises(SettingError, match=r"^bc_m must be a positive length in m, got -0\.02\.$"):
        DeviceSetting.from_mm(-20, 160)


def test_cable_that_cannot_close_names_angle_and_setting():
    # A 50 mm cable closes only with the frame folded over (an element turning
    # about 24°), far beyond what the leaf spring can take.
    params = load_parameters().with_values(cable_length_m=0.05)
    message = (
        r"^the cable \(L_c = 50\.0 mm\) cannot close at shoulder angle 90\.0° with B_c 35 mm, "
        r"B_a 160 mm: the back frame would have to bend beyond its range \(an element turns "
        r"\d+\.\d°, limit 15°\); check the cable length and stiffness\.$"
    )
    with pytest.raises(SolverError, match=message):
        SkelexChain(params).solve(DeviceSetting.from_mm(35, 160), math.radians(90.0))
