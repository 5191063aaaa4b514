"""The worn device's geometry at every frame of a trial, world frame, for review output.

`device_frames` places the solved device (`exosim.model.frame_equilibrium`) on each pose
and reads where its parts are; `DeviceFrames` holds the result as polylines, points and
forces, named ``<side>/<part>``:

- ``r/back_frame``: the frame's base, each link's hinge and the frame's top;
- ``r/shoulder_element``: the frame's top, the shoulder centre O_r and the cable point;
- ``r/arm_link``: the shoulder centre to the cuff;
- ``r/cable``: the cable point to its anchor (mechanism mode only: in profile mode the
  cable carries nothing);
- ``r/cuff`` (a point) and ``r/cuff_force`` (the device's force on the upper arm at the
  cuff);
- ``belt`` (a point): the belt's origin on the sacrum.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from exosim.errors import TrialError
from exosim.model.compose import BELT, ComposedModel
from exosim.model.device import SupportMode
from exosim.model.frame_equilibrium import Trajectory
from exosim.model.myoarm import SIDES

__all__ = ["DeviceFrames", "device_frames"]


@dataclass(frozen=True)
class DeviceFrames:
    """The device's geometry at every frame of the trial, world frame.

    A ``/`` in a name nests it (e.g. ``r/cable``).

    Attributes:
        polylines: name → one (n_points, 3) polyline per trial frame [m] (a sequence
            of n_frames arrays, or an (n_frames, n_points, 3) array): the back
            frame's hinge chain, the cable.
        points: name → one (n_points, 3) array per trial frame [m]: the cuff, the belt.
        forces: name → (origins (n_frames, 3) [m], forces (n_frames, 3) [N]): the
            cuff's force on the arm.
    """

    polylines: Mapping[str, Sequence[np.ndarray] | np.ndarray] = field(default_factory=dict)
    points: Mapping[str, Sequence[np.ndarray] | np.ndarray] = field(default_factory=dict)
    forces: Mapping[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def check(self, n_frames: int) -> None:
        """Raise `TrialError` unless every entry has one value per trial frame."""
        entries = [*self.polylines.items(), *self.points.items()]
        entries += [(name, pair[0]) for name, pair in self.forces.items()]
        entries += [(name, pair[1]) for name, pair in self.forces.items()]
        for name, frames in entries:
            if len(frames) != n_frames:
                raise TrialError(
                    f"The device's {name!r} has {len(frames)} frames and the trial "
                    f"{n_frames}; give one value per trial frame."
                )


def device_frames(
    composed: ComposedModel, human_qpos: np.ndarray, trajectory: Trajectory
) -> DeviceFrames:
    """Where the solved device's parts are at each frame (module docstring).

    Args:
        composed: the human wearing the device.
        human_qpos: (n_frames, human_nq) the poses the trajectory was solved on.
        trajectory: the device's equilibrium at each of them (`solve_frames`).
    """
    model = composed.model
    data = mujoco.MjData(model)
    poses = composed.coupling.apply(np.asarray(human_qpos, float))
    n_frames = poses.shape[0]
    parts = {side: _side_parts(model, composed, side) for side in SIDES}
    polylines = {
        f"{side}/{part}": np.zeros((n_frames, len(ids), 3))
        for side, side_parts in parts.items()
        for part, ids in side_parts.items()
    }
    belt = np.zeros((n_frames, 1, 3))
    for frame, (pose, equilibrium) in enumerate(zip(poses, trajectory.frames, strict=True)):
        data.qpos[:] = np.concatenate([pose, equilibrium.device_qpos])
        mujoco.mj_kinematics(model, data)
        for side, side_parts in parts.items():
            for part, ids in side_parts.items():
                polylines[f"{side}/{part}"][frame] = [_position(data, kind, i) for kind, i in ids]
        belt[frame, 0] = data.xpos[model.body(BELT).id]
    cuffs = trajectory.column("cuff_point_m")  # (n, 2, 3)
    cuff_force = trajectory.cuff_wrench[:, :, :3]  # (n, 2, 3)
    points: dict[str, np.ndarray] = {"belt": belt}
    forces = {}
    for i, side in enumerate(SIDES):
        points[f"{side}/cuff"] = cuffs[:, i, None]
        forces[f"{side}/cuff_force"] = (cuffs[:, i], cuff_force[:, i])
    return DeviceFrames(polylines=polylines, points=points, forces=forces)


def _side_parts(
    model: mujoco.MjModel, composed: ComposedModel, side: str
) -> dict[str, list[tuple[str, int]]]:
    """Part → its points as ("body" | "site", id), in order along it."""
    names = composed.names[side]

    def body(name: str) -> tuple[str, int]:
        return "body", model.body(name).id

    def site(name: str) -> tuple[str, int]:
        return "site", model.site(name).id

    parts = {
        "back_frame": [body(names.frame_base), *map(body, names.links), site(names.top)],
        "shoulder_element": [site(names.top), body(names.shoulder), site(names.cable_point)],
        "arm_link": [body(names.shoulder), site(names.cuff)],
    }
    if composed.mode is SupportMode.MECHANISM:
        parts["cable"] = [site(names.cable_point), site(names.cable_anchor)]
    return parts


def _position(data: mujoco.MjData, kind: str, index: int) -> np.ndarray:
    return data.xpos[index] if kind == "body" else data.site_xpos[index]
