"""MoBL-ARMS as OpenSim computes it, and a MuJoCo model's muscle paths measured against it.

The reference folder (``shared/reference/mobl-arms`` beside the checkout, or any folder
with the same files) holds musculotendon lengths and moment arms that OpenSim 4.6
computed on MoBL-ARMS (Saul et al. 2015; Holzbaur et al. 2005) on a grid of 330 arm
poses. A MuJoCo tendon's moment arm is −dL/dq, so the comparison uses the reference's
−dL/dq (``fd_coupled_*``), with the shoulder-girdle coordinates following; grid rows
that the reference marks as path discontinuities, derivatives it marks as not smooth,
derivatives beyond its own bound for a discontinuity (|moment arm| > 100 mm,
applied to −dL/dq as to OpenSim's moment arm), and poses where OpenSim's path is not a
shortest path are left out.

The last test is the envelope theorem: along a path whose wrap contact points make its
length stationary (a shortest path, as a MuJoCo tendon always is), −dL/dq equals the
moment arm of the path's tension, which the reference also holds (``ma_*``, OpenSim's
moment-arm solver). The reference README finds the two equal (median 0.000 mm) except
where OpenSim's wrap solution is not stationary. Where they differ by more than
`SHORTEST_PATH_TOLERANCE_M` about any coordinate at a pose, the muscle's whole row at
that pose (length included) is left out: the reference is ambiguous there by more than
the fit's RMS target, so no path can meet both values. PECM1–3 and LAT1–3 about
shoulder_elv are not tested: there OpenSim's moment-arm solver leaves out its moving
points' motion, and the two differ everywhere (the README shows how).
"""

import csv
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from exosim.errors import ModelError
from exosim.model.coupling import CoupledCoordinates
from exosim.model.myoarm import side_name

DEFAULT_REFERENCE_DIR = Path(__file__).resolve().parents[3] / "shared" / "reference" / "mobl-arms"
VALIDATION_DIR = Path(__file__).resolve().parents[2] / "validation" / "opensim"
ELBOW_REFERENCE_PATH = VALIDATION_DIR / "elbow_moment_arms.csv"
HELD_OUT_REFERENCE_PATH = VALIDATION_DIR / "held_out_moment_arms.csv"
ROTATION_REFERENCE_PATH = VALIDATION_DIR / "rotation_moment_arms.csv"
COORDINATES = ("elv_angle", "shoulder_elv", "shoulder_rot", "elbow_flexion")
REFERENCE_MUSCLES = (
    "DELT1 DELT2 DELT3 SUPSP INFSP SUBSC TMIN TMAJ PECM1 PECM2 PECM3 LAT1 LAT2 LAT3 CORB "
    "TRIlong TRIlat TRImed BIClong BICshort BRA BRD"
).split()
DISCONTINUITY_MOMENT_ARM_M = 0.1  # the reference README's bound for a path discontinuity
# The reference README's other test: a length this far from the mean of its two
# shoulder_elv neighbours (a wrapping failure or switch).
DISCONTINUITY_LENGTH_M = 0.015
SHORTEST_PATH_TOLERANCE_M = 5e-3  # the moment-arm RMS target of the path fit
# (muscle, coordinate) whose reference moment arm is not −dL/dq anywhere (moving points)
NOT_ENVELOPE = {(m, "shoulder_elv") for m in ("PECM1", "PECM2", "PECM3", "LAT1", "LAT2", "LAT3")}
SHOULDER = COORDINATES[:3]
ELBOW = COORDINATES[3:]
# Which coordinates each muscle crosses (MoBL-ARMS's paths: shoulder muscles run from the
# trunk or girdle to the humerus, the long heads of biceps and triceps on to the forearm).
CROSSED = {
    **{m: SHOULDER for m in REFERENCE_MUSCLES[:15]},
    "TRIlong": COORDINATES,
    "BIClong": COORDINATES,
    "BICshort": COORDINATES,
    **{m: ELBOW for m in ("TRIlat", "TRImed", "BRA", "BRD")},
}


@dataclass(frozen=True)
class ReferencePaths:
    """The reference's lengths and moment arms on its pose grid.

    Attributes:
        muscles: muscle names (MoBL-ARMS's, right arm).
        poses_deg: (n_poses, 4) elv_angle, shoulder_elv, shoulder_rot, elbow_flexion [deg].
        length_m: (n_poses, n_muscles) musculotendon length [m].
        moment_arm_m: (n_poses, n_muscles, 4) −dL/dq about each coordinate [m].
        valid: (n_poses, n_muscles, 4) the moment arm is smooth and the row is no
            discontinuity.
        length_valid: (n_poses, n_muscles) the row is no discontinuity, and OpenSim's
            path there is a shortest path.
    """

    muscles: tuple[str, ...]
    poses_deg: np.ndarray
    length_m: np.ndarray
    moment_arm_m: np.ndarray
    valid: np.ndarray
    length_valid: np.ndarray

    def muscle(self, name: str) -> int:
        return self.muscles.index(name)

    def joined(self, other: "ReferencePaths") -> "ReferencePaths":
        """This reference and `other`'s poses after it (muscles `other` lacks invalid there)."""
        index = [other.muscles.index(m) if m in other.muscles else -1 for m in self.muscles]
        have = np.array([k >= 0 for k in index])
        take = np.array([max(k, 0) for k in index])

        def extend(mine: np.ndarray, theirs: np.ndarray, fill: object) -> np.ndarray:
            mask = have.reshape(1, -1, *([1] * (theirs.ndim - 2)))
            return np.concatenate([mine, np.where(mask, theirs[:, take], fill)])

        return ReferencePaths(
            self.muscles,
            np.concatenate([self.poses_deg, other.poses_deg]),
            extend(self.length_m, other.length_m, np.nan),
            extend(self.moment_arm_m, other.moment_arm_m, np.nan),
            extend(self.valid, other.valid, False),
            extend(self.length_valid, other.length_valid, False),
        )

    def subset(self, poses: np.ndarray) -> "ReferencePaths":
        """The reference on the poses selected by the boolean mask `poses` (n_poses,)."""
        return ReferencePaths(
            self.muscles,
            self.poses_deg[poses],
            self.length_m[poses],
            self.moment_arm_m[poses],
            self.valid[poses],
            self.length_valid[poses],
        )


def _pose_key(row: dict) -> tuple[float, ...]:
    return tuple(float(row[f"{c}_deg"]) for c in COORDINATES)


def _read_rows(path: Path) -> list[dict]:
    try:
        with open(path, newline="") as f:
            return list(csv.DictReader(f))
    except OSError as exc:
        raise ModelError(
            f"Cannot read the MoBL-ARMS reference file {path}: {exc.strerror}; give the folder "
            "with --reference."
        ) from exc


def load_reference_paths(folder: Path = DEFAULT_REFERENCE_DIR) -> ReferencePaths:
    """Read ``moment_arms.csv``, ``moment_arms_fd_check.csv`` and ``path_discontinuities.csv``."""
    folder = Path(folder)
    broken = {(_pose_key(r), r["muscle"]) for r in _read_rows(folder / "path_discontinuities.csv")}
    return _reference_from_rows(
        _read_rows(folder / "moment_arms.csv"),
        _read_rows(folder / "moment_arms_fd_check.csv"),
        broken,
    )


def load_elbow_reference(path: Path = ELBOW_REFERENCE_PATH) -> ReferencePaths:
    """The denser elbow grid (``validation/opensim/elbow_moment_arms.csv``): the muscles
    crossing the elbow at elbow flexion 0–130° in 10° steps, at three shoulder poses,
    computed by OpenSim as the main reference is (its README says how)."""
    return _validation_table(Path(path))


def load_held_out_reference(path: Path = HELD_OUT_REFERENCE_PATH) -> ReferencePaths:
    """Poses between the grid's (``validation/opensim/held_out_moment_arms.csv``): the
    muscles crossing the shoulder at planes of elevation 15–105°, elevations 22.5–142.5°,
    axial rotations −45 and −15°, elbow 0 and 45°, computed by OpenSim as the main
    reference is (its README says how). The path fit never sees them."""
    return _validation_table(Path(path))


def load_rotation_reference(path: Path = ROTATION_REFERENCE_PATH) -> ReferencePaths:
    """The rest of MoBL-ARMS's axial rotation range (``validation/opensim/
    rotation_moment_arms.csv``): the muscles crossing the shoulder at rotations −90, −75,
    +10 and +20° on the grid's planes of elevation and elevations, elbow 0 and 90°,
    computed by OpenSim as the main reference is (its README says how). The path fit never
    sees them. Its elevations are the grid's, so the reference's own discontinuity test
    applies: a length more than `DISCONTINUITY_LENGTH_M` from the mean of its two
    shoulder_elv neighbours is left out."""
    rows = _read_rows(Path(path))
    return _reference_from_rows(rows, rows, _elevation_outliers(rows))


def _elevation_outliers(rows: list[dict]) -> set[tuple[tuple[float, ...], str]]:
    """(pose, muscle) whose length is more than `DISCONTINUITY_LENGTH_M` from the mean of
    the lengths one step below and above in shoulder_elv, where the table has both."""
    k = COORDINATES.index("shoulder_elv")
    length = {(_pose_key(r), r["muscle"]): float(r["mtu_length_m"]) for r in rows}
    steps = sorted({p[k] for p, _ in length})
    outliers = set()
    for (pose, muscle), value in length.items():
        i = steps.index(pose[k])
        if 0 < i < len(steps) - 1:
            below, above = (
                length.get(((*pose[:k], steps[i + d], *pose[k + 1 :]), muscle)) for d in (-1, 1)
            )
            if below is not None and above is not None:
                if abs(value - (below + above) / 2) > DISCONTINUITY_LENGTH_M:
                    outliers.add((pose, muscle))
    return outliers


def _validation_table(path: Path) -> ReferencePaths:
    """A table of ``validation/opensim`` (lengths, moment arms and their flags in one
    file, no discontinuity list)."""
    rows = _read_rows(path)
    return _reference_from_rows(rows, rows, set())


def _reference_from_rows(
    lengths: list[dict], derivatives: list[dict], broken: set[tuple[tuple[float, ...], str]]
) -> ReferencePaths:
    poses = sorted({_pose_key(r) for r in lengths})
    index = {p: i for i, p in enumerate(poses)}
    muscles = tuple(m for m in REFERENCE_MUSCLES if any(r["muscle"] == m for r in lengths))
    column = {m: j for j, m in enumerate(muscles)}
    shape = (len(poses), len(muscles))
    length = np.full(shape, np.nan)
    moment = np.full((*shape, len(COORDINATES)), np.nan)
    solver = np.full((*shape, len(COORDINATES)), np.nan)
    smooth = np.zeros((*shape, len(COORDINATES)), dtype=bool)
    for r in lengths:
        if r["muscle"] in column:
            length[index[_pose_key(r)], column[r["muscle"]]] = float(r["mtu_length_m"])
    for r in derivatives:
        if r["muscle"] not in column:
            continue
        i, j = index[_pose_key(r)], column[r["muscle"]]
        moment[i, j] = [float(r[f"fd_coupled_{c}_m"]) for c in COORDINATES]
        solver[i, j] = [float(r[f"ma_{c}_m"]) for c in COORDINATES]
        smooth[i, j] = [r[f"fd_smooth_{c}"] == "1" for c in COORDINATES]
    length_valid = np.array(
        [
            [(p, m) not in broken and np.isfinite(length[i, j]) for j, m in enumerate(muscles)]
            for i, p in enumerate(poses)
        ]
    )
    # The reference's own criterion for a discontinuity, |moment arm| > 100 mm, applied
    # to −dL/dq too: a wrap switch between the difference's two points shows as a spike.
    plausible = np.abs(np.nan_to_num(moment, nan=np.inf)) <= DISCONTINUITY_MOMENT_ARM_M
    valid = smooth & length_valid[..., None] & plausible
    length_valid &= _shortest_path(muscles, moment, solver, valid)
    valid &= length_valid[..., None]
    return ReferencePaths(muscles, np.array(poses), length, moment, valid, length_valid)


def _shortest_path(
    muscles: tuple[str, ...], moment: np.ndarray, solver: np.ndarray, valid: np.ndarray
) -> np.ndarray:
    """(n_poses, n_muscles): −dL/dq and the moment-arm solver's value agree within
    `SHORTEST_PATH_TOLERANCE_M` about every tested coordinate (see the module docstring)."""
    tested = np.array([[(m, c) not in NOT_ENVELOPE for c in COORDINATES] for m in muscles])
    apart = np.abs(np.nan_to_num(moment - solver, nan=0.0)) > SHORTEST_PATH_TOLERANCE_M
    return ~np.any(apart & valid & tested[None], axis=2)


@dataclass(frozen=True)
class ModelPaths:
    """A MuJoCo model's lengths and moment arms on the reference grid (same layout)."""

    length_m: np.ndarray
    moment_arm_m: np.ndarray


def _coordinate_joints(model: mujoco.MjModel, side: str) -> list[int]:
    return [model.joint(side_name(f"{c}_r", side)).id for c in COORDINATES]


def coupled_qpos(
    model: mujoco.MjModel,
    poses_deg: np.ndarray,
    side: str = "r",
    coupling: CoupledCoordinates | None = None,
) -> np.ndarray:
    """(n_poses, nq) the positions of `poses_deg` ((n_poses, 4) values of `COORDINATES`
    [deg] of one arm; other joints at qpos0), the shoulder girdle following."""
    coupling = coupling or CoupledCoordinates.from_model(model)
    qpos = np.tile(model.qpos0, (len(poses_deg), 1))
    qpos[:, model.jnt_qposadr[_coordinate_joints(model, side)]] = np.deg2rad(poses_deg)
    return coupling.apply(qpos)


class GridEvaluator:
    """Lengths and moment arms (−dL/dq, couplings followed) of one arm's tendons on a pose grid.

    Args:
        model: a compiled model with MyoArm's joints and the tendons ``<muscle>_tendon``.
        poses_deg: (n_poses, 4) values of `COORDINATES` [deg]; other joints at qpos0.
        muscles: the muscles (right-arm names).
        side: "r" or "l".
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        poses_deg: np.ndarray,
        muscles: tuple[str, ...],
        side: str = "r",
    ) -> None:
        self.model = model
        self.poses_deg = np.asarray(poses_deg, dtype=float)
        self.data = mujoco.MjData(model)
        coupling = CoupledCoordinates.from_model(model)
        joints = _coordinate_joints(model, side)
        self.qpos = coupled_qpos(model, poses_deg, side, coupling)
        columns = [
            int(np.flatnonzero(coupling.independent_dofs == model.jnt_dofadr[j])[0]) for j in joints
        ]
        # (n_poses, nv, 4): joint velocities per unit velocity of each coordinate.
        self.slopes = np.stack([coupling.jacobian(q)[:, columns] for q in self.qpos])
        self.tendons = np.array([model.tendon(side_name(f"{m}_tendon", side)).id for m in muscles])

    def evaluate(self, tendons: np.ndarray | None = None) -> ModelPaths:
        """Lengths (n_poses, k) [m] and moment arms (n_poses, k, 4) [m] of `tendons` (ids)."""
        model, data = self.model, self.data
        tendons = self.tendons if tendons is None else tendons
        n = len(self.qpos)
        length = np.empty((n, len(tendons)))
        moment = np.empty((n, len(tendons), len(COORDINATES)))
        rowadr, rownnz = model.ten_J_rowadr[tendons], model.ten_J_rownnz[tendons]
        for i, q in enumerate(self.qpos):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            mujoco.mj_tendon(model, data)
            length[i] = data.ten_length[tendons]
            for k, (adr, nnz) in enumerate(zip(rowadr, rownnz, strict=True)):
                cols = model.ten_J_colind[adr : adr + nnz]
                moment[i, k] = -data.ten_J[adr : adr + nnz] @ self.slopes[i, cols]
        return ModelPaths(length, moment)


@dataclass(frozen=True)
class PathErrors:
    """One muscle's path against the reference.

    Attributes:
        muscle: the name.
        moment_arm_rms_mm, moment_arm_max_mm: coordinate -> RMS and largest error [mm],
            for the coordinates the muscle crosses.
        length_rms_pct, length_max_pct: musculotendon length error [% of the reference].
        length_bias_mm: mean length error [mm].
        poses_left_out: grid poses not compared (discontinuities, not a shortest path).
    """

    muscle: str
    moment_arm_rms_mm: dict[str, float]
    moment_arm_max_mm: dict[str, float]
    length_rms_pct: float
    length_max_pct: float
    length_bias_mm: float
    poses_left_out: int


def path_errors(
    reference: ReferencePaths, paths: ModelPaths, muscle: str, *, column: int | None = None
) -> PathErrors:
    """The errors of `muscle`'s path in `paths` (evaluated on the reference's poses), whose
    column it is (default: its column in the reference)."""
    j = reference.muscle(muscle)
    mine = j if column is None else column
    rms, worst = {}, {}
    for c in CROSSED[muscle]:
        k = COORDINATES.index(c)
        ok = reference.valid[:, j, k]
        err = (paths.moment_arm_m[ok, mine, k] - reference.moment_arm_m[ok, j, k]) * 1e3
        rms[c] = float(np.sqrt(np.mean(err**2)))
        worst[c] = float(np.abs(err).max())
    ok = reference.length_valid[:, j]
    ref = reference.length_m[ok, j]
    err = paths.length_m[ok, mine] - ref
    return PathErrors(
        muscle,
        rms,
        worst,
        float(np.sqrt(np.mean((err / ref) ** 2)) * 100),
        float(np.abs(err / ref).max() * 100),
        float(err.mean() * 1e3),
        int((~ok).sum()),
    )
