"""The hinge chain against closed forms, finite differences, energy, and the device's beam."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import ellipk

from exosim.errors import ModelError, SettingError
from exosim.exo import chain as chain_module
from exosim.exo import chain_fit as chain_fit_module
from exosim.exo.beam import CoRotationalBeam, Support
from exosim.exo.chain import HingeChain, energy_balance
from exosim.exo.chain_deflection import deflection_error_table
from exosim.exo.chain_fit import (
    SINGLE_REVOLUTE_ARC_M,
    chain_along_beam,
    device_loads,
    fit_hinge_chain,
    hinge_layout_m,
)
from exosim.exo.params import load_parameters
from exosim.exo.skelex import DeviceSetting, SkelexChain
from tests.exo.elastica import elastica_tip

LENGTH_M, EI_NM2 = 0.4, 20.0


def uniform_chain(n: int, length_m: float = LENGTH_M, EI_Nm2: float = EI_NM2) -> HingeChain:
    """A straight cantilever as N links: a hinge at the middle of each of N equal
    segments with k = EI/l, built by hand (independent of chain_along_beam)."""
    segment_m = length_m / n
    return HingeChain(
        base_m=(segment_m / 2, 0.0),
        link_lengths_m=[segment_m] * (n - 1) + [segment_m / 2],
        stiffness_Nm_per_rad=[EI_Nm2 / segment_m] * n,
        rest_angles_rad=np.zeros(n),
    )


def random_chain(rng: np.random.Generator, n: int) -> HingeChain:
    return HingeChain(
        base_m=rng.uniform(-0.05, 0.05, 2),
        link_lengths_m=rng.uniform(0.02, 0.06, n),
        stiffness_Nm_per_rad=rng.uniform(200.0, 800.0, n),
        rest_angles_rad=rng.uniform(-0.1, 0.1, n),
        tip_angle_offset_rad=0.05,
    )


@pytest.fixture(scope="module")
def params():
    return load_parameters()


@pytest.fixture(scope="module")
def fitted(params):
    """The fitted N = 10 chain and the paper's single revolute, fitted once."""
    chain, report = fit_hinge_chain(params)
    single, single_report = fit_hinge_chain(params, n_links=1, hinge_arc_m=(SINGLE_REVOLUTE_ARC_M,))
    return chain, report, single, single_report


@pytest.fixture(scope="module")
def table(params, fitted):
    chain, _, single, _ = fitted
    settings = [DeviceSetting.from_mm(bc, ba) for bc in (20, 50) for ba in (160, 200)]
    return deflection_error_table(params, chain=chain, single_revolute=single, settings=settings)


@pytest.mark.parametrize("module", [chain_module, chain_fit_module])
def test_every_exported_name_exists(module):
    for name in module.__all__:
        assert getattr(module, name) is not None


# -- closed forms ----------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 5, 10, 20, 40])
def test_small_tip_force_converges_to_euler_bernoulli(n):
    # Hinge j at s_j = (j + ½)·l turns by F(L − s_j)·l/EI and lifts the tip by that
    # times (L − s_j): Σ = F l³/EI · Σ(k + ½)² = F L³/(3EI) · (1 − 1/(4N²)). The
    # error is second order in 1/N, and the remaining geometric nonlinearity at
    # F L²/EI = 1e-4 is of order (1e-4)², far below the tolerance.
    force = 1e-4 * EI_NM2 / LENGTH_M**2
    tip, _ = uniform_chain(n).tip_pose((0.0, force))
    exact = force * LENGTH_M**3 / (3 * EI_NM2)
    assert tip[1] / exact - 1 == pytest.approx(-1 / (4 * n**2), abs=1e-8)
    assert abs(tip[1] / exact - 1) <= 1 / (4 * n**2) + 1e-8


def test_pure_tip_moment_gives_the_arc_tip_angle():
    # A pure moment loads every hinge alike whatever the shape: φ_j = M·l/EI, and
    # the tip turns M·L/EI exactly, here 95°.
    n, moment = 12, 95 * math.pi / 180 * EI_NM2 / LENGTH_M
    eq = uniform_chain(n).equilibrium((0.0, 0.0), moment)
    assert eq.status.converged
    assert float(eq.tip_angle_rad) == pytest.approx(moment * LENGTH_M / EI_NM2, abs=1e-12)
    assert eq.angles_rad == pytest.approx(np.full(n, moment * LENGTH_M / n / EI_NM2), abs=1e-12)


@pytest.mark.parametrize(("load", "angle", "moment"), [(10.0, math.pi / 2, 0.0), (3.0, 2.3, 0.5)])
def test_large_deflection_converges_to_the_elastica(load, angle, moment):
    # The same layout carries its second-order convergence into large deflection
    # (tip turns 82° and 96°): measured error·N² ≈ 0.41 and 0.25 of the length.
    P, m = load * EI_NM2 / LENGTH_M**2, moment * EI_NM2 / LENGTH_M
    x, y, _ = elastica_tip(LENGTH_M, EI_NM2, P, angle, m)
    errors = []
    for n in (10, 20, 40):
        tip, _ = uniform_chain(n).tip_pose((P * math.cos(angle), P * math.sin(angle)), m)
        errors.append(math.hypot(tip[0] - x, tip[1] - y) / LENGTH_M)
    assert errors[0] < 0.5 / 10**2
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.8) & (ratios < 4.3))  # halving the links quarters the error


@pytest.mark.parametrize("n", [10, 20, 40])
def test_axial_push_buckles_into_the_elastica(n):
    # A cantilever pushed along its axis stays straight below π²EI/(4L²) (the
    # chain's critical load approaches it at O(1/N²): −0.21 % at N = 10). Beyond
    # it, straight is a saddle; the solver leaves it along the buckling mode to the
    # buckled elastica, whose tip angle α solves K(sin²(α/2)) = L·√(P/EI) (K the
    # complete elliptic integral): 80.69° at 1.3 times the Euler load. Measured
    # chain error 0.29° at N = 10, quartering with each doubling.
    euler_N = math.pi**2 * EI_NM2 / (4 * LENGTH_M**2)
    chain = uniform_chain(n)
    below = chain.equilibrium((-0.99 * euler_N, 0.0))
    assert below.status.converged and bool(below.stable)
    assert below.angles_rad == pytest.approx(np.zeros(n), abs=1e-15)
    push_N = 1.3 * euler_N
    m = brentq(lambda m: ellipk(m) - LENGTH_M * math.sqrt(push_N / EI_NM2), 0.0, 0.999)
    alpha = 2 * math.asin(math.sqrt(m))
    above = chain.equilibrium((-push_N, 0.0))
    assert above.status.converged and bool(above.stable)
    tolerance = math.radians(0.32) * (10 / n) ** 2
    assert abs(float(above.tip_angle_rad)) == pytest.approx(alpha, abs=tolerance)


def test_layout_of_a_straight_clamped_beam_is_the_uniform_chain():
    beam = CoRotationalBeam(LENGTH_M, EI_NM2, 8)
    built = chain_along_beam(beam, hinge_layout_m(beam, 5))
    by_hand = uniform_chain(5)
    for name in ("base_m", "link_lengths_m", "stiffness_Nm_per_rad", "rest_angles_rad"):
        assert getattr(built, name) == pytest.approx(getattr(by_hand, name), abs=1e-12)


def test_device_layout_lumps_the_frame_compliance(params):
    # Pin hinge at the supported span's end with 3EI/l (exact for that element); the
    # compliances add up to the frame's under a tip moment, l₀/(3EI) + overhang/EI.
    beam = SkelexChain(params).beam
    span, overhang = beam.element_lengths_m[0], beam.element_lengths_m[1:].sum()
    for arc in (hinge_layout_m(beam, 10), [SINGLE_REVOLUTE_ARC_M]):
        guess = chain_along_beam(beam, arc)
        compliance = np.sum(1 / guess.stiffness_Nm_per_rad)
        assert compliance == pytest.approx((span / 3 + overhang) / beam.EI_Nm2, rel=1e-12)
    arc = hinge_layout_m(beam, 10)
    assert arc[0] == pytest.approx(beam.clamped_base_m + span)
    assert chain_along_beam(beam, arc).stiffness_Nm_per_rad[0] == pytest.approx(
        3 * beam.EI_Nm2 / span
    )


def test_unloaded_guess_reproduces_the_unloaded_beam(params):
    device = SkelexChain(params)
    offset = params.shoulder_centre_in_top_frame_m
    unloaded = device.beam.solve((0.0, 0.0), 0.0, load_offset_m=offset)
    for arc in (hinge_layout_m(device.beam, 10), [SINGLE_REVOLUTE_ARC_M]):
        eq = chain_along_beam(device.beam, arc).equilibrium((0.0, 0.0), load_offset_m=offset)
        assert eq.tip_m == pytest.approx(unloaded.tip_m, abs=1e-12)
        assert float(eq.tip_angle_rad) == pytest.approx(unloaded.tip_angle_rad, abs=1e-12)
        assert eq.load_point_m == pytest.approx(unloaded.load_point_m, abs=1e-12)


# -- derivatives -------------------------------------------------------------------------


def test_tangent_stiffness_matches_finite_differences():
    rng = np.random.default_rng(3)
    chain = random_chain(rng, 7)
    angles = chain.rest_angles_rad + rng.uniform(-0.2, 0.2, 7)
    force, moment, offset = rng.uniform(-200.0, 200.0, 2), 3.0, (-0.05, -0.19)
    K = chain.tangent_stiffness_Nm_per_rad(angles, force, moment, load_offset_m=offset)
    h = 1e-6
    numeric = np.empty((7, 7))
    for j in range(7):
        dx = np.zeros(7)
        dx[j] = h
        plus = chain.residual_Nm(angles + dx, force, moment, load_offset_m=offset)
        minus = chain.residual_Nm(angles - dx, force, moment, load_offset_m=offset)
        numeric[:, j] = (plus - minus) / (2 * h)
    assert K == pytest.approx(numeric, rel=1e-7, abs=1e-6)
    assert K == pytest.approx(K.T, abs=1e-12)  # a dead load is conservative


def test_tip_sensitivity_matches_finite_differences():
    rng = np.random.default_rng(5)
    chain = random_chain(rng, 5)
    load = {"tip_force_N": (60.0, 150.0), "tip_moment_Nm": -2.0, "load_offset_m": (-0.05, -0.19)}
    eq = chain.equilibrium(**load)
    analytic = chain.tip_sensitivity(eq)
    h = 1e-6
    numeric = np.empty((3, 10))
    for j in range(10):
        poses = []
        for sign in (1, -1):
            dp = np.zeros(10)
            dp[j] = sign * h
            other = chain.with_springs(
                chain.stiffness_Nm_per_rad * np.exp(dp[:5]), chain.rest_angles_rad + dp[5:]
            ).equilibrium(**load)
            poses.append(np.append(other.tip_m, other.tip_angle_rad))
        numeric[:, j] = (poses[0] - poses[1]) / (2 * h)
    assert analytic == pytest.approx(numeric, rel=1e-6, abs=1e-9)


def test_batched_equilibria_equal_one_by_one_solves():
    rng = np.random.default_rng(11)
    chain = random_chain(rng, 6)
    forces, moments = rng.uniform(-150.0, 150.0, (4, 3, 2)), rng.uniform(-5.0, 5.0, (4, 3))
    batch = chain.equilibrium(forces, moments, load_offset_m=(0.02, -0.1))
    assert batch.angles_rad.shape == (4, 3, 6) and batch.points_m.shape == (4, 3, 7, 2)
    for i, j in np.ndindex(4, 3):
        one = chain.equilibrium(forces[i, j], moments[i, j], load_offset_m=(0.02, -0.1))
        assert batch.angles_rad[i, j] == pytest.approx(one.angles_rad, rel=0, abs=1e-15)


# -- energy ------------------------------------------------------------------------------


def test_work_of_a_slowly_growing_load_is_the_stored_energy():
    # Quasi-static ramp from rest: the trapezoidal work ∫F·dp + ∫M·dα must equal
    # ½Σk(φ − θ0)², up to the rule's O(1/K²) error (the tip turns about 70°).
    chain = uniform_chain(10)
    force, moment, offset = np.array([-40.0, 250.0]), 2.0, (0.0, -0.1)
    mismatch = []
    for steps in (20, 40):
        ramp = np.linspace(0.0, 1.0, steps + 1)
        path = chain.equilibrium(ramp[:, None] * force, ramp * moment, load_offset_m=offset)
        assert path.status.converged
        assert math.degrees(float(path.tip_angle_rad[-1])) > 60.0
        balance = energy_balance(chain, path)
        assert chain.elastic_energy_J(path.angles_rad[0]) == 0.0
        mismatch.append(balance.relative_mismatch)
    assert mismatch[1] < 5e-6  # measured 2.2e-6
    assert mismatch[0] / mismatch[1] == pytest.approx(4.0, rel=0.05)


def test_work_equals_stored_energy_along_the_device_path(params, fitted):
    # From the least deformed angle down to 20°, load growing and turning: dU = F·dp
    # + M dα still holds at every equilibrium. Measured 1.1e-5 (B_c = 50 mm) at 1°.
    chain = fitted[0]
    mismatch = []
    for step_deg in (2.0, 1.0):
        loads = device_loads(
            params,
            settings=[DeviceSetting.from_mm(50, 160)],
            angles_deg=np.arange(200.0, 19.99, -step_deg),
        )
        path = chain.equilibrium(loads.force_N[0], load_offset_m=loads.load_offset_m)
        mismatch.append(energy_balance(chain, path).relative_mismatch)
    assert mismatch[1] < 2e-5
    assert mismatch[0] / mismatch[1] == pytest.approx(4.0, rel=0.1)


# -- the fit against the device's beam ---------------------------------------------------


def test_fitted_chain_follows_the_beam_within_one_percent(table):
    # Target: within 1 % of the beam length everywhere (eq. 12 and tip distance).
    # Measured: eq. 12 at most 0.026 % (B_c = 20 mm) and 0.036 % (B_c = 50 mm).
    assert set(table.chain_error_pct_max) == {20.0, 50.0}
    for bc in (20.0, 50.0):
        assert table.chain_error_pct_max[bc] < 1.0
        assert table.chain_tip_error_pct_max[bc] < 1.0
        assert table.chain_error_pct_max[bc] < 0.1  # regression margin on the measured
    assert len(table.rows) == 4 * 181


def test_single_revolute_is_reported_and_worse(table):
    # One hinge turns the top on a circle about a fixed point and cannot follow both
    # the top's place and its tangent. Measured: 2.9 % (B_c = 20 mm) and 7.9 %
    # (B_c = 50 mm); with the tip angle left out of the fit, still 2.6 % and 6.9 %.
    for bc in (20.0, 50.0):
        single, chain = table.single_revolute_error_pct_max[bc], table.chain_error_pct_max[bc]
        assert single > 1.0
        assert single > 10 * chain


def test_deflection_is_measured_from_the_least_deformed_angle(table):
    references = dict(table.reference_angle_deg)
    assert references[(20.0, 160.0)] == 200.0  # taut to the end of the range
    assert references[(50.0, 160.0)] == 189.0  # the first slack angle: frame unloaded
    for row in table.rows:
        if row.angle_deg == references[(row.bc_mm, row.ba_mm)]:
            assert row.chain_error_pct == 0.0 and row.single_revolute_error_pct == 0.0


def test_fit_improves_on_the_physical_guess(fitted):
    chain, report, _, single_report = fitted
    assert report.converged and single_report.converged
    assert report.tip_error_max_pct < report.guess_tip_error_max_pct / 10
    assert single_report.tip_error_max_pct < single_report.guess_tip_error_max_pct
    # the prior keeps the springs physical: within 10 % of EI over their length
    ratio = chain.stiffness_Nm_per_rad / report.guess.stiffness_Nm_per_rad
    assert np.all(np.abs(ratio - 1) < 0.1)
    assert report.n_cases == 4 * 37


# -- bad input ---------------------------------------------------------------------------


def test_no_links_is_a_model_error(params):
    with pytest.raises(ModelError, match=r"^n_links must be a positive integer, got 0\.$"):
        fit_hinge_chain(params, n_links=0)
    message = (
        r"^a hinge chain needs at least one link, got link_lengths_m of shape \(0,\); give "
        r"one length per link\.$"
    )
    with pytest.raises(ModelError, match=message):
        HingeChain(base_m=(0, 0), link_lengths_m=[], stiffness_Nm_per_rad=[], rest_angles_rad=[])


@pytest.mark.parametrize("stiffness", [0.0, -5.0])
def test_non_positive_stiffness_is_a_model_error(stiffness):
    message = (
        rf"^stiffness_Nm_per_rad\[1\] must be positive, got {stiffness}; every link needs a "
        rf"positive length and every hinge a positive stiffness\.$"
    )
    with pytest.raises(ModelError, match=message):
        HingeChain(
            base_m=(0, 0),
            link_lengths_m=[0.1, 0.1],
            stiffness_Nm_per_rad=[10.0, stiffness],
            rest_angles_rad=[0, 0],
        )


def test_mismatched_shapes_and_positions_are_model_errors(params):
    with pytest.raises(ModelError, match=r"^rest_angles_rad must have shape \(2,\), got shape"):
        HingeChain((0, 0), [0.1, 0.1], [1.0, 1.0], [0.0])
    with pytest.raises(ModelError, match=r"^hinge_arc_m gives 1 hinge positions for n_links = 10"):
        fit_hinge_chain(params, hinge_arc_m=(0.275,))
    beam = CoRotationalBeam(0.4, 20.0, 10, support=Support.OVERHANGING)
    with pytest.raises(ModelError, match=r"^hinge positions must increase within the frame's"):
        chain_along_beam(beam, [0.2, 0.1])
    with pytest.raises(ModelError, match=r"^hinge angles need a last axis of 2"):
        uniform_chain(2).positions_m([0.0, 0.0, 0.0])


def test_empty_sweep_is_a_setting_error(params):
    with pytest.raises(SettingError, match=r"^the angle sweep is empty"):
        device_loads(params, angles_deg=[])
