"""MoBL-ARMS's own path jumps, and the reference grid's poses next to them.

OpenSim's paths jump where a wrap switches or fails between grid poses; the reference's
discontinuity list (a 15 mm test against grid neighbours) misses most of them.
``validation/opensim/path_jumps.csv`` lists every jump of MoBL-ARMS's paths over 1°
sweeps of the grid's box (`make_path_jumps.py`, run with OpenSim). A continuous path
cannot follow a jump: its length and moment arms on the grid poses either side of it
cannot all match. `away_from_jumps` leaves those poses out, so that the comparison
there tells the fit's errors from the reference's jumps.
"""

import csv
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from exosim.errors import ModelError
from exosim.model.reference import COORDINATES, CROSSED, VALIDATION_DIR, ReferencePaths

PATH_JUMPS_PATH = VALIDATION_DIR / "path_jumps.csv"


@dataclass(frozen=True)
class PathJump:
    """One jump of a MoBL-ARMS path: between `pose_deg` (`COORDINATES`, deg) and 1° further
    along `swept`, the length changes by `length_m` more than its neighbouring steps."""

    muscle: str
    swept: str
    pose_deg: tuple[float, ...]
    length_m: float


def load_path_jumps(path: Path = PATH_JUMPS_PATH) -> list[PathJump]:
    """The jumps listed in `path` (``validation/opensim/path_jumps.csv``'s columns)."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as exc:
        raise ModelError(f"Cannot read MoBL-ARMS's path jumps {path}: {exc.strerror}.") from exc
    return [
        PathJump(
            r["muscle"],
            r["swept"],
            tuple(float(r[f"{c}_deg"]) for c in COORDINATES),
            float(r["length_jump_m"]),
        )
        for r in rows
    ]


def next_to_jumps(reference: ReferencePaths, jumps: list[PathJump]) -> np.ndarray:
    """(n_poses, n_muscles) whether a grid pose is next to one of the muscle's jumps: the
    grid values of the swept coordinate just below and just above the jump's 1° step, the
    other coordinates the jump's (for a muscle not crossing the elbow, at every elbow
    angle of the grid)."""
    poses = reference.poses_deg
    near = np.zeros((len(poses), len(reference.muscles)), dtype=bool)
    for jump in jumps:
        if jump.muscle not in reference.muscles:
            continue
        k = COORDINATES.index(jump.swept)
        values = np.unique(poses[:, k])
        start = jump.pose_deg[k]
        below, above = values[values <= start], values[values >= start + 1.0]
        bracket = [v[i] for v, i in ((below, -1), (above, 0)) if v.size]
        compared = [c for c in range(len(COORDINATES)) if c != k]
        if "elbow_flexion" not in CROSSED[jump.muscle]:
            compared.remove(COORDINATES.index("elbow_flexion"))
        same = np.all(poses[:, compared] == np.array(jump.pose_deg)[compared], axis=1)
        near[:, reference.muscle(jump.muscle)] |= same & np.isin(poses[:, k], bracket)
    return near


def away_from_jumps(reference: ReferencePaths, jumps: list[PathJump]) -> ReferencePaths:
    """`reference` with the values next to its muscles' jumps (`next_to_jumps`) left out."""
    near = next_to_jumps(reference, jumps)
    return replace(
        reference,
        valid=reference.valid & ~near[..., None],
        length_valid=reference.length_valid & ~near,
    )
