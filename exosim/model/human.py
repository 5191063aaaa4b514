"""The exosim human model: bilateral MyoArm on a pelvis and trunk that move in the lab.

Built from myo-sim's ``myoarms`` (see `exosim.model.myoarm`) by editing its
MjSpec in code, which myo-sim itself produces; composing with dm_control.mjcf
would mean writing myo-sim's spec out to XML and parsing it back. The edits:

1. the pelvis (``sacrum``) gets a free joint ``pelvis`` and the trunk a lumbar
   joint at L5/S1 (``lumbar_extension``, ``lumbar_bending``, ``lumbar_rotation``,
   ranges of myo-sim's myotorso lumbar joint); the model stands facing +x;
2. finger and thumb joints are removed (the hand is one rigid body with the
   wrist) together with the muscles that crossed only them, so actuator and
   joint indices are those of the compiled model everywhere;
3. the paths of the shoulder and elbow muscles MoBL-ARMS's reference covers take
   their fit to it (`exosim.model.muscle_paths`);
4. the model is scaled to the subject (`exosim.model.scaling`);
5. the muscles MoBL-ARMS has take its parameters (`exosim.model.muscles`);
6. glenoid sites and marker sites are added; contacts are disabled (inverse
   dynamics prescribes the motion; the skin-and-bone collision geoms would only
   add spurious forces).
"""

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from exosim.model.coupling import CoupledCoordinates
from exosim.model.glenoid import add_glenoid_sites
from exosim.model.markerset import (
    MarkerSet,
    add_marker_sites,
    check_markers_fix_segments,
    load_marker_set,
    marker_set_in_model,
    underfixed_segments,
)
from exosim.model.muscle_paths import DEFAULT_PATHS_PATH, apply_muscle_paths, load_muscle_paths
from exosim.model.muscles import DEFAULT_MUSCLES_PATH, apply_muscle_table, load_muscle_table
from exosim.model.myoarm import SIDES, load_base_spec, quiet_mujoco, side_name
from exosim.model.scaling import Subject, scale_spec, segment_factors
from exosim.model.segments import body_segments, segment_roots

PELVIS_JOINT = "pelvis"
LUMBAR_JOINTS = {  # name: (axis in the lumbar5 frame, range [rad]) from myo-sim's myotorso
    "lumbar_extension": ((0.0, 0.0, 1.0), (-1.35, 0.754)),
    "lumbar_bending": ((1.0, 0.0, 0.0), (-0.436, 0.436)),
    "lumbar_rotation": ((0.0, 1.0, 0.0), (-0.785, 0.785)),
}
# Standing facing +x: the model's y-up body frames turn to MuJoCo's z-up world.
STANDING_QUAT = (np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0)
PELVIS_HEIGHT_M = 1.0  # myo-sim's, for its 1.80 m reference stature; scaled with the pelvis
LENGTH_RANGE_SAMPLES = 2048
LENGTH_RANGE_SEED = 20051101


@dataclass(frozen=True)
class HumanOptions:
    """What the human model is built from.

    Attributes:
        subject: body size and optional segment scales.
        marker_set: a bundled marker-set name or a path to a marker-set file.
        lock_fingers: remove finger and thumb joints and the muscles crossing only them.
        muscles_path: the muscle parameter table.
        muscle_paths_path: the fitted muscle path table.
        mobl_inertia: MoBL-ARMS's segment inertia on both arms and shoulder girdles
            instead of the subject's (`exosim.model.mobl_inertia`; with every segment
            factor 1: MoBL-ARMS's body, `mobl_human`).
    """

    subject: Subject = field(default_factory=Subject)
    marker_set: str = "plugingait_upper"
    lock_fingers: bool = True
    muscles_path: str = str(DEFAULT_MUSCLES_PATH)
    muscle_paths_path: str = str(DEFAULT_PATHS_PATH)
    mobl_inertia: bool = False


@dataclass(frozen=True)
class HumanModel:
    """A compiled human model and the names the rest of exosim relies on.

    Attributes:
        model: the compiled MuJoCo model.
        options: what it was built from.
        coupling: the scapulohumeral coupling (independent and dependent coordinates).
        muscles: actuator names in actuator order.
        marker_set: the markers, each with a site ``marker_LABEL``.
    """

    model: mujoco.MjModel
    options: HumanOptions
    coupling: CoupledCoordinates
    muscles: tuple[str, ...]
    marker_set: MarkerSet

    def default_qpos(self) -> np.ndarray:
        """(nq,) standing, arms hanging, couplings satisfied."""
        return self.coupling.apply(self.model.qpos0)


def make_mobile(spec: mujoco.MjSpec, pelvis_height_m: float) -> None:
    """Free joint at the pelvis, three-axis lumbar joint at L5/S1, standing facing +x."""
    root = spec.body("Full Body")
    sacrum = spec.body("sacrum")
    root.pos = [0.0, 0.0, pelvis_height_m]
    root.quat = list(STANDING_QUAT)
    sacrum.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    sacrum.quat = [1.0, 0.0, 0.0, 0.0]
    root.add_freejoint(name=PELVIS_JOINT)
    lumbar = spec.body("lumbar5")
    for name, (axis, limits) in LUMBAR_JOINTS.items():
        lumbar.add_joint(
            name=name,
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=list(axis),
            range=list(limits),
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )


def lock_fingers(spec: mujoco.MjSpec, model: mujoco.MjModel) -> None:
    """Remove finger and thumb joints, and the muscles (and tendons) crossing only them.

    `model` is `spec` compiled before the change; a muscle crosses a joint if the
    joint lies on the tree path between two bodies its tendon attaches to.
    """
    finger_joints = set()
    for side in SIDES:
        lunate = model.body(side_name("lunate_r", side)).id
        for jnt in range(model.njnt):
            body = model.jnt_bodyid[jnt]
            if body != lunate and _is_descendant(model, body, lunate):
                finger_joints.add(model.joint(jnt).name)
    crossed = _joints_crossed(model)
    for actuator in list(spec.actuators):
        joints = crossed[actuator.target]
        if joints and joints <= finger_joints:
            tendon = spec.tendon(actuator.target)
            spec.delete(actuator)
            spec.delete(tendon)
    for name in sorted(finger_joints):
        spec.delete(spec.joint(name))


def _is_descendant(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = model.body_parentid[body]
    return False


def _path_joints(model: mujoco.MjModel, a: int, b: int) -> set[str]:
    """Joints on the kinematic-tree path between bodies `a` and `b`."""

    def chain(body: int) -> list[int]:
        out = [body]
        while body > 0:
            body = model.body_parentid[body]
            out.append(body)
        return out

    ca, cb = chain(a), chain(b)
    common = set(ca) & set(cb)
    bodies = [x for x in ca if x not in common] + [x for x in cb if x not in common]
    return {
        model.joint(j).name
        for x in bodies
        for j in range(model.body_jntadr[x], model.body_jntadr[x] + model.body_jntnum[x])
    }


def _joints_crossed(model: mujoco.MjModel) -> dict[str, set[str]]:
    """Tendon name -> the joints its path crosses."""
    crossed = {}
    for tendon in range(model.ntendon):
        adr, num = model.tendon_adr[tendon], model.tendon_num[tendon]
        bodies = []
        for k in range(adr, adr + num):
            if model.wrap_type[k] == mujoco.mjtWrap.mjWRAP_SITE:
                bodies.append(model.site_bodyid[model.wrap_objid[k]])
        joints: set[str] = set()
        for a, b in itertools.pairwise(bodies):
            joints |= _path_joints(model, a, b)
        crossed[model.tendon(tendon).name] = joints
    return crossed


def musculotendon_length_ranges_m(model: mujoco.MjModel) -> dict[str, tuple[float, float]]:
    """Actuator name -> (min, max) tendon length [m] over random poses within the joint ranges.

    Poses are uniform in every limited hinge's range (couplings applied), from a fixed seed.
    """
    coupling = CoupledCoordinates.from_model(model)
    rng = np.random.default_rng(LENGTH_RANGE_SEED)
    hinges = [
        j
        for j in range(model.njnt)
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and model.jnt_limited[j]
    ]
    lo, hi = model.jnt_range[hinges].T
    data = mujoco.MjData(model)
    lengths = np.empty((LENGTH_RANGE_SAMPLES, model.nu))
    qpos = np.tile(model.qpos0, (LENGTH_RANGE_SAMPLES, 1))
    qpos[:, model.jnt_qposadr[hinges]] = rng.uniform(
        lo, hi, size=(LENGTH_RANGE_SAMPLES, len(hinges))
    )
    qpos = coupling.apply(qpos)
    for i in range(LENGTH_RANGE_SAMPLES):
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_tendon(model, data)
        mujoco.mj_transmission(model, data)
        lengths[i] = data.actuator_length
    return {
        model.actuator(a).name: (float(lengths[:, a].min()), float(lengths[:, a].max()))
        for a in range(model.nu)
    }


def default_lengths_m(model: mujoco.MjModel) -> np.ndarray:
    """(nu,) musculotendon lengths in the default pose [m]."""
    data = mujoco.MjData(model)
    data.qpos[:] = CoupledCoordinates.from_model(model).apply(model.qpos0)
    mujoco.mj_fwdPosition(model, data)
    return data.actuator_length.copy()


def build_human_spec(options: HumanOptions) -> tuple[mujoco.MjSpec, MarkerSet]:
    """The edited, scaled, uncompiled spec of the human model and its marker set."""
    spec = load_base_spec()
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    make_mobile(spec, PELVIS_HEIGHT_M)
    apply_muscle_paths(spec, load_muscle_paths(Path(options.muscle_paths_path)))
    marker_set = load_marker_set(options.marker_set, spec)
    add_marker_sites(spec, marker_set)
    with quiet_mujoco():
        unscaled = spec.compile()
    if options.lock_fingers:
        lock_fingers(spec, unscaled)
        with quiet_mujoco():
            unscaled = spec.compile()
    check_marker_set(marker_set, unscaled)
    lengths_before = default_lengths_m(unscaled)
    scale_spec(spec, unscaled, options.subject)
    pelvis_factor = segment_factors(unscaled, options.subject)["pelvis"]
    spec.body("Full Body").pos = [0.0, 0.0, PELVIS_HEIGHT_M * pelvis_factor]
    with quiet_mujoco():
        scaled = spec.compile()
    ratio = default_lengths_m(scaled) / lengths_before
    names = [scaled.actuator(a).name for a in range(scaled.nu)]
    apply_muscle_table(
        spec,
        load_muscle_table(Path(options.muscles_path)),
        musculotendon_length_ranges_m(scaled),
        length_scale=dict(zip(names, ratio, strict=True)),
    )
    add_glenoid_sites(spec, scaled)
    return spec, marker_set


def check_marker_set(marker_set: MarkerSet, model: mujoco.MjModel) -> None:
    """Raise ModelError if a segment carrying markers of `marker_set` is not fixed by them."""
    check_markers_fix_segments(marker_set, body_segments(model), _distal_segments(model))


def marker_set_gaps(
    marker_set: MarkerSet, model: mujoco.MjModel, *, covered: set[str] | None = None
) -> list[tuple[str, int, int]]:
    """(segment, available, needed) of each segment `marker_set` leaves unfixed on `model`.

    `covered` names the segments to check (default: those carrying a marker of the set).
    """
    return underfixed_segments(
        marker_set, body_segments(model), _distal_segments(model), covered=covered
    )


def _distal_segments(model: mujoco.MjModel) -> dict[str, set[str]]:
    roots = {segment: model.body(body).id for segment, body in segment_roots().items()}
    return {
        segment: {other for other, root in roots.items() if _is_descendant(model, root, top)}
        for segment, top in roots.items()
    }


def build_human(options: HumanOptions | None = None) -> HumanModel:
    """Build and compile the human model (uncached; see `exosim.model.cache`)."""
    options = options or HumanOptions()
    spec, _ = build_human_spec(options)
    with quiet_mujoco():
        model = spec.compile()
    return human_from_model(model, options)


def human_from_model(model: mujoco.MjModel, options: HumanOptions) -> HumanModel:
    """Wrap a compiled model with its coupling, names and (scaled) marker set."""
    return HumanModel(
        model=model,
        options=options,
        coupling=CoupledCoordinates.from_model(model),
        muscles=tuple(model.actuator(a).name for a in range(model.nu)),
        marker_set=marker_set_in_model(model, options.marker_set),
    )
