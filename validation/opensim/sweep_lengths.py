"""OpenSim 4.6 musculotendon lengths of MoBL-ARMS muscles over a fine sweep of one coordinate.

Run with a Python that has the `opensim` package (4.6), not exosim's:

    python sweep_lengths.py MUSCLE[,MUSCLE...] --sweep shoulder_elv --from 85 --to 150
        [--elv-angle 120] [--shoulder-elv 0] [--shoulder-rot -60] [--elbow-flexion 0]
        [--step 1] [--model MoBL_ARMS_model_for_mujoco.osim]

Prints one line per value of the swept coordinate [deg]: the lengths [mm], and after them the
largest second difference of a length, |L(q+h) − 2 L(q) + L(q−h)| [mm] (microns at 1° for a
smooth path; a wrap switch gives millimetres); ``nan`` where OpenSim's wrapping returns no
path. It shows where the reference grid's rows sit on a broken
stretch of OpenSim's own path, which `path_discontinuities.csv` (a 15 mm test against the
15° grid neighbours) does not catch. Posed as `make_elbow_reference.py` poses (couplers
followed, then `Model.assemble`). This file imports no exosim code.
"""

from __future__ import annotations

import argparse
import math

from make_elbow_reference import DEFAULT_MODEL, Geometry
from make_reference import INDEPENDENT  # this folder's case script: MoBL-ARMS's coordinates

SWEPT = ("elv_angle", "shoulder_elv", "shoulder_rot", "elbow_flexion")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("muscles", help="comma-separated MoBL-ARMS muscle names")
    parser.add_argument("--sweep", choices=SWEPT, required=True)
    parser.add_argument("--from", dest="start", type=float, required=True, help="[deg]")
    parser.add_argument("--to", dest="stop", type=float, required=True, help="[deg]")
    parser.add_argument("--step", type=float, default=1.0, help="[deg]")
    for name in SWEPT:
        parser.add_argument(f"--{name.replace('_', '-')}", type=float, default=0.0, help="[deg]")
    parser.add_argument("--model", default=DEFAULT_MODEL)
    args = parser.parse_args()

    muscles = tuple(args.muscles.split(","))
    geometry = Geometry(args.model, muscles)
    fixed = {name: math.radians(getattr(args, name)) for name in SWEPT}
    n = round((args.stop - args.start) / args.step) + 1
    values = [args.start + i * args.step for i in range(n)]
    rows = []
    for value in values:
        q = {name: 0.0 for name in INDEPENDENT}
        q.update(fixed)
        q[args.sweep] = math.radians(value)
        lengths = geometry.lengths(q)
        rows.append([lengths[m] * 1e3 for m in muscles])
    print(f"{args.sweep}_deg  " + "  ".join(muscles) + "  [mm]")
    for i, (value, row) in enumerate(zip(values, rows, strict=True)):
        if 0 < i < n - 1:
            second = [abs(rows[i + 1][k] - 2 * row[k] + rows[i - 1][k]) for k in range(len(row))]
            jump = f"{max(second):.3f}"
        else:
            jump = "-"
        lengths_mm = "  ".join(f"{v:9.3f}" for v in row)
        print(f"{value:8.2f}  {lengths_mm}   second difference {jump}")


if __name__ == "__main__":
    main()
