"""Whether a muscle path is continuous: fine sweeps over the reference grid's box.

A wrap object can make a path jump: the tendon switches sides of it, or leaves it
with a kink, between two nearby poses. A jump moves the muscle's force direction at
once, which static optimisation then follows from one frame to the next. Each sweep
moves one coordinate in 1° steps through the grid's range, the others at every grid
value; between neighbouring samples, the length must change as its moment arms say
(trapezoidal rule) and the moment arm must not step.
"""

import itertools
from dataclasses import dataclass

import mujoco
import numpy as np

from exosim.model.reference import COORDINATES, CROSSED, GridEvaluator

SWEEP_STEP_DEG = 1.0
GRID_VALUES_DEG = {
    "elv_angle": (0.0, 30.0, 60.0, 90.0, 120.0),
    "shoulder_elv": tuple(float(v) for v in range(0, 151, 15)),
    "shoulder_rot": (-60.0, -30.0, 0.0),
    "elbow_flexion": (0.0, 90.0),
}
# A smooth path's trapezoidal length defect over 1° is microns; a wrap switch is millimetres.
LENGTH_JUMP_M = 0.5e-3
# Per 1° step. OpenSim's own SUPSP path changes 5.1 mm in a degree where it starts to wrap
# its humeral-head sphere; a path switching sides of a 10–30 mm wrap object jumps by
# about its diameter.
MOMENT_ARM_STEP_M = 10e-3


@dataclass(frozen=True)
class PathJumps:
    """A path's largest discontinuities over the sweeps.

    Attributes:
        length_m: largest length change not explained by the moment arms [m].
        moment_arm_m: largest moment-arm change between neighbouring samples [m].
        where_deg: (4,) the pose (`COORDINATES`, deg) of the largest length jump.
    """

    length_m: float
    moment_arm_m: float
    where_deg: tuple[float, ...]

    @property
    def continuous(self) -> bool:
        return self.length_m <= LENGTH_JUMP_M and self.moment_arm_m <= MOMENT_ARM_STEP_M


def _sweeps(muscle: str) -> list[tuple[int, np.ndarray]]:
    """(index of the coordinate swept, (n, 4) poses) of each sweep of a coordinate `muscle`
    crosses."""
    crossed = CROSSED[muscle]
    fixed = {c: (v[0],) for c, v in GRID_VALUES_DEG.items() if c not in crossed}
    sweeps = []
    for c in crossed:
        k = COORDINATES.index(c)
        values = GRID_VALUES_DEG[c]
        line = np.arange(values[0], values[-1] + SWEEP_STEP_DEG / 2, SWEEP_STEP_DEG)
        others = [fixed.get(o, GRID_VALUES_DEG[o]) for o in COORDINATES if o != c]
        for combo in itertools.product(*others):
            poses = np.empty((len(line), len(COORDINATES)))
            poses[:, [i for i in range(len(COORDINATES)) if i != k]] = combo
            poses[:, k] = line
            sweeps.append((k, poses))
    return sweeps


def sweep_poses(muscle: str) -> np.ndarray:
    """(n, 4) every pose of `muscle`'s sweeps [deg]."""
    return np.concatenate([poses for _, poses in _sweeps(muscle)])


def path_jumps(model: mujoco.MjModel, tendon: int, muscle: str, side: str = "r") -> PathJumps:
    """The largest jumps of tendon `tendon` (carrying reference muscle `muscle`) in `model`."""
    sweeps = _sweeps(muscle)
    every_pose = sweep_poses(muscle)
    paths = GridEvaluator(model, every_pose, (), side).evaluate(np.array([tendon]))
    worst_length, worst_arm, where = 0.0, 0.0, (0.0,) * len(COORDINATES)
    step = np.deg2rad(SWEEP_STEP_DEG)
    start = 0
    for k, poses in sweeps:
        rows = slice(start, start + len(poses))
        start += len(poses)
        length, arm = paths.length_m[rows, 0], paths.moment_arm_m[rows, 0, k]
        defect = np.abs(np.diff(length) + 0.5 * (arm[1:] + arm[:-1]) * step)
        i = int(np.argmax(defect))
        if defect[i] > worst_length:
            worst_length, where = float(defect[i]), tuple(poses[i].tolist())
        worst_arm = max(worst_arm, float(np.abs(np.diff(arm)).max()))
    return PathJumps(worst_length, worst_arm, where)
