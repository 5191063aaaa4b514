"""How far a muscle's moment arm about axial rotation could come to MoBL-ARMS's if the path
gained a term that depends on the rotation alone.

Run: .venv/bin/python validation/opensim/rotation_only_bound.py [MUSCLE]   (default DELT1)

Any path element driven by shoulder_rot alone (a moving site whose polynomial is in the
rotation, say) adds to the length a function f(rotation), and to the moment arm about
rotation −f′(rotation), the same at every plane of elevation and elevation. The most such
a term can do on the reference grid, away from MoBL-ARMS's own path jumps (as
`exosim model report` judges), is to remove the mean error at each of the grid's
rotations; this prints the fitted path's error about rotation (RMS and largest, mm) before
and after that per-rotation offset, and the error's mean per rotation and plane. The offset
is a bound: a real element also moves the moment arms about the other coordinates. The
last line frees a term for every pair of rotation and plane of elevation (an element driven
by both), leaving only what varies with the elevation.
"""

from __future__ import annotations

import sys

import numpy as np

from exosim.model.muscle_paths import load_muscle_paths
from exosim.model.path_fit import fitting_model
from exosim.model.reference import COORDINATES, GridEvaluator, load_reference_paths
from exosim.model.reference_jumps import away_from_jumps, load_path_jumps


def main(muscle: str) -> None:
    reference = away_from_jumps(load_reference_paths(), load_path_jumps())
    model = fitting_model([load_muscle_paths()[muscle]])
    paths = GridEvaluator(model, reference.poses_deg, (muscle,)).evaluate()
    j, k = reference.muscle(muscle), COORDINATES.index("shoulder_rot")
    poses = reference.poses_deg
    ok = reference.valid[:, j, k]
    error_mm = (paths.moment_arm_m[ok, 0, k] - reference.moment_arm_m[ok, j, k]) * 1e3
    plane, rotation = poses[ok, 0], poses[ok, 2]
    print(f"{muscle} about shoulder_rot, {ok.sum()} grid rows away from the jumps")
    print("rotation  plane  rows  mean error [mm]")
    for r in np.unique(rotation):
        for p in np.unique(plane):
            here = (rotation == r) & (plane == p)
            if here.any():
                print(f"{r:8.0f} {p:6.0f} {here.sum():5d} {error_mm[here].mean():8.1f}")
    rows = (
        ("the fitted path", error_mm),
        ("with the best rotation-only term", _less_means(error_mm, [rotation])),
        ("with a term per rotation and plane", _less_means(error_mm, [rotation, plane])),
    )
    for label, e in rows:
        rms, largest = np.sqrt(np.mean(e**2)), np.abs(e).max()
        print(f"{label:36s} RMS {rms:5.1f} mm, largest {largest:5.1f} mm")


def _less_means(error: np.ndarray, keys: list[np.ndarray]) -> np.ndarray:
    """`error` less its mean over each group of rows that share the values of `keys`."""
    groups = np.unique(np.stack(keys, axis=1), axis=0, return_inverse=True)[1].reshape(-1)
    means = np.bincount(groups, error) / np.bincount(groups)
    return error - means[groups]


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "DELT1")
