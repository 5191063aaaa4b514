"""The hinge chain of the back frame fitted to the co-rotational beam.

Layout (hinge_layout_m). Each hinge lumps the compliance of one stretch of frame.
On the overhanging Skelex frame the first element is simply supported and its end
node stays put, so its end rotation is exactly M·l/(3EI): a hinge at that node
with k = 3EI/l reproduces it. The cantilevered rest of the flexible length is cut
into N−1 equal segments with a hinge at each segment's midpoint and k = EI/l. A
hinge at the midpoint gets the segment's end rotation exactly, (P l²/2 + M l)/EI,
and its transverse deflection to second order: a uniform cantilever of N midpoint
links under a tip force deflects F L³/(3EI)·(1 − 1/(4N²)), against
(1 + 3/(2N) + 1/(2N²)) with the hinges at the segment starts. The paper's AnyBody
model used one revolute joint 275 mm along the frame (SINGLE_REVOLUTE_ARC_M).

Fit (fit_hinge_chain). The analytic device (exosim.exo.skelex) is swept over its
range (device_loads); the chain carries the force the beam's top receives and its
springs are fitted so that its tip follows the beam's. exosim.exo.chain_deflection
compares the chain and the paper's single revolute with the beam by the paper's
eq. 12.

Frame: the beam's (exosim.exo.beam), as in exosim.exo.chain.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from exosim.errors import ModelError, SettingError, SolverError
from exosim.exo.beam import CoRotationalBeam, Support
from exosim.exo.chain import ChainEquilibrium, HingeChain
from exosim.exo.newton import NewtonStatus
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.profile import DEFAULT_ANGLES_DEG
from exosim.exo.skelex import DeviceSetting, SkelexChain

__all__ = [
    "DEFAULT_PRIOR_WEIGHT",
    "FIT_ANGLES_DEG",
    "SINGLE_REVOLUTE_ARC_M",
    "DeviceLoads",
    "FitReport",
    "chain_along_beam",
    "device_loads",
    "fit_hinge_chain",
    "hinge_layout_m",
    "pose_errors",
]

SINGLE_REVOLUTE_ARC_M = 0.275
"""The paper's AnyBody joint: one revolute 27.5 cm from the start of the frame (2.4)."""

FIT_ANGLES_DEG = np.arange(20.0, 201.0, 5.0)
"""Shoulder angles the fit uses [deg]; the error table checks the 1° grid between them."""

DEFAULT_PRIOR_WEIGHT = 1e-2
"""Weight of the fit's pull towards the physical guess. A 10 % stiffness change, or a
rest-angle change of a tenth of the hinge's largest deflection under the device's
loads, then costs about as much as a tip error of 0.1 % of the beam length in one
of the 148 fitted cases. Measured on the calibrated device, N = 10: largest fitted tip error 0.032 %
of beam length with it, 0.023 % without, where without it the springs wander along
directions the data do not see (one hinge 10 times stiffer, rest angles off by
0.028 rad)."""


# -- layout along the beam -------------------------------------------------------------


def _flexible_span_m(beam: CoRotationalBeam) -> tuple[float, float, float | None]:
    """Start and end of the flexible length along the frame, and the simply supported
    span's end (None for a clamped beam) [m]."""
    start = beam.clamped_base_m
    end = start + float(beam.element_lengths_m.sum())
    pin = start + float(beam.element_lengths_m[0]) if beam.support is Support.OVERHANGING else None
    return start, end, pin


def hinge_layout_m(beam: CoRotationalBeam, n_links: int) -> np.ndarray:
    """Hinge positions (n_links,) along the unloaded frame from its clamped end [m].

    Overhanging beam: hinge 0 at the end of the simply supported span (the node that
    does not move), the other n_links − 1 at the midpoints of equal segments of the
    cantilevered rest. Clamped beam: at the midpoints of n_links equal segments of
    the flexible length.

    Raises:
        ModelError: n_links < 1.
    """
    if int(n_links) != n_links or n_links < 1:
        raise ModelError(f"n_links must be a positive integer, got {n_links}.")
    start, end, pin = _flexible_span_m(beam)
    first = start if pin is None else pin
    segments = int(n_links) - (pin is not None)
    mids = first + (np.arange(segments) + 0.5) * (end - first) / max(segments, 1)
    return mids if pin is None else np.concatenate([[pin], mids])


def _compliance_m_per_EI(beam: CoRotationalBeam, hinge_arc_m: np.ndarray) -> np.ndarray:
    """Length of frame (n,) each hinge lumps [m], the simply supported span counted 1/3.

    A hinge owns the stretch between the midpoints to its neighbours, clipped to the
    flexible length; a hinge at the span's end owns the whole span (its end rotation
    is M·l/(3EI)).
    """
    start, end, pin = _flexible_span_m(beam)
    bounds = np.concatenate([[start], (hinge_arc_m[1:] + hinge_arc_m[:-1]) / 2, [end]])
    if pin is not None:
        at_pin = np.flatnonzero(np.abs(hinge_arc_m - pin) < 1e-9)
        if at_pin.size and at_pin[0] + 1 < bounds.size - 1:
            bounds[at_pin[0] + 1] = pin

    def weighted(s: np.ndarray) -> np.ndarray:  # ∫ from start to s of the weight
        if pin is None:
            return s - start
        return np.minimum(s, pin) / 3 - start / 3 + np.maximum(s - pin, 0.0)

    return np.diff(weighted(np.clip(bounds, start, end)))


def chain_along_beam(beam: CoRotationalBeam, hinge_arc_m: npt.ArrayLike) -> HingeChain:
    """The physical first guess of a chain with hinges at the given places on the frame.

    Geometry: hinges on the unloaded beam's centreline at arc lengths hinge_arc_m,
    links its chords, so the unloaded chain's tip pose is the unloaded beam's; each
    rest angle is then the frame's initial curvature over the stretch between the
    neighbouring chords (κ0 times the link length for a uniform curvature).
    Stiffness: k = EI / (the frame length the hinge lumps), a simply supported
    span counting a third (see hinge_layout_m).

    Args:
        beam: the back frame.
        hinge_arc_m: (N,) increasing positions along the frame from its clamped end,
            within the flexible length [m].

    Raises:
        ModelError: positions not increasing or outside the flexible length.
    """
    arc = np.asarray(hinge_arc_m, dtype=float).reshape(-1)
    start, end, _ = _flexible_span_m(beam)
    if arc.size < 1 or np.any(np.diff(arc) <= 0) or arc[0] < start or arc[-1] > end:
        raise ModelError(
            f"hinge positions must increase within the frame's flexible length "
            f"{start:g}–{end:g} m, got {arc}."
        )
    unloaded = beam.solution(np.zeros(beam.n_elements), 0j, 0j, NewtonStatus(True, 0, 0.0))
    outline = unloaded.outline_m[:, 0] + 1j * unloaded.outline_m[:, 1]
    outline_arc = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(outline)))])
    hinges = np.interp(arc, outline_arc, outline.real) + 1j * np.interp(
        arc, outline_arc, outline.imag
    )
    links = np.diff(np.append(hinges, outline[-1]))
    directions = np.unwrap(np.angle(links))
    return HingeChain(
        base_m=_as_xy(hinges[0]),
        link_lengths_m=np.abs(links),
        stiffness_Nm_per_rad=beam.EI_Nm2 / _compliance_m_per_EI(beam, arc),
        rest_angles_rad=np.diff(directions, prepend=0.0),
        tip_angle_offset_rad=unloaded.tip_angle_rad - directions[-1],
    )


# -- loads the device puts on the frame ------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class DeviceLoads:
    """The load on the frame's top and the beam's response across the device's range.

    All in the beam's base frame. The shoulder element is pinned to the frame at
    the shoulder centre, so the load is a force there and no moment.

    Attributes:
        settings: (S,) device settings.
        angles_deg: (A,) shoulder flexion angles [deg].
        force_N: (S, A, 2) force of the shoulder element on the frame (cable pull plus
            the arm's reaction) [N].
        load_offset_m: (2,) the shoulder centre in the beam-top frame [m].
        beam_tip_m: (S, A, 2) beam top [m].
        beam_tip_angle_rad: (S, A) beam top tangent [rad].
        reference_index: (S,) the least deformed angle per setting (beam top closest to
            its unloaded place), the reference of the paper's deflection (eq. 12).
        beam_length_m: the frame's length [m].
    """

    settings: tuple[DeviceSetting, ...]
    angles_deg: np.ndarray
    force_N: np.ndarray
    load_offset_m: np.ndarray
    beam_tip_m: np.ndarray
    beam_tip_angle_rad: np.ndarray
    reference_index: np.ndarray
    beam_length_m: float


def _corner_settings(params: SkelexParameters) -> tuple[DeviceSetting, ...]:
    return tuple(DeviceSetting(bc, ba) for bc in params.bc_range_m for ba in params.ba_range_m)


def device_loads(
    params: SkelexParameters | None = None,
    *,
    settings: Sequence[DeviceSetting] | None = None,
    angles_deg: npt.ArrayLike = DEFAULT_ANGLES_DEG,
) -> DeviceLoads:
    """Sweep the analytic device (SkelexChain) and collect the frame's load and shape.

    Args:
        params: device parameters; the project's calibrated Skelex 360 by default.
        settings: (S,) settings; the corners of the B_c × B_a range by default.
        angles_deg: (A,) shoulder angles [deg].

    Raises:
        SettingError: a setting or angle outside the device's range.
        SolverError: the device's chain does not close at some angle.
    """
    params = params if params is not None else load_parameters()
    settings = tuple(settings) if settings is not None else _corner_settings(params)
    angles = np.asarray(angles_deg, dtype=float).reshape(-1)
    if angles.size == 0:
        raise SettingError("the angle sweep is empty; give at least one shoulder angle.")
    device = SkelexChain(params)
    beam, n = device.beam, device.beam.n_elements
    offset = complex(*params.shoulder_centre_in_top_frame_m)
    force = np.empty((len(settings), angles.size, 2))
    tip = np.empty_like(force)
    tip_angle = np.empty(force.shape[:2])
    distance = np.empty(force.shape[:2])
    unloaded = beam.solution(np.zeros(n), 0j, offset, NewtonStatus(True, 0, 0.0)).tip_m
    for s, setting in enumerate(settings):
        for a, state in enumerate(device.sweep(setting, np.radians(angles))):
            f = complex(state.unknowns[n], state.unknowns[n + 1])
            solution = beam.solution(state.unknowns[:n], f, offset, state.status)
            force[s, a] = f.real, f.imag
            tip[s, a], tip_angle[s, a] = solution.tip_m, solution.tip_angle_rad
            distance[s, a] = np.linalg.norm(solution.tip_m - unloaded)
    return DeviceLoads(
        settings=settings,
        angles_deg=angles,
        force_N=force,
        load_offset_m=np.array(params.shoulder_centre_in_top_frame_m, dtype=float),
        beam_tip_m=tip,
        beam_tip_angle_rad=tip_angle,
        reference_index=np.argmin(distance, axis=1),
        beam_length_m=params.beam_length_m,
    )


# -- the fit ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class FitReport:
    """How a fitted chain reproduces the beam on the cases it was fitted to.

    Attributes:
        guess: the physical first guess (chain_along_beam) the fit started from.
        hinge_arc_m: (N,) hinge positions along the unloaded frame [m].
        n_cases: load cases fitted (settings × angles).
        rotation_weight_m: a tip rotation error of 1 rad counts as this tip
            displacement [m].
        tip_error_max_pct: largest tip position error, % of beam length.
        tip_angle_error_max_deg: largest tip angle error [deg].
        guess_tip_error_max_pct: the same for the first guess, % of beam length.
        guess_tip_angle_error_max_deg: the same for the first guess [deg].
        converged: the least-squares solver met a tolerance (not only its budget).
        evaluations: residual evaluations of the least-squares solver.
        message: the solver's message.
        seconds: wall time of the fit, the device sweeps included [s].
    """

    guess: HingeChain
    hinge_arc_m: np.ndarray
    n_cases: int
    rotation_weight_m: float
    tip_error_max_pct: float
    tip_angle_error_max_deg: float
    guess_tip_error_max_pct: float
    guess_tip_angle_error_max_deg: float
    converged: bool
    evaluations: int
    message: str
    seconds: float


def pose_errors(
    chain: HingeChain, loads: DeviceLoads
) -> tuple[np.ndarray, np.ndarray, ChainEquilibrium]:
    """Tip position error (S, A) [m] and tip angle error (S, A) [rad] against the beam."""
    eq = chain.equilibrium(loads.force_N, load_offset_m=loads.load_offset_m)
    if not eq.status.converged:
        raise SolverError(
            f"the hinge chain found no equilibrium under a device load (residual "
            f"{eq.status.residual:.1e} rad); check its stiffness."
        )
    position = np.linalg.norm(eq.tip_m - loads.beam_tip_m, axis=-1)
    return position, eq.tip_angle_rad - loads.beam_tip_angle_rad, eq


def fit_hinge_chain(
    params: SkelexParameters | None = None,
    *,
    n_links: int = 10,
    hinge_arc_m: npt.ArrayLike | None = None,
    settings: Sequence[DeviceSetting] | None = None,
    angles_deg: npt.ArrayLike = FIT_ANGLES_DEG,
    rotation_weight_m: float | None = None,
    prior_weight: float = DEFAULT_PRIOR_WEIGHT,
) -> tuple[HingeChain, FitReport]:
    """Fit hinge stiffnesses and rest angles so the chain's tip follows the beam's.

    The device is swept (device_loads); at each setting and angle the chain carries
    the force the beam's top receives, at the same point, and the least-squares fit
    (scipy least_squares, analytic Jacobian by HingeChain.tip_sensitivity) minimises
    per case the tip position error over the beam length and the tip angle error
    times rotation_weight_m over the beam length. The default weight is the distance
    from the tip to the shoulder centre: an angle error δ moves the shoulder centre,
    where the arm and cable attach, by that distance times δ, so both terms measure
    displacement of the points the device works through. Fitted: log k (k stays
    positive) and θ0, from chain_along_beam's physical guess.

    The tip poses along a one-parameter family of loads pin only a few combinations
    of the 2N springs (the data's Jacobian has a condition number of order 1e10 at
    N = 10), so a weak prior holds the rest at the physical guess. Its residuals
    are prior_weight·Δ(log k_i) and prior_weight·Δθ0_i/δ_i, δ_i the hinge's largest
    deflection |φ − θ0| under the device's loads in the guess: each is the relative
    change it makes to the hinge's rotation at full load (DEFAULT_PRIOR_WEIGHT says
    what it costs).

    Args:
        params: device parameters; the project's calibrated Skelex 360 by default.
        n_links: number of links and hinges.
        hinge_arc_m: (n_links,) hinge positions along the frame [m]; hinge_layout_m
            by default. (SINGLE_REVOLUTE_ARC_M,) with n_links=1 is the paper's joint.
        settings: settings fitted; the corners of the B_c × B_a range by default.
        angles_deg: shoulder angles fitted [deg].
        rotation_weight_m: see above; |shoulder centre offset| by default.
        prior_weight: weight of the prior; 0 fits the tip poses alone.

    Returns:
        The fitted chain and how well it fits.

    Raises:
        ModelError: n_links < 1, hinge_arc_m not n_links increasing positions on the
            flexible length, or a negative weight.
        SolverError: the chain found no equilibrium under a device load.
    """
    from scipy.optimize import least_squares  # SciPy's optimisers for the fit only

    started = time.perf_counter()
    for name, value in (("rotation_weight_m", rotation_weight_m), ("prior_weight", prior_weight)):
        if value is not None and not (math.isfinite(value) and value >= 0.0):
            raise ModelError(f"{name} must be a finite weight >= 0, got {value}.")
    params = params if params is not None else load_parameters()
    beam = SkelexChain(params).beam
    if hinge_arc_m is None:
        arc = hinge_layout_m(beam, n_links)
    else:
        arc = np.asarray(hinge_arc_m, dtype=float).reshape(-1)
        if arc.size != n_links:
            raise ModelError(
                f"hinge_arc_m gives {arc.size} hinge positions for n_links = {n_links}; "
                f"give one position per link."
            )
    guess = chain_along_beam(beam, arc)
    loads = device_loads(params, settings=settings, angles_deg=angles_deg)
    offset = loads.load_offset_m
    weight_m = float(np.hypot(*offset)) if rotation_weight_m is None else float(rotation_weight_m)
    scale = np.array([1.0, 1.0, weight_m]) / params.beam_length_m
    target = np.concatenate([loads.beam_tip_m, loads.beam_tip_angle_rad[..., None]], axis=-1)
    k0, n = guess.stiffness_Nm_per_rad, guess.n_links
    _, _, guess_eq = pose_errors(guess, loads)
    deflection = np.abs(guess_eq.angles_rad - guess.rest_angles_rad).reshape(-1, n).max(axis=0)
    prior = prior_weight * np.concatenate([np.ones(n), 1 / np.maximum(deflection, 1e-9)])
    cache: dict[str, object] = {}

    def chain_at(p: np.ndarray) -> HingeChain:
        return guess.with_springs(k0 * np.exp(p[:n]), guess.rest_angles_rad + p[n:])

    def solve(p: np.ndarray) -> tuple[HingeChain, ChainEquilibrium]:
        if cache.get("p") is None or not np.array_equal(cache["p"], p):
            chain = chain_at(p)
            warm = cache.get("angles")
            eq = chain.equilibrium(loads.force_N, load_offset_m=offset, initial_angles_rad=warm)
            if not eq.status.converged:
                eq = chain.equilibrium(loads.force_N, load_offset_m=offset)
            if not eq.status.converged:
                raise SolverError(
                    f"the hinge chain found no equilibrium under a device load during the "
                    f"fit (residual {eq.status.residual:.1e} rad); fit fewer or stiffer links."
                )
            cache.update(p=p.copy(), chain=chain, eq=eq, angles=eq.angles_rad)
        return cache["chain"], cache["eq"]

    def residual(p: np.ndarray) -> np.ndarray:
        _, eq = solve(p)
        pose = np.concatenate([eq.tip_m, eq.tip_angle_rad[..., None]], axis=-1)
        return np.concatenate([((pose - target) * scale).reshape(-1), prior * p])

    def jacobian(p: np.ndarray) -> np.ndarray:
        chain, eq = solve(p)
        d = chain.tip_sensitivity(eq) * scale[:, None]  # (S, A, 3, 2N)
        return np.vstack([d.reshape(-1, 2 * n), np.diag(prior)])

    fit = least_squares(residual, np.zeros(2 * n), jac=jacobian, method="trf", x_scale="jac")
    chain = chain_at(fit.x)
    position, angle, _ = pose_errors(chain, loads)
    guess_position, guess_angle, _ = pose_errors(guess, loads)
    report = FitReport(
        guess=guess,
        hinge_arc_m=arc,
        n_cases=int(position.size),
        rotation_weight_m=weight_m,
        tip_error_max_pct=float(100 * position.max() / params.beam_length_m),
        tip_angle_error_max_deg=float(np.degrees(np.abs(angle).max())),
        guess_tip_error_max_pct=float(100 * guess_position.max() / params.beam_length_m),
        guess_tip_angle_error_max_deg=float(np.degrees(np.abs(guess_angle).max())),
        converged=bool(fit.status > 0),
        evaluations=int(fit.nfev),
        message=str(fit.message),
        seconds=time.perf_counter() - started,
    )
    return chain, report


# -- helpers ---------------------------------------------------------------------------


def _as_xy(z: np.ndarray | complex) -> np.ndarray:
    """Complex points (...,) as real (..., 2)."""
    z = np.asarray(z)
    return np.stack([z.real, z.imag], axis=-1)
