"""The glenoid frame: a site on each scapula at the glenohumeral joint centre.

Built from the scapula's bone mesh and the joint centre:
- origin: the glenohumeral joint centre, the humeral head's centre of rotation
  (origin of the humerus frame, fixed in the scapula frame);
- distraction axis: from the centroid of the glenoid fossa to the joint centre,
  i.e. along the glenoid normal, from the glenoid into the humeral head. The
  fossa is the part of the scapula mesh within 40 mm of the joint centre (the
  mesh's nearest vertices are at 30 mm, the humeral head's radius in this model)
  and within 45° of the glenoid direction, which excludes the acromion and
  coracoid above; the direction starts at the ten nearest vertices and is
  refined from the fossa's centroid three times;
- infero-superior axis: the scapula frame's superior axis (MoBL-ARMS +y)
  projected onto the glenoid plane, pointing superior (the fossa's own long axis
  is not used: the mesh has too few fossa vertices, about 40, to fix it);
- antero-posterior axis: completes a right-handed frame (x = antero-posterior,
  y = infero-superior, z = distraction). It points anterior on the right side and
  posterior on the left; `glenoid_components` reports anterior as positive on both.
"""

import mujoco
import numpy as np

from exosim.model.myoarm import side_name

GLENOID_SITE = "glenoid_r"
FOSSA_RADIUS_M = 0.040
FOSSA_HALF_ANGLE_RAD = np.deg2rad(45.0)


def scapula_vertices_m(model: mujoco.MjModel, side: str) -> np.ndarray:
    """(n, 3) vertices of the scapula's meshes in the scapula frame [m]."""
    body = model.body(side_name("scapula_r", side)).id
    points = []
    for geom in np.flatnonzero(model.geom_bodyid == body):
        if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        mesh = model.geom_dataid[geom]
        start = model.mesh_vertadr[mesh]
        verts = model.mesh_vert[start : start + model.mesh_vertnum[mesh]]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[geom])
        points.append(verts @ rot.reshape(3, 3).T + model.geom_pos[geom])
    return np.vstack(points)


def joint_centre_in_scapula_m(model: mujoco.MjModel, side: str) -> np.ndarray:
    """(3,) the glenohumeral joint centre in the scapula frame [m].

    The bodies between scapula and humerus only rotate about their own origins,
    so the humerus origin sits at a fixed point of the scapula frame.
    """
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    scapula = model.body(side_name("scapula_r", side)).id
    humerus = model.body(side_name("humerus_r", side)).id
    rot = data.xmat[scapula].reshape(3, 3)
    return rot.T @ (data.xpos[humerus] - data.xpos[scapula])


def glenoid_frame(model: mujoco.MjModel, side: str) -> tuple[np.ndarray, np.ndarray]:
    """The glenoid frame in the scapula frame: origin (3,) [m] and rotation (3, 3).

    The rotation's columns are the antero-posterior, infero-superior and
    distraction axes, as in the module docstring.
    """
    centre = joint_centre_in_scapula_m(model, side)
    verts = scapula_vertices_m(model, side)
    offsets = verts - centre
    dist = np.linalg.norm(offsets, axis=1)
    towards_glenoid = offsets[np.argsort(dist)[:10]].mean(axis=0)
    for _ in range(3):
        towards_glenoid /= np.linalg.norm(towards_glenoid)
        in_cone = offsets @ towards_glenoid > dist * np.cos(FOSSA_HALF_ANGLE_RAD)
        fossa = verts[(dist < FOSSA_RADIUS_M) & in_cone]
        towards_glenoid = fossa.mean(axis=0) - centre
    distraction = -towards_glenoid / np.linalg.norm(towards_glenoid)
    superior = np.array([0.0, 1.0, 0.0]) - distraction[1] * distraction
    superior /= np.linalg.norm(superior)
    antero_posterior = np.cross(superior, distraction)
    return centre, np.column_stack([antero_posterior, superior, distraction])


def add_glenoid_sites(spec: mujoco.MjSpec, model: mujoco.MjModel) -> None:
    """Add ``glenoid_r`` and ``glenoid_l`` to the scapulae of `spec`, from compiled `model`."""
    for side in ("r", "l"):
        origin, rot = glenoid_frame(model, side)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rot.flatten())
        spec.body(side_name("scapula_r", side)).add_site(
            name=side_name(GLENOID_SITE, side), pos=origin, quat=quat, size=[0.004], group=4
        )


def glenoid_components(force_in_site: np.ndarray, side: str) -> np.ndarray:
    """(..., 3) infero-superior, antero-posterior (anterior +), distraction [N].

    Args:
        force_in_site: (..., 3) a force in the glenoid site's frame [N].
        side: "r" or "l".
    """
    force = np.asarray(force_in_site, dtype=float)
    anterior_sign = 1.0 if side == "r" else -1.0
    return np.stack([force[..., 1], anterior_sign * force[..., 0], force[..., 2]], axis=-1)
