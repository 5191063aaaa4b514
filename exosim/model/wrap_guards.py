"""Where a path's sites sit about its wrap objects, over the continuity sweeps.

Two states make a MuJoCo tendon jump at a wrap object (MuJoCo's `mju_wrap`):
- a site next to, or siding, the object inside it: the wrap is skipped;
- for a wrap with a side site, the object's centre crossing the polyline from either
  site to the side site's direction on the surface, in the plane MuJoCo wraps in: the
  path wraps the way that polyline winds round the centre, so when one site's direction
  from the centre turns opposite the side site's, the path changes side at once, or
  goes from straight to wrapped. For a sphere that plane passes through its centre and
  both sites, and a side site nearly normal to it turns it fast; both count.
The path fit (`exosim.model.path_fit`) penalises these at every pose of the sweeps on
which `exosim.model.path_continuity` checks the path for jumps, not only at the
reference grid's poses (15° apart, between which a site can dip into its object and
out again). A site's frame relative to its object's body is fixed per pose, so it is
computed once; each evaluation of the fit's geometry is then a few array operations
over the poses.
"""

import mujoco
import numpy as np

from exosim.model.reference import coupled_qpos

CLEARANCE_M = 1e-3  # sites stay this far outside a wrap surface (chosen)
# A site's direction within this angle of opposite the side site's, or a sphere's side
# site within it of the wrap plane's normal, is near a crossing (chosen: over 1° sweeps
# these directions turn by a few degrees a step, so a crossing leaves poses in the band).
CROSSING_BAND_DEG = 10.0


class WrapGuards:
    """How far a path's wrap objects are from making it jump, over a set of poses.

    A site's position in its object's own frame (the geom's axes, about its body's
    origin) at pose i is R_i s + t_i + P_i (b − b₀): s the site's position on its body,
    (R_i, t_i) that body's frame in the object's, and, for a moving site's body (a
    slide-jointed body whose origin b the fit shifts from b₀), P_i its parent's rotation
    into the object's frame; the object's centre, rotated alike, is taken off.

    Args:
        model: the fitting model, holding the geometry the fit starts from.
        wraps: (k, 4) per wrap object: its geom id, the ids of the sites before and
            after it on the path, and its side site's id (−1: none).
        poses_deg: (n, 4) poses (`exosim.model.reference.COORDINATES`) [deg].
    """

    def __init__(self, model: mujoco.MjModel, wraps: np.ndarray, poses_deg: np.ndarray) -> None:
        self.geoms = wraps[:, 0]
        self.sided = wraps[:, 3] >= 0
        # each site's object, in the order before (k), after (k), side (those with one)
        self.sites = np.concatenate([wraps[:, 1], wraps[:, 2], wraps[self.sided, 3]])
        objects = np.concatenate([self.geoms, self.geoms, self.geoms[self.sided]])
        self.objects = objects
        self.cylinder = model.geom_type[objects] == mujoco.mjtGeom.mjGEOM_CYLINDER
        site_body = model.site_bodyid[self.sites]
        parent = model.body_parentid[site_body]
        geom_body = model.geom_bodyid[objects]
        self.site_body, self.origin_m = site_body, model.body_pos[site_body].copy()
        bodies = np.unique(np.concatenate([site_body, parent, geom_body]))
        qpos = coupled_qpos(model, poses_deg)
        data = mujoco.MjData(model)
        xpos = np.empty((len(qpos), len(bodies), 3))
        xmat = np.empty((len(qpos), len(bodies), 3, 3))
        for i, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            xpos[i], xmat[i] = data.xpos[bodies], data.xmat[bodies].reshape(-1, 3, 3)
        index = {int(b): k for k, b in enumerate(bodies)}
        a = [index[int(b)] for b in site_body]
        p = [index[int(b)] for b in parent]
        g = [index[int(b)] for b in geom_body]
        # world -> each object's own frame (its axes: the geom's, fixed in its body)
        frames = [_geom_frame(model.geom_quat[gid]) for gid in objects]
        self.frame = np.array(frames).reshape(-1, 3, 3)
        to_object = self.frame.swapaxes(1, 2)[None] @ xmat[:, g].swapaxes(2, 3)
        n = len(qpos)

        def per_site(rotations: np.ndarray) -> np.ndarray:  # (n, sites, 3, 3) -> (sites, 3n, 3)
            return np.ascontiguousarray(rotations.swapaxes(0, 1)).reshape(-1, 3 * n, 3)

        self.rotation = per_site(to_object @ xmat[:, a])
        self.parent_rotation = per_site(to_object @ xmat[:, p])
        offset = to_object @ (xpos[:, a] - xpos[:, g])[..., None]
        self.translation = np.ascontiguousarray(offset[..., 0].swapaxes(0, 1))

    def distances_m(self, model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
        """For the geometry `model` holds now, at each pose:
        - (n, sites) each site's distance outside its object's surface (a cylinder's
          without its ends, as MuJoCo wraps it) [m] (negative inside);
        - (n, sided wraps) for each wrap with a side site, its radius times how deep in the
          band of `CROSSING_BAND_DEG` about a crossing it is (1 at the crossing, 0 outside
          the band) [m]."""
        local = self._local_m(model)
        radial = local.copy()
        radial[..., 2] *= ~self.cylinder[:, None]
        clearance = np.linalg.norm(radial, axis=2) - model.geom_size[self.objects, 0][:, None]
        return clearance.T, self._crossing_m(model, local)

    def _local_m(self, model: mujoco.MjModel) -> np.ndarray:
        """(sites, n, 3) each site in its object's own frame, centred on it [m]."""
        shift = model.body_pos[self.site_body] - self.origin_m
        centre = np.einsum("kji,kj->ki", self.frame, model.geom_pos[self.objects])
        local = self.translation - centre[:, None, :]
        for k, (site, moved) in enumerate(zip(model.site_pos[self.sites], shift, strict=True)):
            local[k] += (self.rotation[k] @ site).reshape(-1, 3)
            if moved.any():
                local[k] += (self.parent_rotation[k] @ moved).reshape(-1, 3)
        return local

    def _crossing_m(self, model: mujoco.MjModel, local: np.ndarray) -> np.ndarray:
        """(n, sided wraps): see `distances_m`. MuJoCo wraps a cylinder in its
        cross-section, a sphere in the plane through its centre and both sites; the side
        site's direction is its projection on that plane."""
        k = len(self.geoms)
        sided = np.flatnonzero(self.sided)
        rows = (sided, k + sided, 2 * k + np.arange(sided.size))
        before, after, side = (local[r].copy() for r in rows)
        across = ~self.cylinder[sided, None]
        for v in (before, after, side):
            v[..., 2] *= across  # a cylinder's sites on its cross-section
        normal = np.cross(before, after)
        normal_sq = np.maximum(_dot(normal, normal), 1e-30)
        side_sq = np.maximum(_dot(side, side), 1e-30)
        in_plane_sq = np.maximum(side_sq - _dot(side, normal) ** 2 / normal_sq, 1e-30)
        band = 1.0 - np.cos(np.deg2rad(CROSSING_BAND_DEG))
        depth = [
            np.maximum(1.0 - (1.0 + _dot(v, side) / np.sqrt(_dot(v, v) * in_plane_sq)) / band, 0.0)
            for v in (before, after)
        ]
        sine = np.sin(np.deg2rad(CROSSING_BAND_DEG))
        normal_depth = np.maximum(1.0 - np.sqrt(in_plane_sq / side_sq) / sine, 0.0)
        radius = model.geom_size[self.geoms[sided], 0][:, None]
        return (radius * np.maximum(np.maximum(*depth), normal_depth)).T


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _geom_frame(quat: np.ndarray) -> np.ndarray:
    """(3, 3) the geom's axes in its body frame, as columns."""
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)
