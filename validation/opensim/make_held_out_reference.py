"""OpenSim 4.6 lengths and moment arms of MoBL-ARMS's shoulder-crossing muscles at held-out poses.

Run with a Python that has the `opensim` package (4.6), not exosim's:

    python make_held_out_reference.py [--model MoBL_ARMS_model_for_mujoco.osim]
                                      [--out held_out_moment_arms.csv]

The muscle paths are fitted on the shared reference grid (plane of elevation 0-120 deg in
30 deg steps, elevation 0-150 in 15, axial rotation -60/-30/0, elbow 0/90). This script
computes the same columns, with the same methods (`make_elbow_reference.Geometry`), at
poses between the grid's: plane of elevation 15, 45, 75, 105 deg; elevation 22.5, 52.5,
82.5, 112.5, 142.5 deg; axial rotation -45, -15 deg; elbow flexion 0 and 45 deg;
pro_sup = deviation = flexion = 0. The fit never sees them, so they test the fitted
paths between the poses they were fitted on.

This file imports no exosim code.
"""

from __future__ import annotations

import itertools

from make_elbow_reference import HERE, model_and_out_parser, write_table

DEFAULT_OUT = HERE / "held_out_moment_arms.csv"
MUSCLES = tuple(
    "DELT1 DELT2 DELT3 SUPSP INFSP SUBSC TMIN TMAJ PECM1 PECM2 PECM3 LAT1 LAT2 LAT3 CORB "
    "TRIlong BIClong BICshort".split()
)
PLANE_DEG = (15.0, 45.0, 75.0, 105.0)
ELEVATION_DEG = (22.5, 52.5, 82.5, 112.5, 142.5)
ROTATION_DEG = (-45.0, -15.0)
ELBOW_DEG = (0.0, 45.0)


def main() -> None:
    args = model_and_out_parser(__doc__.splitlines()[0], DEFAULT_OUT).parse_args()
    poses = itertools.product(PLANE_DEG, ELEVATION_DEG, ROTATION_DEG, ELBOW_DEG)
    write_table(args.model, poses, MUSCLES, args.out)


if __name__ == "__main__":
    main()
