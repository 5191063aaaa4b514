"""Rigid-tendon Hill muscles: each muscle's force at full activation and passive force.

Each muscle is MoBL-ARMS's Schutte (1993) muscle (`exosim.model.muscle_curves`) with an
inextensible tendon: the tendon stays at its slack length LTS, so the fibres span
x = L_MT − LTS along the tendon. Pennation follows at constant thickness,
l_f sin α = L0 sin α0 and l_f cos α = x, so l_f = √(x² + (L0 sin α0)²), and the fibre
velocity is v_f = cos α · v_MT. Along the tendon, at full activation, the active force
is F0·fl(l_f/L0)·fv(v_f/vmax)·cos α and the passive force F0·fp(l_f/L0)·cos α, with
vmax = 10 L0/s (`models/human/muscles.toml`).

Bounds: a musculotendon shorter than its tendon slack length (x < 0) is slack: x is
taken as 0, so the fibres stand at 90° (force along the tendon 0) or, unpennated, have
zero length (fl = fp = 0); the force falls to 0 continuously as x → 0. Past the
maximum shortening velocity fv is 0; fl and fp are not below 0.

MuJoCo's muscle actuators of the same model (which static optimisation reads today,
and which the exported MJCF and forward simulation use) differ: their pennation is
constant (α0: force F0 cos α0, fibre length along the tendon L0 cos α0) and their
curves are MuJoCo's piecewise quadratics fitted to Schutte's splines.
"""

from dataclasses import dataclass, field

import mujoco
import numpy as np
import numpy.typing as npt

from exosim.errors import ModelError
from exosim.model.muscle_curves import MuscleCurves, load_muscle_curves
from exosim.model.muscles import MuscleTable

__all__ = ["HillMuscles", "MuscleForces"]


@dataclass(frozen=True)
class MuscleForces:
    """Forces along the tendon, (..., m) [N].

    Attributes:
        active_N: at full activation (fl·fv), excluding the passive part.
        passive_N: of the parallel elastic element.
    """

    active_N: np.ndarray
    passive_N: np.ndarray


@dataclass(frozen=True)
class HillMuscles:
    """Per-muscle parameters, (m,) each, and the curves they share.

    Attributes:
        max_isometric_force_N: F0.
        optimal_fibre_length_m: L0.
        tendon_slack_length_m: LTS.
        pennation_rad: α0, at optimal fibre length.
        max_velocity_m_s: maximum shortening velocity of the fibres.
        curves: force–length and force–velocity curves.
        thickness_m: L0 sin α0, the fibres' constant thickness (derived).
    """

    max_isometric_force_N: np.ndarray
    optimal_fibre_length_m: np.ndarray
    tendon_slack_length_m: np.ndarray
    pennation_rad: np.ndarray
    max_velocity_m_s: np.ndarray
    curves: MuscleCurves
    thickness_m: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        fields = (
            "max_isometric_force_N",
            "optimal_fibre_length_m",
            "tendon_slack_length_m",
            "pennation_rad",
            "max_velocity_m_s",
        )
        shape = np.shape(self.max_isometric_force_N)
        for name in fields:
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != shape or value.ndim != 1:
                raise ModelError(
                    f"Muscle parameter {name} has shape {value.shape}; every parameter "
                    f"needs shape {shape}, one value per muscle."
                )
            object.__setattr__(self, name, value)
        for name in ("max_isometric_force_N", "optimal_fibre_length_m", "max_velocity_m_s"):
            if not np.all(getattr(self, name) > 0.0):
                raise ModelError(f"Every muscle's {name} must be positive.")
        if not np.all(self.tendon_slack_length_m >= 0.0):
            raise ModelError("Every muscle's tendon_slack_length_m must be 0 or more.")
        if not np.all((self.pennation_rad >= 0.0) & (self.pennation_rad < np.pi / 2)):
            raise ModelError("Every muscle's pennation_rad must lie in [0, π/2).")
        thickness = self.optimal_fibre_length_m * np.sin(self.pennation_rad)
        object.__setattr__(self, "thickness_m", thickness)

    @classmethod
    def from_model(
        cls, model: mujoco.MjModel, table: MuscleTable, curves: MuscleCurves | None = None
    ) -> "HillMuscles":
        """The muscles of `model`'s actuators, as scaled in the model.

        F0 cos α0, L0 cos α0 and LTS come from each MuJoCo muscle (gainprm and
        lengthrange, which `exosim.model.muscles.apply_muscle_table` set from the
        scaled table); α0 from `table` by name (0 for a muscle it lacks); vmax from
        the table's ``vmax`` [L0/s].

        Raises:
            ModelError: an actuator is not a muscle with an explicit force.
        """
        f0, l0, lts, alpha = (np.empty(model.nu) for _ in range(4))
        for a in range(model.nu):
            name = model.actuator(a).name
            if model.actuator_gaintype[a] != mujoco.mjtGain.mjGAIN_MUSCLE:
                raise ModelError(f"Actuator {name} is not a muscle.")
            lo, hi, force = model.actuator_gainprm[a, :3]
            if force <= 0.0:
                raise ModelError(f"Muscle {name} has no explicit force (gainprm[2] = {force}).")
            shortest, longest = model.actuator_lengthrange[a]
            along = (longest - shortest) / (hi - lo)  # L0 cos α0, MuJoCo's L0
            params = table.muscles.get(name.removesuffix("_l"))
            alpha[a] = params.pennation_rad if params else 0.0
            f0[a] = force / np.cos(alpha[a])
            l0[a] = along / np.cos(alpha[a])
            lts[a] = shortest - lo * along
        return cls(f0, l0, lts, alpha, table.vmax * l0, curves or load_muscle_curves())

    def fibres(self, length_m: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Fibre length [m] and cos α at musculotendon lengths L_MT [m], (..., m) each.

        A musculotendon shorter than its tendon slack length is slack: the fibres stand
        at 90° (unpennated: zero length, cos α 1).
        """
        along = np.maximum(np.asarray(length_m, dtype=float) - self.tendon_slack_length_m, 0.0)
        fibre = np.hypot(along, self.thickness_m)
        cos = np.divide(along, fibre, out=np.ones_like(fibre), where=fibre > 0.0)
        return fibre, cos

    def forces(self, length_m: npt.ArrayLike, velocity_m_s: npt.ArrayLike) -> MuscleForces:
        """Forces along the tendon at musculotendon lengths and velocities, (..., m).

        Args:
            length_m: L_MT [m] (MuJoCo's actuator_length).
            velocity_m_s: dL_MT/dt [m/s], lengthening positive (actuator_velocity).
        """
        fibre, cos = self.fibres(length_m)
        stretch = fibre / self.optimal_fibre_length_m
        speed = cos * np.asarray(velocity_m_s, dtype=float) / self.max_velocity_m_s
        curves = self.curves
        scale = self.max_isometric_force_N * cos
        return MuscleForces(
            active_N=scale * curves.active_force_length(stretch) * curves.force_velocity(speed),
            passive_N=scale * curves.passive_force_length(stretch),
        )
