"""MoBL-ARMS's muscle curves: Schutte (1993) force–length splines and force–velocity.

Data: ``models/human/muscle_curves.toml``, the ``active_force_length_curve`` and
``passive_force_length_curve`` SimmSpline points that all 50 Schutte1993Muscle_Deprecated
muscles of the MoBL-ARMS model file share (written by `exosim.model.mobl_arms`).

OpenSim's SimmSpline is not a natural spline: it is the cubic interpolating spline of
Forsythe, Malcolm & Moler (1977, *Computer Methods for Mathematical Computations*,
routine SPLINE), whose third derivative on the first and last intervals equals that of
the cubic through the four end points; outside the knots it extrapolates linearly with
the end slope. The file repeats the knot 1.15 of the passive curve with the same
value; OpenSim floors the zero spacing at 1e-7 L0, which leaves the spline only C¹
there. Here the spacing is exactly zero, the limit of OpenSim's spline (within 1e-6 F0
of it). On 0.4–1.8 L0 the natural spline through the same points (the repeated knot
taken once) differs by less than 1e-3 F0, since the end knots are at ±35 L0.

Force–velocity: Schutte's (1993) relation as OpenSim's Schutte1993Muscle_Deprecated
(``calcFiberVelocity``) has it, solved for the force: a Hill hyperbola
``kv (1 + v) / (kv − v)`` while shortening and ``(fmax v + K) / (v + K)``,
``K = slope_k kv / (kv + 1)``, while lengthening, with v the fibre velocity in units
of the maximum shortening velocity (lengthening positive). Its damping term is left out.
"""

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from exosim.errors import ModelError

CURVES_PATH = Path(__file__).resolve().parents[2] / "models" / "human" / "muscle_curves.toml"


@dataclass(frozen=True)
class SimmSpline:
    """OpenSim's SimmSpline as polynomial pieces: y_k + b_k dx + c_k dx² + d_k dx³.

    Attributes:
        x: (n,) knots, increasing.
        y: (n,) values at the knots.
        b, c, d: (n,) coefficients of the piece starting at each knot; the last row
            holds the end slope (b) used to extrapolate.
        pieces: (n + 1, 5) (knot, y, b, c, d) of every piece, with the linear
            extrapolations before the first and after the last knot (derived).
    """

    x: np.ndarray
    y: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    pieces: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        inner = np.column_stack([self.x, self.y, self.b, self.c, self.d])[:-1]
        first = [self.x[0], self.y[0], self.b[0], 0.0, 0.0]
        last = [self.x[-1], self.y[-1], self.b[-1], 0.0, 0.0]
        object.__setattr__(self, "pieces", np.vstack([first, inner, last]))

    @classmethod
    def from_points(cls, x: npt.ArrayLike, y: npt.ArrayLike) -> "SimmSpline":
        """The spline through (x, y); a knot may repeat (with the same value) inside.

        Raises:
            ModelError: fewer than four knots, knots decreasing, a repeated knot with
                two values or among the four at either end.
        """
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if x.shape != y.shape or x.ndim != 1 or x.size < 4:
            raise ModelError(
                f"A spline needs four or more (x, y) points, not {x.shape}, {y.shape}."
            )
        h = np.diff(x)
        repeated = h == 0.0
        if (
            np.any(h < 0.0)
            or np.any(np.diff(y)[repeated] != 0.0)
            or repeated[:3].any()
            or repeated[-3:].any()
        ):
            raise ModelError(
                "A spline's knots must increase; a knot may repeat only inside and with one value."
            )
        slope = np.divide(np.diff(y), h, out=np.zeros_like(h), where=~repeated)
        # Second derivatives s_i: C² at the interior knots (C¹ at a repeated knot, the
        # limit of OpenSim's floored spacing); at each end the third derivative
        # (s_1 − s_0)/h_0 equals 6 × the third divided difference.
        n = x.size
        bands = np.zeros((3, n))
        rhs = np.zeros(n)
        bands[1, 1:-1] = 2.0 * (h[:-1] + h[1:])
        bands[0, 2:] = h[1:]
        bands[2, :-2] = h[:-1]
        rhs[1:-1] = 6.0 * np.diff(slope)
        bands[1, 0], bands[0, 1] = -1.0, 1.0
        rhs[0] = 6.0 * h[0] * _third_divided_difference(x[:4], y[:4])
        bands[1, -1], bands[2, -2] = 1.0, -1.0
        rhs[-1] = 6.0 * h[-1] * _third_divided_difference(x[-4:], y[-4:])
        tridiagonal = np.diag(bands[1]) + np.diag(bands[0, 1:], 1) + np.diag(bands[2, :-1], -1)
        s = np.linalg.solve(tridiagonal, rhs)  # a few dozen knots: dense is as quick
        b = np.append(slope - h * (2.0 * s[:-1] + s[1:]) / 6.0, 0.0)
        b[-1] = slope[-1] + h[-1] * (s[-2] + 2.0 * s[-1]) / 6.0
        c = np.append(s[:-1] / 2.0, 0.0)
        d = np.append(np.divide(np.diff(s), 6.0 * h, out=np.zeros_like(h), where=~repeated), 0.0)
        return cls(x, y, b, c, d)

    def __call__(self, t: npt.ArrayLike) -> np.ndarray:
        """Values at `t` (any shape); linear with the end slope outside the knots."""
        t = np.asarray(t, dtype=float)
        knot, y, b, c, d = np.moveaxis(self.pieces[np.searchsorted(self.x, t, side="right")], -1, 0)
        dx = t - knot
        return y + dx * (b + dx * (c + dx * d))


def simm_spline_values(x: npt.ArrayLike, y: npt.ArrayLike, t: npt.ArrayLike) -> np.ndarray:
    """OpenSim's SimmSpline through knots (x, y), at `t`: the line through two knots, the
    parabola through three (its end conditions make the third derivative zero), else
    `SimmSpline`."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size < 4:
        coefficients = np.polynomial.polynomial.polyfit(x, y, x.size - 1)
        return np.polynomial.polynomial.polyval(np.asarray(t, dtype=float), coefficients)
    return SimmSpline.from_points(x, y)(t)


def _third_divided_difference(x: np.ndarray, y: np.ndarray) -> float:
    """f[x0, x1, x2, x3] of four points."""
    first = np.diff(y) / np.diff(x)
    second = np.diff(first) / (x[2:] - x[:-2])
    return float((second[1] - second[0]) / (x[3] - x[0]))


@dataclass(frozen=True)
class ForceVelocity:
    """Schutte's (1993) force–velocity relation (OpenSim's Schutte1993Muscle_Deprecated).

    Attributes:
        kv: curvature of the shortening hyperbola [1].
        slope_k: slope factor of the lengthening branch [1].
        fmax: lengthening force plateau [F0·fl].
    """

    kv: float
    slope_k: float
    fmax: float

    def __post_init__(self) -> None:
        for name in ("kv", "slope_k"):
            if not getattr(self, name) > 0.0:
                raise ModelError(f"The force–velocity {name} must be positive.")
        if not self.fmax > 1.0:
            raise ModelError("The force–velocity fmax must be larger than 1.")

    def __call__(self, velocity: npt.ArrayLike) -> np.ndarray:
        """Force factor at normalised fibre velocity [vmax], lengthening positive.

        Zero at and beyond the maximum shortening velocity (v ≤ −1).
        """
        v = np.asarray(velocity, dtype=float)
        k = self.slope_k * self.kv / (self.kv + 1.0)
        shortening = self.kv * (1.0 + np.maximum(v, -1.0)) / (self.kv - np.minimum(v, 0.0))
        lengthening = (self.fmax * np.maximum(v, 0.0) + k) / (np.maximum(v, 0.0) + k)
        return np.where(v > 0.0, lengthening, shortening)


@dataclass(frozen=True)
class MuscleCurves:
    """The curves every muscle shares: active and passive force–length, force–velocity."""

    active: SimmSpline
    passive: SimmSpline
    force_velocity: ForceVelocity

    def active_force_length(self, length: npt.ArrayLike) -> np.ndarray:
        """Active force factor at normalised fibre length [L0], not below 0 (as OpenSim)."""
        return np.maximum(self.active(length), 0.0)

    def passive_force_length(self, length: npt.ArrayLike) -> np.ndarray:
        """Passive force [F0] at normalised fibre length [L0], not below 0."""
        return np.maximum(self.passive(length), 0.0)


def load_muscle_curves(path: Path = CURVES_PATH) -> MuscleCurves:
    """Read ``muscle_curves.toml``; a missing or malformed entry raises ModelError."""
    try:
        data = tomllib.loads(Path(path).read_text())
        return MuscleCurves(
            active=SimmSpline.from_points(data["active"]["x"], data["active"]["y"]),
            passive=SimmSpline.from_points(data["passive"]["x"], data["passive"]["y"]),
            force_velocity=ForceVelocity(**data["force_velocity"]),
        )
    except (OSError, tomllib.TOMLDecodeError, KeyError, ValueError, TypeError) as exc:
        raise ModelError(f"Cannot read the muscle curves {path}: {exc}.") from exc
