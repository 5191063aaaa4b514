"""The glenohumeral joint reaction: the force the glenoid exerts on the humerus.

Bone on bone, muscle forces excluded, as OpenSim's JointReaction and AnyBody report
it. MuJoCo's `mj_rnePostConstraint` gives, in ``cfrc_int``, the force a body's
parent exerts on the body's subtree, with tendon forces acting on the bodies their
paths touch; for the first body below the scapula (``scapphant``, the phantom body
carrying the humerus) that is the glenohumeral reaction. Tested against a hand
computation (subtree weight and inertia less the muscle forces along their paths).

For static optimisation the reaction must be affine in the activations:
``R(a) = R₀ + K a``. Per muscle, the force its tendon puts on the humerus subtree per
newton of tension is the sum, over path segments that leave the subtree, of the
unit vector from the point inside to the point outside (`path_pull_directions`).
R₀ comes from MuJoCo with the muscle forces removed, plus the passive forces.

Stability (`stability_facets`): the reaction's line of action, through the humeral
head's centre, must pass through the glenoid (van der Helm 1994, J. Biomech.
27:551–569, the Delft shoulder model's criterion; AMMR uses the same rim idea). The
glenoid is an ellipse 39 mm high and 29 mm wide (Iannotti et al. 1992, J. Bone Joint
Surg. Am. 74:491–500, mean height and lower width) at 30 mm from the head's centre
(the nearest scapula-mesh vertices in this model, `exosim.model.glenoid`); seen from
the centre it subtends half-angles of 33.0° infero-superior and 25.8°
antero-posterior. The ellipse is replaced by the 16-sided polygon inscribed in it,
which keeps the linear constraints inside the true rim.
"""

from __future__ import annotations

import mujoco
import numpy as np

from exosim.model.glenoid import glenoid_components
from exosim.model.myoarm import side_name

__all__ = [
    "GLENOID_HALF_ANGLES_RAD",
    "REACTION_BODY",
    "PathGeometry",
    "batch_pull_directions",
    "glenoid_rotation",
    "path_pull_directions",
    "reaction_in_glenoid",
    "stability_facets",
]

REACTION_BODY = "scapphant_r"  # first body below the scapula, carrying the humerus
GLENOID_HEIGHT_M = 0.039  # Iannotti et al. (1992)
GLENOID_WIDTH_M = 0.029  # Iannotti et al. (1992), lower glenoid width
HEAD_TO_GLENOID_M = 0.030  # this model's humeral head radius (see exosim.model.glenoid)
GLENOID_HALF_ANGLES_RAD = (
    float(np.arctan(GLENOID_HEIGHT_M / 2 / HEAD_TO_GLENOID_M)),  # infero-superior
    float(np.arctan(GLENOID_WIDTH_M / 2 / HEAD_TO_GLENOID_M)),  # antero-posterior
)
N_FACETS = 16
_WRAPPING_GEOMS = (int(mujoco.mjtWrap.mjWRAP_SPHERE), int(mujoco.mjtWrap.mjWRAP_CYLINDER))


class PathGeometry:
    """Which body each point of each muscle's path belongs to, for one model."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.tendons = model.actuator_trnid[:, 0].copy()
        site_bodies, offsets = [], []
        self.touches = np.zeros((self.tendons.size, model.nbody), dtype=bool)
        for muscle, tendon in enumerate(self.tendons):
            offsets.append(len(site_bodies))
            start, count = model.tendon_adr[tendon], model.tendon_num[tendon]
            for k in range(start, start + count):
                if model.wrap_type[k] == mujoco.mjtWrap.mjWRAP_SITE:
                    site_bodies.append(model.site_bodyid[model.wrap_objid[k]])
                    self.touches[muscle, site_bodies[-1]] = True
                elif model.wrap_type[k] in _WRAPPING_GEOMS:
                    self.touches[muscle, model.geom_bodyid[model.wrap_objid[k]]] = True
        self.site_bodies = np.array(site_bodies, dtype=int)
        self.site_offsets = np.array(offsets, dtype=int)

    def crossing(self, insides: list[np.ndarray]) -> np.ndarray:
        """(k,) indices of the muscles whose paths may leave one of the subtrees
        `insides` ((nbody,) masks): a site or wrapping geom inside it and one outside.
        The others pull on none of them in any pose."""
        crossing = np.zeros(self.tendons.size, dtype=bool)
        for inside in insides:
            crossing |= (self.touches & inside).any(axis=1) & (self.touches & ~inside).any(axis=1)
        return np.flatnonzero(crossing)

    def points(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All path points of every muscle at data's pose.

        Returns:
            (positions (n, 3) [m], bodies (n,), muscle index (n,)).
        """
        return self._points(
            data.wrap_obj.reshape(-1),
            data.wrap_xpos.reshape(-1, 3),
            data.ten_wrapadr[self.tendons],
            data.ten_wrapnum[self.tendons],
            np.arange(self.tendons.size),
        )

    def _points(
        self,
        wrap_obj: np.ndarray,
        wrap_xpos: np.ndarray,
        adr: np.ndarray,
        num: np.ndarray,
        muscles: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The path points of `num.size` paths (path i muscle `muscles[i]`) in the wrap
        buffers; their owners are the paths' indices."""
        owners = np.repeat(np.arange(num.size), num)
        group_start = np.repeat(np.cumsum(num) - num, num)
        index = np.repeat(adr, num) + np.arange(owners.size) - group_start
        code = wrap_obj[index]
        is_site = code == -1
        sites_before = np.cumsum(is_site) - is_site  # sites earlier in the whole buffer
        site_rank = sites_before - np.repeat(sites_before[np.cumsum(num) - num], num)
        tendon = np.repeat(muscles, num)
        bodies = np.where(
            is_site,
            self.site_bodies[
                np.minimum(self.site_offsets[tendon] + site_rank, len(self.site_bodies) - 1)
            ],
            self.model.geom_bodyid[np.maximum(code, 0)],
        )
        return wrap_xpos[index], bodies, owners


def subtree_mask(model: mujoco.MjModel, root: int) -> np.ndarray:
    """(nbody,) True for `root` and its descendants."""
    inside = np.zeros(model.nbody, bool)
    for body in range(model.nbody):
        ancestor = body
        while ancestor > 0 and ancestor != root:
            ancestor = model.body_parentid[ancestor]
        inside[body] = ancestor == root
    return inside


def path_pull_directions(
    geometry: PathGeometry,
    data: mujoco.MjData,
    inside: np.ndarray,
    *,
    points: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """(n_muscles, 3) force on the subtree `inside` per newton of each muscle's tension.

    A path segment from a point inside the subtree to one outside pulls the inside
    point towards the outside one; segments within either side cancel. `points` is
    `geometry.points(data)` when already at hand (several subtrees, one pose).
    """
    positions, bodies, owners = points if points is not None else geometry.points(data)
    return _pulls(positions, bodies, owners, inside, len(geometry.tendons))


def batch_pull_directions(
    geometry: PathGeometry,
    wrap_obj: np.ndarray,
    wrap_xpos: np.ndarray,
    wrap_adr: np.ndarray,
    wrap_num: np.ndarray,
    insides: list[np.ndarray],
) -> np.ndarray:
    """(c, n_subtrees, n_muscles, 3) `path_pull_directions` of c frames at once.

    Args:
        wrap_obj, wrap_xpos: (c, W), (c, W, 3) MuJoCo's wrap buffers per frame.
        wrap_adr, wrap_num: (c, n_muscles) each muscle's tendon's ten_wrapadr, ten_wrapnum.
        insides: (nbody,) masks of the subtrees.
    """
    c, width = wrap_obj.shape
    muscles = geometry.crossing(insides)  # the others' pulls are zero
    adr = wrap_adr[:, muscles] + width * np.arange(c)[:, None]  # the frames' buffers end to end
    num = wrap_num[:, muscles].reshape(-1)
    points = geometry._points(
        wrap_obj.reshape(-1), wrap_xpos.reshape(-1, 3), adr.reshape(-1), num, np.tile(muscles, c)
    )
    out = np.zeros((c, len(insides), wrap_num.shape[1], 3))
    for i, inside in enumerate(insides):
        out[:, i, muscles] = _pulls(*points, inside, num.size).reshape(c, muscles.size, 3)
    return out


def _pulls(
    positions: np.ndarray, bodies: np.ndarray, owners: np.ndarray, inside: np.ndarray, n: int
) -> np.ndarray:
    """(n, 3) the summed unit pulls of the segments leaving `inside`, per owner."""
    same_muscle = owners[1:] == owners[:-1]
    crossing = same_muscle & (inside[bodies[1:]] != inside[bodies[:-1]])
    first, second = np.flatnonzero(crossing), np.flatnonzero(crossing) + 1
    first_inside = inside[bodies[first]]
    inner = np.where(first_inside, first, second)
    outer = np.where(first_inside, second, first)
    pull = positions[outer] - positions[inner]
    pull /= np.linalg.norm(pull, axis=1, keepdims=True)
    out = np.zeros((n, 3))
    np.add.at(out, owners[inner], pull)
    return out


def glenoid_rotation(model: mujoco.MjModel, data: mujoco.MjData, side: str) -> np.ndarray:
    """(3, 3) world axes of the glenoid frame (columns: antero-posterior, infero-superior,
    distraction as the site carries them)."""
    return data.site_xmat[model.site(side_name("glenoid_r", side)).id].reshape(3, 3)


def reaction_in_glenoid(
    model: mujoco.MjModel, data: mujoco.MjData, side: str, force_world_N: np.ndarray
) -> np.ndarray:
    """(..., 3) infero-superior, antero-posterior (anterior +), distraction components [N]."""
    in_site = np.asarray(force_world_N) @ glenoid_rotation(model, data, side)
    return glenoid_components(in_site, side)


def stability_facets() -> np.ndarray:
    """(16, 3) rows f with f · (is, ap, d) ≤ 0 for a reaction inside the glenoid rim.

    Polygon inscribed in the rim ellipse: cos φ·is/tan α_is + sin φ·ap/tan α_ap ≤
    cos(π/16)·d, for 16 directions φ.
    """
    phi = 2 * np.pi * np.arange(N_FACETS) / N_FACETS
    tan_is, tan_ap = np.tan(GLENOID_HALF_ANGLES_RAD)
    return np.column_stack(
        [np.cos(phi) / tan_is, np.sin(phi) / tan_ap, -np.full(N_FACETS, np.cos(np.pi / N_FACETS))]
    )
