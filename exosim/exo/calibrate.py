"""Calibrate the unpublished Skelex 360 parameters to the paper's published targets.

The paper gives the device's geometry only in part: E·I, the frame's initial
curvature, the cable length L_c, the shoulder-centre offset P_Or_tb, the frame's
tilt and the cable anchor are not published. They are fitted here, inside
physically plausible bounds, to the published figures (TARGETS), as closely as the
mechanism allows (the TARGETS note says which conflict). `exosim calibrate --write`
reruns the fit and rewrites models/skelex/calibrated.toml with the values and how
closely each target is met.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from scipy.optimize import differential_evolution, minimize

from exosim.errors import ExosimError
from exosim.exo.params import DEFAULT_CALIBRATED_PATH, SkelexParameters
from exosim.exo.profile import SupportProfile, support_profile
from exosim.exo.search import Search
from exosim.exo.skelex import DeviceSetting

__all__ = [
    "FITTED",
    "FITTED_AXIS",
    "INITIAL_GUESS",
    "INITIAL_GUESS_INCLINED",
    "TARGETS",
    "Search",
    "Target",
    "TargetResult",
    "calibrate",
    "calibrated_table",
    "evaluate_targets",
    "report_lines",
    "write_calibration",
]


@dataclasses.dataclass(frozen=True)
class Target:
    """A published figure the model should reproduce.

    Attributes:
        name: short identifier.
        bc_mm, ba_mm: the setting it refers to; None for "every setting".
        quantity: "max_force_N", "max_angle_deg", "start_force_N" (support at the
            first angle), "least_deformed_deg", or "centre_anterior_mm" and
            "centre_superior_mm" (shoulder centre at 90° from the frame base, trunk
            frame).
        low, high: the published value as a range (equal for a single value).
        weight: scale of one unit of miss, in the quantity's unit.
        source: where the figure is published.
    """

    name: str
    bc_mm: float | None
    ba_mm: float | None
    quantity: str
    low: float
    high: float
    weight: float
    source: str

    @property
    def wanted(self) -> str:
        """The published value or range as text."""
        if self.low == self.high:
            return f"{self.low:g}"
        return f">= {self.low:g}" if math.isinf(self.high) else f"{self.low:g}-{self.high:g}"


TARGETS = (
    Target("max 50/160", 50, 160, "max_force_N", 40.8, 40.8, 0.5, "paper 3.1, Figure 6"),
    Target("angle 50/160", 50, 160, "max_angle_deg", 85, 85, 1.0, "paper 3.1"),
    Target("max 50/200", 50, 200, "max_force_N", 34.3, 34.3, 0.5, "paper 3.1; manual 3.5 kg"),
    Target("max 20/200", 20, 200, "max_force_N", 4.9, 4.9, 4.0, "manual 0.5 kg (paper 2.1)"),
    Target("angle, all", None, None, "max_angle_deg", 85, 90, 1.0, "paper abstract, 3.1"),
    Target("start, all", None, None, "start_force_N", 0, math.inf, 1.0, "paper 3.1: 20° stop"),
    Target("least 20", 20, 200, "least_deformed_deg", 190, 190, 5.0, "paper 2.3"),
    Target("least 50", 50, 200, "least_deformed_deg", 200, 200, 5.0, "paper 2.3"),
    Target("centre fwd", None, None, "centre_anterior_mm", 30, 110, 10.0, "anthropometry"),
    Target("centre up", None, None, "centre_superior_mm", 300, 400, 10.0, "anthropometry"),
)
"""Published figures. "start" asks that support at the 20° stop is not negative: the
paper's profiles start there with the support decreasing, not reversing.

The targets conflict within this mechanism: with the cable taut up to the least
deformed angle (190°-200°), the torque at B_c = 20 mm cannot fall to a seventh of
that at 50 mm, as the manufacturer's 0.5 kg-3.5 kg range asks (the frame's pull is
nearly linear in its deflection, and the deflection is offset by the same
pretension at every B_c). The weights set the priority: first the paper's own
model results at B_c = 50 mm and the peak angles, then the profile's shape (not
negative at the stop, taut to the least deformed angle), last the manufacturer's
"about 0.5 kg".

"centre fwd" and "centre up" place the shoulder rotation centre, worn and loaded
(every setting, arm at 90°), where the wearer's glenohumeral joint is relative to
the frame's base on the belt (chosen: with the stature proportions of Drillis and
Contini, acromion at 0.818 H and iliac crest near 0.6 H, the joint centre lies
0.3-0.4 m above the belt for H = 1.6-1.9 m, and 30-110 mm in front of the back)."""


@dataclasses.dataclass(frozen=True)
class Fitted:
    """A parameter the calibration fits, with its plausible bounds."""

    key: str
    low: float
    high: float
    reason: str


FITTED = (
    Fitted("EI_Nm2", 3.0, 60.0, "stacked CFRP leaf spring, 30-40 mm by 2-5 mm, E 70-130 GPa"),
    Fitted("initial_curvature_per_m", -2.0, 2.0, "a frame following or bowing off the back"),
    Fitted("base_tilt_deg", -30.0, 30.0, "the frame's base on the belt, within 30° of vertical"),
    Fitted("centre_along_m", -0.05, 0.05, "shoulder joint within 50 mm of the frame top's height"),
    Fitted("centre_across_m", -0.20, 0.0, "shoulder joint up to 200 mm in front of the frame"),
    Fitted("cable_length_m", 0.20, 0.45, "cable runs along the frame"),
    Fitted("anchor_across_m", -0.06, 0.06, "anchor bracket within 60 mm of the frame"),
)
FITTED_AXIS = (
    Fitted(
        "shoulder_axis_inclination_deg",
        0.0,
        25.0,
        "chosen: the paper names an internal-external inclination but gives no value; "
        "up to 25° keeps the arm's plane of motion nearer the sagittal plane, where the "
        "device is worn and its flexion measured, than the scapular plane (about 30°-45° "
        "in front of the frontal plane, so 45°-60° from the sagittal)",
    ),
    Fitted(
        "shoulder_axis_direction_deg",
        0.0,
        180.0,
        "every direction of lean; with the cable anchor and shoulder centre in the "
        "frame's plane, ψ and ψ + 180° are mirror images and support alike",
    ),
)
"""The inclined shoulder axis, fitted with FITTED by `exosim calibrate --inclined`."""
ANCHOR_ALONG_M = 0.028
"""The anchor sits at the end of the clamped base (chosen: the paper's "bottom part")."""


@dataclasses.dataclass(frozen=True)
class TargetResult:
    """How closely a target is met: the model's value and the miss beyond the range."""

    target: Target
    value: float
    miss: float


def _settings(params: SkelexParameters) -> list[tuple[float, float]]:
    return [(bc * 1000, ba * 1000) for bc in params.bc_levels_m for ba in params.ba_range_m]


def _refined_peak_deg(profile: SupportProfile) -> float:
    """Angle of maximum force, refined by a parabola through the top three points."""
    i = profile.max_index
    angles, force = profile.angles_deg, profile.support_force_N
    if 0 < i < len(angles) - 1:
        f0, f1, f2 = force[i - 1 : i + 2]
        denominator = f0 - 2 * f1 + f2
        if denominator < 0:
            step = angles[i + 1] - angles[i]
            return float(angles[i] + 0.5 * step * (f0 - f2) / denominator)
    return float(angles[i])


def _quantity(profile: SupportProfile, quantity: str) -> float:
    if quantity == "max_force_N":
        return float(profile.support_force_N.max())
    if quantity == "max_angle_deg":
        return _refined_peak_deg(profile)
    if quantity == "start_force_N":
        return float(profile.support_force_N[0])
    if quantity.startswith("centre_"):
        at_90 = profile.states[int(np.argmin(np.abs(profile.angles_deg - 90.0)))]
        anterior_mm, superior_mm = at_90.shoulder_centre_m * 1000
        return float(anterior_mm if quantity == "centre_anterior_mm" else superior_mm)
    return profile.least_deformed_angle_deg


def evaluate_targets(
    params: SkelexParameters, *, step_deg: float = 1.0
) -> tuple[list[TargetResult], dict[tuple[float, float], SupportProfile]]:
    """Profiles of every level × B_a and the result for each target.

    For "every setting" targets the value is the worst setting's.
    """
    lo, hi = (math.degrees(a) for a in params.angle_range_rad)
    angles = np.arange(lo, hi + step_deg / 2, step_deg)
    profiles = {
        (bc, ba): support_profile(DeviceSetting.from_mm(bc, ba), angles, params=params)
        for bc, ba in _settings(params)
    }
    results = []
    for target in TARGETS:
        keys = [(target.bc_mm, target.ba_mm)] if target.bc_mm is not None else list(profiles)
        values = [_quantity(profiles[k], target.quantity) for k in keys]
        misses = [max(target.low - v, v - target.high, 0.0) for v in values]
        worst = int(np.argmax(misses))
        results.append(TargetResult(target, values[worst], misses[worst]))
    return results, profiles


def _with_fitted(params: SkelexParameters, values: dict[str, float]) -> SkelexParameters:
    axis = {}
    if "shoulder_axis_inclination_deg" in values:
        axis = {
            "shoulder_axis_inclination_rad": math.radians(values["shoulder_axis_inclination_deg"]),
            "shoulder_axis_direction_rad": math.radians(values["shoulder_axis_direction_deg"]),
        }
    return params.with_values(
        **axis,
        EI_Nm2=values["EI_Nm2"],
        initial_curvature_per_m=values["initial_curvature_per_m"],
        base_tilt_rad=math.radians(values["base_tilt_deg"]),
        shoulder_centre_in_top_frame_m=(values["centre_along_m"], values["centre_across_m"]),
        cable_length_m=values["cable_length_m"],
        cable_anchor_in_base_frame_m=(ANCHOR_ALONG_M, values["anchor_across_m"]),
    )


def _fitted_values(params: SkelexParameters) -> dict[str, float]:
    along, across = params.shoulder_centre_in_top_frame_m
    return {
        "EI_Nm2": params.EI_Nm2,
        "initial_curvature_per_m": params.initial_curvature_per_m,
        "base_tilt_deg": math.degrees(params.base_tilt_rad),
        "centre_along_m": along,
        "centre_across_m": across,
        "cable_length_m": params.cable_length_m,
        "anchor_across_m": params.cable_anchor_in_base_frame_m[1],
        "shoulder_axis_inclination_deg": math.degrees(params.shoulder_axis_inclination_rad),
        "shoulder_axis_direction_deg": math.degrees(params.shoulder_axis_direction_rad),
    }


def _score(results: list[TargetResult]) -> float:
    return sum((r.miss / r.target.weight) ** 2 for r in results)


INITIAL_GUESS = {
    "EI_Nm2": 13.2257,
    "initial_curvature_per_m": 0.4069,
    "base_tilt_deg": 15.0,
    "centre_along_m": -0.05,
    "centre_across_m": -0.14459,
    "cable_length_m": 0.31197,
    "anchor_across_m": -0.04,
}
"""Start of the local search: the optimum of an earlier local search that had tighter
bounds (frame within 15° of vertical, shoulder centre at most 150 mm in front of the
frame) and no placement targets. Rerunning from here reproduces calibrated.toml."""


INITIAL_GUESS_INCLINED = {
    "EI_Nm2": 18.3354,
    "initial_curvature_per_m": -0.140569,
    "base_tilt_deg": 25.9969,
    "centre_along_m": -0.0499091,
    "centre_across_m": -0.189445,
    "cable_length_m": 0.311267,
    "anchor_across_m": -0.0327246,
    "shoulder_axis_inclination_deg": 12.5,
    "shoulder_axis_direction_deg": 90.0,
}
"""Start of the inclined local search: the planar calibration (calibrated.toml) with
the axis inclined halfway through its range, leaning up."""


class _Objective:
    """Weighted squared misses of TARGETS for parameters scaled to [0, 1] (picklable)."""

    def __init__(
        self, start: SkelexParameters, step_deg: float, fitted: tuple[Fitted, ...] = FITTED
    ) -> None:
        self.start, self.step_deg, self.fitted = start, step_deg, fitted
        self.lows = np.array([f.low for f in fitted])
        self.highs = np.array([f.high for f in fitted])

    def values(self, u: np.ndarray) -> dict[str, float]:
        x = self.lows + np.asarray(u) * (self.highs - self.lows)
        return {f.key: float(v) for f, v in zip(self.fitted, x, strict=True)}

    def scaled(self, values: dict[str, float]) -> np.ndarray:
        x = np.array([values[f.key] for f in self.fitted])
        return np.clip((x - self.lows) / (self.highs - self.lows), 0.0, 1.0)

    def __call__(self, u: np.ndarray) -> float:
        try:
            params = _with_fitted(self.start, self.values(u))
            results, _ = evaluate_targets(params, step_deg=self.step_deg)
        except ExosimError:
            return 1e6
        return _score(results)


def calibrate(
    start: SkelexParameters,
    *,
    search: Search = Search.LOCAL,
    max_evaluations: int = 600,
    step_deg: float = 2.0,
    workers: int = 1,
    seed: int = 0,
    inclined: bool = False,
) -> tuple[SkelexParameters, list[TargetResult]]:
    """Fit the unpublished parameters (FITTED) to TARGETS.

    Args:
        start: parameters whose published values are kept; the fitted ones are
            replaced.
        search: local (from INITIAL_GUESS) or global (differential evolution first).
        max_evaluations: objective evaluations of the Nelder–Mead stage.
        step_deg: angle step of the profiles during the fit [deg].
        workers: processes for the global stage.
        seed: random seed of the global stage (the result is reproducible).
        inclined: fit the shoulder axis's inclination and direction too
            (FITTED_AXIS), from INITIAL_GUESS_INCLINED.

    Returns:
        The fitted parameters and the targets evaluated at 1° steps.
    """
    fitted_keys = FITTED + FITTED_AXIS if inclined else FITTED
    objective = _Objective(start, step_deg, fitted_keys)
    u0 = objective.scaled(INITIAL_GUESS_INCLINED if inclined else INITIAL_GUESS)
    if search is Search.GLOBAL:
        found = differential_evolution(
            objective,
            [(0.0, 1.0)] * len(fitted_keys),
            seed=seed,
            popsize=10,
            maxiter=40,
            tol=1e-6,
            polish=False,
            init="sobol",
            updating="deferred",
            workers=workers,
        )
        u0 = found.x
    best = minimize(
        objective,
        u0,
        method="Nelder-Mead",
        bounds=[(0.0, 1.0)] * len(fitted_keys),
        options={"maxfev": max_evaluations, "xatol": 1e-5, "fatol": 1e-7},
    )
    # round as calibrated.toml stores them, so that its report is what it holds
    rounded = {k: float(f"{v:.6g}") for k, v in objective.values(best.x).items()}
    fitted = _with_fitted(start, rounded)
    results, _ = evaluate_targets(fitted)
    return fitted, results


def report_lines(results: list[TargetResult]) -> list[str]:
    """One line per target: wanted, got, miss beyond the published range, source."""
    return [
        f"{r.target.name:<13} wanted {r.target.wanted:<7} got {r.value:7.2f}  "
        f"miss {r.miss:5.2f}  ({r.target.source})"
        for r in results
    ]


def write_calibration(
    params: SkelexParameters,
    results: list[TargetResult],
    path: Path = DEFAULT_CALIBRATED_PATH,
) -> None:
    """Write the fitted values and the target report to calibrated.toml atomically.

    The shoulder axis's keys are written only for an inclined axis, so that a planar
    calibration is written as before.
    """
    lines = [
        "# Calibrated Skelex 360 parameters, written by `exosim calibrate --write`.",
        "# Fitted within plausible bounds (exosim/exo/calibrate.py, FITTED) to the",
        "# paper's published targets. How closely each target is met (1° sweeps):",
        *(f"#   {line}" for line in report_lines(results)),
        "",
        *calibrated_table(params),
        "",
        "[report]  # model value and miss beyond the published range, per target",
        *(f'"{r.target.name}" = {{ got = {r.value:.6g}, miss = {r.miss:.6g} }}' for r in results),
        "",
    ]
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text("\n".join(lines), encoding="utf-8")
    temporary.replace(path)


def calibrated_table(params: SkelexParameters) -> list[str]:
    """The lines of calibrated.toml's [calibrated] table for `params` (6 significant
    digits); the shoulder axis's keys only for an inclined axis."""
    v = _fitted_values(params)
    anchor_along_m = params.cable_anchor_in_base_frame_m[0]
    lines = [
        "[calibrated]",
        f"EI_Nm2 = {v['EI_Nm2']:.6g}",
        f"initial_curvature_per_m = {v['initial_curvature_per_m']:.6g}",
        f"base_tilt_deg = {v['base_tilt_deg']:.6g}",
        f"shoulder_centre_in_top_frame_m = [{v['centre_along_m']:.6g}, {v['centre_across_m']:.6g}]",
        f"cable_length_m = {v['cable_length_m']:.6g}",
        f"cable_anchor_in_base_frame_m = [{anchor_along_m:g}, {v['anchor_across_m']:.6g}]",
    ]
    if params.shoulder_axis_inclination_rad != 0.0:
        lines += [
            f"shoulder_axis_inclination_deg = {v['shoulder_axis_inclination_deg']:.6g}",
            f"shoulder_axis_direction_deg = {v['shoulder_axis_direction_deg']:.6g}",
        ]
    return lines
