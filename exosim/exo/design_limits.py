"""What a fitted design cannot reach, and which of its parameters the target determines.

Unreached: the target angles where the best device still misses by more than the
tolerance (`tolerance_Nm`: 5 % of the target's largest |T|, at least 0.05 N·m),
grouped in contiguous ranges. Each range gets the causes the mechanism shows there,
each computed at the fitted device:

- the cable is slack (its span with the frame unloaded is shorter than the cable), so
  T = 0; the cable that would stay taut is tried, and whether the chain then closes;
- the target is negative: the cable only pulls, so T = B_c·F_c·sin φ is negative only
  where the cable arm has turned past the cable's line (φ < 0);
- a parameter is held at its bound while moving past it would shrink the miss there
  (the gradient of the range's squared miss points out of the box); for E·I, the
  E·I that would match the range alone (T is proportional to E·I);
- more support is wanted near the frame's least deformed angle, where T falls with the
  frame's deflection;
- the target changes faster than the fitted profile does anywhere (N·m/°);
- none of these: the least-squares compromise with the other angles, naming the free
  parameter that the range alone would move the most, and which way.

Determination (local, at the fit): with J = dT/du, the Jacobian per unit of each
free parameter's scaled range, the largest change of one parameter that the others
can compensate to within `IDENTIFY_RMS_NM` of RMS torque is ε·√((JᵀJ/n)⁻¹)ⱼⱼ. A
parameter is determined when that is at most 1 % of its range. The weakest
combination, the singular vector of the smallest singular value, says which
parameters trade off against each other (E·I against the profile's other scales);
it is given as the step that moves its largest part by a tenth of that parameter's
range, with the RMS change of T it makes (linearised). Parameters held at a bound
are left out (the bound holds them).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from exosim.exo.device_design import (
    DesignProblem,
    device_from_values,
    device_torque_Nm,
    torque_and_jacobian,
)
from exosim.exo.profile import SupportProfile, support_profile
from exosim.exo.skelex import SkelexChain

__all__ = ["DesignLimits", "Determination", "Unreached", "design_limits", "tolerance_Nm"]

IDENTIFY_RMS_NM = 0.01
"""The RMS torque change a parameter's change must cause to count as seen [N·m]
(chosen: a tenth of a percent of the device's peak of about 8 N·m)."""
DETERMINED_FRACTION = 0.01  # of the parameter's range
WEAKEST_STEP = 0.1  # the weakest combination's largest part, in its parameter's range
AT_BOUND_U = 1e-6  # scaled distance from a bound that counts as on it
NEAR_DEG = 30.0  # how near the least deformed angle a range is said to be near it [deg]
STEEPER = 1.5  # how much steeper than the fitted profile a target's slope is reported


def tolerance_Nm(target_Nm: np.ndarray) -> float:
    """The miss above which an angle counts as unreached [N·m]."""
    return max(0.05, 0.05 * float(np.max(np.abs(target_Nm))))


@dataclasses.dataclass(frozen=True)
class Unreached:
    """A range of target angles the fitted device misses.

    Attributes:
        from_deg, to_deg: the range [deg].
        worst_deg: the angle of the largest miss [deg].
        worst_miss_Nm: T_model − T_target there [N·m] (negative: too little support).
        causes: what the mechanism shows there, one sentence each.
    """

    from_deg: float
    to_deg: float
    worst_deg: float
    worst_miss_Nm: float
    causes: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class Determination:
    """How well the target fixes one free parameter (at the fit).

    Attributes:
        key: the parameter.
        value: its fitted value.
        uncertainty: the change of it the others compensate to within IDENTIFY_RMS_NM
            (inf: none of T's change is its own); 0 when held at a bound.
        span: its range, high − low.
        at_bound: "low" or "high" when held at that bound, else "".
        determined: at a bound, or uncertainty within 1 % of its range.
    """

    key: str
    value: float
    uncertainty: float
    span: float
    at_bound: str
    determined: bool


@dataclasses.dataclass(frozen=True)
class DesignLimits:
    """What the fitted device cannot reach and what the target determines.

    Attributes:
        tolerance_Nm: the miss above which an angle is unreached [N·m].
        unreached: the ranges missed.
        determinations: per free parameter.
        weakest: the step along the weakest combination (by key, in its unit), its
            largest part a tenth of that parameter's range; empty with fewer than two
            parameters off their bounds.
        weakest_rms_Nm: the RMS change of T along `weakest` (linearised) [N·m].
    """

    tolerance_Nm: float
    unreached: tuple[Unreached, ...]
    determinations: tuple[Determination, ...]
    weakest: dict[str, float]
    weakest_rms_Nm: float


def _ranges(mask: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the contiguous runs where `mask` holds."""
    runs, start = [], None
    for i, flag in enumerate([*mask, False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            runs.append(np.arange(start, i))
            start = None
    return runs


def _slack_cause(problem, values, profile: SupportProfile, idx, target, tol) -> str | None:
    slack = np.array([profile.states[i].cable_slack for i in idx])
    wanted = slack & (target[idx] > tol)
    if not wanted.any():
        return None
    params, setting = device_from_values(problem.base, values)
    chain = SkelexChain(params)
    angles = profile.angles_deg[idx][wanted]
    first, last = float(angles[0]), float(angles[-1])
    span_mm = 1000 * chain._unloaded_distance(setting, math.radians(first))
    needed_m = chain._unloaded_distance(setting, math.radians(last))
    text = (
        f"the cable is slack from {first:g}° (with the frame unloaded its span, "
        f"{span_mm:.1f} mm, is shorter than the {values['cable_length_m'] * 1000:.1f} mm "
        f"cable), so T = 0 where the target asks up to {float(np.max(target[idx][wanted])):.2f} "
        f"N·m; to stay taut to {last:g}° the cable would have to be shorter than "
        f"{needed_m * 1000:.1f} mm"
    )
    bound = next((b for b in problem.bounds if b.key == "cable_length_m"), None)
    if bound is not None and needed_m < bound.low:
        return text + f", below the box's shortest, {bound.low * 1000:g} mm"
    shorter = device_torque_Nm(problem, {**values, "cable_length_m": needed_m * (1 - 1e-3)})
    if shorter is None:
        return text + (
            ", and with such a cable the chain cannot close over the sweep (the frame would "
            "have to bend beyond its range)"
        )
    rms = float(np.sqrt(np.mean((shorter - problem.target.torque_Nm) ** 2)))
    return text + f"; such a cable closes but misses by {rms:.3f} N·m RMS over the whole target"


def _negative_cause(torque, target, angles, idx, tol) -> str | None:
    if not np.any(target[idx] < -tol):
        return None
    k = idx[int(np.argmin(target[idx]))]
    negative = angles[torque < 0]
    where = (
        f"the fitted device's is negative at {negative[0]:g}°–{negative[-1]:g}° only"
        if negative.size
        else "the fitted device's is nowhere negative"
    )
    return (
        f"the target is negative (down to {target[k]:.2f} N·m at {angles[k]:g}°), asking the "
        "device to lower the arm: the cable only pulls, so T = B_c·F_c·sin φ is negative only "
        f"where the cable arm has turned past the cable's line; {where}"
    )


def _bound_causes(problem, values, u, jacobian, miss, idx, torque, target) -> list[str]:
    causes = []
    gradient = miss[idx] @ jacobian[idx]
    for j, bound in enumerate(problem.bounds):
        side = "upper" if u[j] > 1 - AT_BOUND_U else "lower" if u[j] < AT_BOUND_U else ""
        outward = gradient[j] < 0 if side == "upper" else gradient[j] > 0
        if not side or not outward or gradient[j] == 0:
            continue
        text = (
            f"{bound.key} is held at its {side} bound {values[bound.key]:g}, and beyond it the "
            "miss here would shrink"
        )
        if bound.key == "EI_Nm2" and np.any(torque[idx]):
            scale = float(target[idx] @ torque[idx] / (torque[idx] @ torque[idx]))
            text += (
                f": T is proportional to E·I, and this range alone would need E·I ≈ "
                f"{scale * values['EI_Nm2']:.1f} N·m²"
            )
        causes.append(text)
    return causes


def _undeformed_cause(profile: SupportProfile, torque, target, idx) -> str | None:
    least = profile.least_deformed_angle_deg
    angles = profile.angles_deg
    if np.mean(target[idx] - torque[idx]) <= 0 or np.min(np.abs(angles[idx] - least)) > NEAR_DEG:
        return None
    deflection_mm = 1000 * profile.tip_deflection_m
    peak = int(np.argmax(torque))
    return (
        f"the frame is least deformed at {least:g}°, and T follows its deflection: the frame "
        f"top is {np.min(deflection_mm[idx]):.1f}–{np.max(deflection_mm[idx]):.1f} mm from "
        f"unloaded here against {deflection_mm[peak]:.1f} mm where T peaks ({angles[peak]:g}°)"
    )


def _compromise(problem, u, jacobian, miss, idx) -> str:
    """The fallback cause: which free parameter this range alone pulls hardest."""
    text = "the cable is taut and no bound holds a parameter that would help"
    gradient = miss[idx] @ jacobian[idx]
    inside = [j for j in range(u.size) if AT_BOUND_U <= u[j] <= 1 - AT_BOUND_U]
    if not inside or not np.any(gradient[inside]):
        return text + f": {', '.join(problem.free)} cannot shape T(θ) to follow here"
    j = max(inside, key=lambda j: abs(gradient[j]))
    way = "up" if gradient[j] < 0 else "down"
    return (
        f"{text}: a compromise; this range alone would move {problem.bounds[j].key} {way} "
        "(of the free parameters the most), and the other angles hold it where it is"
    )


def _slope_cause(torque, target, angles, idx) -> str | None:
    target_slope = np.abs(np.gradient(target, angles))
    fitted_slope = np.abs(np.gradient(torque, angles))
    k = idx[int(np.argmax(target_slope[idx]))]
    if target_slope[k] <= STEEPER * float(np.max(fitted_slope)):
        return None
    return (
        f"the target changes by up to {target_slope[k]:.3f} N·m/° here (at {angles[k]:g}°), "
        f"steeper than the fitted profile anywhere ({float(np.max(fitted_slope)):.3f} N·m/° "
        "at most): the frame's stiffness and the cable's lever set how fast T can change"
    )


def _determinations(problem, values, u, jacobian) -> tuple[list[Determination], dict, float]:
    """Per free parameter, and the weakest combination (module docstring)."""
    on_low, on_high = u < AT_BOUND_U, u > 1 - AT_BOUND_U
    inside = np.flatnonzero(~(on_low | on_high))
    spans = np.array([b.high - b.low for b in problem.bounds])
    uncertainty_u = np.zeros(u.size)
    weakest: dict[str, float] = {}
    weakest_rms = math.nan
    if inside.size:
        scaled = jacobian[:, inside] / math.sqrt(jacobian.shape[0])
        _, singular, v_t = np.linalg.svd(scaled, full_matrices=False)
        seen = singular > singular[0] * 1e-9
        inverse = np.where(seen, 1.0 / np.where(seen, singular, 1.0) ** 2, np.inf)
        variance = (v_t.T**2 * np.where(v_t.T**2 > 0, inverse, 0.0)).sum(axis=1)
        uncertainty_u[inside] = IDENTIFY_RMS_NM * np.sqrt(variance)
        if inside.size > 1 and seen[-1]:
            step_u = WEAKEST_STEP * v_t[-1] / np.max(np.abs(v_t[-1]))
            weakest_rms = float(singular[-1] * np.linalg.norm(step_u))
            step = step_u * spans[inside]
            weakest = {problem.bounds[j].key: float(d) for j, d in zip(inside, step, strict=True)}
    rows = []
    for j, bound in enumerate(problem.bounds):
        at_bound = "low" if on_low[j] else "high" if on_high[j] else ""
        rows.append(
            Determination(
                key=bound.key,
                value=values[bound.key],
                uncertainty=float(uncertainty_u[j] * spans[j]),
                span=float(spans[j]),
                at_bound=at_bound,
                determined=bool(at_bound) or bool(uncertainty_u[j] <= DETERMINED_FRACTION),
            )
        )
    return rows, weakest, weakest_rms


def design_limits(problem: DesignProblem, values: dict[str, float]) -> DesignLimits:
    """What the device with `values` (every DESIGN_KEYS value, the fit) misses of the
    target and why, and how well the target determines each free parameter."""
    torque, jacobian = torque_and_jacobian(problem, values)
    params, setting = device_from_values(problem.base, values)
    angles, target = problem.target.angles_deg, problem.target.torque_Nm
    profile = support_profile(setting, angles, params=params)
    lows = np.array([b.low for b in problem.bounds])
    highs = np.array([b.high for b in problem.bounds])
    u = (np.array([values[b.key] for b in problem.bounds]) - lows) / (highs - lows)
    miss = torque - target
    tol = tolerance_Nm(target)
    unreached = []
    for idx in _ranges(np.abs(miss) > tol):
        causes = [
            c
            for c in (
                _slack_cause(problem, values, profile, idx, target, tol),
                _negative_cause(torque, target, angles, idx, tol),
                _undeformed_cause(profile, torque, target, idx),
                *_bound_causes(problem, values, u, jacobian, miss, idx, torque, target),
                _slope_cause(torque, target, angles, idx),
            )
            if c
        ]
        if not causes:
            causes.append(_compromise(problem, u, jacobian, miss, idx))
        if idx[0] == 0:
            causes.insert(0, f"at the {angles[0]:g}° stop: T there is {torque[0]:.2f} N·m")
        k = idx[int(np.argmax(np.abs(miss[idx])))]
        unreached.append(
            Unreached(
                float(angles[idx[0]]),
                float(angles[idx[-1]]),
                float(angles[k]),
                float(miss[k]),
                tuple(causes),
            )
        )
    determinations, weakest, weakest_rms = _determinations(problem, values, u, jacobian)
    return DesignLimits(tol, tuple(unreached), tuple(determinations), weakest, weakest_rms)
