"""The human model's muscle paths beside MoBL-ARMS's, as `exosim model report` prints them.

The model is built at MoBL-ARMS's size (`mobl_size_options`: every segment factor 1,
MyoArm's geometry being MoBL-ARMS's; upper arm 0.2907 m), both arms are evaluated on
the reference's pose grid (`GridEvaluator`), and each muscle's right-arm errors are
taken about the coordinates it crosses (`path_errors`). The left arm mirrors the
right, so its largest difference from the right should be about zero.
`elevation_curves` gives the moment arms against shoulder elevation that the figures
draw (`exosim.review.path_figures`).
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exosim.errors import ModelError, SettingError
from exosim.model.human import HumanModel
from exosim.model.reference import (
    COORDINATES,
    CROSSED,
    DEFAULT_REFERENCE_DIR,
    SHORTEST_PATH_TOLERANCE_M,
    GridEvaluator,
    PathErrors,
    ReferencePaths,
    path_errors,
)

__all__ = [
    "FURTHER_TABLES",
    "ElevationCurves",
    "ReferenceComparison",
    "compare_with_reference",
    "comparison_dict",
    "comparison_lines",
    "elevation_curves",
    "reference_folder",
    "skipped_line",
]

FIGURE_MUSCLES = ("DELT1", "DELT2", "DELT3")
FIGURE_ELEVATION_DEG = (0.0, 150.0)
MODEL_CURVE_STEP_DEG = 5.0
# The tables after the grid's: JSON key -> (which poses, the file they come from). The
# first is the grid less the poses next to MoBL-ARMS's own jumps
# (`exosim.model.reference_jumps`), the others `exosim.model.reference`'s validation
# tables, none of them fitted.
FURTHER_TABLES = {
    "mobl_arms_paths_away_from_jumps": (
        "poses less, per muscle, those next to a jump of MoBL-ARMS's own path (counted as "
        "left out)",
        "validation/opensim/path_jumps.csv",
    ),
    "mobl_arms_paths_held_out": (
        "poses between the grid's, held out of the fit",
        "validation/opensim/held_out_moment_arms.csv",
    ),
    "mobl_arms_paths_external_rotation": (
        "poses at axial rotations −90 and −75°, MoBL-ARMS's range beyond the grid's, not fitted",
        "validation/opensim/rotation_moment_arms.csv",
    ),
    "mobl_arms_paths_internal_rotation": (
        "poses at axial rotations +10 and +20°, MoBL-ARMS's range beyond the grid's, not fitted",
        "validation/opensim/rotation_moment_arms.csv",
    ),
}


def reference_folder(given: Path | None) -> Path | None:
    """The reference folder to compare with, or None when the default one is absent.

    Raises:
        ModelError: `given` (a folder named on the command line) does not exist.
    """
    if given is None:
        return DEFAULT_REFERENCE_DIR if DEFAULT_REFERENCE_DIR.is_dir() else None
    if not Path(given).is_dir():
        raise ModelError(
            f"The MoBL-ARMS reference folder {given} does not exist; give the folder that "
            "holds moment_arms.csv with --reference."
        )
    return Path(given)


def skipped_line() -> str:
    """The report's one line when the default reference folder is absent."""
    return (
        f"Muscle paths against MoBL-ARMS: skipped, no reference folder at "
        f"{DEFAULT_REFERENCE_DIR} (give one with --reference)."
    )


@dataclass(frozen=True)
class ReferenceComparison:
    """The model's muscle paths against the reference's, on its whole grid.

    Attributes:
        n_poses: poses of the grid.
        planes_deg: (lowest, highest) plane of elevation of its poses [deg].
        errors: the right arm's errors, one per reference muscle, in its order.
        left_right_moment_arm_mm: largest |right − left| moment arm over muscles,
            poses and the four coordinates [mm].
        left_right_length_mm: largest |right − left| musculotendon length [mm].
    """

    n_poses: int
    planes_deg: tuple[float, float]
    errors: tuple[PathErrors, ...]
    left_right_moment_arm_mm: float
    left_right_length_mm: float

    def muscle(self, name: str) -> PathErrors:
        """The errors of muscle `name` (MoBL-ARMS's name)."""
        return next(e for e in self.errors if e.muscle == name)


def up_to_plane(reference: ReferencePaths, max_plane_deg: float) -> ReferencePaths:
    """`reference`'s poses whose plane of elevation is at most `max_plane_deg` [deg].

    Raises:
        SettingError: no pose of the grid is left.
    """
    keep = reference.poses_deg[:, COORDINATES.index("elv_angle")] <= max_plane_deg
    if not keep.any():
        low = reference.poses_deg[:, COORDINATES.index("elv_angle")].min()
        raise SettingError(
            f"--max-plane-deg {max_plane_deg:g} leaves no pose of the reference grid, whose "
            f"planes of elevation start at {low:g} deg; give a larger value."
        )
    return reference.subset(keep)


def compare_with_reference(human: HumanModel, reference: ReferencePaths) -> ReferenceComparison:
    """Evaluate both arms of `human` (built at MoBL-ARMS's size) on `reference`'s grid."""
    right, left = (
        GridEvaluator(human.model, reference.poses_deg, reference.muscles, side).evaluate()
        for side in ("r", "l")
    )
    planes = reference.poses_deg[:, COORDINATES.index("elv_angle")]
    return ReferenceComparison(
        n_poses=len(reference.poses_deg),
        planes_deg=(float(planes.min()), float(planes.max())),
        errors=tuple(path_errors(reference, right, m) for m in reference.muscles),
        left_right_moment_arm_mm=float(np.abs(right.moment_arm_m - left.moment_arm_m).max() * 1e3),
        left_right_length_mm=float(np.abs(right.length_m - left.length_m).max() * 1e3),
    )


def comparison_dict(comparison: ReferenceComparison) -> dict:
    """The comparison as plain data (moment arms in mm, lengths in %, 3 decimals)."""

    def rounded(values: dict[str, float]) -> dict[str, float]:
        return {c: round(v, 3) for c, v in values.items()}

    return {
        "poses": comparison.n_poses,
        "planes_deg": list(comparison.planes_deg),
        "side": "right",
        "muscles": {
            e.muscle: {
                "moment_arm_rms_mm": rounded(e.moment_arm_rms_mm),
                "moment_arm_max_mm": rounded(e.moment_arm_max_mm),
                "length_rms_pct": round(e.length_rms_pct, 3),
                "length_max_pct": round(e.length_max_pct, 3),
                "poses_left_out": e.poses_left_out,
            }
            for e in comparison.errors
        },
        "left_right_max_difference": {
            "moment_arm_mm": round(comparison.left_right_moment_arm_mm, 4),
            "length_mm": round(comparison.left_right_length_mm, 4),
        },
    }


def comparison_lines(data: dict, *, where: str = "poses", source: str = "") -> list[str]:
    """`comparison_dict`'s table as text lines: per muscle and coordinate RMS / max;
    `where` says which poses they are (after their count), `source` the file holding them."""
    width = 15
    source = f"{source}; " if source else ""
    lines = [
        f"Muscle paths against MoBL-ARMS (OpenSim 4.6, −dL/dq with the girdle following), "
        f"right arm at MoBL-ARMS's size, {data['poses']} {where} ({source}planes of "
        f"elevation {data['planes_deg'][0]:g}–{data['planes_deg'][1]:g}°)",
        "  moment-arm error RMS / max [mm] about each crossed coordinate; length error "
        "RMS / max [%]; poses left out: those the reference marks as discontinuities or",
        "  not smooth, and those where its moment-arm solver and its −dL/dq differ by more "
        f"than {SHORTEST_PATH_TOLERANCE_M * 1e3:g} mm (not a shortest path)",
        "  muscle   " + "".join(f"{c:>{width}}" for c in (*COORDINATES, "length")) + "  left out",
    ]
    for muscle, row in data["muscles"].items():
        cells = []
        for c in COORDINATES:
            if c in CROSSED[muscle]:
                rms, worst = row["moment_arm_rms_mm"][c], row["moment_arm_max_mm"][c]
                cells.append(f"{rms:6.1f} / {worst:5.1f}")
            else:
                cells.append("–")
        cells.append(f"{row['length_rms_pct']:6.1f} / {row['length_max_pct']:5.1f}")
        lines.append(
            f"  {muscle:<9}"
            + "".join(f"{cell:>{width}}" for cell in cells)
            + f"{row['poses_left_out']:>10}"
        )
    mirror = data["left_right_max_difference"]
    lines.append(
        f"  left arm against the right: largest difference {mirror['moment_arm_mm']:.4f} mm "
        f"in moment arm, {mirror['length_mm']:.4f} mm in length"
    )
    return lines


@dataclass(frozen=True)
class ElevationCurves:
    """Moment arms about one coordinate against shoulder elevation, per plane of elevation.

    Shoulder rotation and elbow flexion are 0; the right arm.

    Attributes:
        coordinate: the coordinate the moment arms are about (``shoulder_elv``).
        muscles: the muscles, (n_muscles,).
        planes_deg: (n_planes,) planes of elevation of the reference grid [deg].
        reference_elevation_deg: (n_reference,) the grid's elevations [deg].
        reference_mm: (n_planes, n_reference, n_muscles) the reference's −dL/dq [mm],
            NaN where it marks the value as not smooth or the path as discontinuous.
        model_elevation_deg: (n_model,) elevations the model is evaluated at [deg].
        model_mm: (n_planes, n_model, n_muscles) the model's moment arms [mm].
    """

    coordinate: str
    muscles: tuple[str, ...]
    planes_deg: np.ndarray
    reference_elevation_deg: np.ndarray
    reference_mm: np.ndarray
    model_elevation_deg: np.ndarray
    model_mm: np.ndarray


def elevation_curves(
    human: HumanModel,
    reference: ReferencePaths,
    coordinate: str,
    *,
    muscles: tuple[str, ...] = FIGURE_MUSCLES,
) -> ElevationCurves:
    """The reference's and the model's moment arms about `coordinate` over elevation 0–150°.

    The model is evaluated every `MODEL_CURVE_STEP_DEG` degrees, the reference on its grid.
    """
    lo, hi = FIGURE_ELEVATION_DEG
    poses = reference.poses_deg
    k = COORDINATES.index(coordinate)
    columns = [reference.muscle(m) for m in muscles]
    on_figure = (poses[:, 2] == 0) & (poses[:, 3] == 0) & (poses[:, 1] >= lo) & (poses[:, 1] <= hi)
    planes = np.unique(poses[on_figure, 0])
    elevations = np.unique(poses[on_figure, 1])
    reference_mm = np.full((len(planes), len(elevations), len(muscles)), np.nan)
    for i in np.flatnonzero(on_figure):
        row = np.searchsorted(planes, poses[i, 0]), np.searchsorted(elevations, poses[i, 1])
        values = reference.moment_arm_m[i, columns, k] * 1e3
        reference_mm[row] = np.where(reference.valid[i, columns, k], values, np.nan)
    model_elevation = np.arange(lo, hi + MODEL_CURVE_STEP_DEG / 2, MODEL_CURVE_STEP_DEG)
    grid = np.array([(p, e, 0.0, 0.0) for p in planes for e in model_elevation])
    paths = GridEvaluator(human.model, grid, muscles, "r").evaluate()
    model_mm = paths.moment_arm_m[:, :, k].reshape(len(planes), len(model_elevation), -1) * 1e3
    return ElevationCurves(
        coordinate, muscles, planes, elevations, reference_mm, model_elevation, model_mm
    )
