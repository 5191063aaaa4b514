"""The myo-sim MyoArm base model, loaded as an editable MjSpec.

exosim builds on myo-sim's ``myoarms`` model: both MyoArm arms (MoBL-ARMS,
Holzbaur et al. 2005; Saul et al. 2015) on myo-sim's anatomical torso. The
torso arrives welded to the world; `exosim.model.human` gives it a pelvis free
joint and a lumbar joint. ``myoarms`` is preferred over ``myotorso_arms``
because the latter adds 210 trunk muscles and a five-level lumbar spine tied
together by 13 coupling constraints that the shoulder study does not use, and
it costs more per frame (mj_inverse about 310 µs against 180 µs).
"""

import contextlib
import warnings
from collections.abc import Iterator

import mujoco
import myo_sim

BASE_MODEL = "myoarms"
SIDES = ("r", "l")

# myo-sim attaches its arm specs to the torso with an empty prefix and MuJoCo
# warns about it on every load; the names stay unique, so the warning is noise.
_EMPTY_PREFIX_WARNING = "Attaching a spec with an empty prefix"


@contextlib.contextmanager
def quiet_mujoco() -> Iterator[None]:
    """Silence MuJoCo's empty-prefix attach warning; pass other warnings on."""

    def forward(message: str) -> None:
        if _EMPTY_PREFIX_WARNING not in message:
            warnings.warn(f"MuJoCo: {message.strip()}", RuntimeWarning, stacklevel=2)

    mujoco.set_mju_user_warning(forward)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=_EMPTY_PREFIX_WARNING)
            yield
    finally:
        mujoco.set_mju_user_warning(None)


def load_base_spec() -> mujoco.MjSpec:
    """A fresh, uncompiled copy of myo-sim's bilateral MyoArm model."""
    with quiet_mujoco():
        return myo_sim.load_spec(BASE_MODEL)


PHANTOM_MARK = "phant"  # in the names of MoBL-ARMS's phantom (massless, numerical) bodies
# A phantom body's inertia is that of its own mass at this radius (chosen: negligible,
# positive; exosim.dynamics.inverse says why MoBL-ARMS's own is dropped).
PHANTOM_RADIUS_M = 0.01


def side_name(name: str, side: str) -> str:
    """The name of a right-arm element on `side` ("r" or "l").

    Right-arm names are myo-sim's own (``DELT1``, ``shoulder_elv_r``). myo-sim's
    mirrored left arm turns a trailing ``_r`` into ``_l`` (``shoulder_elv_l``)
    and appends ``_l`` to other names (``DELT1_l``, ``cmc_flexion_l``).
    """
    if side == "r":
        return name
    if name.endswith("_r"):
        return name[:-2] + "_l"
    return name + "_l"
