"""The pelvis angles against SciPy's rotations, a second implementation."""

import numpy as np
from scipy.spatial.transform import Rotation

from exosim.model import coordinates
from exosim.model.human import STANDING_QUAT


def _pelvis_quat(angles: np.ndarray) -> np.ndarray:
    """SciPy's R_world_pelvis = Rz(rotation)·Ry(tilt)·Rx(list)·R_standing (module docstring)."""
    standing = Rotation.from_quat(STANDING_QUAT, scalar_first=True)
    return (Rotation.from_euler("ZYX", angles) * standing).as_quat(scalar_first=True)


def test_the_pelvis_angles_make_scipys_rotation_and_come_back():
    rng = np.random.default_rng(0)
    angles = np.column_stack(
        [rng.uniform(-3.1, 3.1, 500), rng.uniform(-1.5, 1.5, 500), rng.uniform(-3.1, 3.1, 500)]
    )
    ours = coordinates._quat_product(coordinates._quat_from_zyx(angles), coordinates._STANDING)
    theirs = _pelvis_quat(angles)
    np.testing.assert_allclose(np.abs(np.sum(ours * theirs, axis=1)), 1.0, atol=1e-14)
    inverse = coordinates._STANDING * np.array([1.0, -1.0, -1.0, -1.0])
    back = coordinates._zyx_from_quat(coordinates._quat_product(theirs, inverse))
    np.testing.assert_allclose(back, angles, atol=1e-12)


def test_at_a_tilt_of_a_right_angle_the_turn_takes_the_whole_rotation():
    angles = np.array([[0.4, np.pi / 2, 0.0], [-0.3, -np.pi / 2, 0.0]])
    quat = Rotation.from_euler("ZYX", angles).as_quat(scalar_first=True)
    back = coordinates._zyx_from_quat(quat)
    np.testing.assert_allclose(back, angles, atol=1e-7)
