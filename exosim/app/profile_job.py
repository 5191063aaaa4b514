"""The device-profile job: solve every setting, fit gauss5, write tables and figures.

Outputs in the chosen directory (each file written to a temporary name and renamed
into place, so an interrupted run never leaves a half-written file):

- support_profile.csv: bc_mm, ba_mm, shoulder_angle_deg, support_force_N,
  support_torque_Nm, cable_force_N, spring_force_N, tip_deflection_mm;
- gauss5.json: per setting, bc_mm, ba_mm, rms_error_Nm, max_error_Nm and terms
  [{"a_Nm", "b_deg", "c_deg"}] of T(θ) = Σ a·exp(−((θ − b)/c)²), θ in degrees;
- support_force.png (like the paper's Figure 6) and beam_shapes.png (Figure A1).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import json
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from exosim.errors import ExosimError, SettingError
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.profile import Gauss5, SupportProfile, fit_gauss5, support_profile
from exosim.exo.skelex import DeviceSetting, SkelexChain
from exosim.review.figures import plot_beam_shapes, plot_support_profiles

__all__ = [
    "ProfileResult",
    "angle_sweep_deg",
    "gauss5_json",
    "run_profiles",
    "summary_rows",
    "write_outputs",
]

MAX_ANGLES = 100_000  # 0.0018° steps over the device's range; each angle takes ~0.4 ms
CSV_COLUMNS = (
    "bc_mm",
    "ba_mm",
    "shoulder_angle_deg",
    "support_force_N",
    "support_torque_Nm",
    "cable_force_N",
    "spring_force_N",
    "tip_deflection_mm",
)


@dataclasses.dataclass(frozen=True)
class ProfileResult:
    """One setting's profile and its five-term Gaussian fit."""

    profile: SupportProfile
    fit: Gauss5


def angle_sweep_deg(from_deg: float, to_deg: float, step_deg: float) -> np.ndarray:
    """Angles from from_deg to to_deg inclusive in steps of step_deg [deg].

    Raises:
        SettingError: a non-positive step, an empty range or more than MAX_ANGLES angles.
    """
    if not all(math.isfinite(v) for v in (from_deg, to_deg, step_deg)):
        raise SettingError(
            f"the sweep needs finite angles, got --from-deg {from_deg:g}, --to-deg {to_deg:g}, "
            f"--step-deg {step_deg:g}."
        )
    if not step_deg > 0:
        raise SettingError(f"the angle step must be positive, got {step_deg:g}°.")
    if not to_deg >= from_deg:
        raise SettingError(
            f"the sweep must run upwards: --from-deg {from_deg:g} is above --to-deg {to_deg:g}."
        )
    count = math.floor((to_deg - from_deg) / step_deg + 1e-9) + 1
    if count > MAX_ANGLES:
        raise SettingError(
            f"the sweep {from_deg:g}°–{to_deg:g}° in steps of {step_deg:g}° has {count:.3g} "
            f"angles, more than the {MAX_ANGLES} allowed; use a larger step."
        )
    return from_deg + step_deg * np.arange(count)


def run_profiles(
    bc_mm: Sequence[float],
    ba_mm: Sequence[float],
    angles_deg: np.ndarray,
    *,
    params: SkelexParameters | None = None,
) -> list[ProfileResult]:
    """Profiles and fits for every combination of the B_c and B_a values.

    All settings and angles are checked before any solving starts.

    Raises:
        SettingError: a value outside the device's range, or too few angles to fit.
        SolverError: the chain does not close at some angle.
    """
    params = params if params is not None else load_parameters()
    chain = SkelexChain(params)
    settings = [DeviceSetting.from_mm(bc, ba) for bc, ba in itertools.product(bc_mm, ba_mm)]
    for setting in settings:
        chain.check_setting(setting)
    chain.check_angles(np.radians(angles_deg))
    if len(angles_deg) < 15:
        raise SettingError(
            f"the sweep has {len(angles_deg)} angles but the five-term Gaussian fit needs at "
            f"least 15; use a smaller step."
        )
    results = []
    for setting in settings:
        profile = support_profile(setting, angles_deg, params=params)
        results.append(ProfileResult(profile, fit_gauss5(angles_deg, profile.support_torque_Nm)))
    return results


def summary_rows(results: Sequence[ProfileResult]) -> list[dict[str, float]]:
    """Per setting: maximum support, its angle and torque, and the fit's error."""
    rows = []
    for r in results:
        p, i = r.profile, r.profile.max_index
        rows.append(
            {
                "bc_mm": round(p.setting.bc_m * 1000, 6),
                "ba_mm": round(p.setting.ba_m * 1000, 6),
                "max_support_force_N": float(p.support_force_N[i]),
                "max_support_angle_deg": float(p.angles_deg[i]),
                "max_support_torque_Nm": float(p.support_torque_Nm.max()),
                "least_deformed_angle_deg": p.least_deformed_angle_deg,
                "gauss5_rms_error_Nm": r.fit.rms_error_Nm,
                "gauss5_max_error_Nm": r.fit.max_error_Nm,
            }
        )
    return rows


def _csv_text(results: Sequence[ProfileResult]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in results:
        p = r.profile
        for k, angle in enumerate(p.angles_deg):
            writer.writerow(
                [
                    f"{p.setting.bc_m * 1000:g}",
                    f"{p.setting.ba_m * 1000:g}",
                    f"{angle:g}",
                    f"{p.support_force_N[k]:.6f}",
                    f"{p.support_torque_Nm[k]:.6f}",
                    f"{p.cable_force_N[k]:.6f}",
                    f"{p.spring_force_N[k]:.6f}",
                    f"{p.tip_deflection_m[k] * 1000:.6f}",
                ]
            )
    return buffer.getvalue()


def gauss5_json(results: Sequence[ProfileResult]) -> str:
    """gauss5.json's text: per setting bc_mm, ba_mm, the fit's errors and its terms."""
    entries = [
        {
            "bc_mm": r.profile.setting.bc_m * 1000,
            "ba_mm": r.profile.setting.ba_m * 1000,
            "rms_error_Nm": r.fit.rms_error_Nm,
            "max_error_Nm": r.fit.max_error_Nm,
            "terms": r.fit.terms(),
        }
        for r in results
    ]
    return json.dumps(entries, indent=2) + "\n"


def write_outputs(results: Sequence[ProfileResult], out_dir: Path) -> list[Path]:
    """Write the CSV, the fits and the figures into out_dir; returns the paths.

    Raises:
        ExosimError: out_dir cannot be created or written.
    """
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=out_dir, prefix=".profile-") as staging:
            staging = Path(staging)
            (staging / "support_profile.csv").write_text(_csv_text(results), encoding="utf-8")
            (staging / "gauss5.json").write_text(gauss5_json(results), encoding="utf-8")
            profiles = [r.profile for r in results]
            plot_support_profiles(profiles, staging / "support_force.png")
            extremes = _shape_panels(profiles)
            plot_beam_shapes(extremes, staging / "beam_shapes.png")
            written = []
            for name in (
                "support_profile.csv",
                "gauss5.json",
                "support_force.png",
                "beam_shapes.png",
            ):
                os.replace(staging / name, out_dir / name)
                written.append(out_dir / name)
            return written
    except OSError as exc:
        raise ExosimError(
            f"cannot write the profile results to {out_dir}: {exc.strerror}."
        ) from None


def _shape_panels(profiles: Sequence[SupportProfile]) -> list[SupportProfile]:
    """The profiles with the smallest and largest B_c at the first B_a (Figure A1)."""
    ba = profiles[0].setting.ba_m
    same_ba = sorted((p for p in profiles if p.setting.ba_m == ba), key=lambda p: p.setting.bc_m)
    return [same_ba[0]] if len(same_ba) == 1 else [same_ba[0], same_ba[-1]]
