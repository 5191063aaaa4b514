"""The project's muscle data, written from the MoBL-ARMS reference model.

Reads the reference folder (``muscles.csv`` and ``MoBL_ARMS_model_for_mujoco.osim``,
OpenSim's MoBL-ARMS, Saul et al. 2015; Holzbaur et al. 2005) and writes
``models/human/muscles.toml`` (per-muscle parameters under the MyoArm actuator names)
and ``models/human/muscle_curves.toml`` (the force–length splines all muscles share).
The written files are data with their sources; the build reads only them, so the
reference folder is needed only to regenerate them::

    python -m exosim.model.mobl_arms ../shared/reference/mobl-arms
"""

import argparse
import csv
import sys
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exosim.errors import ExosimError, ModelError
from exosim.model.muscle_curves import CURVES_PATH, SimmSpline
from exosim.model.muscles import DEFAULT_MUSCLES_PATH, fit_curve_shape, mujoco_curves

MUSCLES_CSV = "muscles.csv"
MODEL_FILE = "MoBL_ARMS_model_for_mujoco.osim"
MUSCLE_CLASS = "Schutte1993Muscle_Deprecated"
CURVE_NAMES = {"active": "active_force_length_curve", "passive": "passive_force_length_curve"}
# MoBL-ARMS names the finger flexors and extensors by digit letter (index, middle,
# ring, little); MyoArm by digit number (2-5). Checked on myo-sim 0.2.3: the forces
# of FDS2-5 and FDP2-5 are those of FDSI/M/R/L and FDPI/M/R/L.
DIGITS = {"I": "2", "M": "3", "R": "4", "L": "5"}
COMMAND = "python -m exosim.model.mobl_arms ../shared/reference/mobl-arms"
# Schutte's (1993) force–velocity constants, as OpenSim's Schutte1993Muscle_Deprecated
# (calcFiberVelocity) has them: the model file carries none of its own.
SCHUTTE_FORCE_VELOCITY = {"kv": 0.15, "slope_k": 0.13, "fmax": 1.4}
MAX_VELOCITY_L0_S = 10.0


@dataclass(frozen=True)
class ReferenceMuscle:
    """One row of MoBL-ARMS's ``muscles.csv`` (SI units, pennation in degrees)."""

    name: str
    max_isometric_force_N: float
    optimal_fibre_length_m: float
    tendon_slack_length_m: float
    pennation_deg: float


def myoarm_name(mobl_name: str) -> str:
    """The MyoArm actuator name of a MoBL-ARMS muscle (``FDSL`` -> ``FDS5``)."""
    for prefix in ("FDS", "FDP", "EDC"):
        if mobl_name.startswith(prefix) and mobl_name[3:] in DIGITS:
            return prefix + DIGITS[mobl_name[3:]]
    return mobl_name


def read_reference_muscles(reference_dir: Path) -> list[ReferenceMuscle]:
    """The rows of ``muscles.csv`` in `reference_dir`, in file order."""
    path = Path(reference_dir) / MUSCLES_CSV
    try:
        with path.open(newline="") as f:
            return [
                ReferenceMuscle(
                    row["name"],
                    float(row["max_isometric_force_N"]),
                    float(row["optimal_fiber_length_m"]),
                    float(row["tendon_slack_length_m"]),
                    float(row["pennation_angle_deg"]),
                )
                for row in csv.DictReader(f)
            ]
    except (OSError, KeyError, ValueError) as exc:
        raise ModelError(f"Cannot read the reference muscles {path}: {exc}.") from exc


def read_reference_curves(reference_dir: Path) -> dict[str, tuple[list[float], list[float]]]:
    """Curve key -> (x, y) of the SimmSpline all the model file's muscles share.

    Raises:
        ModelError: the file is unreadable, or two muscles have different curves.
    """
    path = Path(reference_dir) / MODEL_FILE
    try:
        muscles = list(ET.parse(path).getroot().iter(MUSCLE_CLASS))
        curves: dict[str, set[tuple[tuple[float, ...], tuple[float, ...]]]] = {}
        for muscle in muscles:
            for key, name in CURVE_NAMES.items():
                spline = muscle.find(f"SimmSpline[@name='{name}']")
                points = tuple(
                    tuple(float(v) for v in spline.findtext(axis).split()) for axis in "xy"
                )
                curves.setdefault(key, set()).add(points)
    except (OSError, ET.ParseError, AttributeError, ValueError) as exc:
        raise ModelError(f"Cannot read the muscle curves of {path}: {exc}.") from exc
    if not muscles or any(len(shapes) != 1 for shapes in curves.values()):
        raise ModelError(f"The muscles of {path} do not share one set of curves.")
    return {key: (list(x), list(y)) for key, ((x, y),) in curves.items()}


def curves_toml(curves: dict[str, tuple[list[float], list[float]]]) -> str:
    """The text of ``muscle_curves.toml``."""
    lines = [
        "# Muscle curves of MoBL-ARMS (Saul et al. 2015, Comput. Methods Biomech. Biomed.",
        "# Eng. 18(13):1445-1458; Holzbaur, Murray & Delp 2005, Ann. Biomed. Eng.",
        "# 33(6):829-840), shared by all 50 Schutte1993Muscle_Deprecated muscles of",
        "# MoBL_ARMS_model_for_mujoco.osim (O2MConverter, commit ad2599d5): the SimmSpline",
        "# points of active_force_length_curve and passive_force_length_curve, x in optimal",
        "# fibre lengths, y in max isometric forces, as in the file.",
        f"# Written by: {COMMAND}",
        "#",
        "# force_velocity: Schutte (1993) as OpenSim's Schutte1993Muscle_Deprecated",
        "# (calcFiberVelocity) has it (Schutte LM, Rodgers MM, Zajac FE, Glaser RM,",
        "# IEEE Trans. Rehabil. Eng. 1(2):109-125, 1993); see exosim.model.muscle_curves.",
        "",
    ]
    for key, (x, y) in curves.items():
        lines += [f"[{key}]", f"x = {_floats(x)}", f"y = {_floats(y)}", ""]
    lines.append("[force_velocity]")
    lines += [f"{key} = {value}" for key, value in SCHUTTE_FORCE_VELOCITY.items()]
    return "\n".join(lines) + "\n"


def muscles_toml(
    muscles: list[ReferenceMuscle],
    curve_shape: tuple[float, float, float],
    curve_rms: tuple[float, float],
) -> str:
    """The text of ``muscles.toml``.

    Args:
        muscles: the rows.
        curve_shape: MuJoCo's (lmin, lmax, fpmax).
        curve_rms: RMS error [F0] of MuJoCo's active and passive curves against Schutte's.
    """
    lmin, lmax, fpmax = curve_shape
    lines = [
        "# Muscle parameters exosim applies over myo-sim's, for every MyoArm muscle that",
        "# MoBL-ARMS has: max isometric force F0, optimal fibre length L0, tendon slack",
        "# length LTS and pennation at optimal fibre length, from the MoBL-ARMS model file",
        "# (Saul KR et al. 2015, Comput. Methods Biomech. Biomed. Eng. 18(13):1445-1458;",
        "# Holzbaur KRS, Murray WM, Delp SL 2005, Ann. Biomed. Eng. 33(6):829-840), as",
        "# OpenSim 4.6 reads it from MoBL_ARMS_model_for_mujoco.osim (reference muscles.csv).",
        f"# Written by: {COMMAND}",
        "#",
        "# Scaling with the subject: L0 and LTS are multiplied by the ratio of the scaled",
        "# to the unscaled musculotendon length in the default pose, as OpenSim's scale",
        "# tool does (OpenSim documentation, How Scaling Works, step 4; the muscles'",
        "# postScale); F0 is not scaled: the scale tool scales only length-dependent",
        "# properties.",
        "#",
        "# Columns: max_isometric_force_N, optimal_fibre_length_m, tendon_slack_length_m,",
        "# pennation_deg. A trailing comment gives the MoBL-ARMS name where it differs.",
        "",
        "[curve]",
        "# MuJoCo's muscle curves (the model's actuators; exosim.dynamics.hill evaluates",
        "# the splines themselves), fitted to MoBL-ARMS's Schutte (1993) splines",
        "# (muscle_curves.toml) by least squares over 0.4-1.6 L0",
        "# (exosim.model.muscles.fit_curve_shape); RMS error "
        f"{curve_rms[0]:.3f} F0 active, {curve_rms[1]:.3f} F0 passive.",
        "# lmin, lmax: force-length support [L0]; fpmax: passive force at (1 + lmax)/2 [F0].",
        "# vmax: maximum shortening velocity [L0/s], 10: the Schutte muscles' time_scale",
        "# 0.1 s in the file, and the value the reference's static optimisation used.",
        "# fvmax: lengthening force plateau [F0], Schutte's fmax 1.4.",
        f"lmin = {lmin:.3f}",
        f"lmax = {lmax:.3f}",
        f"fpmax = {fpmax:.3f}",
        f"vmax = {MAX_VELOCITY_L0_S}",
        f"fvmax = {SCHUTTE_FORCE_VELOCITY['fmax']}",
        "",
        "[muscles]",
    ]
    for m in muscles:
        name = myoarm_name(m.name)
        values = (
            m.max_isometric_force_N,
            m.optimal_fibre_length_m,
            m.tendon_slack_length_m,
            m.pennation_deg,
        )
        row = f"{name} = {_floats(values)}"
        lines.append(row + (f"  # {m.name}" if name != m.name else ""))
    return "\n".join(lines) + "\n"


def _floats(values: Sequence[float]) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def write_muscle_data(
    reference_dir: Path,
    *,
    muscles_path: Path = DEFAULT_MUSCLES_PATH,
    curves_path: Path = CURVES_PATH,
) -> None:
    """Write ``muscle_curves.toml`` and ``muscles.toml`` from `reference_dir`."""
    curves = read_reference_curves(reference_dir)
    Path(curves_path).write_text(curves_toml(curves))
    splines = {key: SimmSpline.from_points(x, y) for key, (x, y) in curves.items()}
    shape = fit_curve_shape(splines["active"], splines["passive"])
    length = np.linspace(0.4, 1.6, 121)
    fitted = mujoco_curves(length, lmin=shape[0], lmax=shape[1], fpmax=shape[2])
    rms = tuple(
        float(np.sqrt(np.mean((mine - np.maximum(splines[key](length), 0.0)) ** 2)))
        for mine, key in zip(fitted, ("active", "passive"), strict=True)
    )
    text = muscles_toml(read_reference_muscles(reference_dir), shape, rms)
    Path(muscles_path).write_text(text)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m exosim.model.mobl_arms", description=__doc__)
    parser.add_argument("reference_dir", type=Path, help="the MoBL-ARMS reference folder")
    args = parser.parse_args(argv)
    try:
        write_muscle_data(args.reference_dir)
    except ExosimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
