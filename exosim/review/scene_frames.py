"""The analysed trial's 3D scene, frame by frame: what the review recordings draw.

Everything is in MuJoCo's world frame (z up), in metres and newtons. The poses come from
`mj_fwdPosition` on the comparison's motion: the bodies that carry bone meshes
(``data.xpos``, ``data.xquat``), the model's marker sites (``marker_<LABEL>``), every
muscle's path (``wrap_xpos``, split at pulleys) and the glenohumeral reaction, the force
the glenoid exerts on the humerus, at the glenoid site (the joint centre) in the world
frame. Both conditions share the motion; they differ in activations and reaction.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from exosim.comparison.pipeline import ComparisonResult
from exosim.errors import TrialError
from exosim.model import HumanModel
from exosim.model.device_frames import DeviceFrames
from exosim.model.myoarm import side_name

__all__ = [
    "CONDITIONS",
    "FORCE_SCALE_M_PER_N",
    "REVIEW_RATE_HZ",
    "ReviewFrames",
    "SceneFrames",
    "activation_colors",
    "condition_rgb",
    "default_every",
    "glenoid_force_world",
    "mesh_bodies",
    "review_frames",
    "scene_frames",
]

REVIEW_RATE_HZ = 25.0  # 3D frames per second of trial by default: 500 frames for 20 s
FORCE_SCALE_M_PER_N = 1e-4  # arrow length per newton: 1 kN draws 10 cm
CONDITIONS = ("free", "exo")
CONDITION_RGB = {"free": (90, 140, 230), "exo": (240, 140, 40)}  # plots and arrows
LEFT_SHADE = 0.65  # left-side lines and arrows are darker
VIRIDIS = np.array(  # viridis at 0, 0.25, 0.5, 0.75, 1
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], float
)


@dataclass(frozen=True)
class SceneFrames:
    """The scene at the shown frames (n of them), world frame.

    Attributes:
        frames: (n,) the trial frames shown.
        times_s: (n,) their times [s].
        bodies: the bodies that carry bone meshes, by name.
        body_ids: (n_bodies,) their ids in the model.
        skeleton_parent: (n_bodies,) each body's nearest ancestor among `bodies`, as an
            index into them, -1 for none (the bones join a body to it).
        body_pos_m: (n, n_bodies, 3) their origins [m].
        body_quat_wxyz: (n, n_bodies, 4) their orientations (w, x, y, z).
        marker_labels: the model's markers.
        model_markers_m: (n, n_markers, 3) their sites [m].
        muscles: the muscles drawn, by name.
        strips: per frame, its muscle paths, each (n_points, 3) [m].
        strip_muscles: per frame, (n_strips,) each strip's muscle (index into `muscles`).
        activations: condition → (n, n_muscles) activation, `muscles`' order.
        glenoid_m: side → (n, 3) the glenohumeral centre [m].
        gh_force_N: (condition, side) → (n, 3) the reaction in the world frame [N].
    """

    frames: np.ndarray
    times_s: np.ndarray
    bodies: tuple[str, ...]
    body_ids: np.ndarray
    skeleton_parent: np.ndarray
    body_pos_m: np.ndarray
    body_quat_wxyz: np.ndarray
    marker_labels: tuple[str, ...]
    model_markers_m: np.ndarray
    muscles: tuple[str, ...]
    strips: tuple[tuple[np.ndarray, ...], ...]
    strip_muscles: tuple[np.ndarray, ...]
    activations: dict[str, np.ndarray]
    glenoid_m: dict[str, np.ndarray]
    gh_force_N: dict[tuple[str, str], np.ndarray]


def activation_colors(activations: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 sRGB colours of activations in [0, 1] on viridis (clipped)."""
    a = np.clip(np.nan_to_num(np.asarray(activations, float)), 0.0, 1.0)
    stops = np.linspace(0.0, 1.0, len(VIRIDIS))
    rgb = [np.interp(a, stops, VIRIDIS[:, c]) for c in range(3)]
    return np.rint(np.stack(rgb, axis=-1)).astype(np.uint8)


def glenoid_force_world(rotation: np.ndarray, components_N: np.ndarray, side: str) -> np.ndarray:
    """(3,) the glenohumeral reaction in the world frame [N].

    Args:
        rotation: (3, 3) the glenoid site's world axes (`glenoid_rotation`).
        components_N: (3,) infero-superior, antero-posterior (anterior +),
            distraction [N] (`exosim.model.glenoid_components`).
        side: "r" or "l".
    """
    infero_superior, anterior, distraction = np.asarray(components_N, float)
    anterior_sign = 1.0 if side == "r" else -1.0  # the site's x is posterior on the left
    return rotation @ np.array([anterior_sign * anterior, infero_superior, distraction])


def default_every(times_s: np.ndarray) -> int:
    """The step between shown 3D frames that comes closest to `REVIEW_RATE_HZ`."""
    if times_s.size < 2:
        return 1
    rate_hz = 1.0 / float(np.mean(np.diff(times_s)))
    return max(1, round(rate_hz / REVIEW_RATE_HZ))


def condition_rgb(condition: str, side: str) -> tuple[int, int, int]:
    """The sRGB colour of a condition's lines and arrows: blue Free, orange Exo; the left
    side darker."""
    shade = 1.0 if side == "r" else LEFT_SHADE
    return tuple(round(c * shade) for c in CONDITION_RGB[condition])


@dataclass(frozen=True)
class ReviewFrames:
    """What a review holds of a trial.

    Attributes:
        selected: (n_selected,) the trial frames of the plots.
        shown: (n_shown,) those of the 3D scene, every `every`-th selected one.
        every: the step between shown frames.
        markers_m: (n_frames, n_markers, 3) the measured markers [m], or None.
        device: the worn device's geometry, or None.
    """

    selected: np.ndarray
    shown: np.ndarray
    every: int
    markers_m: np.ndarray | None
    device: DeviceFrames | None


def review_frames(
    human: HumanModel,
    comparison: ComparisonResult,
    *,
    frames: slice | None,
    every: int | None,
    markers_m: np.ndarray | None,
    marker_labels: Sequence[str],
    device: DeviceFrames | None,
) -> ReviewFrames:
    """The frames, markers and device a review of `comparison` holds, checked.

    Args:
        frames: the trial frames to review (all when None).
        every: show every `every`-th selected frame in 3D; None for `default_every`.
        markers_m: (n_frames, n_markers, 3) the measured markers [m], NaN where
            occluded, or None.
        marker_labels: (n_markers,) their labels.
        device: the device's geometry; None for the comparison's (worn modes).

    Raises:
        TrialError: the motion does not fit the model, the selection holds no frame,
            `every` is below 1, or the markers or device do not match the trial's frames.
    """
    kinematics = comparison.kinematics
    times = np.asarray(kinematics.times_s, float)
    if kinematics.qpos.shape[1] != human.model.nq:
        raise TrialError(
            f"The motion has {kinematics.qpos.shape[1]} coordinates and the model "
            f"{human.model.nq}; review the comparison with the model it ran on."
        )
    selected = np.arange(times.size)[frames if frames is not None else slice(None)]
    if selected.size == 0:
        raise TrialError(
            f"The frames {frames} select none of the trial's {times.size}; choose a slice "
            "inside it."
        )
    every = default_every(times) if every is None else every
    if every < 1:
        raise TrialError(f"every = {every}: give 1 or more (show every `every`-th frame).")
    if markers_m is not None:
        markers_m = np.asarray(markers_m, float)
        if markers_m.shape != (times.size, len(marker_labels), 3):
            raise TrialError(
                f"The measured markers are {markers_m.shape}; give (n_frames={times.size}, "
                f"n_labels={len(marker_labels)}, 3) with one label per marker."
            )
    device = device if device is not None else comparison.device
    if device is not None:
        device.check(times.size)
    return ReviewFrames(selected, selected[::every], every, markers_m, device)


def mesh_bodies(model: mujoco.MjModel) -> dict[int, list[int]]:
    """Body id → its mesh geoms, for bodies other than the world."""
    geoms = np.flatnonzero(
        (model.geom_type == mujoco.mjtGeom.mjGEOM_MESH) & (model.geom_bodyid > 0)
    )
    bodies: dict[int, list[int]] = {}
    for geom in geoms:
        bodies.setdefault(int(model.geom_bodyid[geom]), []).append(int(geom))
    return bodies


def scene_frames(human: HumanModel, comparison: ComparisonResult, shown: np.ndarray) -> SceneFrames:
    """The scene (module docstring) at the trial frames `shown`."""
    model = human.model
    data = mujoco.MjData(model)
    bodies = list(mesh_bodies(model))
    labels = tuple(m.label for m in human.marker_set.markers)
    sites = [model.site(f"marker_{label}").id for label in labels]
    glenoids = {s: model.site(side_name("glenoid_r", s)).id for s in comparison.sides}
    muscle_names, tendons = _muscles(model, comparison.free.muscles)
    columns = {
        c: np.array([getattr(comparison, c).muscles.index(m) for m in muscle_names], dtype=int)
        for c in CONDITIONS
    }
    n = shown.size
    xpos = np.zeros((n, len(bodies), 3))
    xquat = np.zeros((n, len(bodies), 4))
    markers = np.zeros((n, len(sites), 3))
    strips: list[tuple[np.ndarray, ...]] = []
    strip_muscles: list[np.ndarray] = []
    glenoid = {s: np.zeros((n, 3)) for s in comparison.sides}
    force = {(c, s): np.zeros((n, 3)) for c in CONDITIONS for s in comparison.sides}
    for i, frame in enumerate(shown):
        data.qpos[:] = comparison.kinematics.qpos[frame]
        mujoco.mj_fwdPosition(model, data)
        xpos[i] = data.xpos[bodies]
        xquat[i] = data.xquat[bodies]
        markers[i] = data.site_xpos[sites]
        frame_strips, owners = _muscle_strips(data, tendons)
        strips.append(tuple(frame_strips))
        strip_muscles.append(owners)
        for side, site in glenoids.items():
            glenoid[side][i] = data.site_xpos[site]
            rotation = data.site_xmat[site].reshape(3, 3)
            for condition in CONDITIONS:
                gh_N = getattr(comparison, condition).gh_N[frame, ("r", "l").index(side)]
                force[condition, side][i] = glenoid_force_world(rotation, gh_N, side)
    return SceneFrames(
        frames=shown,
        times_s=np.asarray(comparison.kinematics.times_s, float)[shown],
        bodies=tuple(model.body(b).name for b in bodies),
        body_ids=np.array(bodies, dtype=int),
        skeleton_parent=_skeleton_parents(model, bodies),
        body_pos_m=xpos,
        body_quat_wxyz=xquat,
        marker_labels=labels,
        model_markers_m=markers,
        muscles=tuple(muscle_names),
        strips=tuple(strips),
        strip_muscles=tuple(strip_muscles),
        activations={
            c: getattr(comparison, c).activations[shown][:, columns[c]] for c in CONDITIONS
        },
        glenoid_m=glenoid,
        gh_force_N=force,
    )


def _skeleton_parents(model: mujoco.MjModel, bodies: Sequence[int]) -> np.ndarray:
    """(n_bodies,) each body's nearest ancestor among `bodies` (index, -1 for none)."""
    index = {body: k for k, body in enumerate(bodies)}
    parents = []
    for body in bodies:
        parent = int(model.body_parentid[body])
        while parent > 0 and parent not in index:
            parent = int(model.body_parentid[parent])
        parents.append(index.get(parent, -1))
    return np.array(parents, dtype=int)


def _muscles(model: mujoco.MjModel, names: Sequence[str]) -> tuple[list[str], np.ndarray]:
    """The model's muscles (tendon-driven actuators the results name): names, tendons."""
    muscles = [
        a
        for a in range(model.nu)
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_TENDON
        and model.actuator(a).name in names
    ]
    tendons = model.actuator_trnid[muscles, 0]
    return [model.actuator(a).name for a in muscles], np.asarray(tendons, dtype=int)


def _muscle_strips(data: mujoco.MjData, tendons: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Each tendon's path at data's pose, split at pulleys: strips, and each one's muscle."""
    points = data.wrap_xpos.reshape(-1, 3)
    objects = data.wrap_obj.reshape(-1)
    strips, owners = [], []
    for muscle, tendon in enumerate(tendons):
        start, count = data.ten_wrapadr[tendon], data.ten_wrapnum[tendon]
        piece: list[int] = []
        for k in range(start, start + count + 1):
            if k < start + count and objects[k] != -2:  # -2: a pulley ends the strip
                piece.append(k)
                continue
            if len(piece) >= 2:
                strips.append(points[piece].copy())
                owners.append(muscle)
            piece = []
    return strips, np.array(owners, dtype=int)
