"""The project's muscle parameter table, applied to MuJoCo muscles.

Data: ``models/human/muscles.toml``, MoBL-ARMS's F0, L0, LTS and pennation for every
MyoArm muscle the model has (written by `exosim.model.mobl_arms`). MuJoCo's muscle
derives its optimal length L0 and tendon length LT from the actuator's
``lengthrange`` and operating ``range`` (both in gainprm):
L0 = Δlengthrange / Δrange, LT = lengthrange₀ − range₀·L0. Given the
musculotendon length range a muscle actually spans over the joint ranges, the
table's L0·cos α and LTS fix ``range``; the force is F0·cos α.

Scaling: L0 and LTS take the ratio of the scaled to the unscaled musculotendon
length, as OpenSim's scale tool does; F0 is not scaled (nor is it by the scale tool).

MuJoCo's muscle keeps the pennation constant (α0) and uses its own piecewise
quadratic curves, fitted to MoBL-ARMS's Schutte (1993) splines; the rigid-tendon Hill
muscle of `exosim.dynamics.hill` has pennation at constant thickness and the splines
themselves.
"""

import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from exosim.errors import ModelError

DEFAULT_MUSCLES_PATH = Path(__file__).resolve().parents[2] / "models" / "human" / "muscles.toml"


@dataclass(frozen=True)
class MuscleParameters:
    """One muscle's Hill parameters (SI units)."""

    max_isometric_force_N: float
    optimal_fibre_length_m: float
    tendon_slack_length_m: float
    pennation_rad: float

    @property
    def force_along_tendon_N(self) -> float:
        return self.max_isometric_force_N * np.cos(self.pennation_rad)

    @property
    def fibre_length_along_tendon_m(self) -> float:
        return self.optimal_fibre_length_m * np.cos(self.pennation_rad)


@dataclass(frozen=True)
class MuscleTable:
    """The table: per-muscle parameters and the shared curve shape."""

    muscles: dict[str, MuscleParameters]
    lmin: float
    lmax: float
    vmax: float
    fpmax: float
    fvmax: float


def load_muscle_table(path: Path = DEFAULT_MUSCLES_PATH) -> MuscleTable:
    """Read ``muscles.toml``; a missing or malformed entry raises ModelError."""
    try:
        data = tomllib.loads(Path(path).read_text())
        curve = data["curve"]
        muscles = {
            name: MuscleParameters(f0, l0, lts, np.deg2rad(pennation_deg))
            for name, (f0, l0, lts, pennation_deg) in data["muscles"].items()
        }
        return MuscleTable(
            muscles, curve["lmin"], curve["lmax"], curve["vmax"], curve["fpmax"], curve["fvmax"]
        )
    except (OSError, tomllib.TOMLDecodeError, KeyError, ValueError, TypeError) as exc:
        raise ModelError(f"Cannot read the muscle table {path}: {exc}.") from exc


def apply_muscle_table(
    spec: mujoco.MjSpec,
    table: MuscleTable,
    length_ranges_m: dict[str, tuple[float, float]],
    *,
    length_scale: dict[str, float] | None = None,
) -> None:
    """Set each tabled muscle of `spec` (both sides) from `table`.

    Args:
        spec: the model; actuators named as in the table (right) or with ``_l``.
        table: the parameters.
        length_ranges_m: actuator name -> (shortest, longest) musculotendon
            length over the joint ranges [m], measured on the model being built.
        length_scale: actuator name -> factor applied to L0 and LTS, the ratio of
            the scaled to the unscaled musculotendon length (OpenSim's scale tool
            does the same); 1 when absent.
    """
    for actuator in spec.actuators:
        base = actuator.name.removesuffix("_l")
        if base not in table.muscles:
            continue
        params = table.muscles[base]
        k = (length_scale or {}).get(actuator.name, 1.0)
        fibre = params.fibre_length_along_tendon_m * k
        slack = params.tendon_slack_length_m * k
        shortest, longest = length_ranges_m[actuator.name]
        lo, hi = (shortest - slack) / fibre, (longest - slack) / fibre
        if lo <= 0.0:
            raise ModelError(
                f"Muscle {actuator.name}: the tendon slack length {slack:.4f} m is longer than "
                f"the shortest musculotendon length {shortest:.4f} m; check "
                "models/human/muscles.toml."
            )
        prm = np.zeros(10)
        prm[:9] = [
            lo,
            hi,
            params.force_along_tendon_N,
            1.0,
            table.lmin,
            table.lmax,
            table.vmax,
            table.fpmax,
            table.fvmax,
        ]
        actuator.gainprm = prm
        actuator.biasprm = prm
        actuator.lengthrange = [shortest, longest]


def mujoco_curves(
    length: np.ndarray, *, lmin: float, lmax: float, fpmax: float
) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's active force–length and passive force [F0] at normalised `length`."""
    lengthrange = np.array([0.0, 1.0])
    prm = np.array([0.0, 1.0, 1.0, 1.0, lmin, lmax, 10.0, fpmax, 1.4])
    points = [float(x) for x in np.asarray(length)]
    active = np.array([-mujoco.mju_muscleGain(x, 0.0, lengthrange, 1.0, prm) for x in points])
    passive = np.array([-mujoco.mju_muscleBias(x, lengthrange, 1.0, prm) for x in points])
    return active, passive


def fit_curve_shape(
    active: Callable[[np.ndarray], np.ndarray], passive: Callable[[np.ndarray], np.ndarray]
) -> tuple[float, float, float]:
    """(lmin, lmax, fpmax) of MuJoCo's curves closest to `active`, `passive` over 0.4–1.6 L0.

    Only `exosim.model.mobl_arms` fits them, when it writes the table: SciPy's
    optimisers are imported here, not by every command that builds the model.
    """
    from scipy.optimize import least_squares

    length = np.linspace(0.4, 1.6, 121)
    target = np.concatenate([np.maximum(active(length), 0.0), np.maximum(passive(length), 0.0)])

    def residual(p: np.ndarray) -> np.ndarray:
        lmin, lmax, fpmax = p
        return np.concatenate(mujoco_curves(length, lmin=lmin, lmax=lmax, fpmax=fpmax)) - target

    fit = least_squares(residual, [0.1, 2.0, 1.0], bounds=([0.0, 1.01, 0.01], [0.99, 3.0, 3.0]))
    return tuple(float(v) for v in fit.x)
