"""The vertical axis of a marker file, found from the markers or given, turned to z-up.

exosim's world is z-up. C3D files usually are; OpenSim's TRC files are y-up (x
forward, z right). Read as z-up, a y-up recording puts the subject on its side, which
inverse kinematics follows without complaint while gravity then acts sideways.

The direction in which the markers rise is found by comparing them with the model
standing: each trunk marker's median position in the file (pelvis, thorax, head and
shoulder girdle; the arms move), weighted by how far the same marker sits above or
below the others on the standing model. With ``auto`` the file is taken as z-up when
that direction is within 60° of +z, else the file axis nearest to it is taken as the
vertical. With either, a subject whose trunk markers rise more than 60° away from the
vertical lies down, and the trial is refused. With fewer than three trunk markers
(a set of arm landmarks) the file is taken as given: inverse kinematics then holds
the trunk upright (`exosim.mocap.ik`). `check_not_on_side` refuses a motion whose
trunk lies on its side after inverse kinematics (the trunk free: three markers or
more, the vertical given).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from exosim.errors import TrialError
from exosim.mocap.trial import Trial
from exosim.mocap.up_axis import UpAxis
from exosim.model import HumanModel
from exosim.model.markerset import MARKER_SITE_PREFIX
from exosim.model.segments import body_segments, segment_kind

__all__ = [
    "MAX_LIST_DEG",
    "MAX_TILT_DEG",
    "UpAxis",
    "check_not_on_side",
    "orient_trial",
    "rising_direction",
    "side_check_frames",
]

MAX_TILT_DEG = 60.0
"""A subject whose markers rise further than this from the vertical lies down [deg]."""
_TRUNK_SEGMENTS = ("pelvis", "thorax", "shoulder")  # with the head, which is on the thorax
MAX_LIST_DEG = 45.0
"""A subject whose trunk's lateral axis leans further than this from the horizontal lies on
its side [deg]."""


# R_zup_file of each axis: a proper rotation taking that axis to +z.
_TO_Z_UP = {
    UpAxis.Z: np.eye(3),
    UpAxis.Y: np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
    UpAxis.X: np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]),
    UpAxis.MINUS_Z: np.diag([1.0, -1, -1]),
    UpAxis.MINUS_Y: np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    UpAxis.MINUS_X: np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]),
}


def _standing_heights_m(human: HumanModel, labels: tuple[str, ...]) -> dict[str, float]:
    """Height [m] of each labelled marker site of the trunk on the standing model."""
    model = human.model
    data = mujoco.MjData(model)
    data.qpos[:] = human.default_qpos()
    mujoco.mj_kinematics(model, data)
    segments = body_segments(model)
    heights = {}
    for label in labels:
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, MARKER_SITE_PREFIX + label)
        if site < 0:
            continue
        body = model.body(model.site_bodyid[site]).name
        if segment_kind(segments.get(body, "")) in _TRUNK_SEGMENTS:
            heights[label] = float(data.site_xpos[site, 2])
    return heights


def rising_direction(trial: Trial, human: HumanModel) -> np.ndarray | None:
    """(3,) unit direction, in the file's axes, in which the trunk markers rise as on the
    standing model; None with fewer than three of them seen."""
    heights = _standing_heights_m(human, trial.marker_labels)
    labels = [
        label
        for label in heights
        if np.isfinite(trial.marker(label)).all(axis=1).any()  # seen at least once
    ]
    if len(labels) < 3:
        return None
    points = np.array([np.nanmedian(trial.marker(label), axis=0) for label in labels])
    rise = np.array([heights[label] for label in labels])
    direction = (rise - rise.mean()) @ (points - points.mean(axis=0))
    norm = np.linalg.norm(direction)
    return direction / norm if norm > 0 else None


def orient_trial(trial: Trial, human: HumanModel, up_axis: UpAxis = UpAxis.AUTO) -> Trial:
    """The trial with its markers turned so that its vertical axis is +z.

    A note in `Trial.notes` says which axis was taken when it was not z.

    Raises:
        TrialError: no axis is near the markers' rise (auto), or the subject would lie
            down with the axis taken.
    """
    direction = rising_direction(trial, human)
    axis = up_axis
    if up_axis is UpAxis.AUTO:
        axis = UpAxis.Z
        if direction is not None and direction[2] < math.cos(math.radians(MAX_TILT_DEG)):
            k = int(np.argmax(np.abs(direction)))
            axis = [
                (UpAxis.X, UpAxis.MINUS_X),
                (UpAxis.Y, UpAxis.MINUS_Y),
                (UpAxis.Z, UpAxis.MINUS_Z),
            ][k][int(direction[k] < 0)]
    rotation = _TO_Z_UP[axis]
    if direction is not None:
        tilt_deg = math.degrees(math.acos(float(np.clip((rotation @ direction)[2], -1, 1))))
        if tilt_deg > MAX_TILT_DEG:
            raise TrialError(
                f"With {axis.value} up the subject of {trial.name} lies down (the markers rise "
                f"{tilt_deg:.0f}° from the vertical); give the file's vertical axis with "
                "--up-axis (OpenSim's TRC files are y-up)."
            )
    if axis is UpAxis.Z:
        return trial
    how = "found from the markers" if up_axis is UpAxis.AUTO else "as given"
    note = f"the file's vertical axis is {axis.value} ({how}); the markers were turned to z-up."
    return dataclasses.replace(
        trial,
        markers_m=trial.markers_m @ rotation.T,
        notes=(*trial.notes, note),
    )


def side_check_frames(n_frames: int) -> np.ndarray:
    """The frames `check_not_on_side` looks at: at most 50, evenly spread."""
    return np.unique(np.linspace(0, n_frames - 1, min(50, n_frames)).astype(int))


def check_not_on_side(human: HumanModel, qpos: np.ndarray, name: str) -> None:
    """Refuse a motion whose trunk lies on its side in most frames (a file read with the
    wrong vertical axis).

    Args:
        qpos: (n_frames, nq) the motion, or its `side_check_frames` alone (the same
            frames are then looked at).

    Raises:
        TrialError: the thorax's lateral axis leans more than MAX_LIST_DEG from the
            horizontal in the median frame.
    """
    model = human.model
    data = mujoco.MjData(model)
    torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    frames = side_check_frames(qpos.shape[0])
    lean = []
    for frame in frames:
        data.qpos[:] = qpos[frame]
        mujoco.mj_kinematics(model, data)
        lean.append(abs(data.xmat[torso].reshape(3, 3)[2, 2]))  # lateral axis · world z
    list_deg = math.degrees(math.asin(min(1.0, float(np.median(lean)))))
    if list_deg > MAX_LIST_DEG:
        raise TrialError(
            f"The subject of {name} lies on its side (the trunk leans {list_deg:.0f}° "
            "sideways); give the file's vertical axis with --up-axis (OpenSim's TRC files "
            "are y-up)."
        )
