"""OpenSim 4.6 lengths and moment arms of MoBL-ARMS's shoulder-crossing muscles at axial
rotations beyond the shared reference grid's.

Run with a Python that has the `opensim` package (4.6), not exosim's:

    python make_rotation_reference.py [--rotations -90 -75 10 20]
                                      [--model MoBL_ARMS_model_for_mujoco.osim]
                                      [--out rotation_moment_arms.csv]

The shared reference grid holds axial rotation at -60, -30 and 0 deg; MoBL-ARMS's
shoulder_rot range is -90 to +20 deg, and recorded arms go beyond the grid within it
(the bundled screwing trial's at +4 to +11 deg in its task window). This script
computes the same columns, with the same methods (`make_elbow_reference.Geometry`), on
the grid's planes of elevation (0-120 deg in 30) and elevations (0-150 deg in 15) at
the rotations given (default -90, -75, +10 and +20 deg: the rest of MoBL-ARMS's range),
elbow flexion 0 and 90 deg, pro_sup = deviation = flexion = 0.

This file imports no exosim code.
"""

from __future__ import annotations

import itertools

from make_elbow_reference import HERE, model_and_out_parser, write_table
from make_held_out_reference import MUSCLES

DEFAULT_OUT = HERE / "rotation_moment_arms.csv"
PLANE_DEG = (0.0, 30.0, 60.0, 90.0, 120.0)
ELEVATION_DEG = tuple(float(v) for v in range(0, 151, 15))
ELBOW_DEG = (0.0, 90.0)


def main() -> None:
    parser = model_and_out_parser(__doc__.splitlines()[0], DEFAULT_OUT)
    parser.add_argument("--rotations", type=float, nargs="+", default=[-90.0, -75.0, 10.0, 20.0])
    args = parser.parse_args()
    poses = itertools.product(PLANE_DEG, ELEVATION_DEG, args.rotations, ELBOW_DEG)
    write_table(args.model, poses, MUSCLES, args.out)


if __name__ == "__main__":
    main()
