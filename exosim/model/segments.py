"""Body segments of the human model: which bodies move together, and their masses.

Kinematic segments (for scaling and marker checks) are named by their root
body; a body belongs to the segment of its nearest root ancestor. Mass groups
follow the segments of de Leva's (1996) table: the head and neck are weighed
apart from the trunk, and the clavicle and scapula count as trunk.
"""

import tomllib
from dataclasses import dataclass
from pathlib import Path

import mujoco

from exosim.model.myoarm import SIDES, side_name

ANTHROPOMETRY_PATH = Path(__file__).resolve().parents[2] / "models" / "human" / "anthropometry.toml"

# segment -> root body (right-arm names; the left arm uses myo-sim's _l names)
_TRUNK_SEGMENTS = {"pelvis": "sacrum", "thorax": "lumbar5"}
_ARM_SEGMENTS = {
    "shoulder": "clavicle_r",
    "upper_arm": "humerus_r",
    "forearm": "ulna_r",
    "hand": "lunate_r",
}
HEAD_NECK_BODIES = ("head_attach", "neck", "head")
# Degrees of freedom a segment's joint adds, hence the markers that fix it:
# three points fix a free body, two fix a body turning about a point, one
# fixes a body turning about one or two axes.
MARKERS_TO_FIX = {"pelvis": 3, "thorax": 2, "shoulder": 2, "upper_arm": 2, "forearm": 1, "hand": 1}


def segment_roots() -> dict[str, str]:
    """Segment name (``upper_arm_r``, ``pelvis``, ...) -> root body name."""
    roots = dict(_TRUNK_SEGMENTS)
    for side in SIDES:
        for segment, body in _ARM_SEGMENTS.items():
            roots[f"{segment}_{side}"] = side_name(body, side)
    return roots


def segment_kind(segment: str) -> str:
    """The side-free name of a segment: ``upper_arm_l`` -> ``upper_arm``."""
    return segment.removesuffix("_r").removesuffix("_l")


def body_segments(model: mujoco.MjModel) -> dict[str, str]:
    """Body name -> segment name, for every body below the world."""
    root_of = {body: segment for segment, body in segment_roots().items()}
    segments: dict[str, str] = {}
    for body in range(1, model.nbody):
        ancestor = body
        while ancestor > 0 and model.body(ancestor).name not in root_of:
            ancestor = model.body_parentid[ancestor]
        if ancestor > 0:
            segments[model.body(body).name] = root_of[model.body(ancestor).name]
    return segments


def mass_group(body: str, segment: str) -> str:
    """The de Leva segment a body's mass counts toward: ``head_neck``, ``trunk``,
    or the arm segment itself (``upper_arm_r``, ``forearm_l``, ...)."""
    if body in HEAD_NECK_BODIES:
        return "head_neck"
    if segment_kind(segment) in ("pelvis", "thorax", "shoulder"):
        return "trunk"
    return segment


@dataclass(frozen=True)
class Anthropometry:
    """de Leva (1996) segment parameters for one sex (see anthropometry.toml)."""

    mass_fraction: dict[str, float]
    com_fraction: dict[str, float]
    length_m: dict[str, float]


def load_anthropometry(sex: str) -> Anthropometry:
    """The table for `sex` ("male" or "female")."""
    data = tomllib.loads(ANTHROPOMETRY_PATH.read_text())
    return Anthropometry(
        mass_fraction=data["mass_fraction"][sex],
        com_fraction=data["com_fraction"][sex],
        length_m=data["length_m"][sex],
    )
