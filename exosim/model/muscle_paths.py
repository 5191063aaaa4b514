"""Corrections to MyoArm muscle paths.

The middle deltoid (DELT2). MoBL-ARMS routes DELT2 from the deltoid tuberosity
through a humeral via point that moves with shoulder rotation (a
MovingPathPoint, laterally on the humerus: 2–25 mm along the humerus' lateral
+z axis) and over the humeral head (wrap object DELT_TMAJ_LAT_PEC_CORBhh) to
the acromion. myo-sim 0.2.3 replaces the moving point with a fixed site,
``DELT2_DELT2-P2_r``, at z = −30.2 mm: on the medial side of the humerus, and
leaves the humeral-head wrap out of the path. The muscle line from the acromion
then runs through the humeral head, so DELT2 hardly abducts: its moment arm
about elevation in the abduction plane is −4.1 mm (an adductor) with the arm at
the side, where the middle deltoid is the prime abductor. Its two remaining
wraps (``delt2hum`` cylinder, ``Deltoid2`` sphere) are inactive from 0° to 60°
of elevation (removing them changes nothing there).

The fix puts the via point on the lateral side (the sign of z restored, the
other coordinates kept) and wraps the path over the humeral-head sphere, which
MyoArm's humerus already carries, on its lateral side.
"""

import mujoco
import numpy as np

from exosim.model.myoarm import side_name

HUMERAL_HEAD_WRAP = "DELT_TMAJ_LAT_PEC_CORBhh_sphere"
# The side site picks the lateral face of the humeral head: 50 mm along the
# humerus' lateral axis from the head centre, well outside the 30 mm sphere.
HEAD_SIDE_SITE_POS_M = (0.0, 0.0, 0.05)


def fix_middle_deltoid(spec: mujoco.MjSpec, side: str) -> None:
    """Reroute DELT2 of one arm (`side` "r" or "l") as described in the module docstring."""
    mirror = 1.0 if side == "r" else -1.0  # myo-sim mirrors the left arm in z
    via = spec.site(side_name("DELT2_DELT2-P2_r", side))
    via.pos = [via.pos[0], via.pos[1], mirror * abs(via.pos[2])]
    humerus = spec.body(side_name("humerus_r", side))
    head_side = humerus.add_site(
        name=side_name("DELT2_head_sidesite_r", side),
        pos=list(np.array(HEAD_SIDE_SITE_POS_M) * [1.0, 1.0, mirror]),
        group=3,
    )
    tendon_name = side_name("DELT2_tendon", side)
    old = spec.tendon(tendon_name)
    default, width, rgba = old.default(), old.width, list(old.rgba)
    spec.delete(old)
    tendon = spec.add_tendon(name=tendon_name, default=default, width=width, rgba=rgba)
    tendon.wrap_site(side_name("DELT2_DELT2-P1_r", side))
    tendon.wrap_site(via.name)
    tendon.wrap_geom(side_name(HUMERAL_HEAD_WRAP, side), head_side.name)
    tendon.wrap_site(side_name("DELT2_DELT2-P3_r", side))
    tendon.wrap_site(side_name("DELT2_DELT2-P4_r", side))
