"""Support profile over shoulder flexion, and its five-term Gaussian fit.

The paper fitted the support torque over angle with MATLAB's `gauss5`,
T(θ) = Σₖ aₖ·exp(−((θ − bₖ)/cₖ)²) with θ in degrees, and drove the AnyBody
shoulder with it. The same form is fitted here with scipy; it is smooth and costs
five exponentials per evaluation.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
from pathlib import Path

import numpy as np
import numpy.typing as npt

from exosim.errors import SettingError
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.skelex import ChainState, DeviceSetting, SkelexChain

__all__ = [
    "DEFAULT_ANGLES_DEG",
    "Gauss5",
    "SupportProfile",
    "fit_gauss5",
    "read_gauss5",
    "setting_gauss5",
    "support_profile",
]

DEFAULT_ANGLES_DEG = np.arange(20.0, 201.0, 1.0)
"""20° to 200° in 1° steps: the device's range (paper 3.1 and 2.3)."""
_TERM_KEYS = {"a_Nm", "b_deg", "c_deg"}


@dataclasses.dataclass(frozen=True)
class SupportProfile:
    """What the device gives the arm over shoulder flexion, for one setting.

    Attributes:
        setting: B_c and B_a.
        angles_deg: (n,) shoulder flexion [deg].
        support_force_N: (n,) F_a on the arm cuff [N].
        support_torque_Nm: (n,) F_a·B_a about the shoulder centre [N·m].
        cable_force_N: (n,) cable tension [N].
        spring_force_N: (n,) force between shoulder element and beam top [N].
        tip_deflection_m: (n,) beam top's distance from its unloaded position [m].
        states: (n,) the full equilibrium at each angle (beam shape included).
    """

    setting: DeviceSetting
    angles_deg: np.ndarray
    support_force_N: np.ndarray
    support_torque_Nm: np.ndarray
    cable_force_N: np.ndarray
    spring_force_N: np.ndarray
    tip_deflection_m: np.ndarray
    states: tuple[ChainState, ...]

    @property
    def max_index(self) -> int:
        """Index of the maximum support force."""
        return int(np.argmax(self.support_force_N))

    @property
    def least_deformed_angle_deg(self) -> float:
        """Angle at which the beam top is closest to its unloaded position [deg].

        Where the cable is slack over a range of angles (frame unloaded), the middle
        of that range.
        """
        deflection = self.tip_deflection_m
        least = np.flatnonzero(deflection <= deflection.min() + 1e-12)
        return float(np.mean(self.angles_deg[least]))


def support_profile(
    setting: DeviceSetting,
    angles_deg: npt.ArrayLike = DEFAULT_ANGLES_DEG,
    *,
    params: SkelexParameters | None = None,
) -> SupportProfile:
    """Solve the device over a sweep of shoulder angles.

    Args:
        setting: B_c and B_a.
        angles_deg: (n,) shoulder flexion angles [deg], solved in this order with
            each solution warm-starting the next.
        params: device parameters; the project's calibrated Skelex 360 by default.

    Raises:
        SettingError: the setting or an angle is outside the device's range.
        SolverError: the chain does not close at some angle.
    """
    angles = np.asarray(angles_deg, dtype=float).reshape(-1)
    if angles.size == 0:
        raise SettingError("the angle sweep is empty; give at least one shoulder angle.")
    chain = SkelexChain(params if params is not None else load_parameters())
    states = tuple(chain.sweep(setting, np.radians(angles)))

    def column(name: str) -> np.ndarray:
        return np.array([getattr(state, name) for state in states])

    return SupportProfile(
        setting=setting,
        angles_deg=angles,
        support_force_N=column("support_force_N"),
        support_torque_Nm=column("support_torque_Nm"),
        cable_force_N=column("cable_force_N"),
        spring_force_N=column("spring_force_N"),
        tip_deflection_m=column("tip_deflection_m"),
        states=states,
    )


@dataclasses.dataclass(frozen=True)
class Gauss5:
    """T(θ) = Σₖ aₖ·exp(−((θ − bₖ)/cₖ)²), θ in degrees (MATLAB's gauss5 form).

    Attributes:
        a_Nm: (5,) amplitudes [N·m].
        b_deg: (5,) centres [deg].
        c_deg: (5,) widths [deg], positive.
        rms_error_Nm: RMS error of the fit on its data [N·m].
        max_error_Nm: largest absolute error of the fit on its data [N·m].
    """

    a_Nm: np.ndarray
    b_deg: np.ndarray
    c_deg: np.ndarray
    rms_error_Nm: float = math.nan
    max_error_Nm: float = math.nan

    def torque_Nm(self, angles_deg: npt.ArrayLike) -> np.ndarray:
        """Support torque [N·m] at shoulder flexion angles [deg], any shape."""
        theta = np.asarray(angles_deg, dtype=float)[..., None]
        return np.sum(self.a_Nm * np.exp(-(((theta - self.b_deg) / self.c_deg) ** 2)), axis=-1)

    def torque_slope_Nm_per_deg(self, angles_deg: npt.ArrayLike) -> np.ndarray:
        """dT/dθ [N·m/deg] at shoulder flexion angles [deg], any shape."""
        theta = np.asarray(angles_deg, dtype=float)[..., None]
        u = (theta - self.b_deg) / self.c_deg
        return np.sum(-2 * u / self.c_deg * self.a_Nm * np.exp(-(u**2)), axis=-1)

    def terms(self) -> list[dict[str, float]]:
        """The five terms as {"a_Nm", "b_deg", "c_deg"} dictionaries."""
        return [
            {"a_Nm": float(a), "b_deg": float(b), "c_deg": float(c)}
            for a, b, c in zip(self.a_Nm, self.b_deg, self.c_deg, strict=True)
        ]

    @classmethod
    def from_terms(cls, terms: list[dict[str, float]]) -> Gauss5:
        """Inverse of terms().

        Raises:
            SettingError: no terms, a term without exactly a_Nm, b_deg and c_deg as
                finite numbers, or a width c_deg that is not positive.
        """
        if not isinstance(terms, list) or not terms:
            raise SettingError(
                'the support profile has no terms; give a "terms" list of '
                '{"a_Nm", "b_deg", "c_deg"} objects.'
            )
        values = []
        for k, term in enumerate(terms, start=1):
            if not isinstance(term, dict) or set(term) != _TERM_KEYS:
                raise SettingError(
                    f"term {k} of the support profile must have exactly the keys a_Nm, b_deg "
                    f"and c_deg, got {term!r}."
                )
            for key in ("a_Nm", "b_deg", "c_deg"):
                value = term[key]
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise SettingError(
                        f"{key} of term {k} of the support profile must be a number, not {value!r}."
                    )
                if not math.isfinite(value):
                    raise SettingError(
                        f"{key} of term {k} of the support profile must be finite, not {value}."
                    )
            if not term["c_deg"] > 0:
                raise SettingError(
                    f"c_deg of term {k} of the support profile is {term['c_deg']:g}; a width "
                    "must be positive."
                )
            values.append((term["a_Nm"], term["b_deg"], term["c_deg"]))
        a, b, c = (np.array(column, dtype=float) for column in zip(*values, strict=True))
        return cls(a_Nm=a, b_deg=b, c_deg=c)


@functools.lru_cache(maxsize=64)
def setting_gauss5(setting: DeviceSetting, params: SkelexParameters) -> Gauss5:
    """T(θ) of a setting: the five-term Gaussian fit of its support torque, 20°–200° in 1°
    steps, as the paper fitted it for AnyBody (2.4) (cached). The model, the comparison
    and the commands take a setting's T(θ) from here."""
    profile = support_profile(setting, params=params)
    return fit_gauss5(profile.angles_deg, profile.support_torque_Nm)


def read_gauss5(path: str | os.PathLike[str]) -> Gauss5:
    """T(θ) from a file in gauss5.json's format (its first entry if it holds a list).

    Raises:
        SettingError: the file cannot be read, is not JSON, or its terms are not valid.
    """
    path = Path(path)
    advice = "give a gauss5.json from `exosim profile` or a file with the same 'terms' list"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SettingError(f"Cannot read the support profile {path}: {exc.strerror}.") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise SettingError(
            f"Cannot read the support profile {path}: it is not JSON ({exc}); {advice}."
        ) from None
    entry = data[0] if isinstance(data, list) and data else data
    if not isinstance(entry, dict) or "terms" not in entry:
        raise SettingError(
            f"Cannot read the support profile {path}: it has no 'terms' list; {advice}."
        )
    try:
        return Gauss5.from_terms(entry["terms"])
    except SettingError as exc:
        raise SettingError(f"In {path}: {exc}") from None


def fit_gauss5(angles_deg: npt.ArrayLike, torque_Nm: npt.ArrayLike) -> Gauss5:
    """Least-squares five-term Gaussian fit of a torque profile.

    Starts from several deterministic guesses (centres spread over the range,
    amplitudes by linear least squares) and keeps the best local optimum.

    Args:
        angles_deg: (n,) shoulder flexion angles [deg], n ≥ 15.
        torque_Nm: (n,) torques [N·m].

    Raises:
        SettingError: fewer than 15 points, or non-finite values.
    """
    from scipy.optimize import least_squares  # SciPy's optimisers for the fit only

    theta = np.asarray(angles_deg, dtype=float)
    torque = np.asarray(torque_Nm, dtype=float)
    if theta.shape != torque.shape or theta.size < 15:
        raise SettingError(
            f"a five-term Gaussian fit needs at least 15 angle-torque pairs, got {theta.size}."
        )
    if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(torque))):
        raise SettingError("the torque profile to fit contains non-finite values.")
    lo, hi = float(theta.min()), float(theta.max())
    span = hi - lo

    def model(p: np.ndarray) -> np.ndarray:
        a, b, c = p[:5], p[5:10], p[10:]
        return np.sum(a * np.exp(-(((theta[:, None] - b) / c) ** 2)), axis=1)

    def jacobian(p: np.ndarray) -> np.ndarray:
        a, b, c = p[:5], p[5:10], p[10:]
        u = (theta[:, None] - b) / c
        e = np.exp(-(u**2))
        return np.hstack([e, 2 * a * e * u / c, 2 * a * e * u**2 / c])

    best = None
    for width in (0.1, 0.15, 0.25):
        b0 = lo + span * (np.arange(5) + 0.5) / 5
        c0 = np.full(5, width * span)
        basis = np.exp(-(((theta[:, None] - b0) / c0) ** 2))
        a0 = np.linalg.lstsq(basis, torque, rcond=None)[0]
        fit = least_squares(
            lambda p: model(p) - torque,
            np.concatenate([a0, b0, c0]),
            jac=jacobian,
            bounds=(
                np.concatenate([np.full(5, -np.inf), np.full(5, lo - span), np.full(5, 1e-3)]),
                np.concatenate([np.full(5, np.inf), np.full(5, hi + span), np.full(5, 4 * span)]),
            ),
            max_nfev=1000,
        )
        if best is None or fit.cost < best.cost:
            best = fit
    p = best.x
    error = model(p) - torque
    order = np.argsort(p[5:10])
    return Gauss5(
        a_Nm=p[:5][order],
        b_deg=p[5:10][order],
        c_deg=p[10:][order],
        rms_error_Nm=float(np.sqrt(np.mean(error**2))),
        max_error_Nm=float(np.max(np.abs(error))),
    )
