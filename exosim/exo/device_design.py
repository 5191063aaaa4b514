"""Which device delivers a support profile: Skelex parameters fitted to a target T(θ).

The target (design_target.py) is met by bounded least squares of the device model's
support torque (profile.support_profile, the closed chain of skelex.py) against it,
at every target angle with the same weight: the residual is (T_model − T_target)/√n,
so that the cost is the mean squared miss [N·m²]. The free parameters are scaled to
[0, 1] over their bounds. A chain that cannot close somewhere in the sweep (or only
by bending the frame beyond its range) is not an error but an evaluation to reject:
its residual is a constant far above any profile's (PENALTY), so the trust-region
step that reached it is refused. A slack cable is part of the model: T = 0 there.

The manufacturable box (`design_bounds`), each bound with its source:

- EI_Nm2 3–60 N·m², initial_curvature_per_m −2–2 1/m, cable_length_m 0.20–0.45 m,
  anchor_across_m −0.06–0.06 m (the anchor's offset across the frame; its place along
  the frame stays at the clamped base), centre_along_m −0.05–0.05 m and
  centre_across_m −0.20–0 m (the shoulder centre from the frame top), base_tilt_deg
  −30–30°: calibrate.FITTED's plausible box, where each bound's reason is given (a
  CFRP leaf spring's E·I, a frame following the back, the shoulder joint's place);
- bc_mm 20–50 mm and ba_mm 160–200 mm: the device's published ranges (params.toml,
  paper 2.1 and 3.1).

Free by default: DEFAULT_FREE, all but the tilt, which sets how the frame sits on the
belt rather than how it is made. The V's 140° and the frame's length stay as published
(params.toml): the designed device is written in calibrated.toml's format, which holds
the values above and no others.

The starts, their store and the multi-start search: design_starts.py.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from exosim.errors import ExosimError, SettingError, SolverError
from exosim.exo.calibrate import FITTED
from exosim.exo.design_target import DesignTarget
from exosim.exo.params import SkelexParameters
from exosim.exo.profile import support_profile
from exosim.exo.skelex import DeviceSetting, check_setting_mm

__all__ = [
    "DEFAULT_FREE",
    "DESIGN_KEYS",
    "Bound",
    "DesignObjective",
    "DesignProblem",
    "design_bounds",
    "design_problem",
    "device_from_values",
    "device_torque_Nm",
    "device_values",
    "least_squares_fit",
    "torque_and_jacobian",
]

DESIGN_KEYS = (
    "EI_Nm2",
    "initial_curvature_per_m",
    "cable_length_m",
    "anchor_across_m",
    "bc_mm",
    "ba_mm",
    "centre_along_m",
    "centre_across_m",
    "base_tilt_deg",
)
DEFAULT_FREE = DESIGN_KEYS[:8]
PENALTY = 10.0
"""A closed-less evaluation's residual at every angle, in units of the target's largest
|T| + 1 N·m (chosen: ten times more than any profile of the right sign misses by)."""
STEP_U = 1e-5  # finite-difference step in scaled units (Newton solves to 1e-11)
TOLERANCE = 1e-10  # least_squares' ftol, xtol and gtol


@dataclasses.dataclass(frozen=True)
class Bound:
    """A parameter's manufacturable range [low, high] (its unit is in the key)."""

    key: str
    low: float
    high: float
    source: str


def design_bounds(params: SkelexParameters) -> dict[str, Bound]:
    """The manufacturable box by DESIGN_KEYS (the module docstring gives each source)."""
    fitted = {f.key: f for f in FITTED}
    bounds = {
        key: Bound(
            key, fitted[key].low, fitted[key].high, f"calibrate.FITTED: {fitted[key].reason}"
        )
        for key in DESIGN_KEYS
        if key in fitted
    }
    (bc_low, bc_high), (ba_low, ba_high) = params.bc_range_m, params.ba_range_m
    bounds["bc_mm"] = Bound("bc_mm", bc_low * 1000, bc_high * 1000, "params.toml (paper 2.1)")
    bounds["ba_mm"] = Bound("ba_mm", ba_low * 1000, ba_high * 1000, "params.toml (paper 3.1)")
    return {key: bounds[key] for key in DESIGN_KEYS}


def device_values(params: SkelexParameters, bc_mm: float, ba_mm: float) -> dict[str, float]:
    """The DESIGN_KEYS values of a device and setting."""
    along, across = params.shoulder_centre_in_top_frame_m
    return {
        "EI_Nm2": params.EI_Nm2,
        "initial_curvature_per_m": params.initial_curvature_per_m,
        "cable_length_m": params.cable_length_m,
        "anchor_across_m": params.cable_anchor_in_base_frame_m[1],
        "bc_mm": bc_mm,
        "ba_mm": ba_mm,
        "centre_along_m": along,
        "centre_across_m": across,
        "base_tilt_deg": math.degrees(params.base_tilt_rad),
    }


def device_from_values(
    base: SkelexParameters, values: dict[str, float]
) -> tuple[SkelexParameters, DeviceSetting]:
    """`base` with the DESIGN_KEYS `values`, and its setting (ModelError if invalid)."""
    params = base.with_values(
        EI_Nm2=values["EI_Nm2"],
        initial_curvature_per_m=values["initial_curvature_per_m"],
        cable_length_m=values["cable_length_m"],
        cable_anchor_in_base_frame_m=(
            base.cable_anchor_in_base_frame_m[0],
            values["anchor_across_m"],
        ),
        shoulder_centre_in_top_frame_m=(values["centre_along_m"], values["centre_across_m"]),
        base_tilt_rad=math.radians(values["base_tilt_deg"]),
    )
    return params, DeviceSetting.from_mm(values["bc_mm"], values["ba_mm"])


@dataclasses.dataclass(frozen=True)
class DesignProblem:
    """What to fit: the target, the device it starts from and what may change.

    Attributes:
        target: the wanted T(θ).
        base: the device whose parameters are kept where not free (the calibrated one).
        fixed: every DESIGN_KEYS value of the base at its setting (start 0's point).
        bounds: (k,) the free parameters' bounds, in DESIGN_KEYS order.
        max_steps: least-squares function evaluations per start (its Jacobian's not
            counted).
    """

    target: DesignTarget
    base: SkelexParameters
    fixed: dict[str, float]
    bounds: tuple[Bound, ...]
    max_steps: int = 60

    @property
    def free(self) -> tuple[str, ...]:
        """The free parameters' keys."""
        return tuple(b.key for b in self.bounds)


def design_problem(
    target: DesignTarget,
    base: SkelexParameters,
    *,
    bc_mm: float,
    ba_mm: float,
    free: Sequence[str] = DEFAULT_FREE,
    narrowed: dict[str, tuple[float, float]] | None = None,
    max_steps: int = 60,
) -> DesignProblem:
    """The problem, checked: known free names, bounds inside the box, a valid setting.

    Args:
        bc_mm, ba_mm: the setting where B_c, B_a are not free, and start 0's.
        narrowed: tighter bounds (low, high) for some free parameters.

    Raises:
        SettingError: an unknown or repeated name, a bound outside the manufacturable
            box or not low < high, a setting outside the device's range.
    """
    check_setting_mm(bc_mm, ba_mm, base, names=("B_c (--bc-mm)", "B_a (--ba-mm)"))
    box = design_bounds(base)
    unknown = [k for k in free if k not in box]
    if unknown or not free or len(set(free)) != len(free):
        raise SettingError(
            f"--free {','.join(free)} must name distinct parameters of {', '.join(DESIGN_KEYS)}"
            f"{f'; unknown: {unknown[0]}' if unknown else ''}."
        )
    bounds = dict(box)
    for key, (low, high) in (narrowed or {}).items():
        if key not in free:
            raise SettingError(f"--bound {key}: not a free parameter (--free {','.join(free)}).")
        whole = box[key]
        if not (whole.low <= low < high <= whole.high):
            raise SettingError(
                f"--bound {key}={low:g}:{high:g} is not a range inside the manufacturable "
                f"{whole.low:g}–{whole.high:g} ({whole.source}); give low < high inside it."
            )
        bounds[key] = dataclasses.replace(whole, low=low, high=high, source="narrowed (--bound)")
    return DesignProblem(
        target=target,
        base=base,
        fixed=device_values(base, bc_mm, ba_mm),
        bounds=tuple(bounds[k] for k in DESIGN_KEYS if k in free),
        max_steps=max_steps,
    )


def device_torque_Nm(problem: DesignProblem, values: dict[str, float]) -> np.ndarray | None:
    """T at the target's angles of the device with `values`; None if it cannot close."""
    try:
        params, setting = device_from_values(problem.base, values)
        return support_profile(setting, problem.target.angles_deg, params=params).support_torque_Nm
    except ExosimError:
        return None


class DesignObjective:
    """The scaled least-squares problem of one start, counting its model evaluations."""

    def __init__(self, problem: DesignProblem) -> None:
        self.problem = problem
        self.lows = np.array([b.low for b in problem.bounds])
        self.highs = np.array([b.high for b in problem.bounds])
        self.target = problem.target.torque_Nm
        self.root_n = math.sqrt(self.target.size)
        self.penalty = PENALTY * (float(np.max(np.abs(self.target))) + 1.0)
        self.evaluations = 0
        self._last: tuple[bytes, np.ndarray | None] = (b"", None)

    def values(self, u: np.ndarray) -> dict[str, float]:
        x = self.lows + np.asarray(u) * (self.highs - self.lows)
        return {
            **self.problem.fixed,
            **{k: float(v) for k, v in zip(self.problem.free, x, strict=True)},
        }

    def scaled(self, values: dict[str, float]) -> np.ndarray:
        x = np.array([values[k] for k in self.problem.free])
        return np.clip((x - self.lows) / (self.highs - self.lows), 0.0, 1.0)

    def torque(self, u: np.ndarray) -> np.ndarray | None:
        key = np.asarray(u, dtype=float).tobytes()
        if self._last[0] != key:
            self.evaluations += 1
            self._last = (key, device_torque_Nm(self.problem, self.values(u)))
        return self._last[1]

    def residual(self, u: np.ndarray) -> np.ndarray:
        torque = self.torque(u)
        if torque is None:
            return np.full(self.target.size, self.penalty / self.root_n)
        return (torque - self.target) / self.root_n

    def jacobian(self, u: np.ndarray) -> np.ndarray:
        """Forward differences, backward at the upper bound or where forward cannot
        close; a column is zero where neither side closes."""
        u = np.asarray(u, dtype=float)
        r0 = self.residual(u)
        columns = np.zeros((self.target.size, u.size))
        for j in range(u.size):
            for h in (STEP_U, -STEP_U) if u[j] + STEP_U <= 1.0 else (-STEP_U, STEP_U):
                shifted = u.copy()
                shifted[j] += h
                if self.torque(shifted) is not None:
                    columns[:, j] = (self.residual(shifted) - r0) / h
                    break
        self.torque(u)  # leave u's torque as the last evaluated
        return columns


def torque_and_jacobian(
    problem: DesignProblem, values: dict[str, float]
) -> tuple[np.ndarray, np.ndarray]:
    """T [N·m] (n,) of the device with `values` and dT/du (n, k) per unit of each free
    parameter's scaled range (u = (x − low)/(high − low)).

    Raises:
        SolverError: the device cannot close.
    """
    objective = DesignObjective(problem)
    u = objective.scaled(values)
    torque = objective.torque(u)
    if torque is None:
        raise SolverError("the fitted device's chain does not close; this is a bug.")
    return torque, objective.jacobian(u) * objective.root_n


def least_squares_fit(objective: DesignObjective, u0: np.ndarray):
    """SciPy's bounded trust-region least squares of `objective` from `u0` (scaled);
    returns its OptimizeResult."""
    from scipy.optimize import least_squares  # SciPy's optimisers for the fits only

    return least_squares(
        objective.residual,
        u0,
        jac=objective.jacobian,
        bounds=(0.0, 1.0),
        method="trf",
        x_scale=1.0,
        ftol=TOLERANCE,
        xtol=TOLERANCE,
        gtol=TOLERANCE,
        max_nfev=objective.problem.max_steps,
    )
