"""The forms a designed support profile T(θ) may take, and the limits a passive device holds.

A form maps a parameter vector p to T(θ) over the device's range 20°–200° (θ the
shoulder elevation in degrees; outside it the ideal mode holds θ at the range's ends)
and gives T's Jacobian in p, so that an objective's gradient in T at each frame becomes
its gradient in p by the chain rule. Each form states its limits as constraints on p
for SciPy's SLSQP:

- `SplineForm`: a clamped cubic B-spline with n coefficients on uniform knots over
  20°–200°. T is linear in the coefficients, so T's Jacobian is the basis itself. A
  B-spline lies in the convex hull of its coefficients and its derivative is a
  quadratic B-spline whose coefficients are the coefficients' scaled differences, so
  0 ≤ cⱼ ≤ peak gives 0 ≤ T ≤ peak and |Δcⱼ|·3/(tⱼ₊₄ − tⱼ₊₁) ≤ slope gives
  |dT/dθ| ≤ slope at every angle, not only at the knots: linear constraints, exact
  (and slightly conservative) on the whole range. (A PCHIP through knot values has no
  overshoot either, but its slopes are not linear in the values, nor differentiable
  where a slope changes sign.) Some coefficients may be held at given values (bounds
  equal to the value): `uncovered` names those the trials' angles barely reach.
- `Gauss5Form`: the study's five-term Gaussian (a, b, c per term, `Gauss5`), its
  limits checked on a 1° grid (`GRID_DEG`) as nonlinear constraints.

`PassiveLimits.of_device` takes the defaults from the device's own settings (every
B_c level at both ends of B_a): the largest peak torque and the steepest slope of
their T(θ) over 20°–200° (`setting_gauss5`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exosim.errors import SettingError
from exosim.exo.params import SkelexParameters
from exosim.exo.profile import Gauss5, fit_gauss5, setting_gauss5
from exosim.exo.skelex import DeviceSetting

__all__ = [
    "GRID_DEG",
    "RANGE_DEG",
    "Gauss5Form",
    "PassiveLimits",
    "ProfileForm",
    "SplineForm",
    "device_settings",
    "make_form",
]

RANGE_DEG = (20.0, 200.0)
"""The device's range: its stop at 20° (paper 3.1) to the 200° it is recorded to."""
GRID_DEG = np.arange(20.0, 201.0, 1.0)
"""Where the gauss5 form's limits are checked, the profiles drawn and fitted."""
UNCOVERED_BASIS = 1.0 / 6.0
"""A spline coefficient whose basis function stays below this at every angle of a range
is one the range barely reaches (chosen: a uniform cubic B-spline's value one knot
interval inside its support, so the range reaches less than one interval into it)."""
FORMS = ("spline", "gauss5")


@dataclass(frozen=True)
class PassiveLimits:
    """What a passive device can hold: 0 ≤ T ≤ peak and |dT/dθ| ≤ slope over 20°–200°.

    Attributes:
        peak_Nm: the largest support torque [N·m], positive.
        max_slope_Nm_per_deg: the steepest change of torque with angle [N·m/deg], positive.
    """

    peak_Nm: float
    max_slope_Nm_per_deg: float

    def __post_init__(self) -> None:
        for name, option in (
            ("peak_Nm", "--peak-Nm"),
            ("max_slope_Nm_per_deg", "--max-slope-Nm-per-deg"),
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise SettingError(f"{option} must be positive, not {value:g}.")

    @classmethod
    def of_device(cls, params: SkelexParameters) -> PassiveLimits:
        """The largest peak and steepest slope of the device's settings' T(θ)."""
        fits = [setting_gauss5(setting, params) for setting in device_settings(params)]
        return cls(
            peak_Nm=max(float(fit.torque_Nm(GRID_DEG).max()) for fit in fits),
            max_slope_Nm_per_deg=max(
                float(np.abs(fit.torque_slope_Nm_per_deg(GRID_DEG)).max()) for fit in fits
            ),
        )


def device_settings(params: SkelexParameters) -> list[DeviceSetting]:
    """Every B_c level of the device at both ends of its B_a range."""
    return [
        DeviceSetting(bc_m=bc, ba_m=ba) for ba in params.ba_range_m for bc in params.bc_levels_m
    ]


class ProfileForm:
    """A family of T(θ) with parameters p (see the module's docstring)."""

    name: str
    size: int

    def torque_Nm(self, p: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        """T [N·m] at angles [deg] inside 20°–200°, any shape."""
        raise NotImplementedError

    def slope_Nm_per_deg(self, p: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        """dT/dθ [N·m/deg] at angles [deg] inside 20°–200°, any shape."""
        raise NotImplementedError

    def jacobian(self, p: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        """(n, size) dT/dp at the n angles [deg] (flattened)."""
        raise NotImplementedError

    def constraints(self, limits: PassiveLimits) -> list[dict]:
        """SLSQP's inequality constraints (fun(p) ≥ 0) for `limits`."""
        raise NotImplementedError

    def bounds(self, limits: PassiveLimits) -> list[tuple[float, float]]:
        """Each parameter's bounds."""
        raise NotImplementedError

    def start(self, profile: Gauss5, limits: PassiveLimits) -> np.ndarray:
        """Parameters near `profile` (a device setting's T) that meet `limits`."""
        raise NotImplementedError

    def random_start(self, rng: np.random.Generator, limits: PassiveLimits) -> np.ndarray:
        """A seeded start that meets `limits`."""
        raise NotImplementedError

    def violation(self, p: np.ndarray, limits: PassiveLimits) -> float:
        """How far T breaks `limits` on `GRID_DEG` [N·m or N·m/deg]; 0 when it holds."""
        torque = self.torque_Nm(p, GRID_DEG)
        slope = self.slope_Nm_per_deg(p, GRID_DEG)
        return float(
            max(
                0.0,
                -torque.min(),
                torque.max() - limits.peak_Nm,
                np.abs(slope).max() - limits.max_slope_Nm_per_deg,
            )
        )

    def gauss5(self, p: np.ndarray) -> Gauss5:
        """T as a five-term Gaussian: `fit_gauss5` over `GRID_DEG` (errors in the fit)."""
        return fit_gauss5(GRID_DEG, self.torque_Nm(p, GRID_DEG))


class SplineForm(ProfileForm):
    """A clamped cubic B-spline with `size` coefficients on uniform knots over 20°–200°,
    the coefficients `held` (index -> value [N·m]) fixed."""

    name = "spline"

    def __init__(self, size: int, held: dict[int, float] | None = None) -> None:
        if size < 4:
            raise SettingError(f"--knots must be at least 4 (a cubic spline), not {size}.")
        low, high = RANGE_DEG
        self.size = size
        self.held = dict(sorted((held or {}).items()))
        inner = np.linspace(low, high, size - 2)[1:-1]
        self.knots_deg = np.concatenate([[low] * 4, inner, [high] * 4])
        # dT/dθ's coefficients are (cⱼ₊₁ − cⱼ)/stepⱼ: D c, D (size − 1, size)
        self.step_deg = (self.knots_deg[4 : size + 3] - self.knots_deg[1:size]) / 3.0
        self.difference = (np.eye(size - 1, size, 1) - np.eye(size - 1, size)) / self.step_deg[
            :, None
        ]

    def _basis(self, angles_deg: np.ndarray) -> np.ndarray:
        from scipy.interpolate import BSpline  # SciPy's splines for the design only

        theta = np.clip(np.asarray(angles_deg, dtype=float).reshape(-1), *RANGE_DEG)
        return BSpline.design_matrix(theta, self.knots_deg, 3).toarray()

    def torque_Nm(self, p: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        shape = np.shape(angles_deg)
        return (self._basis(angles_deg) @ p).reshape(shape)

    def slope_Nm_per_deg(self, p: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        from scipy.interpolate import BSpline

        theta = np.clip(np.asarray(angles_deg, dtype=float), *RANGE_DEG)
        return BSpline(self.knots_deg, p, 3).derivative()(theta)

    def jacobian(self, p: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        return self._basis(angles_deg)

    def constraints(self, limits: PassiveLimits) -> list[dict]:
        slope, d = limits.max_slope_Nm_per_deg, self.difference
        return [
            {"type": "ineq", "fun": lambda p: slope - d @ p, "jac": lambda p: -d},
            {"type": "ineq", "fun": lambda p: slope + d @ p, "jac": lambda p: d},
        ]

    def bounds(self, limits: PassiveLimits) -> list[tuple[float, float]]:
        free = (0.0, limits.peak_Nm)
        return [(self.held[j],) * 2 if j in self.held else free for j in range(self.size)]

    def violation(self, p: np.ndarray, limits: PassiveLimits) -> float:
        """`ProfileForm.violation`, or how far a held coefficient has moved, if more."""
        moved = [abs(p[j] - value) for j, value in self.held.items()]
        return max([super().violation(p, limits), *moved])

    def uncovered(self, covered_deg: tuple[float, float]) -> list[int]:
        """The coefficients whose basis functions stay below `UNCOVERED_BASIS` at every
        angle of `covered_deg` (lowest, highest [deg]): what angles outside it decide."""
        low, high = covered_deg
        inside = GRID_DEG[(GRID_DEG > low) & (GRID_DEG < high)]
        weight = self._basis(np.concatenate([[low], inside, [high]])).max(axis=0)
        return [int(j) for j in np.flatnonzero(weight < UNCOVERED_BASIS)]

    def holding(self, held: dict[int, float]) -> SplineForm:
        """This form with the coefficients `held` (index -> value [N·m]) fixed."""
        return SplineForm(self.size, held)

    def start(self, profile: Gauss5, limits: PassiveLimits) -> np.ndarray:
        basis = self._basis(GRID_DEG)
        p = np.linalg.lstsq(basis, profile.torque_Nm(GRID_DEG), rcond=None)[0]
        return self._feasible(p, limits)

    def random_start(self, rng: np.random.Generator, limits: PassiveLimits) -> np.ndarray:
        steps = rng.uniform(-1.0, 1.0, self.size - 1) * limits.max_slope_Nm_per_deg
        first = rng.uniform(0.0, limits.peak_Nm)
        return self._feasible(
            first + np.concatenate([[0.0], np.cumsum(steps * self.step_deg)]), limits
        )

    def _feasible(self, p: np.ndarray, limits: PassiveLimits) -> np.ndarray:
        """`p` clipped into the bounds, the held coefficients set, and coefficient by
        coefficient from the first, each free one cut to within the slope limit's reach
        of the one before it and of every held one. (Held values that meet the limits
        leave every such cut non-empty: on a line, intervals that meet pairwise share a
        point.)"""
        out = np.clip(p, 0.0, limits.peak_Nm)
        out[list(self.held)] = list(self.held.values())
        # reach from coefficient 0 to each: the largest change the slope limit allows
        reach = np.concatenate([[0.0], np.cumsum(limits.max_slope_Nm_per_deg * self.step_deg)])
        for j in range(self.size):
            if j in self.held:
                continue
            low, high = 0.0, limits.peak_Nm
            if j:
                step = limits.max_slope_Nm_per_deg * self.step_deg[j - 1]
                low, high = max(low, out[j - 1] - step), min(high, out[j - 1] + step)
            for k, value in self.held.items():
                distance = abs(reach[j] - reach[k])
                low, high = max(low, value - distance), min(high, value + distance)
            out[j] = np.clip(out[j], low, high)
        return out


class Gauss5Form(ProfileForm):
    """The five-term Gaussian, p = (a₁..a₅ [N·m], b₁..b₅ [deg], c₁..c₅ [deg])."""

    name = "gauss5"
    size = 15
    _WIDTH_DEG = (5.0, 400.0)  # chosen: from a bump narrower than the data's step to flat
    _CENTRE_DEG = (-160.0, 380.0)  # the range's span either side of it, as fit_gauss5 allows

    @staticmethod
    def _profile(p: np.ndarray) -> Gauss5:
        return Gauss5(a_Nm=p[:5], b_deg=p[5:10], c_deg=p[10:])

    def torque_Nm(self, p: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        return self._profile(p).torque_Nm(np.clip(angles_deg, *RANGE_DEG))

    def slope_Nm_per_deg(self, p: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        return self._profile(p).torque_slope_Nm_per_deg(np.clip(angles_deg, *RANGE_DEG))

    def jacobian(self, p: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
        theta = np.clip(np.asarray(angles_deg, dtype=float).reshape(-1, 1), *RANGE_DEG)
        a, b, c = p[:5], p[5:10], p[10:]
        u = (theta - b) / c
        e = np.exp(-(u**2))
        return np.hstack([e, 2 * a * e * u / c, 2 * a * e * u**2 / c])

    def _slope_jacobian(self, p: np.ndarray) -> np.ndarray:
        """(n_grid, 15) d(dT/dθ)/dp on `GRID_DEG`."""
        theta = GRID_DEG[:, None]
        a, b, c = p[:5], p[5:10], p[10:]
        u = (theta - b) / c
        e = np.exp(-(u**2))
        slope_a = -2 * u / c * e
        slope_b = 2 * a * e / c**2 * (1 - 2 * u**2)
        slope_c = 2 * a * e * u / c**2 * (2 - 2 * u**2)
        return np.hstack([slope_a, slope_b, slope_c])

    def constraints(self, limits: PassiveLimits) -> list[dict]:
        peak, slope = limits.peak_Nm, limits.max_slope_Nm_per_deg

        def torque(p):
            return self._profile(p).torque_Nm(GRID_DEG)

        def rate(p):
            return self.slope_Nm_per_deg(p, GRID_DEG)

        return [
            {"type": "ineq", "fun": torque, "jac": lambda p: self.jacobian(p, GRID_DEG)},
            {
                "type": "ineq",
                "fun": lambda p: peak - torque(p),
                "jac": lambda p: -self.jacobian(p, GRID_DEG),
            },
            {
                "type": "ineq",
                "fun": lambda p: slope - rate(p),
                "jac": lambda p: -self._slope_jacobian(p),
            },
            {
                "type": "ineq",
                "fun": lambda p: slope + rate(p),
                "jac": lambda p: self._slope_jacobian(p),
            },
        ]

    def bounds(self, limits: PassiveLimits) -> list[tuple[float, float]]:
        return (
            [(-limits.peak_Nm, 2 * limits.peak_Nm)] * 5
            + [self._CENTRE_DEG] * 5
            + [self._WIDTH_DEG] * 5
        )

    def start(self, profile: Gauss5, limits: PassiveLimits) -> np.ndarray:
        p = np.concatenate([profile.a_Nm, profile.b_deg, profile.c_deg])
        low, high = np.array(self.bounds(limits)).T
        return np.clip(p, low, high)

    def random_start(self, rng: np.random.Generator, limits: PassiveLimits) -> np.ndarray:
        a = rng.uniform(0.0, limits.peak_Nm / 3, 5)
        b = np.sort(rng.uniform(*RANGE_DEG, 5))
        c = rng.uniform(30.0, 90.0, 5)
        return np.concatenate([a, b, c])

    def gauss5(self, p: np.ndarray) -> Gauss5:
        """T itself (no fit: its errors are 0)."""
        return Gauss5(a_Nm=p[:5], b_deg=p[5:10], c_deg=p[10:], rms_error_Nm=0.0, max_error_Nm=0.0)


def make_form(name: str, *, knots: int) -> ProfileForm:
    """The form `name` (``spline`` with `knots` coefficients, or ``gauss5``).

    Raises:
        SettingError: an unknown form or too few knots.
    """
    if name == "spline":
        return SplineForm(knots)
    if name == "gauss5":
        return Gauss5Form()
    raise SettingError(f"Unknown --form {name!r}; choose spline or gauss5.")
