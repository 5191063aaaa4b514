"""Skelex 360 parameters: read from models/skelex/params.toml and calibrated.toml."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

from exosim.errors import ModelError

__all__ = [
    "DEFAULT_CALIBRATED_PATH",
    "DEFAULT_PARAMS_PATH",
    "INCLINED_AXIS_KEYS",
    "SkelexParameters",
    "load_parameters",
]

DEFAULT_PARAMS_PATH = Path(__file__).resolve().parents[2] / "models" / "skelex" / "params.toml"
DEFAULT_CALIBRATED_PATH = DEFAULT_PARAMS_PATH.with_name("calibrated.toml")

CALIBRATED_KEYS = (
    "EI_Nm2",
    "initial_curvature_per_m",
    "base_tilt_deg",
    "shoulder_centre_in_top_frame_m",
    "cable_length_m",
    "cable_anchor_in_base_frame_m",
)
INCLINED_AXIS_KEYS = ("shoulder_axis_inclination_deg", "shoulder_axis_direction_deg")
"""Optional calibrated keys: the shoulder element's inclined axis. A calibrated.toml
without them describes the planar device (inclination 0)."""


@dataclasses.dataclass(frozen=True)
class SkelexParameters:
    """Geometry and stiffness of one side of the device (SI units, angles in rad).

    Attributes:
        beam_length_m: back frame length, clamped parts included [m].
        n_elements: co-rotational elements of the back frame.
        clamped_base_m: rigid length at the bottom [m].
        clamped_top_m: rigid length at the top [m].
        last_element_shortening_m: the last element is this much shorter [m].
        overhanging: first element simply supported (else clamped).
        max_element_rotation_rad: largest rotation of one element that the frame
            (and the element theory) allows [rad].
        EI_Nm2: bending stiffness of the back frame [N·m²].
        initial_curvature_per_m: unloaded curvature of the frame [1/m].
        base_tilt_rad: frame base axis from the trunk vertical, positive back [rad].
        shoulder_centre_in_top_frame_m: (along, across) shoulder rotation centre in
            the beam-top frame [m].
        v_angle_rad: angle between the shoulder element's two arms [rad].
        cable_length_m: cable length L_c [m].
        cable_anchor_in_base_frame_m: (along, across) cable anchor in the frame of the
            beam base [m].
        bc_range_m: (min, max) cable arm B_c [m].
        bc_levels_m: the device's B_c levels [m].
        ba_range_m: (min, max) support arm B_a [m].
        angle_range_rad: (min, max) shoulder flexion the device reaches [rad].
        shoulder_axis_inclination_rad: angle between the shoulder element's axis and
            the normal of the frame's plane [rad], in [0, 90°); 0 is the planar
            device of the study.
        shoulder_axis_direction_rad: which way the axis leans, as the angle in the
            frame's plane (trunk frame, from anterior towards superior) of its
            in-plane part [rad]: 0 leans it forward, so that the raised arm swings
            towards the midline; 180° outwards.
    """

    beam_length_m: float
    n_elements: int
    clamped_base_m: float
    clamped_top_m: float
    last_element_shortening_m: float
    overhanging: bool
    max_element_rotation_rad: float
    EI_Nm2: float
    initial_curvature_per_m: float
    base_tilt_rad: float
    shoulder_centre_in_top_frame_m: tuple[float, float]
    v_angle_rad: float
    cable_length_m: float
    cable_anchor_in_base_frame_m: tuple[float, float]
    bc_range_m: tuple[float, float]
    bc_levels_m: tuple[float, ...]
    ba_range_m: tuple[float, float]
    angle_range_rad: tuple[float, float]
    shoulder_axis_inclination_rad: float = 0.0
    shoulder_axis_direction_rad: float = 0.0

    def __post_init__(self) -> None:
        positive = (
            "beam_length_m",
            "EI_Nm2",
            "cable_length_m",
            "v_angle_rad",
            "max_element_rotation_rad",
        )
        for name in positive:
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ModelError(f"Skelex parameter {name} must be positive, got {value}.")
        inclination = self.shoulder_axis_inclination_rad
        if not (math.isfinite(inclination) and 0.0 <= inclination < math.pi / 2):
            raise ModelError(
                "Skelex parameter shoulder_axis_inclination_rad must be in [0, π/2), got "
                f"{inclination}."
            )
        if not math.isfinite(self.shoulder_axis_direction_rad):
            raise ModelError(
                "Skelex parameter shoulder_axis_direction_rad must be finite, got "
                f"{self.shoulder_axis_direction_rad}."
            )
        if self.n_elements < 2:
            raise ModelError(f"the back frame needs at least 2 elements, got {self.n_elements}.")

    def with_values(self, **changes) -> SkelexParameters:
        """A copy with some fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)


def _calibrated_path(params_path: Path) -> Path:
    return params_path.with_name("calibrated.toml")


def _read_toml(path: Path) -> dict:
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ModelError(f"parameter file {path} does not exist.") from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"parameter file {path} is not valid TOML: {exc}.") from None


def load_parameters(
    path: Path | str = DEFAULT_PARAMS_PATH,
    *,
    calibrated: dict | None = None,
    calibration: Path | str | None = None,
) -> SkelexParameters:
    """Read the device parameters.

    Args:
        path: params.toml; the calibrated values are read from calibrated.toml in
            the same folder unless given.
        calibrated: calibrated values by key (CALIBRATED_KEYS, and optionally
            INCLINED_AXIS_KEYS), overriding the file.
        calibration: a file in calibrated.toml's format (e.g. calibrated_inclined.toml,
            `exosim calibrate --inclined --write`) to read them from instead.

    Raises:
        ModelError: a file is missing or malformed, or a value is missing or invalid.
    """
    path = Path(path)
    raw = _read_toml(path)
    where = f"calibrated values for {path.parent}"
    if calibrated is None:
        source = _calibrated_path(path) if calibration is None else Path(calibration)
        calibrated = _read_toml(source).get("calibrated", {})
        where = f"the calibrated values in {source}"
    unknown = set(calibrated) - set(CALIBRATED_KEYS) - set(INCLINED_AXIS_KEYS)
    missing = set(CALIBRATED_KEYS) - set(calibrated)
    if unknown or missing:
        raise ModelError(
            f"{where} must be exactly {', '.join(CALIBRATED_KEYS)}, "
            f"optionally with {', '.join(INCLINED_AXIS_KEYS)}; "
            f"missing {sorted(missing) or 'none'}, unknown {sorted(unknown) or 'none'}. "
            f"Run `exosim calibrate` to write them."
        )
    try:
        beam, shoulder, ranges = raw["beam"], raw["shoulder"], raw["range"]
        support = beam["support"]
        if support not in ("overhanging", "clamped"):
            raise ModelError(f"beam.support must be 'overhanging' or 'clamped', got {support!r}.")
        return SkelexParameters(
            beam_length_m=float(beam["length_m"]),
            n_elements=int(beam["n_elements"]),
            clamped_base_m=float(beam["clamped_base_m"]),
            clamped_top_m=float(beam["clamped_top_m"]),
            last_element_shortening_m=float(beam["last_element_shortening_m"]),
            overhanging=support == "overhanging",
            max_element_rotation_rad=math.radians(beam["max_element_rotation_deg"]),
            EI_Nm2=float(calibrated["EI_Nm2"]),
            initial_curvature_per_m=float(calibrated["initial_curvature_per_m"]),
            base_tilt_rad=math.radians(calibrated["base_tilt_deg"]),
            shoulder_centre_in_top_frame_m=tuple(calibrated["shoulder_centre_in_top_frame_m"]),
            v_angle_rad=math.radians(shoulder["v_angle_deg"]),
            cable_length_m=float(calibrated["cable_length_m"]),
            cable_anchor_in_base_frame_m=tuple(calibrated["cable_anchor_in_base_frame_m"]),
            bc_range_m=tuple(v / 1000 for v in ranges["bc_mm"]),
            bc_levels_m=tuple(v / 1000 for v in ranges["bc_levels_mm"]),
            ba_range_m=tuple(v / 1000 for v in ranges["ba_mm"]),
            angle_range_rad=tuple(math.radians(v) for v in ranges["shoulder_angle_deg"]),
            shoulder_axis_inclination_rad=math.radians(
                calibrated.get("shoulder_axis_inclination_deg", 0.0)
            ),
            shoulder_axis_direction_rad=math.radians(
                calibrated.get("shoulder_axis_direction_deg", 0.0)
            ),
        )
    except KeyError as exc:
        raise ModelError(f"parameter file {path} lacks the value {exc.args[0]!r}.") from None
    except (TypeError, ValueError) as exc:
        raise ModelError(
            f"{where} are not all numbers of the right shape ({exc}); write them with "
            f"`exosim calibrate --write`."
        ) from None
