"""OpenSim 4.6: how far MoBL-ARMS's own muscle paths jump over fine sweeps of the reference grid.

Run with a Python that has the `opensim` package (4.6), not exosim's:

    python make_path_jumps.py [--model MoBL_ARMS_model_for_mujoco.osim] [--out path_jumps.csv]

exosim checks its fitted paths for jumps (`exosim.model.path_continuity`): each sweep moves
one coordinate the muscle crosses in 1 deg steps through the grid's range (plane of
elevation 0-120, elevation 0-150, axial rotation -60-0, elbow flexion 0-90 deg), the others
at every grid value (elbow at 0 for the muscles that do not cross it). This script makes
the same sweeps on MoBL-ARMS with the couplers satisfied (`make_elbow_reference.Geometry`)
and finds every length jump, measuring each step between neighbouring samples i and i+1
by |dL_i - (dL_(i-1) + dL_(i+1)) / 2|, the length change not explained by the steps on
either side (microns on a smooth path; a wrap object switching on, or swallowing a path point,
shows as millimetres; where OpenSim's wrap solution fails, hundreds of millimetres). It
writes one row per jump (a step jumping by more than 0.5 mm, exosim's threshold for its
own paths, and by more than its neighbours): the muscle, the coordinate swept, the pose
at the start of the step [deg] and the jump [m].

This file imports no exosim code.
"""

from __future__ import annotations

import csv
import itertools
import math
import time

import numpy as np
from make_elbow_reference import HERE, Geometry, model_and_out_parser, start_opensim
from make_reference import INDEPENDENT

DEFAULT_OUT = HERE / "path_jumps.csv"
COORDINATES = ("elv_angle", "shoulder_elv", "shoulder_rot", "elbow_flexion")
GRID_VALUES_DEG = {
    "elv_angle": (0.0, 30.0, 60.0, 90.0, 120.0),
    "shoulder_elv": tuple(float(v) for v in range(0, 151, 15)),
    "shoulder_rot": (-60.0, -30.0, 0.0),
    "elbow_flexion": (0.0, 90.0),
}
SHOULDER = "DELT1 DELT2 DELT3 SUPSP INFSP SUBSC TMIN TMAJ PECM1 PECM2 PECM3 LAT1 LAT2 LAT3 CORB"
BIARTICULAR = "TRIlong BIClong BICshort"
STEP_DEG = 1.0
JUMP_M = 0.5e-3  # exosim.model.path_continuity.LENGTH_JUMP_M


def sweeps(crossed: tuple[str, ...]) -> list[tuple[str, np.ndarray]]:
    """(coordinate swept, (n, 4) poses [deg]) of every sweep over the `crossed` coordinates."""
    out = []
    for c in crossed:
        k = COORDINATES.index(c)
        values = GRID_VALUES_DEG[c]
        line = np.arange(values[0], values[-1] + STEP_DEG / 2, STEP_DEG)
        others = [
            GRID_VALUES_DEG[o] if o in crossed else (GRID_VALUES_DEG[o][0],)
            for o in COORDINATES
            if o != c
        ]
        for combo in itertools.product(*others):
            poses = np.empty((len(line), len(COORDINATES)))
            poses[:, [i for i in range(len(COORDINATES)) if i != k]] = combo
            poses[:, k] = line
            out.append((c, poses))
    return out


def jumps(geometry: Geometry, muscles: list[str], crossed: tuple[str, ...]) -> tuple[list, int]:
    """Every jump of `muscles` over the sweeps of `crossed`: (muscle, coordinate swept, pose
    at the start of the step [deg], jump [m]) per step that jumps by more than `JUMP_M` and
    more than the steps on either side (the steps next to a jump see half of it in their
    neighbours' mean); and the number of steps per muscle."""
    found, steps = [], 0
    for c, poses in sweeps(crossed):
        lengths = {m: [] for m in muscles}
        for pose in poses:
            q = {n: 0.0 for n in INDEPENDENT}
            q.update({name: math.radians(v) for name, v in zip(COORDINATES, pose, strict=True)})
            for m, value in geometry.lengths(q).items():
                if m in lengths:
                    lengths[m].append(value)
        steps += len(poses) - 1
        for m in muscles:
            d = np.diff(lengths[m])
            neighbours = np.empty_like(d)
            neighbours[1:-1] = 0.5 * (d[:-2] + d[2:])
            neighbours[0], neighbours[-1] = d[1], d[-2]
            jump = np.abs(d - neighbours)
            padded = np.concatenate([[0.0], jump, [0.0]])
            peak = (jump > JUMP_M) & (jump >= padded[:-2]) & (jump >= padded[2:])
            found += [(m, c, tuple(poses[i].tolist()), float(jump[i])) for i in peak.nonzero()[0]]
    return found, steps


def main() -> None:
    args = model_and_out_parser(__doc__.splitlines()[0], DEFAULT_OUT).parse_args()
    t0 = start_opensim()
    shoulder, biarticular = SHOULDER.split(), BIARTICULAR.split()
    geometry = Geometry(args.model, tuple(shoulder + biarticular))
    shoulder_jumps, shoulder_steps = jumps(geometry, shoulder, COORDINATES[:3])
    biarticular_jumps, biarticular_steps = jumps(geometry, biarticular, COORDINATES)
    every = shoulder_jumps + biarticular_jumps
    with args.out.open("w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(["muscle", "swept", *(f"{c}_deg" for c in COORDINATES), "length_jump_m"])
        for m, c, pose, jump in every:
            writer.writerow([m, c, *(f"{v:g}" for v in pose), f"{jump:.7f}"])
    for m in shoulder + biarticular:
        mine = [jump for muscle, _, _, jump in every if muscle == m]
        steps = shoulder_steps if m in shoulder else biarticular_steps
        print(
            f"{m:9s} {len(mine):4d} jumps in {steps} steps, largest "
            f"{max(mine, default=0.0) * 1e3:8.2f} mm"
        )
    print(f"wrote {len(every)} rows to {args.out}")
    print(f"elapsed {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
