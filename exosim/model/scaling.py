"""Scaling the human model to a subject: geometry, masses, inertias.

Geometry scales uniformly per segment: positions of child bodies, sites, joints,
geoms and meshes of a segment's bodies, the sizes of its wrap geoms, and the
travel of its coupled slide joints (moving path sites), by the segment's factor.
From body height alone every segment gets height / reference height, where the
reference height is the model's upper-arm length divided by de Leva's (1996)
upper-arm-to-stature ratio. Per-segment factors (from a static trial, say) can
replace it segment by segment (`Subject.segment_scales`).

Masses follow de Leva's (1996) fractions of body mass per segment, shared among
a segment's bodies in the proportions myo-sim gives them; inertias scale with
mass and with the square of the segment's factor. Muscle lengths are rescaled
by `exosim.model.muscles` from the scaled paths.
"""

from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np

from exosim.errors import ModelError
from exosim.model.myoarm import side_name
from exosim.model.segments import body_segments, load_anthropometry, mass_group, segment_kind

Sex = Literal["male", "female"]
HEIGHT_RANGE_M = (1.0, 2.3)  # chosen: adult statures well outside the 1st-99th percentiles
MASS_RANGE_KG = (30.0, 250.0)  # chosen likewise; the upper bound admits heavy workers
SCALE_RANGE = (0.6, 1.5)  # per-segment factor: a larger change means a mislabelled marker
SCALE_NUMERIC_PREFIX = "exosim_scale_"  # model numerics recording each segment's factor


@dataclass(frozen=True)
class Subject:
    """The subject the model is scaled to.

    Attributes:
        height_m: body height [m].
        mass_kg: body mass [kg].
        sex: selects de Leva's male or female table.
        segment_scales: optional segment name (``upper_arm_r``, ...) -> length
            factor from a static trial; segments not named scale with height.
    """

    height_m: float = 1.75
    mass_kg: float = 75.0
    sex: Sex = "male"
    segment_scales: tuple[tuple[str, float], ...] = field(default=())

    def __post_init__(self) -> None:
        lo, hi = HEIGHT_RANGE_M
        if not lo <= self.height_m <= hi:
            raise ModelError(
                f"Subject height {self.height_m} m is not a human adult's; give a height between "
                f"{lo} and {hi} m."
            )
        lo, hi = MASS_RANGE_KG
        if not lo <= self.mass_kg <= hi:
            raise ModelError(
                f"Subject mass {self.mass_kg} kg is outside {lo}-{hi} kg; check the value and its "
                "unit."
            )
        if self.sex not in ("male", "female"):
            raise ModelError(
                f"Subject sex must be 'male' or 'female' (de Leva's tables), not {self.sex!r}."
            )
        lo, hi = SCALE_RANGE
        for segment, factor in self.segment_scales:
            if not lo <= factor <= hi:
                raise ModelError(
                    f"Scale factor {factor:.3f} for {segment} is outside {lo}-{hi}; check the "
                    "static trial's markers."
                )


def applied_segment_factors(model: mujoco.MjModel) -> dict[str, float]:
    """Segment name -> the length factor `scale_spec` gave it (stored in the model)."""
    out = {}
    for i in range(model.nnumeric):
        name = model.numeric(i).name
        if name.startswith(SCALE_NUMERIC_PREFIX):
            out[name.removeprefix(SCALE_NUMERIC_PREFIX)] = float(model.numeric(i).data[0])
    return out


def upper_arm_length_m(model: mujoco.MjModel, side: str = "r") -> float:
    """Shoulder to elbow joint centre of the model [m]: the ulna's origin in the humerus frame."""
    return float(np.linalg.norm(model.body_pos[model.body(side_name("ulna_r", side)).id]))


def reference_height_m(model: mujoco.MjModel, sex: Sex) -> float:
    """The stature the unscaled model stands for [m], from its upper-arm length."""
    table = load_anthropometry(sex).length_m
    return upper_arm_length_m(model) * table["stature"] / table["upper_arm"]


def segment_factors(model: mujoco.MjModel, subject: Subject) -> dict[str, float]:
    """Segment name -> length factor for `subject`."""
    uniform = subject.height_m / reference_height_m(model, subject.sex)
    factors = {segment: uniform for segment in set(body_segments(model).values())}
    factors.update(dict(subject.segment_scales))
    return factors


def segment_masses_kg(model: mujoco.MjModel, subject: Subject) -> dict[str, float]:
    """Body name -> mass [kg] for `subject` (de Leva fractions, myo-sim proportions)."""
    fractions = load_anthropometry(subject.sex).mass_fraction
    segments = body_segments(model)
    groups: dict[str, list[int]] = {}
    for body, segment in segments.items():
        groups.setdefault(mass_group(body, segment), []).append(model.body(body).id)
    masses = {}
    for group, bodies in groups.items():
        target = fractions[segment_kind(group)] * subject.mass_kg
        total = model.body_mass[bodies].sum()
        for body in bodies:
            masses[model.body(body).name] = float(model.body_mass[body] * target / total)
    return masses


def scale_spec(spec: mujoco.MjSpec, model: mujoco.MjModel, subject: Subject) -> None:
    """Scale `spec` in place to `subject`; `model` is `spec` compiled before scaling."""
    segments = body_segments(model)
    unknown = set(dict(subject.segment_scales)) - set(segments.values())
    if unknown:
        raise ModelError(
            f"Unknown segment(s) {sorted(unknown)}; segments are {sorted(set(segments.values()))}."
        )
    factors = segment_factors(model, subject)
    for segment, factor in sorted(factors.items()):
        spec.add_numeric(name=SCALE_NUMERIC_PREFIX + segment, data=[factor])
    masses = segment_masses_kg(model, subject)
    mesh_factor: dict[str, float] = {}
    for body in spec.bodies:
        if body.name not in segments:
            continue
        k = factors[segments[body.name]]
        if body.parent is not None and body.parent.name in segments:
            body.pos = np.asarray(body.pos) * factors[segments[body.parent.name]]
        # Inertial data from the compiled model: some bodies take theirs from geoms.
        compiled = model.body(body.name)
        body.explicitinertial = True
        body.fullinertia = [np.nan, 0, 0, 0, 0, 0]
        body.mass = masses[body.name]
        mass_ratio = masses[body.name] / compiled.mass[0] if compiled.mass[0] > 0 else 0.0
        body.inertia = compiled.inertia * mass_ratio * k**2
        body.ipos = compiled.ipos * k
        body.iquat = compiled.iquat
        for child in (*body.sites, *body.joints, *body.frames):
            child.pos = np.asarray(child.pos) * k
        for geom in body.geoms:
            geom.pos = np.asarray(geom.pos) * k
            if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
                if geom.meshname not in mesh_factor:
                    mesh = spec.mesh(geom.meshname)
                    mesh.scale = np.asarray(mesh.scale) * k
                    mesh_factor[geom.meshname] = k
                elif mesh_factor[geom.meshname] != k:
                    raise ModelError(
                        f"Mesh {geom.meshname} is shared by segments scaled differently."
                    )
            else:
                geom.size = np.asarray(geom.size) * k
    _scale_coupled_slides(spec, segments, factors)


def _scale_coupled_slides(
    spec: mujoco.MjSpec, segments: dict[str, str], factors: dict[str, float]
) -> None:
    """A slide joint coupled to another joint moves by a length: its polynomial scales with
    the segment of its body."""
    for eq in spec.equalities:
        if eq.type != mujoco.mjtEq.mjEQ_JOINT:
            continue
        joint = spec.joint(eq.name1)
        if joint.type != mujoco.mjtJoint.mjJNT_SLIDE or joint.parent.name not in segments:
            continue
        data = np.array(eq.data)
        data[:5] *= factors[segments[joint.parent.name]]
        eq.data = data
