"""OpenSim 4.6: what each of a MoBL-ARMS muscle's wrap objects adds to its path at given poses.

Run with a Python that has the `opensim` package (4.6), not exosim's:

    python wrap_contributions.py MUSCLE POSE [POSE ...] [--model MoBL_ARMS_model_for_mujoco.osim]

Each POSE is ``plane,elevation,rotation`` [deg] (elbow and wrist at 0). Prints, per pose,
the musculotendon length [mm] and the −dL/dq moment arms about elv_angle, shoulder_elv and
shoulder_rot [mm] (central differences, h = 0.5 deg, the couplers followed) with every wrap
object of the muscle's path active, then with each switched off in turn. A wrap object
whose switching off changes nothing does not touch the path there. Posed as
`make_elbow_reference.py` poses (couplers followed, then `Model.assemble`). This file
imports no exosim code.
"""

from __future__ import annotations

import argparse
import math

from make_elbow_reference import DEFAULT_MODEL, Geometry
from make_reference import INDEPENDENT  # this folder's case script: MoBL-ARMS's coordinates

SHOULDER = ("elv_angle", "shoulder_elv", "shoulder_rot")
STEP_RAD = math.radians(0.5)


def _wrap_objects(geometry: Geometry, muscle: str) -> dict:
    """The wrap objects of `muscle`'s path, by name."""
    wraps = geometry.muscles[muscle].getGeometryPath().getWrapSet()
    names = [wraps.get(i).getWrapObjectName() for i in range(wraps.getSize())]
    bodies = geometry.model.getBodySet()
    found = {}
    for b in range(bodies.getSize()):
        objects = bodies.get(b).getWrapObjectSet()
        for k in range(objects.getSize()):
            if objects.get(k).getName() in names:
                found[objects.get(k).getName()] = objects.get(k)
    return found


def _line(geometry: Geometry, muscle: str, q: dict[str, float]) -> str:
    def length(values: dict[str, float]) -> float:
        return geometry.lengths(values)[muscle]

    arms = [
        -(length({**q, c: q[c] + STEP_RAD}) - length({**q, c: q[c] - STEP_RAD})) / (2 * STEP_RAD)
        for c in SHOULDER
    ]
    return f"L {length(q) * 1e3:7.1f}  arms " + " ".join(f"{a * 1e3:6.1f}" for a in arms)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("muscle")
    parser.add_argument("poses", nargs="+", help="plane,elevation,rotation [deg]")
    parser.add_argument("--model", default=DEFAULT_MODEL)
    args = parser.parse_args()
    geometry = Geometry(args.model, (args.muscle,))
    wraps = _wrap_objects(geometry, args.muscle)
    print(f"{args.muscle}: length [mm], moment arms about {', '.join(SHOULDER)} [mm]")
    for pose in args.poses:
        angles = [math.radians(float(v)) for v in pose.split(",")]
        q = {name: 0.0 for name in INDEPENDENT} | dict(zip(SHOULDER, angles, strict=True))
        print(f"pose {pose}")
        for off in (None, *wraps):
            for name, wrap in wraps.items():
                wrap.set_active(name != off)
            geometry.state = geometry.model.initSystem()
            label = "all wraps" if off is None else f"without {off}"
            print(f"  {label:<22} {_line(geometry, args.muscle, q)}")
        for wrap in wraps.values():
            wrap.set_active(True)
        geometry.state = geometry.model.initSystem()


if __name__ == "__main__":
    main()
