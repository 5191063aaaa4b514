"""OpenSim 4.6 elbow moment arms of MoBL-ARMS's elbow-crossing muscles on a fine elbow grid.

Run with a Python that has the `opensim` package (4.6), not exosim's:

    python make_elbow_reference.py [--model MoBL_ARMS_model_for_mujoco.osim]
                                   [--check moment_arms_fd_check.csv] [--lengths moment_arms.csv]
                                   [--out elbow_moment_arms.csv]

The shared reference grid (`moment_arms.csv`, `moment_arms_fd_check.csv`) has only elbow_flexion
0 and 90°. This script computes, with the same methods, the musculotendon lengths and moment arms
of TRIlong TRIlat TRImed BIClong BICshort BRA BRD at elbow_flexion 0, 10, …, 130° and the shoulder
poses (elv_angle, shoulder_elv, shoulder_rot) = (0, 0, 0), (90, 90, 0), (60, 120, −30);
pro_sup = deviation = flexion = 0.

Methods (as for the shared reference):

- Pose: the independent coordinates are set, each dependent coordinate is set from its
  CoordinateCouplerConstraint's function of its independent coordinate, then `Model.assemble`.
- `mtu_length_m`: `Muscle.getLength` (musculotendon path length).
- `ma_<coord>_m`: `Muscle.computeMomentArm(state, coordinate)` (effective moment arm of the
  coupled system).
- `fd_coupled_<coord>_m`: −dL/dq by central differences, h = 1e-3 rad, each evaluation posed as
  above (the dependent coordinates follow); at a range limit (shoulder_elv 0, elbow_flexion 0 and
  130) one-sided second-order differences into the range.
- `fd_smooth_<coord>`: 1 if the differences with h and h/10 agree within 0.2 mm, else 0.

Before the grid it recomputes three rows of `moment_arms_fd_check.csv` (their lengths from
`moment_arms.csv`) and stops if any length, moment arm or difference is off by more than 0.01 mm.

This file imports no exosim code.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from collections.abc import Iterable
from pathlib import Path

import opensim as osim
from make_reference import INDEPENDENT  # this folder's case script: MoBL-ARMS's coordinates

HERE = Path(__file__).resolve().parent
REFERENCE_DIR = HERE.parents[1].parent / "shared" / "reference" / "mobl-arms"
DEFAULT_MODEL = REFERENCE_DIR / "MoBL_ARMS_model_for_mujoco.osim"
DEFAULT_CHECK = REFERENCE_DIR / "moment_arms_fd_check.csv"
DEFAULT_LENGTHS = REFERENCE_DIR / "moment_arms.csv"
DEFAULT_OUT = HERE / "elbow_moment_arms.csv"

MA_COORDS = ("elv_angle", "shoulder_elv", "shoulder_rot", "elbow_flexion")
MUSCLES = ("TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA", "BRD")
SHOULDER_POSES_DEG = ((0.0, 0.0, 0.0), (90.0, 90.0, 0.0), (60.0, 120.0, -30.0))
ELBOW_DEG = tuple(float(v) for v in range(0, 131, 10))
H_RAD = 1e-3
SMOOTH_TOL_M = 2e-4
CHECK_TOL_M = 1e-5
CHECK_ROWS = (
    ((0.0, 0.0, 0.0, 0.0), "BRA"),
    ((0.0, 0.0, 0.0, 90.0), "BRA"),
    ((90.0, 90.0, 0.0, 90.0), "TRIlong"),
)
COLUMNS = (
    "elv_angle_deg",
    "shoulder_elv_deg",
    "shoulder_rot_deg",
    "elbow_flexion_deg",
    "muscle",
    "mtu_length_m",
    *(f"ma_{c}_m" for c in MA_COORDS),
    *(f"fd_coupled_{c}_m" for c in MA_COORDS),
    *(f"fd_smooth_{c}" for c in MA_COORDS),
)


class Geometry:
    """The model, its state, and posing with the couplers satisfied."""

    def __init__(self, model_path: Path, muscle_names: tuple[str, ...] = MUSCLES) -> None:
        self.model = osim.Model(str(model_path))
        # Same patch as the shared reference (0 makes the force-velocity relation singular);
        # it does not enter lengths or moment arms.
        muscles = self.model.updMuscles()
        for i in range(muscles.getSize()):
            if muscles.get(i).getMaxContractionVelocity() == 0.0:
                muscles.get(i).setMaxContractionVelocity(10.0)
        self.state = self.model.initSystem()
        coords = self.model.getCoordinateSet()
        self.coords = {name: coords.get(name) for name in INDEPENDENT}
        self.ranges = {name: (c.getRangeMin(), c.getRangeMax()) for name, c in self.coords.items()}
        self.couplers = []
        constraints = self.model.getConstraintSet()
        for i in range(constraints.getSize()):
            coupler = osim.CoordinateCouplerConstraint.safeDownCast(constraints.get(i))
            if coupler is None:
                continue
            self.couplers.append(
                (
                    coords.get(coupler.getDependentCoordinateName()),
                    coupler.getIndependentCoordinateNames().get(0),
                    coupler.getFunction(),
                )
            )
        self.muscles = {name: self.model.getMuscles().get(name) for name in muscle_names}
        self.max_assemble_shift_rad = 0.0

    def pose(self, q_rad: dict[str, float]) -> None:
        """Set the independent coordinates, the dependent ones from the couplers, and assemble."""
        s = self.state
        for name, coord in self.coords.items():
            coord.setValue(s, q_rad[name], False)
        for dependent, independent, function in self.couplers:
            value = function.calcValue(osim.Vector(1, q_rad[independent]))
            dependent.setValue(s, value, False)
        before = [self.model.getCoordinateSet().get(i).getValue(s) for i in range(self._n())]
        self.model.assemble(s)
        self.model.realizePosition(s)
        after = [self.model.getCoordinateSet().get(i).getValue(s) for i in range(self._n())]
        shift = max(abs(a - b) for a, b in zip(after, before, strict=True))
        self.max_assemble_shift_rad = max(self.max_assemble_shift_rad, shift)

    def _n(self) -> int:
        return self.model.getCoordinateSet().getSize()

    def lengths(self, q_rad: dict[str, float]) -> dict[str, float]:
        self.pose(q_rad)
        return {name: m.getLength(self.state) for name, m in self.muscles.items()}

    def fd_moment_arms(self, q_rad: dict[str, float], coord: str, h: float) -> dict[str, float]:
        """−dL/dq [m] about `coord` with the dependent coordinates following (step h)."""
        lo, hi = self.ranges[coord]
        q0 = q_rad[coord]
        tol = 1e-9

        def at(offset: float) -> dict[str, float]:
            return self.lengths({**q_rad, coord: q0 + offset})

        if q0 - h < lo - tol:  # at the lower limit: forward, second order
            l0, l1, l2 = at(0.0), at(h), at(2 * h)
            return {m: -(-3 * l0[m] + 4 * l1[m] - l2[m]) / (2 * h) for m in self.muscles}
        if q0 + h > hi + tol:  # at the upper limit: backward, second order
            l0, l1, l2 = at(0.0), at(-h), at(-2 * h)
            return {m: -(3 * l0[m] - 4 * l1[m] + l2[m]) / (2 * h) for m in self.muscles}
        lp, lm = at(h), at(-h)
        return {m: -(lp[m] - lm[m]) / (2 * h) for m in self.muscles}

    def rows(self, q_deg: tuple[float, float, float, float]) -> dict[str, dict[str, float]]:
        """Every output column except the pose, per muscle, at (elv, shoulder_elv, rot, elbow)."""
        q_rad = {name: 0.0 for name in INDEPENDENT}
        for name, value in zip(MA_COORDS, q_deg, strict=True):
            q_rad[name] = math.radians(value)
        out: dict[str, dict[str, float]] = {m: {} for m in self.muscles}
        fd = {}
        for coord in MA_COORDS:
            fine = self.fd_moment_arms(q_rad, coord, H_RAD)
            finer = self.fd_moment_arms(q_rad, coord, H_RAD / 10)
            fd[coord] = (fine, finer)
        self.pose(q_rad)  # last: the moment arms and lengths at the pose itself
        for m, muscle in self.muscles.items():
            row = out[m]
            row["mtu_length_m"] = muscle.getLength(self.state)
            for coord in MA_COORDS:
                row[f"ma_{coord}_m"] = muscle.computeMomentArm(
                    self.state, self.model.getCoordinateSet().get(coord)
                )
            for coord in MA_COORDS:
                row[f"fd_coupled_{coord}_m"] = fd[coord][0][m]
            for coord in MA_COORDS:
                fine, finer = fd[coord]
                row[f"fd_smooth_{coord}"] = int(abs(fine[m] - finer[m]) <= SMOOTH_TOL_M)
        return out


def _read_grid(path: Path) -> dict[tuple[tuple[float, ...], str], dict[str, str]]:
    with path.open(newline="") as f:
        return {
            (tuple(float(r[f"{c}_deg"]) for c in MA_COORDS), r["muscle"]): r
            for r in csv.DictReader(f)
        }


def check_against_reference(geometry: Geometry, check_csv: Path, lengths_csv: Path) -> bool:
    """Recompute CHECK_ROWS of the shared reference; True if all within CHECK_TOL_M.

    Moment arms and differences from moment_arms_fd_check.csv, the length from moment_arms.csv.
    """
    reference = _read_grid(check_csv)
    lengths = _read_grid(lengths_csv)
    compared = [
        "mtu_length_m",
        *(f"ma_{c}_m" for c in MA_COORDS),
        *(f"fd_coupled_{c}_m" for c in MA_COORDS),
    ]
    flags = [f"fd_smooth_{c}" for c in MA_COORDS]
    ok = True
    print(
        f"check against {check_csv.name} and {lengths_csv.name} "
        f"(tolerance {CHECK_TOL_M * 1e3:.2f} mm):"
    )
    for q_deg, muscle in CHECK_ROWS:
        ref = {
            **reference[(q_deg, muscle)],
            "mtu_length_m": lengths[(q_deg, muscle)]["mtu_length_m"],
        }
        new = geometry.rows(q_deg)[muscle]
        worst = max(abs(new[c] - float(ref[c])) for c in compared)
        same_flags = all(int(ref[c]) == new[c] for c in flags)
        row_ok = worst <= CHECK_TOL_M and same_flags
        ok = ok and row_ok
        pose = "/".join(f"{v:g}" for v in q_deg)
        print(
            f"  {muscle:8s} at {pose:12s} max |diff| {worst * 1e3:.5f} mm over {len(compared)} "
            f"values, flags {'equal' if same_flags else 'DIFFER'}: {'ok' if row_ok else 'FAIL'}"
        )
        for c in compared:
            print(f"    {c:28s} reference {float(ref[c]):+.7f}  now {new[c]:+.7f}")
    return ok


def write_rows(
    geometry: Geometry,
    poses_deg: Iterable[tuple[float, float, float, float]],
    muscles: tuple[str, ...],
    out: Path,
) -> int:
    """Write `COLUMNS` for `muscles` at each of `poses_deg` (elv, shoulder_elv, rot, elbow)."""
    n = 0
    with out.open("w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(COLUMNS)
        for q_deg in poses_deg:
            rows = geometry.rows(q_deg)
            for m in muscles:
                row = rows[m]
                values = [f"{v:g}" for v in q_deg] + [m]
                for c in COLUMNS[5:]:
                    v = row[c]
                    values.append(str(v) if isinstance(v, int) else f"{v:.7f}")
                writer.writerow(values)
                n += 1
    return n


def write_table(
    model: Path, poses_deg: Iterable[tuple[float, ...]], muscles: tuple[str, ...], out: Path
) -> None:
    """Start OpenSim, write `COLUMNS` for `muscles` at `poses_deg` into `out`, and report."""
    started_s = start_opensim()
    geometry = Geometry(model, muscles)
    n = write_rows(geometry, poses_deg, muscles, out)
    report_rows(n, out, geometry, started_s)


def model_and_out_parser(description: str, default_out: Path) -> argparse.ArgumentParser:
    """The scripts' arguments: --model (the .osim) and --out (the CSV written)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL)
    parser.add_argument("--out", type=Path, default=default_out)
    return parser


def start_opensim() -> float:
    """OpenSim's log cut to errors and its version printed; the start time [s]."""
    osim.Logger.setLevelString("error")
    print(osim.GetVersionAndDate(), flush=True)
    return time.perf_counter()


def report_rows(n: int, out: Path, geometry: Geometry, started_s: float) -> None:
    """Print what `write_rows` wrote, the assembly's largest shift and the time taken."""
    print(f"wrote {n} rows to {out}")
    print(f"largest coordinate change by Model.assemble: {geometry.max_assemble_shift_rad:.1e} rad")
    print(f"elapsed {time.perf_counter() - started_s:.1f} s")


def main() -> None:
    parser = model_and_out_parser(__doc__.splitlines()[0], DEFAULT_OUT)
    parser.add_argument("--check", type=Path, default=DEFAULT_CHECK)
    parser.add_argument("--lengths", type=Path, default=DEFAULT_LENGTHS)
    args = parser.parse_args()

    started_s = start_opensim()
    geometry = Geometry(args.model)
    if not check_against_reference(geometry, args.check, args.lengths):
        sys.exit("the recomputed rows do not match the reference; nothing written")
    poses = [(*shoulder, elbow) for shoulder in SHOULDER_POSES_DEG for elbow in ELBOW_DEG]
    n = write_rows(geometry, poses, MUSCLES, args.out)
    report_rows(n, args.out, geometry, started_s)


if __name__ == "__main__":
    main()
